"""Planar FFS with tangential thrust (Taheri 2014, chapter 2): free final angle, the central
body's surface, the inverse-polynomial peer, the chapter's scenarios and the tangential
verification."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from shaping import KeplerianBody, ShapingProblem, SolverOptions, Transfer, build_shape, verify
from shaping.config import ConfigError, load_scenario, parse_scenario
from shaping.models import GEOCENTRIC, HELIOCENTRIC, TANGENTIAL_PLANAR, Units
from shaping.shapes.families import make_family
from shaping.shapes.guesses import phasing_extreme, tanh_profile, two_cubic_profile
from shaping.shapes.shape import ShapedStates
from shaping.solvers import inverse_polynomial as ip
from tests.rounding import ROUNDING_SENSITIVE  # noqa: E402

JD0 = 2451545.0


def circular(units, r_i, r_f, theta_f, T, n_rev, limit_du=None, free=False):
    m0 = (theta_f - r_f**-1.5 * T) % (2 * math.pi)
    dep = KeplerianBody("dep", r_i, 0.0, 0.0, 0.0, 0.0, 0.0, JD0, units=units)
    arr = KeplerianBody("arr", r_f, 0.0, 0.0, 0.0, 0.0, m0, JD0, units=units)
    days = T * units.TIME / 86400.0
    return Transfer(dep, arr, JD0, (days, days), n_rev, None if limit_du is None else limit_du * units.A,
                    dynamics=replace(TANGENTIAL_PLANAR, units=units), free_theta_f=free)


@pytest.mark.parametrize("method,order", [("fourier", 2), ("fourier", 5), ("bezier", 4), ("bezier", 9)])
@pytest.mark.parametrize("free_end", [False, True])
def test_eliminated_coefficients_meet_the_imposed_conditions(method, order, free_end):
    fam = make_family(method, order, free_end=free_end)
    rng = np.random.default_rng(order)
    b = rng.normal(size=4)
    ends = np.array([0.0, 1.0])
    finals = []
    for _ in range(3):
        X = rng.normal(size=fam.n_free)
        c = fam.coefficients(b, X)
        q, q1 = fam.basis(ends, 0) @ c, fam.basis(ends, 1) @ c
        got = np.array([q[0], q[1], q1[0], q1[1]])
        imposed = list(fam.imposed)
        assert np.allclose(got[imposed], b[imposed], atol=1e-12)
        G, H = fam.reduced(ends, 0)
        assert np.allclose(G @ b + H @ X, q, atol=1e-12)  # the reduced form is the same curve
        finals.append(q[1])
    if free_end:
        assert fam.n_free == fam.n_coef - 3 and np.ptp(finals) > 1e-3  # the final value moves with X
    else:
        assert fam.n_free == fam.n_coef - 4


def test_free_end_fourier_matches_appendix_b2():
    """Eq. (B.6) in scaled time (q' = T q_dot): c1 = theta_i - c0/2 - sum_{n>=2} c_n,
    d1 = (q'(0) - q'(1)) / (2 pi) - sum_{odd n>=3} n d_n, d2 = (q'(0) + q'(1)) / (4 pi) -
    sum_{even n>=4} n d_n / 2; c2 is free."""
    n = 6
    fam = make_family("fourier", n, free_end=True)
    assert fam.fixed_coefficients == (1, 2, 4)  # a_1, b_1, b_2 of [a0, a1, b1, a2, b2, ...]
    rng = np.random.default_rng(3)
    b = rng.normal(size=4)
    c = fam.coefficients(b, rng.normal(size=fam.n_free))
    a, d = c[1::2], c[2::2]  # a_k (Taheri's c_k), b_k (d_k), k = 1..n
    k = np.arange(1, n + 1)
    assert c[1] == pytest.approx(b[0] - c[0] / 2 - a[1:].sum(), abs=1e-12)
    odd, even = (k >= 3) & (k % 2 == 1), (k >= 4) & (k % 2 == 0)
    assert d[0] == pytest.approx((b[2] - b[3]) / (2 * math.pi) - (k * d)[odd].sum(), abs=1e-12)
    assert d[1] == pytest.approx((b[2] + b[3]) / (4 * math.pi) - 0.5 * (k * d)[even].sum(), abs=1e-12)


def _ip_states(coef, theta):
    """Time derivatives of r and theta along an inverse-polynomial arc (analytic in theta)."""
    n = coef.size
    P = [np.polynomial.polynomial.polyder(coef, m) if m else coef for m in range(4)]
    u, u1, u2, u3 = (np.polynomial.polynomial.polyval(theta, p) for p in P)
    r = 1.0 / u
    r_th, r_thth = -u1 / u**2, (2 * u1**2 - u * u2) / u**3
    F = u**4 / (u + u2)  # theta_dot^2 (mu = 1)
    dF = (4 * u**3 * u1 * (u + u2) - u**4 * (u1 + u3)) / (u + u2) ** 2
    thd = np.sqrt(F)
    thdd = 0.5 * dF
    rd = r_th * thd
    rdd = r_thth * thd**2 + r_th * thdd
    assert n >= 6
    return ShapedStates(("r", "theta"), [r, rd, rdd, theta, thd, thdd])


def test_residual_vanishes_on_an_exact_tangential_arc():
    """Eq. (2.10) is zero along an inverse-polynomial arc, which flies tangential thrust exactly
    (Wall and Conway 2009), and not along a non-tangential one."""
    bc = ip.IPBoundary(1.0, 1.5, 0.0, 0.0, 1.0, 1.5**-1.5, 1.6 * math.pi)
    coef = ip.coefficients(bc, 7, 1e-3)
    th = np.linspace(0.0, bc.psi, 201)
    st = _ip_states(coef, th)
    res = TANGENTIAL_PLANAR.residuals(st, 1.0)[0]  # T = 1: tau-derivatives are time derivatives
    assert np.max(np.abs(res)) < 1e-12
    bent = ShapedStates(("r", "theta"), [st.r, st.r1, st.r2 + 0.01, st.th, st.th1, st.th2])
    assert np.max(np.abs(TANGENTIAL_PLANAR.residuals(bent, 1.0)[0])) > 1e-4


def test_inverse_polynomial_circular_orbit_is_a_coast():
    bc = ip.IPBoundary(1.0, 1.0, 0.0, 0.0, 1.0, 1.0, 3.0)
    for degree in (6, 7):
        c = ip.coefficients(bc, degree, 0.0)
        assert np.allclose(c, [1.0] + [0.0] * (degree - 1), atol=1e-12)
        assert ip.time_of_flight(c, 3.0) == pytest.approx(3.0, rel=1e-12)


def test_inverse_polynomial_reproduces_the_dissertation_leo_geo_statements():
    """Taheri 2014, section 2.4.2: the time-free ("6th degree") IP flies 7 revolutions in
    206,331.4 s; the fixed-time ("7th degree") IP at 120,000 s winds inside the Earth."""
    ri, rf = 6570e3 / GEOCENTRIC.L, 42160e3 / GEOCENTRIC.L
    tr = circular(GEOCENTRIC, ri, rf, 47.123, 148.73, 7)
    free = ip.solve(tr, 6, psi=15 * math.pi)
    assert free.success and free.tof == pytest.approx(206331.4, abs=2.0)
    fixed = ip.solve(tr, 7, psi=15 * math.pi)
    assert fixed.tof == pytest.approx(148.73 * GEOCENTRIC.TIME, rel=1e-8)
    assert fixed.below_surface and not fixed.success and "below the central body's surface" in fixed.message
    # an IP trajectory is an exact solution: flying its T_a along the velocity meets its end
    v = verify(free)
    assert v.position_error_km < 0.01 and v.velocity_error_m_s < 1e-3


def test_free_theta_f_ends_on_the_arrival_circle():
    """Appendix B.2: orbit raising onto GEO with theta_f free."""
    sc = load_scenario("leo-geo-raising")
    res = sc.problem().solve()
    assert res.success
    st = res.problem.shape.states(res.problem.boundary.tau_conditions(res.x[-1]), res.x[:-1], [1.0])
    rf = 42160e3 / GEOCENTRIC.L
    assert st.r[0] == pytest.approx(rf, abs=1e-10) and abs(st.r1[0]) < 1e-10
    assert st.th1[0] / res.x[-1] == pytest.approx(rf**-1.5, rel=1e-10)
    th_target = float(res.problem.boundary.arrival_state(res.x[-1])[1])
    assert abs(res.problem.theta_f(res.x) - th_target) > 1e-3  # not the target's angle: free
    assert res.radius_min >= GEOCENTRIC.surface
    assert res.summary()["theta_f_rad"] == pytest.approx(res.problem.theta_f(res.x))


def test_free_theta_f_shape_mismatch_and_non_circular_target_are_refused():
    tr = circular(GEOCENTRIC, 1.03, 6.61, 47.1, 148.7, 7, free=True)
    with pytest.raises(ValueError, match="theta_f is free"):
        ShapingProblem(tr, build_shape("fourier", (2, 4), 40))
    dep = KeplerianBody("dep", 1.03, 0.0, 0.0, 0.0, 0.0, 0.0, JD0, units=GEOCENTRIC)
    ecc = KeplerianBody("arr", 6.61, 0.1, 0.0, 0.0, 0.0, 0.0, JD0, units=GEOCENTRIC)
    with pytest.raises(ValueError, match="theta_f: a free final angle needs a circular"):
        Transfer(dep, ecc, JD0, (1.0, 1.0), 7, dynamics=replace(TANGENTIAL_PLANAR, units=GEOCENTRIC),
                 free_theta_f=True)


def test_bad_geocentric_inputs_are_named():
    low = KeplerianBody("low", 0.9, 0.0, 0.0, 0.0, 0.0, 0.0, JD0, units=GEOCENTRIC)
    ok = KeplerianBody("ok", 1.1, 0.0, 0.0, 0.0, 0.0, 0.0, JD0, units=GEOCENTRIC)
    with pytest.raises(ValueError, match="departure: its orbit's periapsis .* below the central body's surface"):
        Transfer(low, ok, JD0, (1.0, 1.0), 1, dynamics=replace(TANGENTIAL_PLANAR, units=GEOCENTRIC))
    with pytest.raises(ValueError, match="units: mu and the length unit"):
        Units.canonical("bad", -3.986e14, 6378e3)
    base = {"name": "x", "transfer": {"model": "tangential-planar", "central_body": "earth",
                                      "departure": {"circular_km": 6000}, "arrival": {"circular_km": 42160},
                                      "tof_s": 1e5, "n_rev": 3},
            "shape": {"method": "fourier", "order": {"r": 2, "theta": 3}, "nodes": 30}}
    with pytest.raises(ConfigError, match="transfer.departure: its orbit's periapsis"):
        parse_scenario(base)
    bad = {**base, "transfer": {**base["transfer"], "central_body": "moon"}}
    with pytest.raises(ConfigError, match="transfer.central_body: unknown central body 'moon'"):
        parse_scenario(bad)
    bad = {**base, "transfer": {**base["transfer"], "departure": {"circular_km": 7000}, "arrival": "mars",
                                   "departure_jd": JD0}}
    with pytest.raises(ConfigError, match="transfer.arrival: a geocentric .* takes circular orbits"):
        parse_scenario(bad)
    bad = {**base, "transfer": {**base["transfer"], "departure": {"circular_km": 7000}},
           "shape": {**base["shape"], "order": {"r": 2, "theta": 3, "z": 2}}}
    with pytest.raises(ConfigError, match="shape.order.z: unknown key"):
        parse_scenario(bad)
    bad = {**base, "transfer": {**base["transfer"], "departure": {"circular_km": 7000}, "tof_days": 1.0}}
    with pytest.raises(ConfigError, match="give exactly one of tof_days, tof_s, tof_tu"):
        parse_scenario(bad)
    with pytest.raises(ConfigError, match="shape.guess: expected one of"):
        parse_scenario({**base, "transfer": {**base["transfer"], "departure": {"circular_km": 7000}},
                        "shape": {**base["shape"], "guess": "spline"}})


def test_guess_profiles():
    tau = np.linspace(0.0, 1.0, 101)
    b = (1.03, 1.03, 0.0, 0.0)
    r = two_cubic_profile(tau, b, 0.4, 1.2)
    assert r[0] == pytest.approx(1.03) and r[-1] == pytest.approx(1.03)
    assert r.max() == pytest.approx(1.2) and tau[np.argmax(r)] == pytest.approx(0.4)
    assert np.all(np.diff(r[: 40]) >= 0) and np.all(np.diff(r[41:]) <= 0)
    assert phasing_extreme(1.0, 2.0, 2.0) == pytest.approx(1.0)  # the circular rate: no excursion
    th = tanh_profile(tau, (1.0, 6.6, 0, 0), 148.7, 2.0)
    assert th[0] == pytest.approx(1.0, abs=1e-6) and th[-1] == pytest.approx(6.6, abs=1e-6)
    with pytest.raises(ValueError, match="guess_join"):
        SolverOptions(guess="two-cubic", guess_join=1.5)


def test_chapter_two_scenarios_load_and_phasing_meets_its_limit():
    sc = load_scenario("leo-phasing-90")
    assert sc.transfer.units is GEOCENTRIC or sc.transfer.units == GEOCENTRIC
    assert sc.transfer.max_accel == pytest.approx(0.0204 * GEOCENTRIC.A)
    res = sc.problem().solve()
    assert res.success and res.max_accel_ratio <= 1.0 + 1e-6
    st = res.problem.shape.states(res.problem.boundary.tau_conditions(res.x[-1]), res.x[:-1], [1.0])
    assert st.r[0] == pytest.approx(6577.6e3 / GEOCENTRIC.L, abs=1e-10)  # back on r_i
    assert res.radius_min >= GEOCENTRIC.surface
    em = load_scenario("earth-mars-planar")
    assert em.transfer.units == HELIOCENTRIC and em.transfer.n_rev == 1
    assert float(em.problem().boundary.arrival_state(13.447)[1]) == pytest.approx(9.831, abs=1e-9)


@ROUNDING_SENSITIVE
def test_tangential_verification_converges_with_the_fourier_terms():
    """The residual is zero only at the points, so the forward integration with T_a along the
    velocity is the honest quality number: it shrinks as the series grows (Table 2.1's case)."""
    tr = circular(HELIOCENTRIC, 1.0, 1.5234, 9.831, 13.447, 1)
    opts = SolverOptions(n_app=300, max_iter=1000, limit_check=False)
    errs = []
    for orders, nodes in (((2, 5), 22), ((8, 10), 80)):
        res = ShapingProblem(tr, build_shape("fourier", orders, nodes), opts).solve()
        assert res.success
        errs.append(res.trim["miss_before_km"])  # the shape's own flight, before the trim
    assert errs[0] > 1e4 and errs[1] < 10.0


def test_solver_options_fingerprint_is_stable():
    """Stored sweeps (and the basin prior's labels) are keyed by this text: fields added later
    appear only when set, so a new default does not orphan a stored result."""
    o = SolverOptions(n_app=300, max_iter=500, graph="mx")
    assert o.fingerprint() == ("SolverOptions(n_app=300, limit_nodes=None, tof_starts=(), fallback_starts=(0.25, "
                               "0.5, 0.75), tol=1e-09, max_iter=500, ipopt={}, radius_floor=None, limit_check=True, "
                               "graph='mx')")
    assert SolverOptions(guess="tanh").fingerprint().endswith("graph='sx', guess='tanh')")


@ROUNDING_SENSITIVE
def test_gpm_refines_a_planar_case_as_the_3d_model():
    """A planar shape seeds the GPM of the same transfer in the 3D two-body model (z = 0, the
    thrust free in direction): the optimal-control value beside the shape's (benchmarks/planar.py;
    Taheri 2014, Table 2.3, 90-degree phasing)."""
    from shaping.models import TWO_BODY
    from shaping.solvers.refine import GPMProblem, RefineOptions

    sc = load_scenario("leo-phasing-90")
    shaped = sc.problem().solve()
    tr3 = replace(sc.transfer, dynamics=replace(TWO_BODY, units=sc.transfer.units))
    gpm = GPMProblem(tr3, RefineOptions(nodes=10, segments=12))
    out = gpm.solve(gpm.guess_from_shaping(shaped))
    assert out.success and out.max_accel_ratio <= 1.0 + 1e-6
    assert out.delta_v < shaped.delta_v  # free direction, optimal: 0.50 against 0.71 km/s
    assert out.verification.position_error_km < 1.0
    z = np.concatenate([x[:, 2] for x in out.X])
    assert np.max(np.abs(z)) < 1e-9
    with pytest.raises(ValueError, match="dynamics: the GPM refines 3D"):
        GPMProblem(sc.transfer)
    with pytest.raises(ValueError, match="theta_f: the GPM refines rendezvous"):
        raising = load_scenario("leo-geo-raising").transfer
        GPMProblem(replace(raising, dynamics=replace(TWO_BODY, units=raising.units)))


def test_result_repr_prints_even_with_nested_class_results():
    from shaping.strategies.revolutions import search

    sc = load_scenario("leo-phasing-90").with_transfer(n_rev="auto")
    p = sc.problem()
    found = search(sc.transfer, p.shape, p.options)
    text = repr(found)
    assert "delta_v" in text and "success" in text and "class_results" in found


# The flown correction (shaping.solvers.trim). Untrimmed flights of the built-ins' terms, from
# `python benchmarks/planar.py`: Earth-Mars 8/10 terms on 80 points miss by 22 km, the 90-degree
# phasing at the printed 3/6 terms by 3.2 km (its thrust on the limit over whole arcs).
TRIMMED_MISS_KM = 1e-3


@pytest.mark.parametrize("name", ["earth-mars-planar", "leo-phasing-90"])
def test_trim_makes_the_built_in_tangential_shape_fly_within_its_limit(name):
    from shaping.solvers.trim import CHECK_POINTS

    sc = load_scenario(name)
    res = sc.problem().solve()
    assert res.success, res.message
    assert res.trim["applied"], res.trim["reason"]
    assert res.trim["miss_before_km"] > 1.0
    v = verify(res)  # the result's thrust is the trimmed one
    assert v.position_error_km < TRIMMED_MISS_KM and v.velocity_error_m_s < 1e-3
    t = np.linspace(0.0, res.tof, CHECK_POINTS)
    peak = np.max(np.linalg.norm(res.thrust(t), axis=1))
    assert peak <= sc.transfer.max_accel * (1.0 + 1e-6)
    # the trim is a correction, not a new trajectory: the thrust moves by a small part of the limit
    shift = np.max(np.linalg.norm(res.thrust(t) - res.shape_thrust(t), axis=1))
    assert shift < 0.05 * sc.transfer.max_accel


def test_a_trims_flights_share_the_shapes_samples_and_fly_the_same_bits():
    """The trim's flights fit their thrust at the same times, so :func:`trimmed_thrust` keeps
    the shape's samples in the trim's memo: the thrust is the same to the bit with and without
    it, and the trim (Earth-Mars planar) gives the same coefficients and miss as its flights
    computed without the memo."""
    from shaping.solvers import trim as trim_mod

    res = load_scenario("earth-mars-planar").problem().solve()
    assert res.trim["applied"]
    c = np.asarray(res.trim["coefficients"])
    t = np.linspace(0.0, res.tof, 257)
    memo: dict = {}
    first = trim_mod.trimmed_thrust(res, c, t, memo)
    assert len(memo) == 1 and np.array_equal(first, trim_mod.trimmed_thrust(res, c, t))
    assert np.array_equal(trim_mod.trimmed_thrust(res, 2.0 * c, t, memo), trim_mod.trimmed_thrust(res, 2.0 * c, t))
    assert len(memo) == 1  # the second call's samples came from the memo
    again = trim_mod.trim(res)
    assert np.array_equal(again["coefficients"], c)
    plain = _trim_without_memo(trim_mod, res)
    assert np.array_equal(again["coefficients"], plain["coefficients"])
    assert again["verification"].position_error_km == plain["verification"].position_error_km
    assert again["flights"] == plain["flights"]


def _trim_without_memo(trim_mod, res):
    """:func:`trim` with every flight sampling the shape afresh."""
    keep = trim_mod._miss
    try:
        trim_mod._miss = lambda result, coefficients, index, memo=None: keep(result, coefficients, index, None)
        return trim_mod.trim(res)
    finally:
        trim_mod._miss = keep


def test_a_trim_beyond_the_limit_is_not_applied_and_says_why():
    """The 180-degree phasing (benchmarks/scenarios/: no built-in) misses by 264 km at 8/10
    terms; closing it would take 1.15 x its limit (`python benchmarks/planar.py`)."""
    import pathlib

    path = pathlib.Path(__file__).resolve().parents[2] / "benchmarks" / "scenarios" / "leo-phasing-180.toml"
    sc = load_scenario(path)
    res = ShapingProblem(sc.transfer, build_shape("fourier", (8, 10), 80), sc.shape_config().options()).solve()
    assert not res.success and res.status == 7
    assert not res.trim["applied"] and "x a_max" in res.trim["reason"]
    assert res.get("thrust_trim") is None
