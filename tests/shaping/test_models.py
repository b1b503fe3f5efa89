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
    Transfer,
    build_shape,
    get_body,
    get_model,
    load_scenario,
    verify,
)
from shaping.core.constants import AU, MU_SUN
from shaping.models import TANGENTIAL_PLANAR
from tests.rounding import ROUNDING_SENSITIVE  # noqa: E402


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
    n_rz = sum(build_shape("bezier", (10, 10), 3).sizes)
    p2 = ShapingProblem(tr2, build_shape("bezier", (10, 10), 50), opts)
    # from the 3D optimum's r and theta blocks: the same point is the planar optimum (from the
    # papers' guess each model may reach a different local optimum, as on an AMD EPYC machine:
    # 5594.88 km/s at 720 d for the 3D model against 5594.13 at 900 d for the planar one)
    r2 = p2.solve(np.concatenate([r3.x[:n_rz], r3.x[-1:]]))
    assert r3.success and r2.success and p2.solve().success
    assert r2.delta_v == pytest.approx(r3.delta_v, rel=1e-6)
    assert r2.tof == pytest.approx(r3.tof, rel=1e-6) and r2.n_rev == r3.n_rev
    # the same coefficients: the 3D vector has the z block (zeros) the planar one has not
    np.testing.assert_allclose(r2.x[:n_rz], r3.x[:n_rz], rtol=1e-6)
    np.testing.assert_allclose(r3.x[n_rz:-1], 0.0, atol=1e-9)
    assert abs(r3.state(r3.tof / 2)[0, 2]) < 1.0  # m: the 3D shape stays in the plane
    assert r2.thrust_cylindrical([0.0, r2.tof]).shape == (2, 2)
    v2, v3 = verify(r2), verify(r3)
    assert v2.position_error_km < 1.0 and v2.velocity_error_m_s < 1e-3
    assert v2.position_error_km == pytest.approx(v3.position_error_km, rel=0.5, abs=1e-3)


def _taheri_earth_mars(max_accel_du):
    """Taheri (2014) Table 2.1: circular coplanar Earth (r 1, theta 0) to Mars (r 1.5234,
    theta_f = 9.831 rad with N_rev 1) in T = 13.447 TU, thrust limit in DU/TU^2."""
    jd0, T, th_f = 2460000.5, 13.447, 9.831
    m0 = (th_f - 1.5234**-1.5 * T) % (2 * math.pi)
    earth = KeplerianBody("earth-circular", 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, jd0)
    mars = KeplerianBody("mars-circular", 1.5234, 0.0, 0.0, 0.0, 0.0, m0, jd0)
    days = T * HELIOCENTRIC.TIME / 86400.0
    return Transfer(earth, mars, jd0, (days, days), 1,
                    None if max_accel_du is None else max_accel_du * HELIOCENTRIC.A, dynamics=TANGENTIAL_PLANAR)


@ROUNDING_SENSITIVE
def test_tangential_thrust_ffs_on_taheri_table_2_1():
    """Planar FFS with the thrust along the velocity (eq. (2.10) in least squares at the
    discretisation points). At Table 2.1's n_r = 2, n_theta = 5 on 22 points the least-squares
    optimum leaves residuals of 1.7e-2: not a tangential-thrust trajectory (status 7; flown
    tangentially it misses Mars by 17 million km). With 8/10 terms on 80 points the
    unconstrained (UFF) and constrained (CFF, 0.02 DU/TU^2) problems solve, the CFF shape meets
    Mars within tens of km when flown, and a limit well below the dissertation's minimum (0.017
    DU/TU^2) does not solve."""
    opts = SolverOptions(n_app=300, max_iter=1000, limit_check=False)
    paper = ShapingProblem(_taheri_earth_mars(0.02), build_shape("fourier", (2, 5), 22), opts).solve()
    assert not paper.success and paper.status == 7 and "least squares" in paper.message
    assert 1e-2 < paper.residual_max < 5e-2 and paper.verification.position_error_km > 1e6
    shape = build_shape("fourier", (8, 10), 80)
    uff = ShapingProblem(_taheri_earth_mars(None), shape, opts).solve()
    cff = ShapingProblem(_taheri_earth_mars(0.02), shape, opts).solve()
    low = ShapingProblem(_taheri_earth_mars(0.012), shape, opts).solve()
    assert uff.success and cff.success and not low.success
    assert cff.peak_accel / HELIOCENTRIC.A <= 0.02 * (1 + 1e-6) < uff.peak_accel / HELIOCENTRIC.A
    assert cff.residual_max < 1e-4
    assert verify(cff).position_error_km < 100.0


def test_residuals_as_equality_rows_hold_at_the_nodes():
    """A model may impose its residuals as equalities instead (more free coefficients than
    nodes): eq. (2.10) then holds at every node to IPOPT's tolerance."""
    model = replace(TANGENTIAL_PLANAR, residual_objective=False)
    tr = replace(_taheri_earth_mars(0.03), dynamics=model)
    shape = build_shape("fourier", (4, 6), 10)
    r = ShapingProblem(tr, shape, SolverOptions(n_app=100, max_iter=300, limit_check=False)).solve()
    st = shape.states(r.problem.boundary.tau_conditions(r.x[-1]), r.x[:-1])
    assert np.max(np.abs(model.residuals(st, r.x[-1])[0])) < 1e-6


def test_geocentric_units_and_the_leo_geo_rendezvous_of_table_2_2():
    """Taheri (2014) Table 2.2 in its own units (1 DU = the Earth's radius, 1 TU = 806.8 s):
    LEO (6,570 km) to GEO (42,160 km) in 120,000 s, theta_f = 15 pi (7 revolutions), tangential
    thrust, Fourier 2/3 on 40 points. The unconstrained FFS (UFF) solves and, as the
    dissertation says, stays above the Earth's surface. (r_i = 1.0301 DU, not the table's
    1.0313: theta_dot_i = 0.95652 and 6,570 km say so; docs/conventions.md.)"""
    from shaping.models import GEOCENTRIC

    assert GEOCENTRIC.TIME == pytest.approx(806.8, abs=0.05)
    model = replace(TANGENTIAL_PLANAR, units=GEOCENTRIC)
    jd0, T = 2460000.5, 148.73
    ri, rf = 6570e3 / GEOCENTRIC.L, 42160e3 / GEOCENTRIC.L
    assert ri**-1.5 == pytest.approx(0.95652, abs=1e-4) and rf**-1.5 == pytest.approx(0.058842, abs=1e-5)
    m0 = (47.123 - rf**-1.5 * T) % (2 * math.pi)
    leo = KeplerianBody("leo", ri, 0.0, 0.0, 0.0, 0.0, 0.0, jd0, units=GEOCENTRIC)
    geo = KeplerianBody("geo", rf, 0.0, 0.0, 0.0, 0.0, m0, jd0, units=GEOCENTRIC)
    days = T * GEOCENTRIC.TIME / 86400.0
    assert days * 86400.0 == pytest.approx(120000.0, rel=1e-4)
    with pytest.raises(ValueError, match="departure: its states are in geocentric"):
        Transfer(leo, geo, jd0, (days, days), 7)  # the default model is heliocentric
    tr = Transfer(leo, geo, jd0, (days, days), 7, dynamics=model)
    shape = build_shape("fourier", (2, 3), 40)
    r = ShapingProblem(tr, shape, SolverOptions(n_app=300, max_iter=1000)).solve()
    # the dissertation's 2/3 terms meet eq. (2.10) only in least squares (status 7; 3/5 on 60
    # points and more solve: benchmarks/planar.py)
    assert r.status == 7 and r.n_rev == 7 and r.verification.position_error_km > 1e3
    st = shape.states(r.problem.boundary.tau_conditions(r.x[-1]), r.x[:-1], np.linspace(0.0, 1.0, 2001))
    assert st.r.min() >= ri * (1 - 1e-6) > 1.0
    assert r.state(0.0)[0, 0] == pytest.approx(6570e3, rel=1e-9)
