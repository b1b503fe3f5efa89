"""Gauss pseudospectral refinement (issue 3)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.special import roots_legendre

from shaping import FixedState, KeplerianBody, Transfer, get_body, load_scenario, verify
from shaping.core.constants import AU, DAY
from shaping.models import HELIOCENTRIC as _U
from shaping.solvers.gpm_collocation import differentiation_matrix, lagrange_interpolate
from shaping.solvers.refine import GPMProblem, RefineOptions, Spacecraft
from tests.rounding import ROUNDING_SENSITIVE  # noqa: E402

# Fan et al. 2020, Table 1 (GPM row): 5.674 km/s at 889.11 days; "within 0.5% counts" (issue 3)
FAN_EM_GPM_DV_KM_S = 5.674
# Fan et al. 2020, Table 2 (GPM row): 11.254 km/s; issue 3 asks for "at or below within 1%"
FAN_ED_GPM_DV_KM_S = 11.254


@pytest.mark.parametrize("n", [4, 10, 20])
def test_collocation_is_exact_for_polynomials(n):
    tau, w = roots_legendre(n)
    pts = np.concatenate([[-1.0], tau])
    D = differentiation_matrix(pts)[1:]
    rng = np.random.default_rng(n)
    c = rng.normal(size=n + 1)  # x(tau) of degree n: its derivative is collocated exactly
    x = np.polynomial.polynomial.polyval(pts, c)
    dx = np.polynomial.polynomial.polyval(tau, np.polynomial.polynomial.polyder(c))
    np.testing.assert_allclose(D @ x, dx, atol=1e-9 * np.max(np.abs(dx)))
    # Gauss quadrature gives the end value exactly for x' of degree <= 2n - 1
    assert x[0] + w @ dx == pytest.approx(np.polynomial.polynomial.polyval(1.0, c), abs=1e-10)
    xs = np.linspace(-1, 1, 7)
    np.testing.assert_allclose(lagrange_interpolate(pts, x[:, None], xs)[:, 0],
                               np.polynomial.polynomial.polyval(xs, c), atol=1e-9)


def test_coast_arc_matches_kepler_propagation():
    body = KeplerianBody.from_elements("orbit", 1.3, 0.2, 5.0, 40.0, 60.0, 10.0, 2460000.0)
    T_days = 300.0
    target = FixedState.from_si("there", body.state_si(2460000.0 + T_days))
    tr = Transfer(body, target, 2460000.0, (T_days, T_days), n_rev=0, max_accel=1e-4)
    g = GPMProblem(tr, RefineOptions(nodes=12, segments=4))
    T = T_days * DAY / _U.TIME
    # start from the coast itself, perturbed: the transcription must come back to it
    guess = g.guess_from_cartesian(T, lambda t: body.state_si(2460000.0 + t / DAY) * 1.001,
                                   lambda t: np.full((len(t), 3), 1e-6))
    r = g.solve(guess)
    assert r.success, r.message
    assert r.delta_v < 0.05  # m/s: a coast, up to the smoothing of |u|
    t = g.node_times(r.T).ravel() * _U.TIME
    np.testing.assert_allclose(r.state(t)[:, :3] / AU, body.state_si(2460000.0 + t / DAY)[:, :3] / AU, atol=1e-8)


@pytest.fixture(scope="module")
def em_refined():
    sc = load_scenario("earth-mars")
    shaped = sc.problem("bezier").solve()
    gpm = sc.gpm_problem()
    return shaped, gpm, gpm.solve(gpm.guess_from_shaping(shaped))


def test_earth_mars_min_dv_reproduces_fan_gpm(em_refined):
    shaped, gpm, r = em_refined
    assert r.success, r.message
    assert r.delta_v / 1e3 <= FAN_EM_GPM_DV_KM_S * 1.005
    assert r.delta_v < shaped.delta_v
    assert r.max_accel_ratio <= 1 + 1e-6
    assert 850 < r.tof_days < 950  # Fan et al.: 889.11 days
    # bang-bang-like: most of the time at the limit or coasting
    a = np.linalg.norm(r.control(r.control_times()), axis=1) / gpm.transfer.max_accel
    assert np.mean((a > 0.95) | (a < 0.05)) > 0.8
    v = verify(r)
    assert v.position_error_km < 1e4 and v.velocity_error_m_s < 1.0


def test_shaping_warm_start_beats_naive(em_refined):
    _, gpm, r = em_refined
    naive = gpm.solve(gpm.naive_guess())
    assert not naive.success or naive.nit > r.nit


def test_min_fuel_mass_and_thrust_limit():
    sc = load_scenario("earth-mars")
    shaped = sc.problem("bezier").solve()
    gpm = sc.gpm_problem(problem="min-fuel")
    r = gpm.solve(gpm.guess_from_shaping(shaped))
    assert r.success, r.message
    m0 = sc.spacecraft.mass_kg
    assert 0 < r.final_mass < m0
    assert r.delta_v == pytest.approx(sc.spacecraft.isp_s * 9.80665 * math.log(m0 / r.final_mass), rel=1e-12)
    fmax = np.max(np.linalg.norm(r.control(r.control_times()), axis=1))
    assert fmax <= r.max_thrust * (1 + 1e-6)
    assert r.delta_v < shaped.delta_v


def test_bad_input_names_the_field():
    tr = load_scenario("earth-mars").transfer
    with pytest.raises(ValueError, match="spacecraft"):
        GPMProblem(tr, RefineOptions(problem="min-fuel"))
    with pytest.raises(ValueError, match="nodes"):
        RefineOptions(nodes=3)
    with pytest.raises(ValueError, match="problem"):
        RefineOptions(problem="max-fun")
    with pytest.raises(ValueError, match="bound"):
        RefineOptions(bound="box")
    with pytest.raises(ValueError, match="spacecraft.isp_s"):
        Spacecraft(1000.0, -5.0)
    g = GPMProblem(tr, RefineOptions(problem="min-fuel"), Spacecraft(1000.0, 3000.0))
    with pytest.raises(ValueError, match="spacecraft.max_thrust_n"):
        g.solve(g.naive_guess())


def test_infeasible_refinement_is_reported():
    tr = Transfer(get_body("earth"), get_body("mars"), 2461102.0, (300.0, 300.0), n_rev=0, max_accel=1e-6)
    g = GPMProblem(tr, RefineOptions(nodes=8, segments=4, max_iter=300))
    r = g.solve(g.naive_guess())
    assert not r.success
    assert "IPOPT" in r.message


def test_free_departure_date_within_a_window():
    from dataclasses import replace

    sc = load_scenario("earth-mars")
    shaped = sc.problem("bezier").solve()
    sc = replace(sc, refine=replace(sc.refine, departure_window_days=(-20.0, 20.0)))
    gpm = sc.gpm_problem()
    r = gpm.solve(gpm.guess_from_shaping(shaped))
    assert r.success, r.message
    assert abs(r.departure_jd - sc.transfer.departure_jd) <= 20.0 + 1e-6
    assert r.delta_v / 1e3 <= FAN_EM_GPM_DV_KM_S * 1.005
    v = verify(r)  # integrates from the departure state at the optimised date
    assert v.position_error_km < 1e4


def test_component_bounds_allow_more_than_the_magnitude(em_refined):
    """Each inertial component within +-a_max contains the ball |u| <= a_max: the optimum can
    only be lower, the components stay within the limit, the magnitude may exceed it."""
    shaped, _, ball = em_refined
    gpm = load_scenario("earth-mars").gpm_problem(bound="components")
    r = gpm.solve(gpm.guess_from_shaping(shaped))
    assert r.success, r.message
    assert r.delta_v <= ball.delta_v * (1 + 1e-4)
    amax = gpm.transfer.max_accel
    u = r.control(r.control_times())
    assert np.max(np.abs(u)) <= amax * (1 + 1e-6)
    assert r.max_accel_ratio == pytest.approx(np.max(np.abs(u)) / amax, rel=1e-9)
    assert np.max(np.linalg.norm(u, axis=1)) > 1.2 * amax


def test_refinement_keeps_the_revolution_class():
    """The cylindrical transcription flies the warm start's revolutions: the refined azimuth
    ends 2 pi K from the target's, K that of the shape."""
    sc = load_scenario("earth-mars")
    shaped = sc.problem("bezier").solve()
    gpm = sc.gpm_problem()
    guess = gpm.guess_from_shaping(shaped)
    r = gpm.solve(guess)
    th = r.cylindrical(np.array([0.0, r.tof]))[:, 1]
    assert r.n_rev == int(math.floor((th[1] - th[0]) / (2 * math.pi)))
    assert gpm.turns_of({"X": r.X, "T": r.T}) == gpm.turns_of(guess)


@ROUNDING_SENSITIVE
def test_earth_dionysus_min_dv_reaches_fan_gpm():
    """Fan et al. settings (a_max 8e-5, departure JD 2458925.5, time free), warm-started from the
    Bezier shape of the 5-revolution class (our N_rev = whole revolutions; docs/conventions.md)."""
    sc = load_scenario("earth-dionysus").with_transfer(n_rev=5)
    shaped = sc.problem("bezier").solve()
    gpm = sc.gpm_problem(segments=24)  # the fixed mesh of benchmarks/refine.py
    r = gpm.solve(gpm.guess_from_shaping(shaped))
    assert r.success, r.message
    assert r.delta_v / 1e3 <= FAN_ED_GPM_DV_KM_S * 1.01
    assert r.max_accel_ratio <= 1 + 1e-6
    assert r.verification.position_error_km < 1.5e5


@pytest.mark.parametrize("name, gpops_dv_km_s", [
    ("earth-mars-ffs", 5.7077),  # Taheri 2014, Table 4.2 (GPOPS), T_max 0.15 N
    ("earth-1989ml", 4.021),     # Table 4.3 (GPOPS), T_max 0.3015 N
    ("earth-tempel1", 11.48),    # Table 4.4 (GPOPS), T_max 0.5912 N
])
def test_min_fuel_reproduces_taheri_gpops_within_2_percent(name, gpops_dv_km_s):
    sc = load_scenario(name)
    gpm = sc.gpm_problem()
    r = gpm.solve(gpm.guess_from_shaping(sc.problem("fourier").solve()))
    assert r.success, r.message
    assert r.delta_v / 1e3 == pytest.approx(gpops_dv_km_s, rel=0.02)
    assert r.max_thrust <= sc.spacecraft.max_thrust_n * (1 + 1e-6)


def test_guess_is_a_dataclass_and_mappings_still_work():
    from shaping.solvers.refine import Guess

    sc = load_scenario("earth-mars")
    gpm = sc.gpm_problem()
    g = gpm.naive_guess()
    assert isinstance(g, Guess) and g.kind == "naive" and len(g.X) == gpm.K
    again = Guess.of({"T": g.T, "X": list(g.X), "U": list(g.U)})
    assert again.kind == "user" and again.T == g.T
    with pytest.raises(ValueError, match="guess: missing 'U'"):
        Guess.of({"T": g.T, "X": g.X})
    with pytest.raises(ValueError, match="guess: expected"):
        gpm.solve(42)


def test_phases_burn_coast_burn_with_their_own_durations():
    """Earth-Mars min-dV as three phases (burn, coast, burn) with their own duration variables:
    the coast arc's controls stay zero, the durations add up to the time of flight, the result
    verifies. One phase of K segments is the unphased mesh."""
    from shaping.solvers.refine import Phase

    sc = load_scenario("earth-mars")
    shaped = sc.problem("bezier").solve()
    opts = RefineOptions(nodes=8, segments=12)
    one = GPMProblem(sc.transfer, opts)
    r1 = one.solve(one.guess_from_shaping(shaped))
    same = GPMProblem(sc.transfer, opts, phases=[Phase(1.0, 12)])
    r1b = same.solve(same.guess_from_shaping(shaped))
    assert r1.success and r1b.success
    assert r1b.delta_v == pytest.approx(r1.delta_v, rel=1e-6)
    gpm = GPMProblem(sc.transfer, opts, phases=[Phase(0.35, 5), Phase(0.3, 3, coast=True), Phase(0.35, 5)])
    assert gpm.K == 13 and list(gpm.coasting) == [False] * 5 + [True] * 3 + [False] * 5
    r = gpm.solve(gpm.guess_from_shaping(shaped))
    assert r.success, r.message
    assert sum(r.durations) == pytest.approx(r.T, rel=1e-12)
    assert all(np.all(u == 0.0) for u in r.U[5:8])
    t_coast = np.linspace(r.edges()[5], r.edges()[8], 7)[1:-1] * _U.TIME
    assert np.allclose(r.control_cylindrical(t_coast), 0.0)
    # the Earth-Mars min-dV optimum is burn-coast-burn (Fan et al. Fig. 8): a coast phase costs
    # nothing, and free durations put the mesh edges on the switches (5.67518 against 5.67532
    # km/s on 12 equal segments)
    assert r.delta_v == pytest.approx(r1.delta_v, rel=1e-3)
    assert r.verification.position_error_km < 1e3
    summary = r.summary()
    assert [p["coast"] for p in summary["phases"]] == [False, True, False]
    with pytest.raises(ValueError, match="phases: the fractions"):
        GPMProblem(sc.transfer, opts, phases=[Phase(0.5, 2), Phase(0.4, 2)])
    with pytest.raises(ValueError, match="breaks"):
        gpm.with_breaks(np.linspace(0, 1, 5))
