"""The dynamics seam (issue 12): the unit system a problem carries, and a second model of motion
that plugs into the same shape NLP, result sampling and verification with no edit to them."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from shaping import (
    HELIOCENTRIC,
    TWO_BODY,
    TWO_BODY_PLANAR,
    KeplerianBody,
    ShapingProblem,
    SolverOptions,
    build_shape,
    get_body,
    get_model,
    load_scenario,
    verify,
)
from shaping.constants import AU, MU_SUN


def test_heliocentric_units_are_the_canonical_ones():
    u = HELIOCENTRIC
    assert u.L == AU and u.mu == MU_SUN
    assert u.TIME == math.sqrt(AU**3 / MU_SUN)
    assert u.TIME / 86400.0 == pytest.approx(58.1324, rel=1e-5)  # a year is 2 pi TU
    assert u.V == pytest.approx(29784.7, rel=1e-5) and u.A == pytest.approx(u.V / u.TIME)
    tr = load_scenario("earth-mars").transfer
    assert tr.units is HELIOCENTRIC and tr.dynamics is TWO_BODY
    lo, _ = tr.tof_bounds
    assert lo == tr.tof_days[0] * 86400.0 / u.TIME


def test_unknown_model_and_mismatched_shape_are_clear_errors():
    with pytest.raises(ValueError, match="dynamics: unknown model"):
        get_model("n-body")
    tr = load_scenario("earth-mars").transfer
    with pytest.raises(ValueError, match="dynamics"):
        replace(tr, dynamics="two-body")
    with pytest.raises(ValueError, match="shape: the model 'two-body-planar'"):
        ShapingProblem(replace(tr, dynamics=TWO_BODY_PLANAR), build_shape("bezier", (8, 8, 6), 30))


def _coplanar(name: str, jd: float) -> KeplerianBody:
    a, e, _, raan, argp, M = get_body(name).elements(jd)
    return KeplerianBody(f"{name}-coplanar", a, e, 0.0, raan, argp, M, jd)


def test_planar_model_equals_the_3d_model_on_a_coplanar_transfer():
    """Earth-Mars with both orbits moved into the ecliptic: the planar model (z removed, two
    shaped coordinates) and the 3D model (whose z stays zero) reach the same optimum; the planar
    result samples and verifies through the same code as the 3D one."""
    sc = load_scenario("earth-mars")
    jd = sc.transfer.departure_jd
    tr3 = replace(sc.transfer, departure=_coplanar("earth", jd), arrival=_coplanar("mars", jd))
    tr2 = replace(tr3, dynamics=TWO_BODY_PLANAR)
    opts = SolverOptions(n_app=200, max_iter=500)
    r3 = ShapingProblem(tr3, build_shape("bezier", (10, 10, 6), 50), opts).solve()
    r2 = ShapingProblem(tr2, build_shape("bezier", (10, 10), 50), opts).solve()
    assert r3.success and r2.success
    assert r2.delta_v == pytest.approx(r3.delta_v, rel=1e-6)
    assert r2.tof == pytest.approx(r3.tof, rel=1e-6) and r2.n_rev == r3.n_rev
    # the same coefficients: the 3D vector has the z block (zeros) the planar one has not
    n_rz = sum(build_shape("bezier", (10, 10), 3).sizes)
    np.testing.assert_allclose(r2.x[:n_rz], r3.x[:n_rz], rtol=1e-6)
    np.testing.assert_allclose(r3.x[n_rz:-1], 0.0, atol=1e-9)
    assert abs(r3.state(r3.tof / 2)[0, 2]) < 1.0  # m: the 3D shape stays in the plane
    assert r2.thrust_cylindrical([0.0, r2.tof]).shape == (2, 2)
    v2, v3 = verify(r2), verify(r3)
    assert v2.position_error_km < 1.0 and v2.velocity_error_m_s < 1e-3
    assert v2.position_error_km == pytest.approx(v3.position_error_km, rel=0.5, abs=1e-3)
