"""The planar Earth-Moon CR3BP model (Taheri 2014, chapter 5): units, the forward equations
(Jacobi constant, the two primaries' frames), and the inverse dynamics against them."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from shaping.models import CR3BP_EARTH, CR3BP_MOON, EARTH_MOON, get_model
from shaping.models.cr3bp import (
    MU_RATIO,
    CR3BPPlanar,
    circular_orbit_state,
    from_barycentric,
    jacobi,
    to_barycentric,
)
from shaping.shapes.shape import ShapedStates

U = EARTH_MOON


def _integrate(model, state, t_end, thrust=None, rtol=1e-12):
    """Integrate canonical rotating states with the model's SI right-hand side."""
    scale = np.array([U.L] * 3 + [U.V] * 3)

    def f(t, y):
        a = np.zeros(3) if thrust is None else thrust(y)
        rd, vd = model.rhs(y[:3], y[3:], model.steer(y[3:], a * U.A) if thrust is not None else a, mu=U.mu)
        return np.concatenate([rd, vd])

    sol = solve_ivp(f, (0.0, t_end * U.TIME), np.asarray(state) * scale, method="DOP853", rtol=rtol,
                    atol=1e-9 * scale, dense_output=True)
    return sol, scale


def test_units_and_mass_ratio_match_section_5_9():
    assert MU_RATIO == pytest.approx(0.01215, abs=1e-5)  # Taheri 2014, section 5.2
    assert U.TIME / 86400.0 == pytest.approx(4.3424, abs=2e-4)  # section 5.9: 1 TU = 4.3424 d
    assert U.L == 384400e3
    assert get_model("cr3bp-planar-moon") is CR3BP_MOON
    with pytest.raises(ValueError, match="primary: expected 'earth' or 'moon'"):
        CR3BPPlanar(primary="sun")


def test_jacobi_constant_is_conserved_without_thrust():
    y0 = circular_orbit_state(100_000e3, 0.3)  # a perturbed orbit about the Earth, felt by the Moon
    sol, scale = _integrate(CR3BP_EARTH, y0, 5.0)
    C = jacobi(sol.y.T / scale)
    assert np.ptp(C) < 1e-8 and abs(C[0] - jacobi(y0)) < 1e-14  # DOP853 at rtol 1e-12


def test_earth_and_moon_centred_equations_are_one_motion():
    y0 = circular_orbit_state(300_000e3, 0.2)
    sol_e, scale = _integrate(CR3BP_EARTH, y0, 2.0)
    y0_m = from_barycentric(to_barycentric(y0, "earth"), "moon")
    sol_m, _ = _integrate(CR3BP_MOON, y0_m, 2.0)
    end_e = to_barycentric(sol_e.y[:, -1] / scale, "earth")
    end_m = to_barycentric(sol_m.y[:, -1] / scale, "moon")
    assert np.max(np.abs(end_e - end_m)) < 1e-9
    assert jacobi(y0, "earth") == pytest.approx(jacobi(y0_m, "moon"), abs=1e-13)


def _polar_states(model, sol, scale, times, thrust=None):
    """Polar coordinates and their time derivatives along an integrated arc (T = 1 TU, so
    tau-derivatives are time derivatives)."""
    rows = []
    for t in times:
        y = sol.sol(t) / scale
        p, v = y[:3], y[3:]
        a_si = model.rhs(y[:3] * U.L, y[3:] * U.V,
                         (np.zeros(3) if thrust is None else model.steer(y[3:], thrust(y) * U.A)))[1]
        a = np.array(a_si) / U.A
        r = math.hypot(p[0], p[1])
        th = math.atan2(p[1], p[0])
        rd = (p[0] * v[0] + p[1] * v[1]) / r
        thd = (p[0] * v[1] - p[1] * v[0]) / r**2
        rdd = (v[0] ** 2 + v[1] ** 2 + p[0] * a[0] + p[1] * a[1]) / r - rd**2 / r
        thdd = (p[0] * a[1] - p[1] * a[0]) / r**2 - 2.0 * rd * thd / r
        rows.append((r, rd, rdd, th, thd, thdd))
    cols = np.array(rows).T
    return ShapedStates(("r", "theta"), list(cols))


@pytest.mark.parametrize("model", [CR3BP_EARTH, CR3BP_MOON], ids=["earth", "moon"])
def test_inverse_dynamics_invert_the_forward_equations(model):
    """On a ballistic arc the inverse dynamics (eqs. (5.1)-(5.4)) give zero thrust; on an arc
    flown with T_a along the rotating velocity they give that thrust and a zero residual."""
    y0 = circular_orbit_state((60_000e3 if model.primary == "earth" else 8_000e3), 1.0, model.primary)
    times = np.linspace(0.0, 0.5 * U.TIME, 7)
    sol, scale = _integrate(model, y0, 0.5)
    st = _polar_states(model, sol, scale, times)
    a_r, a_th = model.control(st, 1.0)
    assert np.max(np.abs(a_r)) < 1e-8 and np.max(np.abs(a_th)) < 1e-8
    ta = 2e-3  # canonical, along the velocity

    def thrust(y):
        return ta * y[3:] / np.linalg.norm(y[3:])

    sol, scale = _integrate(model, y0, 0.5, thrust)
    st = _polar_states(model, sol, scale, times, thrust)
    assert np.max(np.abs(model.residuals(st, 1.0)[0])) < 1e-9
    assert np.allclose(model.thrust_magnitude(st, 1.0), ta, rtol=1e-6)


def test_circular_orbit_state_is_circular_about_its_primary():
    y = circular_orbit_state(1837.4e3, 0.0, "moon")  # 100 km above the Moon
    r = np.hypot(y[0], y[1])
    v_inertial = np.hypot(y[3], y[4] + r)  # add the frame's rotation back
    assert v_inertial == pytest.approx(math.sqrt(MU_RATIO / r), rel=1e-12)


def test_the_shape_nlp_flies_a_cr3bp_escape_arc():
    """The model plugs into the shape NLP unchanged: between the ends of an arc flown with
    constant tangential thrust from a 100,000 km orbit (1.5 TU, 1.5 turns in the rotating frame),
    Fourier 4/6 on 40 points meets eq. (5.6) well enough to fly to the end (verified)."""
    from shaping import ShapingProblem, SolverOptions, Transfer, build_shape
    from shaping.ephem.ephemeris import FixedState

    y0 = circular_orbit_state(100_000e3, 0.0)
    T, ta = 1.5, 3e-2

    def thrust(y):
        return ta * y[3:] / np.linalg.norm(y[3:])

    sol, scale = _integrate(CR3BP_EARTH, y0, T, thrust)
    yf = sol.y[:, -1] / scale
    dep = FixedState("start", tuple(y0[:3]), tuple(y0[3:]), U)
    arr = FixedState("end", tuple(yf[:3]), tuple(yf[3:]), U)
    days = T * U.TIME / 86400.0
    tr = Transfer(dep, arr, 2451545.0, (days, days), 1, None, dynamics=CR3BP_EARTH)
    res = ShapingProblem(tr, build_shape("fourier", (4, 6), 40), SolverOptions(max_iter=1000)).solve()
    assert res.success and res.verification.position_error_km < 10.0


def test_polar_and_rotating_frames_round_trip():
    """Earth-centred polar -> rotating Cartesian -> barycentric -> Moon-centred -> polar about the
    Moon, and back: the states of section 5.2's two coordinate systems (Figure 5.1)."""
    from shaping.core.frames import cartesian_to_cylindrical, cylindrical_to_cartesian
    from shaping.models.cr3bp import from_barycentric, to_barycentric

    rng = np.random.default_rng(5)
    for _ in range(20):
        polar_e = np.array([rng.uniform(0.02, 1.5), rng.uniform(-np.pi, np.pi), 0.0,
                            rng.normal(0, 0.3), rng.normal(0, 2.0), 0.0])
        pos, vel = cylindrical_to_cartesian(*polar_e)
        cart_e = np.array([*pos, *vel], dtype=float)
        cart_m = from_barycentric(to_barycentric(cart_e, "earth"), "moon")
        assert cart_m[0] == pytest.approx(cart_e[0] - 1.0, abs=1e-15)  # the Moon at (1, 0) from the Earth
        polar_m = np.array([float(v) for v in cartesian_to_cylindrical(cart_m[:3], cart_m[3:])])
        pos, vel = cylindrical_to_cartesian(*polar_m)
        back = from_barycentric(to_barycentric(np.array([*pos, *vel], dtype=float), "moon"), "earth")
        np.testing.assert_allclose(back, cart_e, atol=1e-13)
        again = np.array([float(v) for v in cartesian_to_cylindrical(back[:3], back[3:])])
        np.testing.assert_allclose(again[[0, 2, 3, 4, 5]], polar_e[[0, 2, 3, 4, 5]], atol=1e-12)
        assert np.cos(again[1] - polar_e[1]) == pytest.approx(1.0, abs=1e-12)


def test_orbits_below_either_surface_are_named():
    from shaping.core.constants import R_EARTH, R_MOON
    from shaping.missions.perkins import nondimensional_acceleration

    with pytest.raises(ValueError, match="below the earth's surface"):
        circular_orbit_state(R_EARTH - 1e3, primary="earth")
    with pytest.raises(ValueError, match="below the moon's surface"):
        circular_orbit_state(R_MOON - 1.0, primary="moon")
    with pytest.raises(ValueError, match="radius"):
        circular_orbit_state(float("nan"))
    circular_orbit_state(R_MOON + 100e3, primary="moon")  # Table 5.6's 100 km lunar orbit
    with pytest.raises(ValueError, match="max_accel"):
        nondimensional_acceleration(0.0, 3.986e14, R_EARTH + 315e3)
    with pytest.raises(ValueError, match="max_accel"):
        nondimensional_acceleration(-1e-3, 3.986e14, R_EARTH + 315e3)
