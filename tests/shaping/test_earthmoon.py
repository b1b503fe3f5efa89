"""The three-phase Earth-Moon CR3BP transfer (Taheri 2014, chapter 5; shaping.missions.earthmoon)."""

from __future__ import annotations

import copy
import math
from dataclasses import replace

import numpy as np
import pytest

from shaping import ConfigError
from shaping.core.constants import DAY, MU_EARTH, MU_MOON, R_EARTH
from shaping.missions.earthmoon import (
    SETTINGS,
    EarthMoonCase,
    Outer,
    PhaseShape,
    arc_need,
    builtin_cases,
    coast_stm,
    escape_head,
    jacobi_time,
    legs,
    load_case,
    phase_problems,
    polish_point,
    screen,
    shape_ladder,
    solve,
    solve_inner,
    solve_windows,
    tide_ratio,
    verified_phase,
    window_cuts,
)
from shaping.missions.perkins import mean_path, nondimensional_acceleration, ramp_turns_for, spiral
from shaping.models import CR3BP_EARTH, CR3BP_EARTH_FREE, CR3BP_MOON
from shaping.models.cr3bp import EARTH_MOON
from shaping.solvers.status import Status
from shaping.solvers.verify import SPLIT_TOL, PiecewiseThrust, verify


def patch_everywhere(monkeypatch, name: str, value) -> None:
    """Replace ``name`` in every module of the Earth-Moon package that holds it (each module looks
    its collaborators up in its own namespace)."""
    import importlib

    import shaping.missions.earthmoon as pkg

    mods = [pkg, *(importlib.import_module(f"{pkg.__name__}.{m}") for m in ("case", "spirals", "phases", "inner",
                                                                          "phasing", "outer"))]
    hit = [m for m in mods if hasattr(m, name)]
    assert hit, name
    for m in hit:
        monkeypatch.setattr(m, name, value)


def test_the_four_cases_of_table_5_6_are_built_in():
    assert builtin_cases() == [f"earth-moon-{k}" for k in (1, 2, 3, 4)]
    c = load_case("earth-moon-1")
    assert (c.h_initial_km, c.h_final_km, c.max_accel, c.prograde) == (315.0, 100.0, 3.237e-2, True)
    assert (c.escape.n_r, c.escape.n_theta, c.escape.ppr) == (6, 8, 10)  # Table 5.2
    assert c.reference["tof_days"] == 6.878
    assert not load_case("earth-moon-2").prograde  # the retrograde lunar orbit of section 5.9.2
    # eq. (5.20): whole turns to escape, 12 and 2 in the dissertation for case 1
    assert c.n_rev_max() == (12, 2)


def test_spiral_without_ramp_is_the_mean_path_and_the_ramp_removes_the_wiggle():
    """The spiral switched on at once escapes when the mean path says (a^-0.25 - 0.808) but its
    radial velocity swings between 0 and about 4 a once per revolution; the ramped one (the
    default) follows the Edelbaum spiral's r_dot = 2 a r^1.5 once the thrust is on."""
    a = 1e-3
    s0, s1 = spiral(a, 0.0), spiral(a)
    assert s0.t_escape * a**0.75 == pytest.approx(mean_path().T_escape_of(a), rel=2e-3)
    assert ramp_turns_for(a) == pytest.approx(max(2.0, 0.05 / (2 * math.pi * a)))
    first = s0.at(np.linspace(0.0, 2 * math.pi, 2001))["v_r"]
    assert first.max() > 3.0 * a and first.min() < 0.1 * a
    on = ramp_turns_for(a)  # turns until the thrust is fully on
    after = s1.at(np.linspace(on + 0.5, on + 2.0, 2001) * 2 * math.pi)
    assert np.max(np.abs(after["v_r"] / (2 * a * after["r"] ** 1.5) - 1.0)) < 0.05
    with pytest.raises(ValueError, match="ramp_turns"):
        spiral(a, -1.0)


def test_phases_meet_by_construction():
    """Section 5.6.2: the escape ends where the intermediate starts, the capture starts where it
    ends (Moon-centred + (1, 0)), on the circular orbits at both ends."""
    c = load_case("earth-moon-1")
    te, tc = c.escape_times()
    lg = legs(c, Outer(0.9 * te, 0.9 * tc, math.radians(250.0)))
    np.testing.assert_array_equal(lg.intermediate[0], lg.escape[1])
    np.testing.assert_allclose(lg.intermediate[1][1:], lg.capture[0][1:])
    assert lg.intermediate[1][0] == pytest.approx(lg.capture[0][0] + 1.0)
    assert np.hypot(*lg.escape[0][:2]) == pytest.approx((R_EARTH + 315e3) / 384400e3)
    assert math.degrees(math.atan2(lg.escape[1][1], lg.escape[1][0])) % 360 == pytest.approx(250.0)
    assert lg.turns_e / (2 * math.pi) == pytest.approx(12.6, abs=0.1)  # rotating-frame turns at 0.9 TE


def test_capture_and_intermediate_phases_fly_in_the_cr3bp():
    """One outer point of case 1: the capture spiral (Fourier 4/6, Table 5.2) from the boundary-
    forced fit of the spiral converges and, flown tangentially in the CR3BP, ends within 100 km
    of the lunar orbit; the intermediate arc (free steering) flies exactly within the limit."""
    c = load_case("earth-moon-1")
    te, tc = c.escape_times()
    probs = phase_problems(c, Outer(0.9 * te, 0.9 * tc, math.radians(180.0), 3.0 * DAY))
    cap = probs["capture"][0].solve(probs["capture"][1])
    assert cap.problem.dynamics is CR3BP_MOON and cap.success
    assert cap.verification.position_error_km < 100.0 and cap.max_accel_ratio <= 1.0 + 1e-6
    mid = probs["intermediate"][0].solve()
    assert mid.problem.dynamics is CR3BP_EARTH_FREE and mid.success
    assert verify(mid).position_error_km < 1e-3
    assert probs["escape"][0].dynamics is CR3BP_EARTH


def test_spirals_flown_in_the_cr3bp_end_where_the_outer_level_says():
    """The default end conditions: the escape spiral flown in the CR3BP from the circular orbit
    ends at theta_f,e (its start angle found for it), the capture flown backwards ends on the
    lunar orbit; both lie within a few hundred km of the two-body spirals' (the Moon's pull
    over 12 turns; the Earth's tide on the Moon's spiral)."""
    from dataclasses import replace

    c = load_case("earth-moon-1")
    te, tc = c.escape_times()
    o = Outer(0.9 * te, 0.9 * tc, math.radians(250.0))
    a, b = legs(c, o), legs(replace(c, spirals_in="two-body"), o)
    assert math.degrees(math.atan2(a.escape[1][1], a.escape[1][0])) % 360 == pytest.approx(250.0, abs=1e-6)
    np.testing.assert_array_equal(a.capture[1], b.capture[1])  # the lunar orbit itself
    for x, y in ((a.escape[1], b.escape[1]), (a.capture[0], b.capture[0]), (a.escape[0], b.escape[0])):
        assert 0.0 < np.linalg.norm(x[:2] - y[:2]) * 384400.0 < 500.0
    assert a.turns_e == pytest.approx(b.turns_e, abs=0.01)
    with pytest.raises(ValueError, match="spirals_in"):
        replace(c, spirals_in="perkins")


def test_theta_fc_places_the_capture_on_the_lunar_orbit():
    """theta_f,c of the outer point (None: the case's 270 deg) is where the capture ends on the
    lunar orbit; the escape does not depend on it."""
    c = load_case("earth-moon-1")
    te, tc = c.escape_times()
    o = Outer(0.9 * te, 0.9 * tc, math.radians(250.0))
    same = legs(c, replace(o, theta_fc=math.radians(270.0)))
    base, moved = legs(c, o), legs(c, replace(o, theta_fc=0.0))
    np.testing.assert_array_equal(base.capture[1], same.capture[1])
    for lg, deg in ((base, 270.0), (moved, 0.0)):
        x, y = lg.capture[1][:2]
        assert math.degrees(math.atan2(y, x)) % 360.0 == pytest.approx(deg, abs=1e-9)
    np.testing.assert_array_equal(base.escape[1], moved.escape[1])


def test_the_tide_a_spiral_must_follow_is_the_other_primarys_differential_pull():
    """tide_ratio: 2 mu_E r / d^3 at the capture's start, over the limit; against the exact
    difference of the Earth's pull at that distance towards the Earth and at the Moon."""
    c = load_case("earth-moon-1")
    te, tc = c.escape_times()
    lg = legs(c, Outer(0.8 * te, 0.8 * tc, math.radians(240.0)))
    other, ratio = tide_ratio(c, "capture", lg)
    d = EARTH_MOON.L
    r = math.hypot(*lg.capture[0][:2]) * d
    exact = MU_EARTH / (d - r) ** 2 - MU_EARTH / d**2
    assert other == "Earth" and ratio * c.max_accel == pytest.approx(exact, rel=3 * r / d)
    assert ratio < 0.01  # case 1: the thrust dwarfs it (case 4's capture: 0.52, docs/conventions.md)


def test_the_coasting_arcs_transition_matrix_is_its_flights_derivative():
    """coast_stm's Phi against central differences of the coast itself, and the model's
    gravity Jacobian against differences of its forward equations (both primaries)."""
    for model in (CR3BP_EARTH, CR3BP_MOON):
        u, (x, y), h = model.units, (0.7, 0.3), 1e-6

        def acc(px, py, model=model, u=u):
            return np.array(model.rhs((px * u.L, py * u.L, 0.0), (0.0,) * 3, (0.0,) * 3)[1][:2]) / u.A

        num = np.column_stack([(acc(x + h, y) - acc(x - h, y)) / (2 * h), (acc(x, y + h) - acc(x, y - h)) / (2 * h)])
        np.testing.assert_allclose(model.gravity_jacobian(x, y), num, atol=1e-8)
    s0, times = np.array([0.6, 0.2, 0.1, 0.5]), np.linspace(0.0, 2.0, 21)
    X, Phi = coast_stm(CR3BP_EARTH_FREE, s0, times)
    num = np.column_stack([(coast_stm(CR3BP_EARTH_FREE, s0 + d, times)[0][-1]
                            - coast_stm(CR3BP_EARTH_FREE, s0 - d, times)[0][-1]) / 2e-7 for d in 1e-7 * np.eye(4)])
    np.testing.assert_allclose(Phi[-1], num, atol=1e-6 * np.abs(Phi[-1]).max())


def test_the_arcs_linearised_need_is_nothing_on_the_coast_and_linear_off_it():
    """arc_need: a target on the coasting arc needs no thrust; a small displacement needs
    thrust in proportion (the minimum-energy steering is linear in it) and less with time."""
    s0, T = np.array([0.6, 0.2, 0.1, 0.5]), 2.0
    X, _ = coast_stm(CR3BP_EARTH_FREE, s0, np.linspace(0.0, T, 11))
    d = np.array([1e-3, -2e-3, 1e-3, 0.0])
    need = arc_need(s0, [X[-1], X[-1] + d, X[-1] + 2 * d], [T / 2, T], limit=1e-3)
    assert need[1, 0] == pytest.approx(0.0, abs=1e-9)
    assert need[1, 2] == pytest.approx(2 * need[1, 1], rel=1e-6)
    assert need[1, 1] > 0
    # a target on the coast at T is off the coast at T / 2 and costs more there
    assert need[0, 0] > need[1, 0]


def test_the_phasing_screen_pairs_the_spirals_flights(monkeypatch):
    """screen: outer points at the asked fractions, within its need, best first, each a
    pair of the flights' own end states (case 1, 4 angles: cheap)."""
    c = load_case("earth-moon-1")
    te, tc = c.escape_times()
    found = screen(c, angles=4, fractions=(0.9, 1.0), need=1e9)
    assert len(found) == 2 * 4 * 2 * 4 * 5  # fractions e x angles x fractions c x angles x T_m (3-10 d)
    assert [n for n, _ in found] == sorted(n for n, _ in found)
    outers = [o for _, o in found]
    assert {round(o.T_e / te, 9) for o in outers} == {0.9, 1.0} == {round(o.T_c / tc, 9) for o in outers}
    assert {round(o.T_m / DAY, 9) for o in outers} == {3.0, 4.0, 5.0, 7.0, 10.0}
    assert {round(math.degrees(o.theta_fc) % 360, 6) for o in outers} == {0.0, 90.0, 180.0, 270.0}
    # the screen's escape end is the state legs() flies to that theta_f,e (the secant's start)
    n, o = found[0]
    lg = legs(c, o)
    need = arc_need(lg.intermediate[0][[0, 1, 3, 4]], lg.intermediate[1][[0, 1, 3, 4]], [o.T_m / EARTH_MOON.TIME],
                    c.max_accel / EARTH_MOON.A)
    assert need[0, 0] == pytest.approx(n, rel=1e-3)
    assert screen(c, angles=4, fractions=(0.9,), need=0.0) == []
    for kw, key in (({"angles": 0}, "angles"), ({"fractions": (0.5, 1.2)}, "fractions")):
        with pytest.raises(ValueError, match=key):
            screen(c, **kw)


def test_the_jacobi_time_sends_only_low_limits_to_the_screen():
    """jacobi_time at the grid's first fraction: well inside the arc's range for cases 1-2
    (docs/conventions.md; case 3: 6.8 d, case 4: 16.6 d > 10, one-off); and |dC| / (2 a v)."""
    from shaping.models.cr3bp import jacobi

    for name in ("earth-moon-1", "earth-moon-2"):
        c = load_case(name)
        assert 0 < jacobi_time(c, SETTINGS.grid_fractions[0]) < 0.5 * c.tm_days[1] * DAY
    c = load_case("earth-moon-1")
    te, tc = c.escape_times()
    xe, xm = legs(c, Outer(0.8 * te, 0.8 * tc, math.pi)).intermediate
    v = 0.5 * (math.hypot(*xe[3:5]) + math.hypot(*xm[3:5]))
    expect = abs(jacobi(xm, "earth") - jacobi(xe, "earth")) / (2 * c.max_accel / EARTH_MOON.A * v) * EARTH_MOON.TIME
    assert jacobi_time(c, 0.8) == pytest.approx(expect, rel=1e-12)


def test_an_arc_at_the_iteration_limit_within_every_constraint_is_kept():
    """verified_phase: the free intermediate arc at IPOPT's iteration limit that meets the limit and
    flies to its end counts (its delta-V marked not converged); one that misses it does not."""
    c = load_case("earth-moon-1")
    te, tc = c.escape_times()
    probs = phase_problems(c, Outer(0.8 * te, 0.8 * tc, math.radians(240.0), 4.0 * DAY))
    prob, x0 = probs["intermediate"]
    res = prob.solve(x0)
    assert res.success
    capped = copy.copy(res)
    capped["success"], capped["status"], capped["message"] = False, Status.ITERATION_LIMIT, "iteration limit reached"
    out = verified_phase(capped, c.verify_tol_km)
    assert out.success and "not converged" in out.message
    far = copy.copy(capped)
    far["success"], far["status"] = False, Status.ITERATION_LIMIT
    assert not verified_phase(far, 1e-9).success  # misses its end at this tolerance


def test_an_arc_far_over_the_limit_is_stopped_at_the_screen():
    """The intermediate arc's runs carry ``SETTINGS.arc_screen`` (the spirals' do not). Case 1
    at T_e 0.6 TE, T_c 0.7 TE, theta_f,e 180 deg, theta_f,c 270 deg, T_m 3 d (AMD EPYC): without
    the screen the arc runs IPOPT's 1,000 iterations and ends at 1.92 x the limit; with it the
    run stops at the screen's iteration (IPOPT's 300th callback, its iteration 293) at 3.51 x,
    infeasible, and says so."""
    from shaping.missions.earthmoon.settings import SETTINGS

    c = load_case("earth-moon-1")
    te, tc = c.escape_times()
    probs = phase_problems(c, Outer(0.6 * te, 0.7 * tc, math.radians(180.0), 3.0 * DAY, math.radians(270.0)))
    assert probs["intermediate"][0].options.screen == SETTINGS.arc_screen == (300, 2.0)
    assert probs["escape"][0].options.screen is None and probs["capture"][0].options.screen is None
    prob, x0 = probs["intermediate"]
    res = prob.solve(x0)
    assert not res.success and res.status == Status.INFEASIBLE and res.nit <= SETTINGS.arc_screen[0]
    assert res.ipopt_status == "User_Requested_Stop" and res.max_accel_ratio > SETTINGS.arc_screen[1]
    assert "stopped by the screen" in res.message


def test_richer_shapes_come_after_the_tables():
    ladder = shape_ladder(PhaseShape(4, 6, ppr=0.8))
    assert ladder[0] == PhaseShape(4, 6, ppr=0.8)
    assert [(p.n_r, p.n_theta, p.ppr) for p in ladder[1:]] == [(4, 6, 2.0), (6, 8, 2.0), (8, 10, 2.0), (10, 12, 5.0)]
    assert shape_ladder(PhaseShape(8, 8, points=30))[1].points == 75


def test_piecewise_thrust_halves_what_one_series_cannot_follow():
    """A thrust turning 300 times (a spiral of hundreds of revolutions) is more than a degree-512
    series resolves: the pieces are halved until each is (before, the error was of order 1)."""
    w = 2 * math.pi * 300

    def thrust(t):
        t = np.asarray(t, float)
        return np.stack([np.cos(w * t), np.sin(w * t), 0.0 * t], axis=-1)

    p = PiecewiseThrust(thrust, [0.0, 1.0])
    assert len(p.pieces) > 1 and p.max_error < SPLIT_TOL and p.edges == [0.0, 1.0]
    t = np.linspace(0.0, 1.0, 777)
    assert max(np.max(np.abs(p(x) - thrust([x])[0])) for x in t) < 1e-7


def test_a_phase_meets_the_limit_on_the_dense_grid():
    """Case 1's capture and intermediate at one outer point: flown within 100 km and exactly,
    and within the limit on the dense grid, not only at the nodes (the NLP's limit lowered by
    the excess between the nodes when there is one)."""
    c = load_case("earth-moon-1")
    te, tc = c.escape_times()
    r = solve_inner(c, Outer(0.9 * te, 0.9 * tc, math.radians(180.0), 3.0 * DAY))
    for name in ("capture", "intermediate"):
        p = r.phases[name]
        assert p.success, p.message
        assert p.max_accel_ratio_dense <= 1.0 + 1e-6 and p["limit_factor"] <= 1.0
    assert r.phases["capture"].verification.position_error_km < 100.0


def _capture_over_between_nodes(ratio: float):
    """Case 1's capture at one outer point, solved, marked ``ratio`` x the limit on the dense grid."""
    c = load_case("earth-moon-1")
    te, tc = c.escape_times()
    outer = Outer(0.9 * te, 0.9 * tc, math.radians(180.0), 3.0 * DAY)
    res = copy.copy(solve_inner(c, outer, dense=False).phases["capture"])
    assert res.success
    res["max_accel_ratio_dense"] = ratio
    return c, outer, res


@pytest.mark.parametrize("passes", [0, 1])
def test_a_phase_over_the_limit_between_its_nodes_is_unsuccessful_and_says_why(monkeypatch, passes):
    """A phase whose thrust stays over the limit between its nodes comes back unsuccessful with
    ``Status.INFEASIBLE`` and the reason, never a crash: after the last of ``dense_passes``
    (0 here), or where the phase does not solve at the lowered limit (its solve replaced by one
    that fails). Case 3's densify met the second on its best point."""
    from shaping.missions.earthmoon import phases as ph
    from shaping.missions.earthmoon import settings as st

    c, outer, res = _capture_over_between_nodes(1.01)
    patch_everywhere(monkeypatch, "SETTINGS", replace(st.SETTINGS, dense_passes=passes))
    if passes:
        def failing(case, tight, x0):
            out = copy.copy(res)
            out["success"], out["status"], out["message"] = False, Status.SOLVER_FAILED, "no solve"
            return out
        monkeypatch.setattr(ph, "solved_phase", failing)
    out = ph.within_dense(c, outer, "capture", res, legs(c, outer))
    assert not out.success and out.status == Status.INFEASIBLE
    assert "exceeds the limit between the nodes (1.0100 x a_max" in out.message
    assert res.success  # the phase given is left as it was


def test_where_a_lower_limit_does_not_solve_the_limit_goes_to_extra_points(monkeypatch):
    """within_dense's second route (``SETTINGS.dense_extra``): the phase's solve at a lowered
    limit replaced by one that fails, the one with the limit also at 2 x the phase's nodes by
    one that meets the limit on the dense grid; the first pass of that route is at the case's
    limit, and the result says which route it took (case 3's capture, docs/conventions.md)."""
    from shaping.missions.earthmoon import phases as ph

    c, outer, res = _capture_over_between_nodes(1.02)
    seen = []

    def solve(case, tight, x0):
        out = copy.copy(res)
        extra = tight.options.limit_nodes
        seen.append((extra, tight.transfer.max_accel / c.max_accel))
        if extra is None:
            out["success"], out["status"], out["message"] = False, Status.SOLVER_FAILED, "no solve"
        else:
            out["max_accel_ratio_dense"], out["limit_factor"], out["message"] = 0.999, 1.0, "converged"
        return out

    monkeypatch.setattr(ph, "solved_phase", solve)
    out = ph.within_dense(c, outer, "capture", res, legs(c, outer))
    n = res.problem.shape.nodes.size
    assert out.success and "the limit also at" in out.message
    assert seen == [(None, pytest.approx(1.0 / 1.02**2 * (1 - 1e-4))), (2 * n, 1.0)]


def test_a_spiral_in_windows_flies_and_reads_as_one_phase(tmp_path):
    """Case 1's capture (2 turns) cut into one-turn windows (`solve_windows`, the rung of
    spirals under a strong tide: case 4's capture, docs/conventions.md): every window flies
    within the limit on its dense grid; together they take the phase's time and turns, and the
    summary and the plots read them as one phase."""
    from shaping.plots import plot_earth_moon

    c = load_case("earth-moon-1")
    te, tc = c.escape_times()
    o = Outer(0.9 * te, 0.9 * tc, math.radians(180.0), 3.0 * DAY)
    lg = legs(c, o)
    cuts = window_cuts(lg.flown_c, SETTINGS.window_turns)
    turns = np.abs(lg.flown_c[4][cuts] - lg.flown_c[4][0]) / (2 * math.pi)
    assert cuts[0] == 0 and cuts[-1] == lg.flown_c[0].size - 1 and np.all(np.diff(cuts) > 0)
    assert np.diff(turns) == pytest.approx(np.full(len(cuts) - 1, turns[-1] / (len(cuts) - 1)), abs=0.02)
    w = solve_windows(c, o, "capture", lg)
    assert w.success, w.message
    assert len(w.pieces()) == len(cuts) - 1 == 3  # 2.1 turns in windows of about one
    assert w.tof == pytest.approx(o.T_c, rel=1e-12)
    assert w.max_accel_ratio_dense <= 1.0 + 1e-6
    assert w.verification.position_error_km < 1.0
    r = solve_inner(c, o)
    assert w.n_rev == r.phases["capture"].n_rev == 2
    r.phases["capture"] = w
    assert r.summary()["phases"]["capture"]["windows"] == 3
    assert [f.name for f in plot_earth_moon(r, tmp_path)] == ["trajectory.png", "thrust.png"]


def test_a_sparsely_sampled_spiral_is_flown_again_for_its_windows(monkeypatch):
    """solve_windows flies a spiral again, denser, when its samples are too few for a window's
    fit (SETTINGS.window_samples per turn): case 1's escape, 12 turns on the legs' 112 samples (case 4's
    escape has 10 per turn; its first window failed so, docs/conventions.md). The denser flight
    is the same flight: the same end state."""

    c = load_case("earth-moon-1")
    te, tc = c.escape_times()
    o = Outer(0.8 * te, 0.8 * tc, math.radians(180.0), 3.0 * DAY)
    lg = legs(c, o, samples=50)
    turns = abs(lg.turns_e) / (2 * math.pi)
    assert lg.flown_e[0].size < SETTINGS.window_samples * turns
    calls = []

    def spy(case, outer, samples=2000):
        calls.append(samples)
        return legs(case, outer, samples)

    patch_everywhere(monkeypatch, "legs", spy)
    solve_windows(c, o, "escape", lg)
    assert len(calls) == 1 and calls[0] >= SETTINGS.window_samples * turns
    dense = legs(c, o, samples=calls[0])
    np.testing.assert_allclose(dense.escape[1], lg.escape[1], rtol=0, atol=1e-12)
    calls.clear()
    solve_windows(c, o, "capture", legs(c, o))  # 2 turns on 2000 samples: flown once only
    assert calls == []


def test_the_escapes_quiet_turns_are_its_head():
    """escape_head: the windows whose far end feels the Moon's tide below SETTINGS.head_tide x the limit
    (case 4: r below about 0.26 of the Earth-Moon distance) merge into one head; none when
    fewer than two windows are quiet."""
    c = load_case("earth-moon-4")
    d = EARTH_MOON.L
    r = np.linspace(0.02, 0.6, 601) * d
    polar = (None, r)
    cuts = list(range(0, 601, 50))
    tide = (MU_MOON / (d - r) ** 2 - MU_MOON / d**2) / c.max_accel
    quiet = int(np.argmax(tide >= SETTINGS.head_tide))
    k = escape_head(c, polar, cuts)
    assert cuts[k] <= quiet < cuts[k + 1] and 0.25 < r[quiet] / d < 0.27
    assert escape_head(c, (None, np.full(601, 0.9 * d)), cuts) == 0  # nothing quiet
    assert escape_head(c, (None, np.full(601, 0.01 * d)), cuts) == len(cuts) - 1  # all quiet


class _Phase:
    def __init__(self, ok, tof):
        self.success, self.tof = ok, tof


class _Point:
    def __init__(self, outer, ok, te, tc):
        self.outer, self.success, self.phases_success = outer, ok, ok
        self.phases = {"escape": _Phase(True, outer.T_e), "intermediate": _Phase(ok, outer.T_m),
                       "capture": _Phase(True, outer.T_c)}
        self.tof_days = (outer.T_e + outer.T_m + outer.T_c) / DAY


def test_the_local_descent_shortens_each_time_to_where_the_points_stop_flying():
    """A made-up feasibility map: T_m >= 4.3 d and the escape above 0.72 of its time fly only
    with theta_f,c at 0 deg (the start's 270 deg flies at T_m >= 6.5 d); the capture flies
    down to the fractions' floor. The descent moves theta_f,c, ends within one last step of each
    boundary, and never uses more points than it is given."""
    case = load_case("earth-moon-2")
    te, tc = 10.0 * DAY, 3.0 * DAY
    seen = []

    def run(o):
        fc = math.degrees(o.fc(case)) % 360.0
        ok = o.T_e / te >= 0.72 - 1e-9 and o.T_m >= (4.3 if abs(fc) < 1e-6 else 6.5) * DAY
        seen.append(o)
        return _Point(o, ok, te, tc)

    start = run(Outer(0.8 * te, 0.8 * tc, math.radians(330.0), 7.0 * DAY))
    seen.clear()
    best = polish_point(case, start, run, te, tc, 200)
    assert 0 < len(seen) < 200
    assert math.degrees(best.outer.fc(case)) % 360.0 == pytest.approx(0.0, abs=1e-9)
    assert 4.3 * DAY <= best.outer.T_m < (4.3 + 0.25) * DAY
    assert 0.72 <= best.outer.T_e / te < 0.72 + 0.025
    assert best.outer.T_c / tc == pytest.approx(min(SETTINGS.grid_fractions))
    seen.clear()
    polish_point(case, start, run, te, tc, 3)
    assert len(seen) == 3


def test_the_outer_level_says_where_it_is(monkeypatch):
    """solve(progress=...): one line per outer point (its variables, its outcome) and per stage,
    on a made-up feasibility map (T_m >= 5 d flies); a progress that cannot be called is named."""

    case = load_case("earth-moon-1")
    te, tc = case.escape_times()

    def fake(c, o, options=None, cache=None, dense=True, windows_first=False, lg=None):
        p = _Point(o, o.T_m >= 5.0 * DAY - 1e-6, te, tc)
        p.message, p.time = "made up", 0.0
        return p

    patch_everywhere(monkeypatch, "solve_inner", fake)
    patch_everywhere(monkeypatch, "densify", lambda point, *a, **k: point)
    patch_everywhere(monkeypatch, "jacobi_time", lambda *a, **k: 0.0)
    lines = []
    best = solve(case, progress=lines.append, polish=4, flights=())
    assert best.success
    points = [ln for ln in lines if "outer point" in ln]
    assert len(points) == best.evaluations
    assert "T_m 3 d): infeasible in intermediate" in points[0]
    assert any("T_m 5 d): feasible, " in ln for ln in points)
    assert any("descent from" in ln for ln in lines) and "dense grid" in lines[-1]
    assert all(ln.startswith("[") and " s] " in ln for ln in lines)
    with pytest.raises(ValueError, match="progress"):
        solve(case, progress="stderr")


def test_the_screens_candidates_are_chosen_by_their_arc_before_their_spirals(monkeypatch):
    """In the screen's regime a point's phases are solved one at a time, the intermediate arc
    (seconds) before the spirals (minutes): a candidate whose arc does not fly has no spiral
    solved and is never solved in full, in the screen and in the descent, and the message counts
    them (a made-up map: arcs fly at T_m >= 7 d)."""

    case = load_case("earth-moon-1")
    te, tc = case.escape_times()
    cands = [(0.1 * k, Outer(0.9 * te, 0.9 * tc, 1.0, tm * DAY, 2.0)) for k, tm in enumerate((3.0, 5.0, 8.0, 9.0))]
    full = []

    def fake(c, o, options=None, cache=None, dense=True, windows_first=False, lg=None):
        full.append(o)
        p = _Point(o, True, te, tc)
        p.message, p.time = "made up", 0.0
        return p

    patch_everywhere(monkeypatch, "solve_inner", fake)
    patch_everywhere(monkeypatch, "densify", lambda point, *a, **k: point)
    patch_everywhere(monkeypatch, "jacobi_time", lambda *a, **k: 1e9)
    patch_everywhere(monkeypatch, "screen", lambda *a, **k: cands)
    solved = []

    def phase(c, o, name, lg, options=None, start=0, dense=False, windows_first=False):
        solved.append((name, o))
        assert windows_first  # the screen's regime: the spirals' windows first
        return _Res(success=name != "intermediate" or o.T_m >= 7.0 * DAY - 1e-6, tof=o.T_m, status=Status.INVALID_SHAPE)

    patch_everywhere(monkeypatch, "solve_phase", phase)
    patch_everywhere(monkeypatch, "legs", lambda c, o: None)
    best = solve(case, flights=())
    assert best.success and full[0] is cands[2][1]
    assert all(o.T_m >= 7.0 * DAY - 1e-6 for o in full)  # the descent's shorter arcs too
    assert best.outer.T_m == pytest.approx(7.0 * DAY)
    assert best.message.startswith("screen: ") and "ruled out phase by phase" in best.message
    # one phase at a time, the arc first; a candidate whose arc fails has no spiral solved
    assert [n for n, o in solved if o is cands[0][1]] == ["intermediate"]
    assert [n for n, o in solved if o is cands[2][1]] == ["intermediate", "capture", "escape"]


class _Res(dict):
    __getattr__ = dict.get


@pytest.mark.parametrize("tide", [0.3, 1.0])
def test_under_a_tide_windows_come_first_where_asked(monkeypatch, tide):
    """solve_phase under a strong tide (``window_tide`` 0.25 and more): an escape tries its
    windows only; a capture under less than ``windows_only_tide`` (0.4) its ladder first, and its
    windows first with ``windows_first`` (the screen's regime), the ladder after they fail; a
    capture under more its windows only; the windows are never solved twice."""
    import shaping.missions.earthmoon as em

    case = load_case("earth-moon-4")
    calls = []
    patch_everywhere(monkeypatch, "tide_ratio", lambda c, name, lg: ("moon", tide))
    patch_everywhere(monkeypatch, "_turns", lambda name, lg: 10.0)
    patch_everywhere(monkeypatch, "solve_windows",
                        lambda *a, **k: calls.append("windows") or _Res(success=False, message="w"))
    patch_everywhere(monkeypatch, "phase_problem", lambda *a, **k: (None, None))
    patch_everywhere(monkeypatch, "solved_phase",
                     lambda *a, **k: calls.append("ladder") or _Res(success=False, message="l"))
    rungs = len(shape_ladder(case.capture))
    capture = (["ladder"] * rungs + ["windows"], ["windows"] + ["ladder"] * rungs) if tide < 0.4 else (["windows"],) * 2
    for name, first, expect in (("escape", False, ["windows"]), ("escape", True, ["windows"]),
                                ("capture", False, capture[0]), ("capture", True, capture[1])):
        calls.clear()
        r = em.phases.solve_phase(case, None, name, None, windows_first=first)
        assert calls == expect, (name, first)
        assert not r.success and "tide" in r.message


def test_an_arc_just_over_the_limit_is_solved_again_below_it(monkeypatch):
    """_near_miss: a free arc IPOPT leaves infeasible within SETTINGS.arc_near x the limit is solved
    again from its point at SETTINGS.arc_limit x the limit; farther off, or feasible, it is left as it
    is."""
    import shaping.missions.earthmoon as em

    case = load_case("earth-moon-4")
    asked = []
    patch_everywhere(monkeypatch, "phase_problem",
                     lambda c, o, name, ps, lg, options=None, max_accel=None: (max_accel, None))
    patch_everywhere(monkeypatch, "solved_phase", lambda c, a, x0: asked.append((a, x0)) or _Res(
        success=True, message="ok", limit_factor=a / c.max_accel))
    near = _Res(success=False, status=Status.INFEASIBLE, max_accel_ratio=1.0004, x="x", message="needs 1.000 x")
    again = em.phasing._near_miss(case, None, near, None)
    assert again.success and "solved again" in again.message
    assert asked == [(pytest.approx(case.max_accel * em.SETTINGS.arc_limit), "x")]
    for res in (_Res(success=False, status=Status.INFEASIBLE, max_accel_ratio=em.SETTINGS.arc_near * 1.01, x="x"),
                _Res(success=True, status=Status.CONVERGED, max_accel_ratio=0.99, x="x"),
                _Res(success=False, status=Status.INVALID_SHAPE, max_accel_ratio=1.0004, x="x")):
        assert em.phasing._near_miss(case, None, res, None) is res


def test_the_phase_cache_reads_one_direction_as_one_key():
    """phase_keys: an angle written as 195 deg or -165 deg (the descent wraps the angles it
    keeps) and an unset theta_f,c against the case's 270 deg are the same phases (case 4's
    descent solved its capture again at -165 deg, where it did not fly; docs/conventions.md)."""
    import shaping.missions.earthmoon as em

    c = load_case("earth-moon-4")
    a = em.phase_keys(Outer(1.0, 2.0, math.radians(-53.059), 3.0, math.radians(195.0)), c)
    b = em.phase_keys(Outer(1.0, 2.0, math.radians(306.941), 3.0, math.radians(-165.0)), c)
    assert a == b
    assert em.phase_keys(Outer(1.0, 2.0, math.pi, 3.0), c) == em.phase_keys(
        Outer(1.0, 2.0, -math.pi, 3.0, math.radians(-90.0)), c)
    assert em.phase_keys(Outer(1.0, 2.0, 1.0, 3.0, 2.0), c)["capture"] != em.phase_keys(
        Outer(1.0, 2.0, 1.0, 3.0, 2.001), c)["capture"]


def test_an_escapes_quiet_turns_fly_as_the_law(monkeypatch, tmp_path):
    """solve_windows: the escape's head (`escape_head`) is the spiral's own CR3BP flight
    (`FlownHead`), not a shape: it ends where the legs' flight does at the head's cut (so the
    first window starts there), its time and turns are the flight's, its delta-V the integral of
    the law's thrust (eq. (5.5): case.margin x the limit, switched on smoothly), the windows after
    it are shapes, and the summary, the plots and the continuous flight's guess read it with them.
    Case 1's 12-turn escape with its first 6 windows as the head (case 4's 702 turns in `solve`)."""
    import shaping.missions.earthmoon as em
    from shaping.missions.earthmoon.spirals import escape_thrust
    from shaping.plots import plot_earth_moon

    c = load_case("earth-moon-1")
    te, tc = c.escape_times()
    o = Outer(0.8 * te, 0.8 * tc, math.radians(180.0), 3.0 * DAY)
    lg = legs(c, o, samples=int(SETTINGS.window_samples * 13))
    cuts = window_cuts(lg.flown_e, SETTINGS.window_turns)
    patch_everywhere(monkeypatch, "escape_head", lambda case, polar, cs: 6)
    w = em.solve_windows(c, o, "escape", lg)
    assert w.success, w.message
    head, first = w.pieces()[0], w.pieces()[1]
    assert isinstance(head, em.FlownHead) and len(w.pieces()) == 1 + len(cuts) - 1 - 6
    t, r, th = lg.flown_e[0], lg.flown_e[1], lg.flown_e[4]
    assert head.tof == pytest.approx(t[cuts[6]] - t[0], rel=1e-14)
    assert head.n_rev == int(abs(th[cuts[6]] - th[0]) // (2 * math.pi))
    end = head.flight().state(head.tof)[0]
    assert np.hypot(end[0], end[1]) == pytest.approx(r[cuts[6]], rel=1e-9)  # where the first window starts
    np.testing.assert_allclose(first.state(0.0)[0, :2], end[:2], rtol=0, atol=1e-3 * np.hypot(end[0], end[1]))
    _, magnitude = escape_thrust(c.r_initial, c.margin * c.max_accel)
    fine = np.linspace(0.0, head.tof, 200001)
    assert head.delta_v == pytest.approx(np.trapezoid(magnitude(fine), fine), rel=1e-6)
    assert head.max_accel_ratio == pytest.approx(c.margin, rel=1e-6)
    assert w.tof == pytest.approx(o.T_e, rel=1e-12) and "a head of 6 turns" in w.message
    assert w.problem is first.problem and w.verification.window >= 1
    thrust = head.flight().thrust(np.array([0.5 * head.tof]))[0]
    v = head.flight().state(0.5 * head.tof)[0, 3:]
    along = np.linalg.norm(np.cross(thrust, v)) / (np.linalg.norm(thrust) * np.linalg.norm(v))
    assert along == pytest.approx(0.0, abs=1e-9)  # along the flown velocity
    r_in = solve_inner(c, o)
    r_in.phases["escape"] = w
    assert r_in.summary()["phases"]["escape"]["windows"] == len(w.pieces())
    assert [f.name for f in plot_earth_moon(r_in, tmp_path)] == ["trajectory.png", "thrust.png"]
    g = em.flight_guess(r_in)
    head_edges = g.times <= head.tof * (1 + 1e-12)
    turns = abs(th[cuts[6]] - th[0]) / (2 * math.pi)  # the head sampled as the shapes are: per turn
    assert np.all(np.diff(g.times) > 0) and head_edges.sum() >= int(turns * SETTINGS.flight_per_turn)


@pytest.mark.slow
def test_case_1_end_to_end_beside_table_5_6():
    """Case 1 by the default outer level: every phase feasible, N_rev 12 / 2 as Table 5.6 (the
    escape one turn fewer where the descent shortens it), the total time of flight below the
    table's 6.878 d, each phase end within 100 km."""
    r = solve(load_case("earth-moon-1"))
    assert r.success, r.message
    assert r.phases["escape"].n_rev in (11, 12) and r.phases["capture"].n_rev == 2
    assert r.tof_days <= 6.878 * 1.1
    assert all(p.verification.position_error_km < 100.0 for p in r.phases.values())
    assert all(p.max_accel_ratio_dense <= 1.0 + 1e-6 for p in r.phases.values())  # the dense grid too


def test_bad_input_is_named(tmp_path):
    with pytest.raises(ValueError, match="h_initial_km"):
        EarthMoonCase("x", -10.0, 100.0, 1e-3)
    with pytest.raises(ValueError, match="max_accel"):
        EarthMoonCase("x", 300.0, 100.0, 0.0)
    with pytest.raises(ValueError, match="verify_tol_km"):
        EarthMoonCase("x", 300.0, 100.0, 1e-3, verify_tol_km=-1.0)
    assert [load_case(f"earth-moon-{k}").verify_tol_km for k in (1, 2, 3, 4)] == [100.0, 100.0, 384.4, 384.4]
    with pytest.raises(ValueError, match="n_r"):
        PhaseShape(1, 6, ppr=10)
    with pytest.raises(ValueError, match="ppr"):
        PhaseShape(4, 6)
    bad = tmp_path / "bad.toml"
    bad.write_text("[earth_moon]\nh_initial_km = 300.0\nh_final_km = 100.0\nmax_accel_m_s2 = -1.0\n")
    with pytest.raises(ConfigError, match="earth_moon.max_accel_m_s2"):
        load_case(str(bad))
    bad.write_text("[earth_moon]\nh_initial_km = 300.0\nh_final_km = 100.0\nmax_accel_m_s2 = 1e-3\n"
                   "escape = { n_r = 6, n_theta = 6, ppr = 10, bogus = 1 }\n")
    with pytest.raises(ConfigError, match="earth_moon.escape.bogus"):
        load_case(str(bad))
    with pytest.raises(ValueError, match="T_e"):
        legs(load_case("earth-moon-1"), Outer(1e9, 1e3, 0.0))
    with pytest.raises(ValueError, match="theta_fe"):
        legs(load_case("earth-moon-1"), Outer(1e5, 1e3, float("nan")))
    with pytest.raises(ValueError, match="theta_fc"):
        legs(load_case("earth-moon-1"), Outer(1e5, 1e3, 0.0, None, float("inf")))
    with pytest.raises(ValueError, match="polish"):
        solve(load_case("earth-moon-1"), polish=-1)
    # the spiral's acceleration is named too
    with pytest.raises(ValueError, match="max_accel_m_s2"):
        nondimensional_acceleration(-1.0, MU_EARTH, R_EARTH)


def test_flight_stops_where_the_tangential_velocity_vanishes_or_a_body_is_hit():
    limits = CR3BP_EARTH.flight_limits()
    assert len(limits) == 3  # the Earth, the Moon, the velocity
    at_rest = np.array([1e8, 0.0, 0.0, 0.0, 0.0, 0.0])
    assert limits[0](at_rest) > 0 and limits[2](at_rest) < 0
    inside_moon = np.array([384400e3 + 100.0, 0.0, 0.0, 1.0, 0.0, 0.0])
    assert limits[1](inside_moon) < 0
    assert len(CR3BP_EARTH_FREE.flight_limits()) == 2


def test_the_command_names_a_bad_earth_moon_file(tmp_path, capsys):
    from shaping.cli import main

    bad = tmp_path / "my-moon.toml"
    bad.write_text("[earth_moon]\nh_initial_km = 300.0\nh_final_km = -5.0\nmax_accel_m_s2 = 1e-2\n")
    assert main(["solve", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "earth_moon.h_final_km" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()
    assert main(["solve", "earth-moon-1", "--on-off", "--out", str(tmp_path / "o")]) == 2
    assert "--on-off" in capsys.readouterr().err


def test_the_direct_continuation_is_capped_and_the_free_first_follows(monkeypatch):
    """continuous (the dissertation's problem): the side-thrust stage straight from the phases'
    thrust runs at most SETTINGS.flight_direct_iterations and SETTINGS.flight_direct_seconds per
    IPOPT attempt; where it does not
    converge, the free flight, the side stage from it (uncapped) and the tangential law follow
    (case 2: its direct stage ran 7,000 iterations for 631 s without converging; capped, the
    free-first ladder reaches the same flight, 14.375061 d; docs/benchmarks.md)."""
    import shaping.missions.earthmoon.outer as outer

    calls, seconds = [], []

    class _Stage:
        def __init__(self, converged):
            self.converged, self.mesh, self.iterations, self.solve_time, self.message = converged, [], 1, 0.1, "m"

        def as_guess(self, bounds):
            return _G()

    class _G:
        bounds: list = []

    def fake(target, guess, steering="free", **kw):
        calls.append((steering, kw.get("side"), kw.get("max_iter")))
        seconds.append(kw.get("max_seconds"))
        return _Stage(converged=len(calls) > 1)

    monkeypatch.setattr(outer, "solve_flight", fake)
    monkeypatch.setattr(outer, "law_bodies", lambda guess, target: guess)
    monkeypatch.setattr(outer, "flight_guess", lambda point, problem: _G())
    meshed = []
    monkeypatch.setattr(outer, "law_mesh", lambda guess: meshed.append(guess) or guess)
    point = type("P", (), {"case": load_case("earth-moon-2")})()
    outer.continuous(point, "dissertation")
    cap = SETTINGS.flight_direct_iterations
    assert calls == [("free", 0.0, cap), ("free", None, None), ("free", 0.0, None), ("tangential", None, None)]
    assert len(meshed) == 1  # the law's stage starts on the mesh fit for it (cr3bp_flight.law_mesh)
    assert seconds == [SETTINGS.flight_direct_seconds, None, None, None]
    assert cap < 7000
