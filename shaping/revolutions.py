"""Revolution search: solve every plausible revolution class of a transfer and keep the best.

A shaped transfer flies a fixed revolution class (the 2 pi K added to the target's azimuth,
:class:`shaping.boundary.BoundaryModel`). Eq. (5) of Fan et al. (2020) gives one estimate of
it; the best class can be a neighbour (a state-to-state transfer tried by hand picked one
revolution too many), and a time-free transfer may allow several. :func:`search` solves the
classes of :meth:`BoundaryModel.revolution_classes` in two passes: a screen (one start capped
at ``SCREEN_ITER`` iterations per class, nearest to eq. (5) first, walking outward in each
direction until two classes in a row are dominated: failed, or worse than the best so far),
then the full solve (all starts) of the best screened class and of any within ``RUNNER_UP`` of
it (none feasible in the screen: of eq. (5)'s class and of the one closest to the limit). It
returns the best feasible full solve with every class tried in ``n_rev_candidates``
(``screen_only`` marks the classes that only had the screen).

With a thrust limit, the limit check runs once for the whole search, before any screen
(:func:`limit_verdicts`): class by class until one can be flown within a_max T_max by its
shape without the limit; a class shown out of reach is neither screened nor solved, and when
every class is, the search ends there (:func:`out_of_reach`). The classes' own solves do not
repeat the check.
"""

from __future__ import annotations

import math
from dataclasses import replace

from .boundary import BoundaryModel, Transfer
from .nlp import ShapingProblem, SolverOptions
from .result import ShapingResult
from .shape import ShapeModel

#: Consecutive dominated classes after which the walk stops in a direction.
PATIENCE = 2

#: IPOPT iterations of a screening solve (one start, no fallback starts, no limit check).
SCREEN_ITER = 250

#: Screened classes within this fraction of the best screened delta-V get the full solve too.
RUNNER_UP = 0.02


def candidate(n_rev: int, result: ShapingResult) -> dict:
    """The JSON row of one class tried: outcome, delta-V (or why it failed)."""
    ok = bool(result.success)
    return {"n_rev": int(n_rev), "n_rev_flown": int(result.n_rev), "success": ok, "status": int(result.status),
            "delta_v_km_s": result.delta_v / 1e3 if ok else None,
            "tof_days": result.tof_days if ok else None, "iterations": int(result.nit),
            "solve_time_s": result.solve_time, "message": result.message}


def limit_verdicts(transfer: Transfer, shape: ShapeModel, options: SolverOptions,
                   classes: list[int]) -> dict[int, ShapingResult]:
    """The limit check of :meth:`ShapingProblem.limit_verdict` class by class (eq. (5)'s first)
    until one class's relaxed shape can be flown within a_max T_max: the verdicts of the classes
    shown out of reach before it (a class whose relaxed solve did not converge is not judged,
    and the search still tries it)."""
    verdicts: dict[int, ShapingResult] = {}
    for k in classes:
        totals = {"time": 0.0, "iter": 0, "eval": 0, "solves": 0}
        verdict = ShapingProblem(replace(transfer, n_rev=k), shape, options).limit_verdict(totals)
        if verdict is not None:
            verdicts[k] = verdict
        elif totals["need"] is not None:  # reachable in class k: the search decides
            break
    return verdicts


def out_of_reach(verdicts: dict[int, ShapingResult]) -> ShapingResult:
    """The result of a search whose every class was shown out of reach: the verdict of the class
    that needs the smallest multiple of a_max, its message naming every class."""
    k_best = min(verdicts, key=lambda k: (verdicts[k].limit_multiple_needed, k))
    best = verdicts[k_best]
    best["n_rev_candidates"] = [{**candidate(k, r), "screen_only": True,
                                 "limit_multiple_needed": r.limit_multiple_needed} for k, r in sorted(verdicts.items())]
    best["n_solves"] = len(verdicts)
    best["search_iterations"] = sum(int(r.nit) for r in verdicts.values())
    best["solve_time"] = sum(r.solve_time for r in verdicts.values())
    best["class_results"] = dict(sorted(verdicts.items()))
    best["n_rev_class"] = k_best
    best["message"] = (f"{best.message} (every revolution class of {sorted(verdicts)} needs at least "
                       f"{best.limit_multiple_needed:.3g} x a_max, class {k_best} the least)")
    return best


def search(transfer: Transfer, shape: ShapeModel, options: SolverOptions | None = None,
           classes: list[int] | None = None) -> ShapingResult:
    """Solve the plausible revolution classes of ``transfer`` (its ``n_rev`` is ignored) and
    return the best feasible result, or the best failure when none is feasible.

    The result carries ``n_rev_candidates`` (one :func:`candidate` row per class tried, in
    class order) and ``class_results`` (class -> :class:`ShapingResult`, for the refinement
    pipeline). ``classes`` overrides the plausible set (tried in the order given, no early
    stop).
    """
    options = options or SolverOptions()
    base = BoundaryModel(replace(transfer, n_rev="auto"))
    order = list(classes) if classes is not None else base.revolution_classes()
    if not order:
        raise ValueError("n_rev: no revolution class to try")
    proven: dict[int, ShapingResult] = {}
    if options.limit_check and transfer.max_accel is not None:
        proven = limit_verdicts(transfer, shape, options, order)
        if len(proven) == len(order):
            return out_of_reach(proven)
        options = replace(options, limit_check=False)  # checked once, for the whole search
    screen_opts = replace(options, max_iter=min(SCREEN_ITER, options.max_iter), fallback_starts=(),
                          tof_starts=(), limit_check=False)
    # a class shown out of reach counts as a failed screen and a failed full solve, unsolved
    screened: dict[int, ShapingResult] = dict(proven)
    results: dict[int, ShapingResult] = dict(proven)

    def screen(k: int) -> ShapingResult:
        if k not in screened:
            screened[k] = ShapingProblem(replace(transfer, n_rev=k), shape, screen_opts).solve()
        return screened[k]

    def full(k: int) -> ShapingResult:
        if k not in results:
            r = screened.get(k)
            # a screen that converged within the limit with T off its bounds is what the full
            # solve's first start would return, and it would try no fallback start: reuse it
            settled = (r is not None and r.status in (0, 1) and not r.problem.on_tof_bound(r.x)
                       and not options.tof_starts and r.nit < screen_opts.max_iter)
            results[k] = r if settled else ShapingProblem(replace(transfer, n_rev=k), shape, options).solve()
        return results[k]

    def value(r: ShapingResult) -> float:
        return r.delta_v if r.success else math.inf

    # 1. screen: one capped start per class, walking outward from eq. (5)'s class
    if classes is not None:
        for k in order:
            screen(k)
    else:
        start = order[0]
        screen(start)
        for step in (+1, -1):
            misses, k = 0, start + step
            while misses < PATIENCE and k in order:
                best = min(value(r) for r in screened.values())
                prev = screened.get(k - step)
                r = screen(k)
                worse = not r.success or value(r) > best or (prev is not None and value(r) > value(prev))
                misses = misses + 1 if worse else 0
                k += step
    # 2. full solves (all starts) for the best screened classes; none feasible: every class
    ranked = sorted((k for k in screened if screened[k].success), key=lambda k: (value(screened[k]), k))
    if ranked:
        top = value(screened[ranked[0]])
        for k in ranked:
            if value(screened[k]) <= top * (1.0 + RUNNER_UP):
                full(k)
    if not any(r.success for r in results.values()):  # eq. (5)'s class, then the one closest to the limit
        closest = min(screened, key=lambda k: (screened[k].max_accel_ratio or math.inf, k))
        for k in dict.fromkeys([order[0], closest]):
            if full(k).success:
                break
    feasible = [k for k, r in results.items() if r.success]
    if feasible:
        k_best = min(feasible, key=lambda k: (results[k].delta_v, k))
    else:  # the failure closest to the limit, for its message
        k_best = min(results, key=lambda k: (results[k].max_accel_ratio or math.inf, k))
    best = results[k_best]
    # the work done: every screen, and every full solve that was not a reused screen
    work = [*screened.values(), *(r for k, r in results.items() if r is not screened.get(k))]
    best["n_solves"] = sum(int(r.get("n_solves", 1)) for r in work)
    best["search_iterations"] = sum(int(r.nit) for r in work)
    tried = {**screened, **results}
    best["n_rev_candidates"] = [{**candidate(k, tried[k]), "screen_only": k not in results} for k in sorted(tried)]
    best["class_results"] = dict(sorted(tried.items()))
    best["n_rev_class"] = k_best
    if not feasible:
        best["message"] = f"{best.message} (no revolution class of {sorted(results)} is feasible)"
    return best
