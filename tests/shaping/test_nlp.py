"""The shaping NLP: derivatives, the Earth-Mars reproduction, limits and failures."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from shaping import ShapingProblem, SolverOptions, Transfer, build_shape, get_body, verify
from shaping.core.constants import AU, DAY
from shaping.models import HELIOCENTRIC as _U
from shaping.models import TWO_BODY
from tests.conftest import (
    FAN_EM_BEZIER_DV_KM_S,
    FAN_EM_BEZIER_TOF_DAYS,
    LIMIT_RATIO_TOL,
    REPRODUCE_REL,
    VERIFY_POS_KM,
    VERIFY_VEL_M_S,
)

JD_FAN_EM = 2461102.0  # Fan et al. 2020, Earth to Mars


def em_transfer(**kw) -> Transfer:
    args = dict(departure=get_body("earth"), arrival=get_body("mars"), departure_jd=JD_FAN_EM,
                tof_days=(500.0, 1500.0), n_rev=1, max_accel=1.5e-4, name="em")
    args.update(kw)
    return Transfer(**args)


def test_nlp_derivatives_match_finite_differences():
    p = ShapingProblem(em_transfer(), build_shape("bezier", (6, 6, 5), 20), SolverOptions(n_app=100))
    nlp = p.graph.nlp
    f = ca.Function("f", [nlp["x"], nlp["p"]], [nlp["f"], nlp["g"]])
    J = ca.Function("J", [nlp["x"], nlp["p"]], [ca.gradient(nlp["f"], nlp["x"]), ca.jacobian(nlp["g"], nlp["x"])])
    rng = np.random.default_rng(3)
    w = np.concatenate([p.x_paper / p.scale,
                        np.array([float(v) for v in p.boundary.arrival_state(p.x_paper[-1])]) / p.y_scale,
                        rng.uniform(0.2, 1.0, p.shape.nodes.size)])
    w[: p.n_x] *= 1 + 0.01 * rng.normal(size=p.n_x)
    gf, Jg = (np.array(v) for v in J(w, p.params))
    h = 1e-7
    for k in range(w.size):
        e = np.zeros_like(w)
        e[k] = h
        fp, gp = (np.array(v).ravel() for v in f(w + e, p.params))
        fm, gm = (np.array(v).ravel() for v in f(w - e, p.params))
        assert (fp - fm)[0] / (2 * h) == pytest.approx(gf[k, 0], rel=1e-5, abs=1e-8)
        np.testing.assert_allclose((gp - gm) / (2 * h), Jg[:, k], rtol=1e-5, atol=1e-6)


def test_evaluate_matches_independent_numpy_dynamics():
    p = ShapingProblem(em_transfer(), build_shape("fourier", (4, 4, 3), 30), SolverOptions(n_app=100))
    x = p.x_paper
    ev = p.evaluate(x)
    st = p.shape.states(p.boundary.tau_conditions(x[-1]), x[:-1])
    a = np.sqrt(sum(c**2 for c in TWO_BODY.control(st, x[-1]))) * _U.A
    np.testing.assert_allclose(ev["accel"], a, rtol=1e-10)
    assert ev["delta_v"] == pytest.approx(x[-1] * _U.TIME * (p.weights @ a), rel=1e-10)


def test_earth_mars_bezier_reproduces_fan_table_1(earth_mars_result):
    r = earth_mars_result
    assert r.success, r.message
    dv = r.delta_v / 1e3
    # Fan et al. 2020, Table 1: 5.705 km/s; at or below it, or within 1%
    assert dv <= FAN_EM_BEZIER_DV_KM_S * (1 + REPRODUCE_REL)
    assert r.tof_days == pytest.approx(FAN_EM_BEZIER_TOF_DAYS, rel=0.02)
    assert r.max_accel_ratio <= 1 + LIMIT_RATIO_TOL
    assert r.max_accel_ratio_dense >= r.max_accel_ratio - 1e-12
    v = verify(r)
    assert v.position_error_km < VERIFY_POS_KM
    assert v.velocity_error_m_s < VERIFY_VEL_M_S


def test_result_sampling_is_consistent(earth_mars_result):
    r = earth_mars_result
    tr = r.problem.transfer
    s0, s1 = r.state([0.0, r.tof])
    np.testing.assert_allclose(s0, tr.departure.state_si(tr.departure_jd), rtol=1e-9, atol=1.0)
    np.testing.assert_allclose(s1, tr.arrival.state_si(tr.departure_jd + r.tof / DAY), rtol=1e-9, atol=1.0)
    t = np.linspace(0.1, 0.9, 7) * r.tof
    h = 10.0
    fd = (r.position(t + h) - r.position(t - h)) / (2 * h)
    np.testing.assert_allclose(r.velocity(t), fd, rtol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(r.thrust(t), axis=1), np.linalg.norm(r.thrust_cylindrical(t), axis=1),
                               rtol=1e-12)
    cyl = r.cylindrical(t)
    np.testing.assert_allclose(np.hypot(*r.position(t)[:, :2].T), cyl[:, 0], rtol=1e-12)
    assert r.summary()["delta_v_km_s"] == pytest.approx(r.delta_v / 1e3)


def test_same_answer_run_after_run(earth_mars):
    a = earth_mars.problem("bezier").solve()
    b = earth_mars.problem("bezier").solve()
    np.testing.assert_array_equal(a.x, b.x)
    assert a.nit == b.nit


def test_fixed_time_cubic_analytic_case():
    # Orders 3/3/3: no free coefficient, the transfer is the cubic of eqs. (18)-(19).
    tr = em_transfer(tof_days=(900.0, 900.0), max_accel=None)
    p = ShapingProblem(tr, build_shape("bezier", (3, 3, 3), 60), SolverOptions(n_app=200))
    assert p.n_x == 1
    r = p.solve()
    assert r.success, r.message
    assert r.tof_days == pytest.approx(900.0)
    # delta-V by a dense quadrature of the analytic cubic's thrust
    tau = np.linspace(0.0, 1.0, 20001)
    st = p.shape.states(p.boundary.tau_conditions(r.x[-1]), r.x[:-1], tau)
    a = np.sqrt(sum(c**2 for c in TWO_BODY.control(st, r.x[-1])))
    dense_dv = np.trapezoid(a, tau) * r.x[-1] * _U.V
    assert r.delta_v == pytest.approx(dense_dv, rel=1e-3)
    assert r.max_accel_ratio is None


def test_unconstrained_is_below_constrained(earth_mars_result):
    p = ShapingProblem(em_transfer(max_accel=None), build_shape("bezier", (12, 12, 8), 90))
    r = p.solve()
    assert r.success, r.message
    assert r.delta_v <= earth_mars_result.delta_v + 1e-6


def test_limit_on_dense_nodes_closes_the_gap():
    shape = build_shape("bezier", (8, 8, 6), 30)
    plain = ShapingProblem(em_transfer(), shape, SolverOptions(n_app=100)).solve()
    dense = ShapingProblem(em_transfer(), shape, SolverOptions(n_app=100, limit_nodes=150)).solve()
    assert plain.success and dense.success, (plain.message, dense.message)
    # The guarantee: with the limit on 150 nodes the 2001-point check holds to 1e-3. (Whether
    # the plain solution violates it between its 30 nodes, and which local optimum the denser
    # NLP reaches, depends on IPOPT's path; neither is asserted.)
    assert dense.max_accel_ratio_dense <= 1 + 1e-3
    assert dense.max_accel_ratio <= 1 + 1e-6


def test_infeasible_limit_returns_unsuccessful_result():
    p = ShapingProblem(em_transfer(max_accel=1e-6, tof_days=(500.0, 600.0)), build_shape("bezier", (8, 8, 6), 40),
                       SolverOptions(n_app=100, max_iter=300))
    r = p.solve()
    assert not r.success
    assert r.status == 2
    assert "a_max" in r.message and "x a_max" in r.message


def test_out_of_reach_limit_is_checked_once_for_every_revolution_class():
    """With ``n_rev = "auto"`` the limit check runs once, before the revolution search, for every
    class at once (issue 32): one solve and nothing else, every class listed with the multiple."""
    from shaping.strategies.revolutions import search

    tr = em_transfer(max_accel=1e-6, tof_days=(600.0, 1200.0), n_rev="auto")
    shape = build_shape("bezier", (8, 8, 6), 40)
    r = search(tr, shape, SolverOptions(n_app=100))
    classes = [c["n_rev"] for c in r.n_rev_candidates]
    assert not r.success and r.status == 2
    assert len(classes) >= 3 and r.n_solves == 1
    assert f"every revolution class of {classes}" in r.message
    need = {c["limit_multiple_needed"] for c in r.n_rev_candidates}
    assert need == {r.limit_multiple_needed} and r.limit_multiple_needed > 10
    assert "x a_max" in r.message and "at least" in r.message


def test_span_bound_is_below_every_class_bound_and_the_delta_v_test():
    """The bound with the azimuth free over classes 0-3 is a lower bound of each class's own
    bound (the span contains every class), and each class's bound is at least the delta-V
    test's (integral |a| dt) / T_max of the relaxed optimum (Cauchy-Schwarz, T <= T_max)."""
    from dataclasses import replace

    tr = em_transfer(max_accel=1e-6, tof_days=(600.0, 1200.0))
    shape = build_shape("bezier", (8, 8, 6), 40)
    opts = SolverOptions(n_app=100)
    p = ShapingProblem(replace(tr, n_rev=1), shape, opts)
    span, _, stats, _ = p.limit_bound(classes=(0, 3))
    assert span is not None and stats["return_status"] == "Solve_Succeeded"
    for k in (0, 1, 2, 3):
        q = ShapingProblem(replace(tr, n_rev=k), shape, opts)
        own, _, _, _ = q.limit_bound()
        assert own >= span * (1.0 - 1e-6), k
    rel = p.relaxed()
    x, st, _ = rel.run(rel.x_paper, None)
    dv = rel.evaluate(x)["delta_v"] / p.units.V  # canonical
    own, _, _, _ = p.limit_bound()
    assert own >= dv / (tr.tof_days[1] * DAY / p.units.TIME) * (1.0 - 1e-6)


def test_reachable_limit_passes_the_class_check():
    """A limit the shape can meet in some class lets the search run as before."""
    from shaping.strategies.revolutions import limit_verdicts

    tr = em_transfer(tof_days=(600.0, 1200.0), n_rev="auto")
    shape = build_shape("bezier", (8, 8, 6), 40)
    assert limit_verdicts(tr, shape, SolverOptions(n_app=100, max_iter=300), [1, 2]) == {1: None, 2: None}


def test_user_x0_is_used(earth_mars_result):
    p = earth_mars_result.problem
    r = p.solve(x0=earth_mars_result.x)
    assert r.success
    assert r.nit < earth_mars_result.nit
    assert r.delta_v == pytest.approx(earth_mars_result.delta_v, rel=1e-8)


@pytest.mark.parametrize("bad", [np.zeros(3), np.full(25, np.nan)])
def test_bad_x0_names_the_field(earth_mars_result, bad):
    with pytest.raises(ValueError, match="x0"):
        earth_mars_result.problem.solve(x0=bad)


def test_transfer_validation_names_fields():
    with pytest.raises(ValueError, match="max_accel_m_s2"):
        em_transfer(max_accel=-1e-4)
    with pytest.raises(ValueError, match="tof_days: bounds are inverted"):
        em_transfer(tof_days=(900.0, 800.0))
    with pytest.raises(ValueError, match="tof_days: must be finite"):
        em_transfer(tof_days=(math.nan, 800.0))
    # found by tests/shaping/test_config_fuzz.py: 2e303 days parsed and overflowed to inf seconds
    with pytest.raises(ValueError, match="tof_days: must be at most"):
        em_transfer(tof_days=(2.08e303, 2.08e303))
    with pytest.raises(ValueError, match="tof_days: must be at least"):
        em_transfer(tof_days=(5e-324, 900.0))  # found likewise: a denormal that underflows to 0
    with pytest.raises(ValueError, match="departure_jd"):
        em_transfer(departure_jd=math.nan)
    with pytest.raises(ValueError, match="n_rev"):
        em_transfer(n_rev=-1)


def test_auto_n_rev_by_eq_5():
    p = ShapingProblem(em_transfer(n_rev="auto"), build_shape("bezier", (5, 5, 4), 20), SolverOptions(n_app=50))
    # Earth-Mars at ~860 days sweeps a bit under two turns: one whole revolution.
    assert p.boundary.n_rev == 1
    assert p.boundary.n_rev_at(p.boundary.tof_ref) == 1


def test_fixed_state_target():
    s = get_body("mars").state_si(JD_FAN_EM + 900.0)
    from shaping import FixedState

    tr = em_transfer(arrival=FixedState.from_si("mars@900d", s), tof_days=(900.0, 900.0))
    r = ShapingProblem(tr, build_shape("bezier", (8, 8, 6), 60)).solve()
    assert r.success, r.message
    np.testing.assert_allclose(r.state(r.tof)[0, :3] / AU, s[:3] / AU, atol=1e-9)


def test_an_option_ipopt_rejects_is_an_input_error():
    """IPOPT answers Invalid_Option for a linear solver its CasADi build lacks (HSL's ma27), with
    garbage statistics: a ValueError naming the options, not an 'infeasible' result."""
    from dataclasses import replace

    from shaping import load_scenario
    from shaping.solvers.nlp import ShapingProblem

    p = load_scenario("earth-mars").problem("bezier")
    bad = ShapingProblem(p.transfer, p.shape, replace(p.options, ipopt={"linear_solver": "ma27"}))
    with pytest.raises(ValueError, match="ipopt: IPOPT rejected an option"):
        bad.solve()


def test_a_screened_start_stops_over_its_ratio_and_runs_unchanged_within_it():
    """``SolverOptions.screen``: a run whose iterate at the screen's iteration needs more than
    its ratio x a_max ends there, judged infeasible at that point and saying so (not a time
    limit); a run within it is IPOPT's run without the screen, to the bit (Earth-Mars, Bezier
    6/6/5 on 20 nodes, the first start only)."""
    from dataclasses import replace

    from shaping.solvers.nlp_starts import FirstStart, Starts

    one = Starts((FirstStart(),), recentre=False)
    opts = SolverOptions(n_app=100)
    shape = build_shape("bezier", (6, 6, 5), 20)
    plain = ShapingProblem(em_transfer(), shape, opts).solve(starts=one)
    assert plain.success and plain.nit > 3
    wide = ShapingProblem(em_transfer(), shape, replace(opts, screen=(3, 1e6))).solve(starts=one)
    assert np.array_equal(wide.x, plain.x) and wide.nit == plain.nit
    p = ShapingProblem(em_transfer(), shape, replace(opts, screen=(1, 1.0)))
    ratio_1 = ShapingProblem(em_transfer(), shape, replace(opts, max_iter=1)).solve(starts=one).max_accel_ratio
    assert ratio_1 > 1.0  # the start's first iterate is over the limit: the screen stops it
    cut = p.solve(starts=one)
    assert not cut.success and cut.status == 2 and cut.nit == 1
    assert cut.max_accel_ratio == pytest.approx(ratio_1, rel=1e-12)
    assert "stopped by the screen at IPOPT's callback 1" in cut.message and "SolverOptions.screen" in cut.message
    for bad in ((0, 2.0), (10, 0.5), (10, math.nan), (10,), (True, 2.0), [10, 2.0]):
        with pytest.raises(ValueError, match="screen"):
            SolverOptions(screen=bad)
