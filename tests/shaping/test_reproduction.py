"""Regression of the benchmark numbers against the papers' tables (benchmarks/reproduce_tables.py).

Reference values sit in each scenario's [reference] table with their source; the tolerances
are those issue 2 sets (lower delta-V than published always passes).
"""

from __future__ import annotations

import math

import pytest

from shaping import load_scenario

# (scenario, method, transfer changes, relative tolerance above the published delta-V)
FAST = [
    ("earth-mars", "bezier", {}, 0.01),        # Fan et al. 2020, Table 1: within 1%
    ("earth-dionysus", "bezier", {"n_rev": 3}, 0.03),    # Fan et al. 2020, Table 2: within 3%
    ("earth-mars", "fourier", {}, 0.02),       # Fan et al. 2020, Table 1 FFS row: within 2%
    ("earth-mars-ffs", "fourier", {}, 0.02),   # Taheri 2014, Table 4.2
]
SLOW = [
    ("earth-dionysus", "fourier", {"n_rev": 3}, 0.02),   # Fan et al. 2020, Table 2 FFS row
    ("earth-1989ml", "fourier", {}, 0.02),     # Taheri 2014, Table 4.3
    ("earth-tempel1", "fourier", {}, 0.02),    # Taheri 2014, Table 4.4
    # Taheri 2014, Table 4.5 read with its own T_a,max column (2.5e-4): see docs/conventions.md
    ("earth-dionysus-ffs", "fourier", {"max_accel": 2.5e-4}, 0.02),
]


def _check(name, method, changes, tol):
    sc = load_scenario(name)
    if changes:
        sc = sc.with_transfer(**changes)
    r = sc.problem(method).solve()
    ref = sc.reference[method]["delta_v_km_s"]
    assert r.success, r.message
    assert r.delta_v / 1e3 <= ref * (1 + tol), f"{name}/{method}: {r.delta_v / 1e3:.4f} km/s vs {ref}"
    assert r.max_accel_ratio <= 1 + 1e-6
    return r


@pytest.mark.parametrize(("name", "method", "changes", "tol"), FAST, ids=[f"{c[0]}-{c[1]}" for c in FAST])
def test_published_rows(name, method, changes, tol):
    _check(name, method, changes, tol)


@pytest.mark.slow
@pytest.mark.parametrize(("name", "method", "changes", "tol"), SLOW, ids=[f"{c[0]}-{c[1]}" for c in SLOW])
def test_published_rows_slow(name, method, changes, tol):
    _check(name, method, changes, tol)


def test_dionysus_both_readings_of_the_revolution_count():
    # Fan et al. 2020 say "the number of revolutions is 5" (Table 2: 16.379 km/s, 3238.41 days).
    # 3 whole revolutions (our convention) reproduce the table; the literal 5 in the eq. (5)
    # count is our 4 and costs about 16.76 km/s (docs/conventions.md).
    sc = load_scenario("earth-dionysus")
    r3 = sc.with_transfer(n_rev=3).problem("bezier").solve()
    r4 = sc.with_transfer(n_rev=4).problem("bezier").solve()
    assert r3.success and r4.success
    assert r3.n_rev == 3 and r4.n_rev == 4
    assert r3.delta_v / 1e3 == pytest.approx(16.379, rel=0.01)
    assert r3.tof_days == pytest.approx(3238.41, rel=0.02)
    assert r4.delta_v / 1e3 == pytest.approx(16.76, rel=0.01)


def test_dionysus_ffs_text_limit_matches_the_tabulated_final_mass():
    # Taheri 2014, Table 4.5: m_f = 2230.3203 kg from 4000 kg at Isp 3000 s, i.e. a rocket-equation
    # delta-V of 17.18 km/s, under the text's 8e-5 m/s^2 limit.
    r = load_scenario("earth-dionysus-ffs").problem().solve()
    dv_mass = 3000 * 9.80665 * math.log(4000 / 2230.3203) / 1e3
    assert r.success, r.message
    assert r.delta_v / 1e3 == pytest.approx(dv_mass, rel=0.03)
