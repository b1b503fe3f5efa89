"""The refinement pipeline: from a scenario to a verified Gauss-pseudospectral optimum, for any
transfer a user brings.

:func:`refine` chains what a single :meth:`shaping.solvers.refine.GPMProblem.solve` cannot do alone:

1. **Shape** the transfer (``--from bezier|fourier``): one revolution class, or with
   ``n_rev = "auto"`` the revolution search of :mod:`shaping.strategies.revolutions`.
2. **A usable start, always.** A shape that meets the limit is the guess (route ``shape``).
   When the thrust-limited shape is infeasible or leaves the physical domain, the shape is
   solved again with the limit removed and r kept above ``RELAXED_FLOOR`` x the smaller
   boundary radius (route ``relaxed shape``); the GPM then enforces the real limit. Only when
   that fails too does the naive guess take over (route ``naive``).
3. **Homotopies where a direct attempt fails**: on the limit (solve with the bound at the
   guess's peak control, then ``HOMOTOPY_STEPS`` geometric steps down to the real one, each
   warm-started from the last with its controls scaled into the next bound and T free at once;
   route ``+ limit homotopy``) and, for min-fuel, on the objective
   (min-dV with a_max = F_max / m0, which the min-fuel problem can always fly, then min-fuel
   from it; route ``+ min-dV homotopy``).
4. **Revolution classes** (``n_rev = "auto"``): the best shaped class is refined first, then
   its neighbours while the refined objective keeps improving in that direction (the shape's
   ranking of classes does not predict the optimum's: Earth-Dionysus shapes best in 3
   revolutions, its GPM optimum flies 5).
5. **Adaptive mesh** (h-refinement in the spirit of GPOPS-II): the best result is verified by
   forward integration; while it misses the target by more than ``mesh_tol_km``, each
   segment's own error is estimated by integrating it alone from its collocated start
   (:func:`shaping.solvers.verify.segment_errors`), the segments within ``SPLIT_FRACTION`` of the worst
   are halved, and the problem is solved again warm from the last solution. The scenario's
   mesh is the starting mesh; the final one is in the result (``mesh_breaks``).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ..config import Scenario
from ..core import budget
from ..core.backend import NUMPY
from ..solvers.gpm_collocation import lagrange_interpolate
from ..solvers.gpm_objectives import sun_distance
from ..solvers.refine import GPMProblem, Guess, RefineResult
from ..solvers.result import ShapingResult
from ..solvers.status import SOLVED, Status, time_limited
from ..solvers.verify import segment_errors
from .revolutions import search

#: Radius floor of the relaxed shape, as a fraction of the smaller boundary radius.
RELAXED_FLOOR = 0.5

#: Limit-homotopy solves from the guess's peak control down to the real limit (the last is the
#: real limit).
HOMOTOPY_STEPS = 4

#: A shaping that shows the limit short by more than this factor (with the limit removed, its
#: delta-V over a_max T_max) ends the refinement before any GPM solve: a general trajectory
#: can beat the shape family, but not by that much (a min-fuel burn's rocket-equation delta-V
#: at F_max exceeds a_max T_max by a factor 1.4 on the Jiang cases).
UNREACHABLE = 2.0

#: Farthest class from the best shaped one that the refined walk tries.
MAX_CLASS_STEPS = 4

#: Segments whose own error is at least this fraction of the worst segment's are split.
SPLIT_FRACTION = 0.25


def shape(scenario: Scenario, method: str | None = None) -> ShapingResult:
    """The scenario's shaping solve: the revolution search when ``n_rev = "auto"``."""
    budget.report("shape", f"{method or scenario.method}, revolution class {scenario.transfer.n_rev}")
    problem = scenario.problem(method)
    if scenario.transfer.n_rev == "auto":
        return search(scenario.transfer, problem.shape, problem.options)
    result = problem.solve()
    return time_limited(result) if budget.was_cut() else result


def as_guess(result: RefineResult, bound: float | None = None) -> Guess:
    """A refinement as the guess of the next solve on the same mesh; with ``bound`` (canonical
    control units) each control is scaled into |u| <= bound, so the next homotopy step starts
    inside its tighter limit (from the looser step's bang-bang optimum IPOPT stalled:
    Earth-Mars 1.5 x a_max -> a_max, 3000 iterations)."""
    U = list(result.U)
    if bound is not None:
        U = [u * np.minimum(1.0, bound / np.maximum(np.linalg.norm(u, axis=1), 1e-300))[:, None] for u in U]
    return Guess(result.T, tuple(result.X), tuple(U), result.guess_kind)


def _start(gpm: GPMProblem, shaped: ShapingResult | None) -> tuple[Guess, list[str], ShapingResult | None]:
    """The GPM guess for one revolution class, the route taken and the shape it came from."""
    if shaped is None:
        return gpm.naive_guess(), ["naive"], None
    if shaped.success:
        return gpm.guess_from_shaping(shaped), ["shape"], shaped
    bm = shaped.problem.boundary
    floor = RELAXED_FLOOR * min(bm.departure[0], float(bm.arrival_state(bm.tof_ref)[0]))
    relaxed = shaped.problem.relaxed(radius_floor=floor).solve()
    if relaxed.success:
        return gpm.guess_from_shaping(relaxed, kind="relaxed shape"), ["relaxed shape"], relaxed
    return gpm.naive_guess(), ["naive (shape and relaxed shape failed)"], None


def _min_dv_twin(gpm: GPMProblem, guess: Guess) -> GPMProblem:
    """The min-dV problem with a_max = F_max / m0 on the same mesh (the objective homotopy)."""
    if gpm.transfer.power is not None:  # the array's thrust at the initial mass is the twin's limit
        transfer = gpm.transfer
    else:
        fmax = gpm.spacecraft.max_thrust_n
        if fmax is None:
            fmax = gpm.peak_control(guess) * gpm.thrust_unit
        transfer = replace(gpm.transfer, max_accel=fmax / gpm.spacecraft.mass_kg)
    return GPMProblem(transfer, replace(gpm.options, problem="min-dv"), gpm.spacecraft, breaks=gpm.breaks)


def solve_with_homotopy(gpm: GPMProblem, guess: Guess, route: list[str],
                        source: ShapingResult | None = None) -> RefineResult:
    """Solve directly; where that fails, by the limit homotopy, then (min-fuel) the objective
    homotopy. ``route`` gains what was used; the result is not verified yet."""
    result = gpm.solve(guess, check=False)
    if result.success or budget.expired():
        return result
    limit = gpm.limit_of(guess)
    peak = gpm.peak_control(guess)
    if math.isfinite(limit) and peak > limit * (1.0 + 1e-6):
        ratio = peak / limit
        current, ok = guess, True
        scales = [ratio ** (1.0 - i / HOMOTOPY_STEPS) for i in range(1, HOMOTOPY_STEPS + 1)]
        # T free at once after the first step: held at a looser step's (shorter) optimum, the
        # tighter problem has no solution
        for i, (scale, following) in enumerate(zip(scales[:-1], scales[1:], strict=True)):
            budget.report("refine", f"limit homotopy step {i + 1} of {HOMOTOPY_STEPS}, {scale:.3g} x the limit")
            step = gpm.solve(current, limit_scale=scale, check=False, fix_tof_first=None if i == 0 else False)
            if not step.success or budget.expired():
                ok = False
                break
            current = as_guess(step, bound=following * limit)
        if ok:
            final = gpm.solve(current, check=False, fix_tof_first=False)
            if final.success:
                route.append("limit homotopy")
                return final
    if gpm.options.problem == "min-fuel" and not budget.expired():
        budget.report("refine", "min-dV homotopy (min-dV at F_max / m0, then min-fuel from it)")
        twin = _min_dv_twin(gpm, guess)
        twin_guess = twin.guess_from_shaping(source, kind=guess.kind) if source is not None else twin.naive_guess()
        twin_route: list[str] = []
        mdv = solve_with_homotopy(twin, twin_guess, twin_route)
        if mdv.success and not budget.expired():
            final = gpm.solve(gpm.guess_from_shaping(mdv, kind=guess.kind), check=False)
            if final.success:
                route.extend([*twin_route, "min-dV homotopy"])
                return final
    return result


def _mesh_row(result: RefineResult) -> dict:
    v = result.get("verification")
    return {"segments": int(result.problem.K), "nodes": int(result.problem.options.nodes),
            "success": bool(result.success), "iterations": int(result.nit),
            "position_error_km": None if v is None else v.position_error_km}


def split_breaks(breaks: np.ndarray, errors: np.ndarray, fraction: float = SPLIT_FRACTION) -> np.ndarray:
    """Halve every segment whose error is at least ``fraction`` of the largest."""
    worst = float(np.max(errors))
    out = [breaks[0]]
    for k in range(errors.size):
        if worst > 0 and errors[k] >= fraction * worst:
            out.append(0.5 * (breaks[k] + breaks[k + 1]))
        out.append(breaks[k + 1])
    return np.asarray(out)


#: A break placed at a switch of a power-limited thrust closer than this fraction of the time of
#: flight to an existing break moves that break instead.
SWITCH_MIN_FRACTION = 2e-3


def switch_breaks(result: RefineResult) -> np.ndarray:
    """The mesh with a break at each switch of the throttle (the thrust over what the law gives
    there crossing one half) inside a segment: a bang-bang thrust that switches inside a
    segment is a polynomial ringing about the switch, which overshoots the law between the LG
    points and spends propellant the collocation does not see. The crossing is taken on the
    segment's control interpolant; a switch within ``SWITCH_MIN_FRACTION`` of a break moves it."""
    problem = result.problem
    breaks = np.asarray(problem.breaks, dtype=float)
    edges = np.asarray(result.edges())
    T = float(result.T)
    tau = np.linspace(-1.0, 1.0, 201)
    out = list(breaks)
    for k, (X, U) in enumerate(zip(result.X, result.U, strict=True)):
        Ui = lagrange_interpolate(problem.mesh.tau, U, tau)
        Xi = lagrange_interpolate(problem.mesh.state_points, X, tau)
        lim = problem.objective.power_limit(problem, sun_distance(problem, Xi), NUMPY)
        throttle = np.linalg.norm(Ui, axis=1) / np.maximum(lim, 1e-300)
        on = throttle > 0.5
        for j in np.flatnonzero(on[1:] != on[:-1]):
            t = edges[k] + (0.5 * (tau[j] + tau[j + 1]) + 1.0) / 2.0 * (edges[k + 1] - edges[k])
            f = t / T
            near = int(np.argmin(np.abs(np.asarray(out) - f)))
            if abs(out[near] - f) < SWITCH_MIN_FRACTION:
                if 0 < near < len(out) - 1:
                    out[near] = f
            else:
                out.append(f)
    out = np.unique(np.clip(out, 0.0, 1.0))
    return out


def _mesh_rank(result: RefineResult) -> tuple:
    """Order of the meshes' results: resolved ones (the power check passed) first, then the
    smaller miss."""
    return (result.status == Status.UNDER_RESOLVED, result.verification.position_error_km)


def adapt_mesh(result: RefineResult) -> RefineResult:
    """Verify ``result`` and refine its mesh until the forward integration meets the target
    within ``mesh_tol_km`` (see the module docstring); return the best verified result with
    ``mesh_history`` (one row per mesh solved)."""
    opts = result.problem.options
    if "verification" not in result:
        GPMProblem.check(result)
    history = [_mesh_row(result)]
    best = current = result
    for i in range(opts.mesh_rounds):
        if current.get("verification") is None or (current.verification.position_error_km <= opts.mesh_tol_km
                                                    and current.status != Status.UNDER_RESOLVED):
            break
        if budget.expired():
            break
        breaks = None
        if current.transfer.power is not None:  # switches inside segments first
            breaks = switch_breaks(current)
            if breaks.size == current.problem.breaks.size and np.allclose(breaks, current.problem.breaks):
                breaks = None
        if breaks is None:
            breaks = split_breaks(current.problem.breaks, segment_errors(current))
        if breaks.size - 1 > opts.max_segments:
            break
        budget.report("refine", f"mesh round {i + 1}: {breaks.size - 1} segments (the last misses the target by "
                                f"{current.verification.position_error_km:.3g} km, tolerance {opts.mesh_tol_km:g} km)")
        finer = current.problem.with_breaks(breaks)
        nxt = finer.solve(finer.guess_from_shaping(current, kind=current.guess_kind), fix_tof_first=False,
                          check=False)
        if nxt.status not in SOLVED:
            history.append(_mesh_row(nxt))
            break
        nxt = nxt.problem.recentre(nxt)
        GPMProblem.check(nxt)
        history.append(_mesh_row(nxt))
        current = nxt
        if _mesh_rank(nxt) < _mesh_rank(best):
            best = nxt
    for key in ("route", "shaped"):
        if key in result:
            best[key] = result[key]
    best["mesh_history"] = history
    return best


def _objective(result: RefineResult) -> float:
    """Delta-V of a converged and verified refinement (min-fuel: the rocket equation's, so lower
    is a heavier final mass), infinite otherwise."""
    return result.delta_v if result.status in SOLVED and math.isfinite(result.delta_v) else math.inf


def refinable(scenario: Scenario, shaped: ShapingResult) -> bool:
    """Whether a failed shaping of ``scenario`` is worth the refinement: the GPM can pose the
    problem (a 3D cylindrical model, a fixed final angle) and the shaping did not show the limit
    out of reach by more than ``UNREACHABLE``."""
    tr = scenario.transfer
    need = shaped.get("limit_multiple_needed")
    return (tr.dynamics.coordinates == ("r", "theta", "z") and not tr.free_theta_f
            and (need is None or need <= UNREACHABLE))


# Long by design: the class walk and the adaptive mesh share the cache of the classes refined.
def refine(scenario: Scenario, source: str | None = None, shaped: ShapingResult | None = None) -> RefineResult:
    """Refine ``scenario`` by the GPM from ``source`` (``"bezier"``, ``"fourier"`` or
    ``"naive"``; default the scenario's shape method), with its ``[refine]`` settings;
    ``shaped`` is the scenario's :func:`shape` by ``source`` when the caller has it already.

    Returns the verified :class:`shaping.solvers.refine.RefineResult` with ``route`` (how the start was
    made, e.g. ``"relaxed shape + limit homotopy"``), ``shaped`` (the shaping result behind the
    start, or None), ``n_rev_candidates`` (the shaping search's classes, with
    ``n_rev = "auto"``), ``refine_candidates`` (one row per class refined) and
    ``mesh_history``.
    """
    source = source or scenario.method
    auto = scenario.transfer.n_rev == "auto"
    if source == "naive":
        shaped_all = None
    else:
        shaped_all = shaped if shaped is not None else shape(scenario, source)
    need = None if shaped_all is None else shaped_all.get("limit_multiple_needed")
    if budget.expired():  # the shaping took the whole time: its result is all there is
        gpm = scenario.gpm_problem()
        res = gpm.unsolved(gpm.naive_guess(), f"{budget.expiry_text()}; no GPM solve was started",
                           status=Status.TIME_LIMIT)
        res["shaped"] = shaped_all
        return res
    if need is not None and need > UNREACHABLE:
        gpm = scenario.gpm_problem()
        return gpm.unsolved(gpm.naive_guess(), f"the shaping shows the limit out of reach ({shaped_all.message})")
    by_class: dict[int, ShapingResult | None] = {}
    if shaped_all is not None and "class_results" in shaped_all:
        by_class.update(shaped_all.class_results)
        first = int(shaped_all.n_rev_class)
    elif shaped_all is not None:
        first = int(shaped_all.problem.boundary.n_rev)
        by_class[first] = shaped_all
    else:
        first = int(scenario.gpm_problem().boundary.n_rev)
    attempts: dict[int, RefineResult] = {}

    def attempt(k: int) -> RefineResult:
        if k in attempts:
            return attempts[k]
        sc = scenario.with_transfer(n_rev=k) if auto else scenario
        gpm = sc.gpm_problem()
        shaped = None
        if source != "naive":
            shaped = by_class.get(k)
            if shaped is None:
                shaped = by_class[k] = sc.problem(source).solve()
        guess, route, used = _start(gpm, shaped)
        so_far = budget.best_so_far({j: _objective(r) for j, r in attempts.items()})
        budget.report("refine", f"revolution class {k} from the {' + '.join(route)}{so_far}")
        result = solve_with_homotopy(gpm, guess, route, used)
        if not budget.expired():  # DE421 bodies: onto their states at the solved epochs
            result = result.problem.recentre(result)
        result["route"] = " + ".join(route)
        result["shaped"] = used if used is not None else shaped
        if result.status in SOLVED:
            GPMProblem.check(result)
            if result.status == Status.UNDER_RESOLVED:  # a class is judged on a mesh that resolves it
                result = adapt_mesh(result)
        attempts[k] = result
        return result

    attempt(first)
    if auto:  # walk to the neighbouring classes while the refined objective improves
        for step in (+1, -1):
            k = first + step
            while 0 <= k and abs(k - first) <= MAX_CLASS_STEPS and not budget.expired():
                if not _objective(attempt(k)) < _objective(attempts[k - step]):
                    break
                k += step
    best_k = min(attempts, key=lambda k: (_objective(attempts[k]), k))
    best = attempts[best_k]
    if best.status in (*SOLVED, Status.UNDER_RESOLVED) and "mesh_history" not in best and not budget.expired():
        best = adapt_mesh(best)
    best["refine_candidates"] = [
        {"n_rev": k, "success": bool(r.status in SOLVED), "delta_v_km_s": _objective(r) / 1e3
         if math.isfinite(_objective(r)) else None, "final_mass_kg": r.final_mass, "iterations": int(r.nit),
         "route": r.route, "message": r.message}
        for k, r in sorted(attempts.items())]
    if shaped_all is not None and "n_rev_candidates" in shaped_all:
        best["n_rev_candidates"] = shaped_all.n_rev_candidates
    if budget.was_cut():
        best = time_limited(best)
    return best
