"""The batched interior-point method (shaping.solvers.batch_nlp) against IPOPT on the same
problems, its scope, and the sweep's batch path."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from shaping import ShapingProblem, build_shape, load_scenario
from shaping.config import ConfigError
from shaping.models import TWO_BODY
from shaping.solvers import batch_nlp
from shaping.solvers.nlp import SolverOptions

#: The sweep's settings (shaping.sweep.grid.point_options): fixed TOF, no limit check, MX graph.
OPTS = SolverOptions(n_app=300, max_iter=300, limit_check=False, graph="mx", fallback_starts=(), tof_starts=())


def _problems(shape, points):
    sc = load_scenario("earth-mars-ffs")
    return [ShapingProblem(replace(sc.transfer, tof_days=(tof, tof), departure_jd=sc.transfer.departure_jd + dep,
                                   n_rev=n), shape, OPTS) for dep, tof, n in points]


def test_the_batch_meets_ipopt_on_the_points_both_solve():
    """Earth-Mars (the earth-mars-ffs scenario, Bezier 12/12/8 on 40 nodes, a_max 1.5e-4 m/s^2)
    at fixed times of flight: where IPOPT converges within the limit the batch does too, to the
    same delta-V (relative 1e-5: each stops at its own tolerance, 1e-9, of the same NLP), or leaves it
    unconverged within the sweeps' retry ratio for IPOPT to finish (``shaping.sweep.grid.finish``:
    a line search that stalls at the limit, where IPOPT's restoration phase goes on); an infeasible
    point is infeasible both ways."""
    from shaping.solvers.batch_nlp import promising

    shape = build_shape("bezier", (12, 12, 8), 40)
    points = [(0, 700.0, 1), (0, 950.0, 1), (100, 950.0, 1), (200, 700.0, 1), (200, 1200.0, 1), (0, 700.0, 3)]
    probs = _problems(shape, points)
    ref = [p.solve() for p in probs]
    got = batch_nlp.solve_batch(probs)
    assert sum(r.success for r in ref) >= 4 and sum(b.success for b in got) >= 3
    for r, b in zip(ref, got, strict=True):
        assert b is not None and type(b) is type(r)
        if r.success:
            assert b.success or promising(b), b.message
            if b.success:
                assert b.delta_v == pytest.approx(r.delta_v, rel=1e-5)
                assert b.max_accel_ratio_dense == pytest.approx(r.max_accel_ratio_dense, rel=1e-4)
        else:
            assert not b.success
        assert b.ipopt_status in ("Solve_Succeeded", "Solved_To_Acceptable_Level", "Maximum_Iterations_Exceeded",
                                  "Restoration_Failed")


def test_a_fourier_shape_meets_ipopt_and_its_radius_floor_is_checked():
    """The scenario's own Fourier 6/6/4 on 40 nodes (Taheri 2014, Table 4.2 settings), whose IPOPT
    problem carries radius rows: where IPOPT converges within the limit the batch does too, to
    the same delta-V (the rows inactive at both points), or leaves the point unconverged within the
    sweeps' retry ratio for IPOPT to finish; a floor the trajectory must cross (1.2 AU, above
    Earth's orbit) leaves every batch point unsuccessful, its message naming the floor."""
    from shaping.solvers.batch_nlp import promising

    shape = build_shape("fourier", (6, 6, 4), 40)
    points = [(0, 950.0, 1), (0, 800.0, 1), (100, 950.0, 1), (200, 1200.0, 1), (0, 1100.0, 2)]
    probs = _problems(shape, points)
    assert all(p.graph.guard_rows and batch_nlp.supported(p) is None for p in probs)
    ref = [p.solve() for p in probs]
    got = batch_nlp.solve_batch(probs)
    assert sum(r.success for r in ref) >= 3
    for r, b in zip(ref, got, strict=True):
        if r.success and b.success:
            assert b.delta_v == pytest.approx(r.delta_v, rel=1e-5)
        assert not r.success or b.success or promising(b), b.message
        assert not b.success or b.radius_min >= probs[0].r_floor * probs[0].units.L
    assert sum(r.success and b.success for r, b in zip(ref, got, strict=True)) >= 2
    bezier = build_shape("bezier", (12, 12, 8), 40)
    high = [ShapingProblem(p.transfer, bezier, replace(OPTS, radius_floor=1.2)) for p in probs[:2]]
    for b in batch_nlp.solve_batch(high):
        assert not b.success and "radius floor" in b.message


def test_what_the_batch_does_not_pose_is_left_to_ipopt():
    shape = build_shape("bezier", (8, 8, 6), 30)
    sc = load_scenario("earth-mars-ffs")
    fixed = replace(sc.transfer, tof_days=(950.0, 950.0))
    unlimited = ShapingProblem(replace(fixed, max_accel=None), shape, OPTS)
    assert "limit" in batch_nlp.supported(unlimited)
    assert batch_nlp.supported(ShapingProblem(fixed, shape, OPTS)) is None
    out = batch_nlp.solve_batch([unlimited, ShapingProblem(fixed, shape, OPTS)])
    assert out[0] is None and out[1] is not None
    with pytest.raises(ValueError, match="one shape model"):
        batch_nlp.solve_batch([ShapingProblem(fixed, shape, OPTS),
                               ShapingProblem(fixed, build_shape("bezier", (8, 8, 6), 30), OPTS)])


def test_the_time_free_earth_mars_solve_is_fans_table_1_point():
    """Earth-Mars with T free (the earth-mars scenario: Fan et al. 2020, Table 1, Bezier 12/12/8 on
    90 nodes, 1.5e-4 m/s^2), a batch of one from the papers' guess: IPOPT's point, 5705.638 m/s
    at 873.84 d (this project's Table 1 row, 5.7056 km/s against the paper's 5.705), to 1e-6."""
    p = load_scenario("earth-mars").problem()
    assert batch_nlp.supported(p) is None and p.transfer.tof_free
    ref = p.solve()
    got = batch_nlp.solve_batch([p])[0]
    assert got.success and got.ipopt_status == "Solve_Succeeded", got.message
    assert got.delta_v == pytest.approx(5705.638, abs=0.01)
    assert got.delta_v == pytest.approx(ref.delta_v, rel=1e-6)
    assert got.tof / 86400.0 == pytest.approx(ref.tof / 86400.0, rel=1e-5)
    assert got.n_rev == ref.n_rev


def test_a_time_free_batch_mixes_with_fixed_times_and_keeps_its_bounds():
    """Problems with T free and T fixed in one call: each solves as it would alone (delta-V to
    1e-8), and a free T ends within its transfer's bounds; a window too short to fly ends
    unsuccessful on its bound, not outside it."""
    shape = build_shape("bezier", (12, 12, 8), 40)
    sc = load_scenario("earth-mars-ffs")
    free = ShapingProblem(replace(sc.transfer, tof_days=(800.0, 1100.0), n_rev=1), shape, OPTS)
    short = ShapingProblem(replace(sc.transfer, tof_days=(300.0, 320.0), n_rev=1), shape, OPTS)
    fixed = _problems(shape, [(0, 950.0, 1)])[0]
    both = batch_nlp.solve_batch([free, fixed, short])
    assert both[0].success and both[1].success and not both[2].success
    assert both[0].delta_v == pytest.approx(batch_nlp.solve_batch([free])[0].delta_v, rel=1e-8)
    assert both[1].delta_v == pytest.approx(batch_nlp.solve_batch([fixed])[0].delta_v, rel=1e-8)
    for r, p in ((both[0], free), (both[2], short)):
        lo, hi = p.transfer.tof_bounds
        assert lo <= r.x[-1] <= hi
    assert both[0].delta_v <= both[1].delta_v * (1 + 1e-9)  # 950 d lies in the free window


def test_the_time_free_derivatives_are_the_conditions_and_the_nodes_own():
    """The T-column of the Jacobian and the T-row of the Lagrangian's Hessian (the arrival state
    and the scaled-time conditions moving with T, chained through the node function) against
    central differences of the batch's own evaluation."""
    p = load_scenario("earth-mars").problem()
    ev = batch_nlp._Evaluator(p.shape, p.dynamics)
    n, m = ev.maps.n, ev.maps.m
    sT = p.scale[-1]
    lo, hi = np.array(p.transfer.tof_bounds) / sT
    tm = batch_nlp._Times(ev.maps, None, params=p.parameters()[None, :19],
                          fn=batch_nlp._compiled_conditions(p.dynamics, p.boundary.kind),
                          lo=np.array([lo]), hi=np.array([hi]))
    scale = np.concatenate([p.scale[:-1], [sT]])[None]
    Z = (p.x_paper / scale[0])[None]
    s2 = np.array([1 / p.a_ref**2])
    lam = np.random.default_rng(0).uniform(0.5, 1.5, m)

    def jac(Z):
        X, T, U0, U1, _ = tm.at(np.arange(1), Z * scale, 2)
        _, g, _, g_T, _, _ = ev.derivatives(U0, X, T, s2, True)
        J = batch_nlp._per_node(g[:, :, None, :], ev.maps.H)[:, :, 0, :] * scale[:, None, :n]
        return np.concatenate([J, (((g * U1).sum(2) + g_T) * sT)[:, :, None]], axis=2)[0]

    def psi(Z):
        X, T, U0, _, _ = tm.at(np.arange(1), Z * scale)
        return ev.values(U0, X, T, s2)[0][0]

    X, T, U0, U1, U2 = tm.at(np.arange(1), Z * scale, 2)
    _, g, Hu, g_T, H_uT, H_TT = ev.derivatives(U0, X, T, s2, True)
    v = ev.hessian_times(Hu, U1) + H_uT
    lw = lam[None] * s2[:, None]
    W_XT = ((lw[:, :, None] * v).reshape(1, -1) @ ev.maps.Hflat)[0] * scale[0, :n] * sT
    W_TT = ((lw * ((U1 * v).sum(2) + (H_uT * U1).sum(2) + H_TT)).sum() + (lam * (g[0] * U2[0]).sum(1)).sum()) * sT**2
    h, e = 1e-6, np.eye(n + 1)[n]
    J_fd = (psi(Z + h * e) - psi(Z - h * e)) / (2 * h)
    np.testing.assert_allclose(jac(Z)[:, -1], J_fd, rtol=1e-5, atol=1e-6 * np.abs(J_fd).max())
    W_fd = (lam @ jac(Z + h * e) - lam @ jac(Z - h * e)) / (2 * h)
    np.testing.assert_allclose(W_XT, W_fd[:n], rtol=1e-4, atol=1e-6 * np.abs(W_fd).max())
    assert W_TT == pytest.approx(W_fd[n], rel=1e-5)


def test_the_compiled_node_function_equals_casadis_own():
    nodes = batch_nlp._compiled_nodes(TWO_BODY, ("r", "theta", "z"))
    u = np.random.default_rng(3).uniform(0.5, 1.5, (7, 9))
    T = np.full(7, 12.0)
    first = nodes(u, T)
    compiled, nodes._c = nodes._c, None
    try:
        second = nodes(u, T)
    finally:
        nodes._c = compiled
    for a, b in zip(first, second, strict=True):
        np.testing.assert_allclose(a, b, rtol=1e-13, atol=1e-13)


def _both_ways(tmp_path, text: str):
    """The sweep file ``text`` run by the batch (its default) and by IPOPT (``solver = "ipopt"``),
    in this process: the two stored row sets, indexed by point id."""
    from shaping import sweep

    (tmp_path / "b.toml").write_text(text)
    (tmp_path / "i.toml").write_text(text.replace("max_iter = 300", 'max_iter = 300\nsolver = "ipopt"'))
    kw = {"workers": 0, "progress": False, "plots": False, "compile_graphs": False}
    b = sweep.load(sweep.run(tmp_path / "b.toml", out=tmp_path / "ob", **kw)).set_index("point_id")
    i = sweep.load(sweep.run(tmp_path / "i.toml", out=tmp_path / "oi", **kw)).set_index("point_id")
    return b, i


def test_a_sweep_by_the_batch_stores_the_points_ipopt_does(tmp_path):
    """A small Earth-Mars grid (3 departures x 4 TOFs x 2 classes) both ways: the same feasible
    points, the same delta-V to 1e-5."""
    text = """
name = "tiny"
scenario = "earth-mars-ffs"
[sweep]
departure = {start = "2015-04-01 TDB", stop = "2015-06-01 TDB", step_days = 30}
tof_days = {start = 700, stop = 850, step = 50}
n_rev = [1, 2]
methods = ["bezier"]
max_iter = 300
"""
    b, i = _both_ways(tmp_path, text)
    assert i.success.sum() >= 4
    assert (b.success == i.success).all()
    ok = i.success
    np.testing.assert_allclose(b.delta_v_km_s[ok], i.delta_v_km_s[ok], rtol=1e-5)
    assert set(b.start) <= {"batch", "paper", "neighbour"} and "batch" in set(b.start)


def test_a_sweeps_revolution_search_by_the_batch_finds_ipopts_classes(tmp_path):
    """A grid with ``n_rev = "auto"`` at fixed times of flight (2 departures x 3 TOFs): the batch
    solves every class of each point at once (``shaping.sweep.grid.class_screen``) and finds
    every point IPOPT's revolution search finds, in the same class, to the same delta-V
    (1e-5); a point without a feasible class goes to the search."""
    text = """
name = "tiny-auto"
scenario = "earth-mars-ffs"
[sweep]
departure = {start = "2015-04-01 TDB", stop = "2015-05-01 TDB", step_days = 30}
tof_days = [600, 800, 1000]
n_rev = "auto"
methods = ["bezier"]
max_iter = 300
"""
    b, i = _both_ways(tmp_path, text)
    assert i.success.sum() >= 4 and not (i.success & ~b.success).any()
    ok = i.success
    assert (b.n_rev[ok] == i.n_rev[ok]).all()
    np.testing.assert_allclose(b.delta_v_km_s[ok], i.delta_v_km_s[ok], rtol=1e-5)
    assert set(b.start[b.success]) <= {"batch", "revolution search"} and (b.start == "batch").sum() >= 4
    assert set(b.start[~b.success]) <= {"revolution search"}


@pytest.mark.parametrize("name, delta_v", [("earth-mars", 5705.638), ("earth-1989ml", 4086.35)])
def test_the_revolution_search_screens_every_class_by_the_batch(name, delta_v):
    """``search(screen="batch")`` (the default) screens every plausible class in one batch and
    keeps IPOPT's full solve of the best unless the batch's screen is better: the class IPOPT's
    one-at-a-time screen finds, to a delta-V no worse than it (relative 1e-6), every class of
    ``revolution_classes`` screened. The delta-Vs are this project's (docs/benchmarks.md:
    Earth-Mars Fan Table 1, 5.7056 km/s in class 1; Earth-1989ML, 4.0864 km/s in class 1), the
    second where the batch's screen ends 0.03 m/s below IPOPT's."""
    from shaping.shapes.boundary import BoundaryModel
    from shaping.strategies.revolutions import search

    sc = load_scenario(name).with_transfer(n_rev="auto")
    p = sc.problem()
    by_batch = search(sc.transfer, p.shape, p.options)
    by_ipopt = search(sc.transfer, p.shape, p.options, screen="ipopt")
    assert by_batch.success and by_ipopt.success
    assert by_batch.n_rev_class == by_ipopt.n_rev_class == 1
    assert by_batch.delta_v <= by_ipopt.delta_v * (1 + 1e-6)
    assert by_batch.delta_v == pytest.approx(delta_v, abs=0.05)
    tried = {c["n_rev"] for c in by_batch.n_rev_candidates}
    assert tried == set(BoundaryModel(sc.transfer).revolution_classes())
    with pytest.raises(ValueError, match="screen"):
        search(sc.transfer, p.shape, p.options, screen="fast")


def test_a_time_free_sweep_by_the_batch_stores_ipopts_points(tmp_path):
    """A sweep without ``tof_days`` (the earth-mars scenario's 500-1500 d, T free) over 4
    departures x 2 classes: the batch's points are IPOPT's (delta-V to 1e-6), and a point the
    batch ends on a TOF bound is solved by IPOPT with its fallback starts."""
    text = """
name = "tiny-free"
scenario = "earth-mars"
[sweep]
departure = {start = "2026-05-01 TDB", stop = "2026-12-01 TDB", step_days = 60}
n_rev = [1, 2]
methods = ["bezier"]
max_iter = 300
"""
    b, i = _both_ways(tmp_path, text)
    assert i.success.sum() >= 6 and (b.success == i.success).all()
    np.testing.assert_allclose(b.delta_v_km_s[i.success], i.delta_v_km_s[i.success], rtol=1e-6)
    assert (b.start == "batch").sum() >= 3
    on_bound = (b.tof_days - 1500.0).abs() < 1.0
    assert on_bound.any() and set(b.start[on_bound]) == {"paper"}


def test_a_bad_solver_name_is_named(tmp_path):
    from shaping.sweep import load_sweep

    f = tmp_path / "s.toml"
    f.write_text('scenario = "earth-mars-ffs"\n[sweep]\ndeparture = {start = "2015-01-01 TDB", stop = "2015-02-01 TDB",'
                 ' step_days = 30}\ntof_days = [800]\nn_rev = [1]\nsolver = "gurobi"\n')
    with pytest.raises(ConfigError, match="sweep.solver"):
        load_sweep(f)


def test_a_bad_start_is_refused_alone():
    """A start with a NaN, or of the wrong length, fails its own problem with a message naming
    it; the other problems of the batch solve."""
    shape = build_shape("bezier", (12, 12, 8), 40)
    probs = _problems(shape, [(0, 950.0, 1), (0, 950.0, 1), (0, 950.0, 1)])
    nan = probs[1].x_paper.copy()
    nan[3] = np.nan
    out = batch_nlp.solve_batch(probs, [None, nan, probs[2].x_paper[:-2]])
    assert out[0].success
    for i in (1, 2):
        assert not out[i].success and f"problem {i}: x0s" in out[i].message


def test_a_point_solves_the_same_alone_and_in_a_batch_with_points_that_need_regularising():
    """Whether a condensed Newton matrix counts as positive definite is LAPACK's Cholesky of that
    matrix, whatever else is in the stack: a nearly singular positive definite matrix passes
    beside an indefinite one, and a point solved alone ends as it does among infeasible points
    (same status, delta-V to 1e-8: the stack's products round alike to within a few ulps)."""
    K = np.stack([np.diag([1.0, 1e-14, 1.0]), np.diag([1.0, -1.0, 1.0]), np.eye(3)])
    assert batch_nlp._positive_definite(K).tolist() == [True, False, True]
    assert batch_nlp._positive_definite(K[:1]).tolist() == [True]
    shape = build_shape("bezier", (12, 12, 8), 40)
    # 950 d N_rev 1 is feasible, 500 d N_rev 3 far over the limit (its Newton matrices indefinite)
    probs = _problems(shape, [(0, 950.0, 1), (0, 500.0, 3), (50, 500.0, 3), (100, 520.0, 4)])
    together = batch_nlp.solve_batch(probs)
    alone = batch_nlp.solve_batch(probs[:1])[0]
    assert alone.success and together[0].success
    assert together[0].ipopt_status == alone.ipopt_status == "Solve_Succeeded"
    assert together[0].delta_v == pytest.approx(alone.delta_v, rel=1e-8)
    assert not any(r.success for r in together[1:])


def test_the_batchs_checks_are_the_problems_own():
    """The batch judges every point with the numbers of ShapingProblem.evaluate and dense_check,
    computed for the whole batch at once: the same to 1e-12."""
    shape = build_shape("bezier", (12, 12, 8), 40)
    probs = _problems(shape, [(0, 950.0, 1), (0, 700.0, 1), (100, 520.0, 4)])
    for p, r in zip(probs, batch_nlp.solve_batch(probs), strict=True):
        ev = p.evaluate(r.x)
        peak, dv, r_min, ratio = p.dense_check(r.x)
        assert r.delta_v == pytest.approx(ev["delta_v"], rel=1e-12)
        assert r.peak_accel == pytest.approx(ev["peak_accel"], rel=1e-12)
        assert r.max_accel_ratio == pytest.approx(ev["max_accel_ratio"], rel=1e-12)
        assert r.peak_accel_dense == pytest.approx(peak, rel=1e-12)
        assert r.delta_v_dense == pytest.approx(dv, rel=1e-12)
        assert r.radius_min == pytest.approx(r_min * p.units.L, rel=1e-12)
        assert r.max_accel_ratio_dense == pytest.approx(ratio, rel=1e-12)


def test_the_hessian_by_coordinate_pairs_is_the_whole_product():
    """The Hessian in the free coefficients, assembled per pair of coordinates over the node
    Hessian's pattern, equals sum_k H_k^T A_k H_k over the dense node matrices."""
    shape = build_shape("bezier", (12, 12, 8), 40)
    ev = batch_nlp._Evaluator(shape, TWO_BODY)
    rows, cols = batch_nlp._hessian_pattern(TWO_BODY, ("r", "theta", "z"))
    mask = np.zeros((9, 9), dtype=bool)
    mask[rows, cols] = True
    assert (mask == mask.T).all() and 0 < mask.sum() < 81  # a symmetric pattern with structural zeros
    A = np.random.default_rng(5).normal(size=(4, 40, 9, 9))
    A = (A + A.transpose(0, 1, 3, 2)) * mask
    dense = np.einsum("kip,bkij,kjq->bpq", ev.maps.H, A, ev.maps.H)
    np.testing.assert_allclose(ev.hessian(A[:, :, rows, cols]), dense, rtol=1e-12, atol=1e-12 * np.abs(dense).max())


def test_a_start_far_over_the_limit_is_left_unsolved_and_says_so():
    """``guess_ratio``: a problem whose start needs more than that multiple of a_max is returned
    at its start, infeasible, with 0 iterations and a message saying it was not solved; the
    others solve as without the screen."""
    shape = build_shape("bezier", (12, 12, 8), 40)
    probs = _problems(shape, [(0, 950.0, 1), (0, 500.0, 3)])
    ratios = [p.evaluate(p.x_paper)["max_accel_ratio"] for p in probs]
    assert ratios[0] < 30 < ratios[1]
    got = batch_nlp.solve_batch(probs, guess_ratio=30)
    assert got[0].success and got[0].delta_v == pytest.approx(batch_nlp.solve_batch(probs[:1])[0].delta_v, rel=1e-8)
    assert not got[1].success and got[1].nit == 0 and got[1].ipopt_status == "Not_Solved"
    assert "not solved" in got[1].message and got[1].max_accel_ratio == pytest.approx(ratios[1])
    for bad in (0.5, -1, "x", float("nan")):
        with pytest.raises(ValueError, match="guess_ratio"):
            batch_nlp.solve_batch(probs, guess_ratio=bad)


@pytest.mark.parametrize("value, ok", [(100, 100.0), (2.5, 2.5), (False, None), (0.5, None), (-3, None),
                                       ("high", None), (True, None)])
def test_the_sweeps_guess_ratio_is_checked(tmp_path, value, ok):
    from shaping.sweep import load_sweep

    f = tmp_path / "s.toml"
    v = str(value).lower() if isinstance(value, bool) else (f'"{value}"' if isinstance(value, str) else value)
    f.write_text('scenario = "earth-mars-ffs"\n[sweep]\ndeparture = {start = "2015-01-01 TDB", stop = "2015-02-01 TDB",'
                 f' step_days = 30}}\ntof_days = [800]\nn_rev = [1]\nguess_ratio = {v}\n')
    if ok is None and value is not False:
        with pytest.raises(ConfigError, match="sweep.guess_ratio"):
            load_sweep(f)
    else:
        assert load_sweep(f).guess_ratio == ok


def test_bad_problems_are_refused_by_name_and_alone():
    """Bad input never fails the rest of a batch: an inverted TOF range or a zero limit is
    refused where the problem is made, naming the field; a problem whose boundary state turns
    out NaN gets its own unsuccessful result naming it while the others solve."""
    sc = load_scenario("earth-mars-ffs")
    with pytest.raises(ValueError, match="tof_days: bounds are inverted"):
        replace(sc.transfer, tof_days=(900.0, 800.0))
    with pytest.raises(ValueError, match="max_accel_m_s2"):
        replace(sc.transfer, tof_days=(900.0, 900.0), max_accel=0.0)
    shape = build_shape("bezier", (12, 12, 8), 40)
    probs = _problems(shape, [(0, 950.0, 1), (0, 950.0, 1), (0, 950.0, 1)])
    probs[1].boundary.departure = (float("nan"), *probs[1].boundary.departure[1:])
    out = batch_nlp.solve_batch(probs)
    assert out[0].success and out[2].success
    assert not out[1].success and "problem 1: the boundary conditions" in out[1].message


def test_the_positive_definite_test_is_the_same_without_numpys_stacked_cholesky(monkeypatch):
    """Without numpy's stacked Cholesky (another numpy's layout) the test falls back to one
    factorisation of the stack and, where that fails, LAPACK's of each matrix: the same answers."""
    K = np.stack([np.diag([1.0, 1e-14, 1.0]), np.diag([1.0, -1.0, 1.0]), np.eye(3)])
    stacked = batch_nlp._positive_definite(K).tolist()
    monkeypatch.setattr(batch_nlp, "_cholesky", None)
    assert batch_nlp._positive_definite(K).tolist() == stacked == [True, False, True]
    assert batch_nlp._positive_definite(K[[0, 2]]).tolist() == [True, True]
