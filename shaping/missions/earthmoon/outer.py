"""The outer level over T_e, T_m, T_c and the final angles (grid, differential evolution or the
phasing screen, then a local descent), and the continuous flight that makes the best point's
phases one trajectory."""

from __future__ import annotations

import math
import time

import numpy as np

from ...core.constants import DAY
from ...models.cr3bp import (
    EARTH_MOON,
)
from ...solvers.cr3bp_flight import FlightGuess, FlightResult, law_mesh, matched_law
from ...solvers.cr3bp_flight import Target as FlightTarget
from ...solvers.cr3bp_flight import solve as solve_flight
from .case import (
    PHASES,
    PROBLEMS,
    TWO_PI,
    EarthMoonCase,
    Outer,
    phase_keys,
    wrap_angle,
)
from .inner import EarthMoonResult, densify, solve_inner
from .phases import FlownHead
from .phasing import (
    jacobi_time,
    ruled_out,
    screen,
)
from .settings import SETTINGS


def polish_point(case: EarthMoonCase, best: EarthMoonResult, run, te: float, tc: float, trials: int) -> EarthMoonResult:
    """Compass descent on the total time from the feasible point ``best`` (``SETTINGS.polish_steps``);
    ``run`` solves one outer point (and records it; None: ruled out without a full solve).
    Returns the shortest feasible point met."""
    o = best.outer
    x = {"T_m": best.phases["intermediate"].tof, "f_e": o.T_e / te, "f_c": o.T_c / tc}
    low = {"T_m": case.tm_days[0] * DAY, "f_e": min(SETTINGS.grid_fractions), "f_c": min(SETTINGS.grid_fractions)}
    step = {k: s0 for k, s0, _ in SETTINGS.polish_steps}
    last = {k: m for k, _, m in SETTINGS.polish_steps}
    angles = (o.theta_fe, o.fc(case))
    used = 0
    while used < trials and any(step[k] >= last[k] * (1 - 1e-9) for k in step):
        for k in step:
            if step[k] < last[k] * (1 - 1e-9) or used >= trials:
                continue
            v = max(x[k] - step[k], low[k])
            if v >= x[k] * (1 - 1e-12):  # at its bound already
                step[k] = 0.0
                continue
            trial = {**x, k: v}
            for d_fe, d_fc in SETTINGS.polish_angles:
                if used >= trials:
                    break
                th = (wrap_angle(angles[0] + math.radians(d_fe)), wrap_angle(angles[1] + math.radians(d_fc)))
                r = run(Outer(trial["f_e"] * te, trial["f_c"] * tc, th[0], trial["T_m"], th[1]))
                used += 1
                if r is not None and r.success and r.tof_days < best.tof_days:
                    best, x, angles = r, trial, th
                    break
            else:
                step[k] *= 0.5
    return best


def _describe(case: EarthMoonCase, outer: Outer) -> str:
    """An outer point in words (the progress lines)."""
    te, tc = case.escape_times()
    tm = "free" if outer.T_m is None else f"{outer.T_m / DAY:g} d"
    return (f"T_e {outer.T_e / te:.3g} TE, T_c {outer.T_c / tc:.3g} TE, theta_f,e {math.degrees(outer.theta_fe):.1f}, "
            f"theta_f,c {math.degrees(outer.fc(case)):.1f} deg, T_m {tm}")


def _merit(r: EarthMoonResult) -> float:
    """Total time of flight (days) of a feasible point; infeasible ones rank after every
    feasible one by how many phases fail."""
    return r.tof_days if r.success else 1e3 * (1 + sum(not p.success for p in r.phases.values()))


# Long by design: the grid, differential-evolution and screen outer levels share the run cache, the
# progress and the polish.
def solve(case: EarthMoonCase, method: str = "grid", seed: int = 0, options=None, maxiter: int = 10,
          popsize: int = 4, polish: int = SETTINGS.polish_trials, progress=None,
          flights: tuple[str, ...] = ("free-steering", "dissertation")) -> EarthMoonResult:
    """The outer level: choose T_e, T_m, T_c and theta_f,e (and theta_f,c for ``"de"``) for the shortest
    total time of flight with every phase feasible.

    ``"grid"`` (default): a deterministic multistart: the spirals at ``SETTINGS.grid_fractions`` of their
    escape times (the next fraction only when no point of the previous one flies), theta_f,e on
    ``SETTINGS.grid_theta_fe`` and for each the intermediate's time on ``SETTINGS.grid_tm_days`` (within
    ``case.tm_days``), shortest first, up to the first that flies (the spirals' phases are
    solved once per angle and time, not per T_m). ``"de"``: scipy's differential evolution over
    (T_e / TE_e, T_c / TE_c, theta_f,e, T_m, theta_f,c) within eq. (5.26)'s bounds and section
    5.6.2's angles (population ``popsize`` x 5, ``maxiter`` generations, ``seed``), the dissertation's
    genetic algorithm with exact-derivative inner solves; theta_f,c stays the case's on the
    grid and is a fifth variable (0-360 deg) of the evolution.

    ``"screen"``: the outer points of :func:`screen` (the spirals near escape, phased so the arc
    between them is nearly natural), best first, each ruled out at its first phase that does not
    fly (:func:`ruled_out`: the arc, the capture, the escape, the spirals' windows first; the
    descent's points too), up to ``SETTINGS.screen_arcs`` candidates, ``SETTINGS.screen_tries`` points whose
    phases all fly, or the first feasible one. ``"grid"`` turns to it by itself where the arc
    cannot make up the spirals' energy at the grid's first fraction (:func:`jacobi_time` longer
    than ``case.tm_days``' upper end: case 4 at 16.6 d, cases 1-3 at 0.18-6.8 d); the screen
    falls back to the grid if no pair passes.

    Each is followed by the local descent :func:`polish_point` from its best feasible point (as
    many outer points as the search used, at least ``SETTINGS.polish_min`` and at most ``polish``; 0:
    none).

    ``progress``: called with one line of text per stage and per outer point solved (the
    command prints them on stderr: case 4 takes about an hour).

    ``flights``: the problems of :data:`PROBLEMS` whose continuous flight (:func:`continuous`)
    follows when the best point's phases fly (none: the phases alone), each from
    :func:`flight_point`: the best point, or for the dissertation's problem the best one whose
    spirals last within eq. (5.26)'s bounds."""
    if method not in ("grid", "de", "screen"):
        raise ValueError(f"method: expected 'grid', 'de' or 'screen', got {method!r}")
    if isinstance(polish, bool) or not isinstance(polish, int) or polish < 0:
        raise ValueError(f"polish: expected a number of outer points >= 0, got {polish!r}")
    if progress is not None and not callable(progress):
        raise ValueError(f"progress: expected a callable taking one line of text or None, got {progress!r}")
    unknown = [f for f in flights if f not in PROBLEMS]
    if unknown:
        raise ValueError(f"flights: unknown problem {unknown[0]!r}; choose from {', '.join(PROBLEMS)}")
    t0 = time.perf_counter()
    te, tc = case.escape_times()
    cache: dict = {}
    evaluated: list[EarthMoonResult] = []

    def say(text: str) -> None:
        if progress is not None:
            progress(f"[{time.perf_counter() - t0:7.1f} s] {text}")

    arc_first = False  # the screen's regime: one phase at a time, the arc first (:func:`ruled_out`)
    rejected = []

    def run(outer: Outer) -> EarthMoonResult | None:
        t1 = time.perf_counter()
        failed, lg = ruled_out(case, outer, options, cache) if arc_first else (None, None)
        if failed is not None:
            rejected.append(outer)
            later = SETTINGS.rule_out_order[SETTINGS.rule_out_order.index(failed) + 1:]
            skipped = " and ".join(n for n in later if phase_keys(outer, case)[n] not in cache)
            say(f"outer point ({_describe(case, outer)}): its {failed} does not fly"
                + (f"; {skipped} not solved" if skipped else "") + f" ({time.perf_counter() - t1:.0f} s)")
            return None
        try:
            r = solve_inner(case, outer, options, cache, dense=False, windows_first=arc_first, lg=lg)
        except ValueError as exc:  # an outer point whose phases cannot be set up
            raise ValueError(f"outer point {outer}: {exc}") from exc
        evaluated.append(r)
        say(f"outer point {len(evaluated)} ({_describe(case, outer)}): "
            + (f"feasible, {r.tof_days:.3f} d" if r.success else
               "infeasible in " + ", ".join(k for k in PHASES if not r.phases[k].success))
            + f" ({time.perf_counter() - t1:.0f} s)")
        return r

    if method == "grid" and jacobi_time(case, SETTINGS.grid_fractions[0]) > case.tm_days[1] * DAY:
        method = "screen"  # the grid's spirals end too deep in their wells for any arc of the range
    if method == "screen":
        say(f"screen: the spirals from {SETTINGS.screen_angles} angles each, paired by arc_need")
        found = screen(case)
        say(f"screen: {len(found)} candidates within {SETTINGS.screen_need:g}"
            + (f", the best need {found[0][0]:.2f}" if found else "")
            + f"; up to {SETTINGS.screen_arcs} arcs, up to {SETTINGS.screen_tries} points in full")
        arc_first = True
        for _, outer in found[:SETTINGS.screen_arcs]:
            r = run(outer)
            if (r is not None and r.success) or len(evaluated) >= SETTINGS.screen_tries:
                break
        arc_first = bool(found)  # the descent too (case 4: a spiral costs minutes, its arc seconds)
        if found and not evaluated:  # no candidate's arc flies: the best one in full, to say why
            arc_first = False
            run(found[0][1])
            arc_first = True
        if not evaluated:  # no pair within SETTINGS.screen_need: the grid as usual
            method = "grid"
    if method == "grid":
        lo_m, hi_m = case.tm_days
        times = [t for t in SETTINGS.grid_tm_days if lo_m <= t <= hi_m] or [lo_m]
        for f in SETTINGS.grid_fractions:
            if any(r.success for r in evaluated):
                break
            for th in SETTINGS.grid_theta_fe:
                for tm in times:
                    r = run(Outer(f * te, f * tc, math.radians(th), tm * DAY))
                    if r.success or not (r.phases["escape"].success and r.phases["capture"].success):
                        break
                if r.success and tm == times[0]:  # no angle of this fraction is shorter: the descent goes on
                    break
    elif method == "de":
        from scipy.optimize import differential_evolution

        lo_m, hi_m = case.tm_days

        def merit(v):
            return _merit(run(Outer(v[0] * te, v[1] * tc, math.radians(v[2]), v[3] * DAY, math.radians(v[4]))))

        differential_evolution(merit, [(0.8, 1.0), (0.8, 1.0), (180.0, 360.0), (lo_m, hi_m), (0.0, 360.0)],
                               seed=seed, maxiter=maxiter, popsize=popsize, polish=False, tol=0.0, atol=0.0)
    start = min(evaluated, key=_merit)
    if polish and start.success:
        say(f"descent from {start.tof_days:.3f} d")
        polish_point(case, start, run, te, tc, min(polish, max(SETTINGS.polish_min, len(evaluated) + len(rejected))))
    # the best points within the limit between their nodes too: the first that stays feasible
    ranked = sorted(evaluated, key=_merit)
    say("the best points on the dense grid")
    best, dropped = None, 0
    for r in ranked:
        if not r.success:
            break
        d = densify(r, options, cache)
        if d.success:
            best = d
            break
        dropped += 1
    if best is None:
        best = ranked[0] if not ranked[0].success else densify(ranked[0], options, cache)
    best.time = time.perf_counter() - t0
    best.evaluations = len(evaluated)
    feasible = sum(r.success for r in evaluated) - dropped
    note = f" ({dropped} more met the limit at the nodes only)" if dropped else ""
    if rejected:
        note += f" ({len(rejected)} more ruled out phase by phase before a full solve)"
    best.message = (f"{method}: {feasible} of {len(evaluated)} outer points feasible{note}; "
                    f"best: {best.message}")
    if best.phases_success and flights:
        for name in flights:
            point = flight_point(best, evaluated, name, options, cache)
            if point is None:
                best.message += (f"; no continuous flight for the {name} problem: no feasible outer point "
                                 "within its bounds")
                say(best.message)
                continue
            say(f"the phases as one continuous flight: {name} ({PROBLEMS[name][0]} thrust, from the outer point of "
                f"{point.tof_days:.3f} d)")
            flight = continuous(point, name, progress=say)
            flight.shaped_tof_days = point.tof_days
            best.add_flight(name, flight)
            say(f"{name}: {best.flights[name].message}")
        best.time = time.perf_counter() - t0
    return best


def within_bounds(point: EarthMoonResult, problem: str) -> bool:
    """Whether the spirals of ``point`` last within the duration bounds of ``problem``
    (:data:`PROBLEMS`: eq. (5.26)'s 0.8-1.0 TE for the dissertation's, none for free steering)."""
    bounds = PROBLEMS[problem][1]
    if bounds is None:
        return True
    te, tc = point.case.escape_times()
    lo, hi = bounds[0] * (1 - 1e-9), bounds[1] * (1 + 1e-9)
    return lo <= point.outer.T_e / te <= hi and lo <= point.outer.T_c / tc <= hi


def flight_point(best: EarthMoonResult, evaluated: list, problem: str, options=None,
                 cache: dict | None = None) -> EarthMoonResult | None:
    """The outer point the continuous flight of ``problem`` starts from: ``best`` when its spirals
    are within the problem's bounds, else the shortest feasible point of ``evaluated`` that is,
    within the limit on the dense grid (:func:`densify`); None when no point is."""
    if within_bounds(best, problem):
        return best
    for r in sorted((r for r in evaluated if r.success and within_bounds(r, problem)), key=_merit):
        d = densify(r, options, cache)
        if d.success:
            return d
    return None


def _pieces(res) -> list:
    return res.pieces() if hasattr(res, "pieces") else [res]


def flight_guess(point: EarthMoonResult, problem: str = "free-steering",
                 per_turn: int = SETTINGS.flight_per_turn) -> FlightGuess:
    """The phases of ``point`` as the start of :func:`shaping.solvers.cr3bp_flight.solve`: each phase
    (each window; an escape's :class:`FlownHead` is its own flight) flown from its own start,
    sampled on intervals of at most 1 / ``per_turn`` of a turn about either primary (at least
    ``SETTINGS.flight_min_intervals`` per phase), states in the Earth-centred rotating frame,
    the flown thrust at each interval's midpoint; the phases' duration bounds those of
    ``problem`` (:data:`PROBLEMS`)."""
    from ...solvers.verify import fly

    if problem not in PROBLEMS:
        raise ValueError(f"problem: expected one of {', '.join(PROBLEMS)}, got {problem!r}")
    u = EARTH_MOON
    case = point.case
    te, tc = case.escape_times()
    fractions = PROBLEMS[problem][1] or (min(SETTINGS.grid_fractions), 1.0)
    bounds = [(fractions[0] * te, fractions[1] * te), (case.tm_days[0] * DAY, case.tm_days[1] * DAY),
              (fractions[0] * tc, fractions[1] * tc)]
    times, states, controls, phases = [0.0], [], [], []
    offset = 0.0
    for p, name in enumerate(PHASES):
        edges_p = []
        for piece in _pieces(point.phases[name]):
            law = isinstance(piece, FlownHead)  # the escape's quiet turns: already a flight
            fl = piece.flight() if law else fly(piece, dense=True)
            moon = not law and piece.problem.dynamics.primary == "moon"
            T = float(piece.tof)
            t = np.linspace(0.0, T, 4001)
            y = fl.state(t)
            xy = y[:, :2] / u.L + (np.array([1.0, 0.0]) if moon else 0.0)
            activity = (np.abs(np.diff(np.unwrap(np.arctan2(xy[:, 1], xy[:, 0]))))
                        + np.abs(np.diff(np.unwrap(np.arctan2(xy[:, 1], xy[:, 0] - 1.0)))))
            total = np.concatenate([[0.0], np.cumsum(activity)])
            k = max(int(math.ceil(total[-1] / (TWO_PI / per_turn))), 1)
            cuts = np.interp(np.linspace(0.0, total[-1], k + 1), total, t)
            edges_p.append((offset, cuts, fl, moon))
            offset += T
        n_p = sum(len(c) - 1 for _, c, _, _ in edges_p)
        refine = max(1, int(math.ceil(SETTINGS.flight_min_intervals / n_p)))
        for start, cuts, fl, moon in edges_p:
            fine = np.interp(np.linspace(0, len(cuts) - 1, refine * (len(cuts) - 1) + 1), np.arange(len(cuts)), cuts)
            shift = np.array([1.0, 0.0, 0.0, 0.0]) if moon else 0.0
            y = fl.state(fine)
            edge_states = np.column_stack([y[:, 0] / u.L, y[:, 1] / u.L, y[:, 3] / u.V, y[:, 4] / u.V]) + shift
            mid = 0.5 * (fine[:-1] + fine[1:])
            a = fl.thrust(mid)[:, :2] / u.A
            if not states:
                states.append(edge_states[0])
            states.extend(edge_states[1:])
            controls.extend(a)
            phases.extend([p] * (len(fine) - 1))
            times.extend(start + fine[1:])
    return FlightGuess(np.array(times), np.array(states), np.array(controls), np.array(phases), bounds)


def _law_split(guess: FlightGuess, collocated: int = SETTINGS.flight_collocated,
               most: int = SETTINGS.flight_max_intervals) -> tuple[int, int]:
    """The intervals :func:`law_bodies` optimises: ``range(i0, i1)`` of the guess's (all of
    them up to ``most``)."""
    n = len(guess.controls)
    if n <= most:
        return 0, n
    ph = guess.phases.astype(int)
    last = int(ph.max())
    keep = max((collocated - int(np.sum((ph > 0) & (ph < last)))) // 2, 1)
    return max(int(np.sum(ph == 0)) - keep, 0), n - max(int(np.sum(ph == last)) - keep, 0)


def law_bodies(guess: FlightGuess, target: FlightTarget, collocated: int = SETTINGS.flight_collocated,
               thrust: float = SETTINGS.flight_law_thrust, most: int = SETTINGS.flight_max_intervals) -> FlightGuess:
    """``guess`` with the inner turns of its spirals as fixed laws where it has more than
    ``most`` intervals (cases 3-4): tangential thrust at ``thrust`` x the limit, one law
    interval for the escape's first turns, flown from the initial orbit to the energy and polar
    angle of the guess where the rest of it begins, and one for the capture's last, flown back
    from the lunar orbit to the guess where the capture's optimised turns end
    (:func:`shaping.solvers.cr3bp_flight.matched_law`); each spiral keeps
    ``(collocated - arc) / 2`` optimised intervals beside the intermediate arc."""
    n = len(guess.controls)
    i0, i1 = _law_split(guess, collocated, most)
    if (i0, i1) == (0, n):
        return guess
    ph = guess.phases.astype(int)
    last = int(ph.max())
    u = EARTH_MOON
    s = thrust * target.max_accel / u.A
    times, states, controls, phases, laws = [], [], [], [], []
    t = 0.0
    if i0 > 0:
        y0, dur = matched_law(target, guess.states[i0], s, True, (guess.times[i0] - guess.times[0]) / u.TIME)
        times, states = [0.0], [y0]
        controls.append(s * y0[2:4] / np.linalg.norm(y0[2:4]))
        phases.append(0)
        laws.append(True)
        t = dur * u.TIME
    times.extend(t + guess.times[i0:i1 + 1] - guess.times[i0])
    states.extend(guess.states[i0:i1 + 1])
    controls.extend(guess.controls[i0:i1])
    phases.extend(ph[i0:i1])
    laws.extend([False] * (i1 - i0))
    if i1 < n:
        yf, dur = matched_law(target, guess.states[i1], -s, False, (guess.times[-1] - guess.times[i1]) / u.TIME)
        times.append(times[-1] + dur * u.TIME)
        states.append(yf)
        controls.append(-s * guess.states[i1][2:4] / np.linalg.norm(guess.states[i1][2:4]))
        phases.append(last)
        laws.append(True)
    return FlightGuess(np.array(times), np.array(states), np.array(controls), np.array(phases, dtype=int),
                       list(guess.bounds), tuple(guess.names), np.array(laws))


def continuous(point: EarthMoonResult, problem: str = "free-steering", progress=None) -> FlightResult:
    """The phases of ``point`` made one trajectory (:func:`shaping.solvers.cr3bp_flight.solve` from
    :func:`flight_guess`) for ``problem`` (:data:`PROBLEMS`).

    The tangential law is reached by continuation, since the phases' thrust (the intermediate
    arc's free) projected onto the velocity starts too far from it: the free flight within the
    problem's duration bounds with its thrust across the velocity bounded to
    ``SETTINGS.flight_sides`` of the limit in turn (one mesh each; where that does not converge,
    the same after an unbounded free flight), then the tangential flight from the last, with its
    mesh rounds. The first ladder's stages stop at ``SETTINGS.flight_direct_iterations`` and
    ``SETTINGS.flight_direct_seconds`` per attempt. A ladder that does not converge ends with its
    last stage's result."""
    case = point.case
    target = FlightTarget(case.r_initial, case.r_final, case.max_accel, case.prograde)
    guess = law_bodies(flight_guess(point, problem), target)
    if PROBLEMS[problem][0] == "free":
        return solve_flight(target, guess, "free", progress=progress)
    rows, iterations, spent = [], 0, 0.0
    start = guess
    # the side-thrust bounds from the phases' thrust; where the first does not converge, the free
    # flight first
    for n, ladder in enumerate(lad for lad in (SETTINGS.flight_sides, (None, *SETTINGS.flight_sides)) if lad):
        guess = start
        # the direct ladder: capped in iterations and in time
        cap = {"max_iter": SETTINGS.flight_direct_iterations, "max_seconds": SETTINGS.flight_direct_seconds} \
            if n == 0 else {}
        for side in ladder:
            stage = solve_flight(target, guess, "free", side=side, mesh_rounds=1, progress=progress, **cap)
            what = "free steering" if side is None else f"side thrust <= {side:g} x the limit"
            rows += [{**m, "stage": f"continuation: {what}"} for m in stage.mesh]
            iterations, spent = iterations + stage.iterations, spent + stage.solve_time
            if not stage.converged:
                break
            guess = stage.as_guess(guess.bounds)
        if stage.converged:
            break
    if not stage.converged:
        stage.message = f"the tangential law's continuation stopped at {what}: {stage.message}"
        stage.mesh, stage.iterations, stage.solve_time = rows, iterations, spent
        return stage
    final = solve_flight(target, law_mesh(guess), "tangential", progress=progress)
    final.mesh, final.iterations, final.solve_time = rows + final.mesh, iterations + final.iterations, \
        spent + final.solve_time
    return final
