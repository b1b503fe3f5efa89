"""Shared fixtures and reference tolerances (units in the names)."""

from __future__ import annotations

import os

import pytest

# Tests build their NLPs: no compiled graphs read from or compiled into the user's cache
# (shaping.solvers.graph_cache); tests/shaping/test_graph_cache.py sets its own folder and mode.
os.environ["SHAPING_GRAPH_CACHE"] = "off"

from shaping import load_scenario

# Fan et al. 2020, Table 1 (Bezier row): delta-V 5.705 km/s, TOF 874.26 days.
FAN_EM_BEZIER_DV_KM_S = 5.705
FAN_EM_BEZIER_TOF_DAYS = 874.26
#: "within 1% counts as reproduced" (issue 2)
REPRODUCE_REL = 0.01
LIMIT_RATIO_TOL = 1e-6
VERIFY_POS_KM = 10.0
VERIFY_VEL_M_S = 0.01


@pytest.fixture(scope="session")
def earth_mars():
    return load_scenario("earth-mars")


@pytest.fixture(scope="session")
def earth_mars_result(earth_mars):
    return earth_mars.problem("bezier").solve()
