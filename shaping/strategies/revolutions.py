"""Revolution search: solve every plausible revolution class of a transfer and keep the best.

A shaped transfer flies a fixed revolution class (the 2 pi K added to the target's azimuth,
:class:`shaping.shapes.boundary.BoundaryModel`). Eq. (5) of Fan et al. (2020) gives one estimate of
it; the best class can be a neighbour (a state-to-state transfer tried by hand picked one
revolution too many), and a time-free transfer may allow several. :func:`search` solves the
classes of :meth:`BoundaryModel.revolution_classes` in two passes: a screen (one start capped
at ``SCREEN_ITER`` iterations per class, nearest to eq. (5) first, walking outward in each
direction until two classes in a row are dominated: failed, or worse than the best so far),
then the full solve (all starts) of the best screened class and of any within ``RUNNER_UP`` of
it (none feasible in the screen: of eq. (5)'s class and of the one closest to the limit). It
returns the best feasible full solve with every class tried in ``n_rev_candidates``
(``screen_only`` marks the classes that only had the screen).

The screen is the batched solver's by default (``screen="batch"``, :func:`batch_screens`): every
class of the plausible set at once, in one :func:`shaping.solvers.batch_nlp.solve_batch` call
with the same start and iteration cap, so the walk reads classes already screened; a class the
batch leaves unconverged but worth IPOPT's solve (:func:`shaping.solvers.batch_nlp.promising`)
gets IPOPT's screen, and a class the batch does not pose is screened by IPOPT when the walk
reaches it. ``screen="ipopt"`` screens every class by IPOPT, one at a time (the reference path,
and the sweeps' search of a point whose classes the batch has screened already).

With a thrust limit, the limit check (:meth:`ShapingProblem.limit_verdict`) runs once per
problem before the search: one least-squares solve with the arrival azimuth free over every
class the search may try, so its bound holds for all of them; when it shows the limit out of
reach (by more than :data:`shaping.solvers.limit_check.VERDICT_MARGIN`), the search ends there with the
multiple of a_max it needs
(:func:`span_verdict`). When no screen is feasible, each class gets its own check
(:func:`limit_verdicts`, :func:`out_of_reach` when every class is shown out of reach)
before any full solve, and a class shown out of reach is not solved again. The papers' guess of
a class within the limit's mean square proves the limit within reach, so a feasible transfer
pays for no solve of the check.
"""

from __future__ import annotations

import copy
import math
from dataclasses import replace

from ..core import budget
from ..shapes.boundary import BoundaryModel, Transfer
from ..shapes.shape import ShapeModel
from ..solvers.nlp import ShapingProblem, SolverOptions
from ..solvers.result import ShapingResult
from ..solvers.status import SOLVED, time_limited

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
                   classes: list[int]) -> dict[int, ShapingResult | None]:
    """The limit check of :meth:`ShapingProblem.limit_verdict` for each class of ``classes``:
    class -> its verdict (shown out of reach) or None (within reach, or not judged: the bound's
    solve did not converge)."""
    return {k: ShapingProblem(replace(transfer, n_rev=k), shape, options).limit_verdict() for k in classes}


def out_of_reach(verdicts: dict[int, ShapingResult], screens: tuple[ShapingResult, ...] = ()) -> ShapingResult:
    """The result of a search whose every class was shown out of reach, each by its own check:
    the verdict of the class that needs the smallest multiple of a_max, its message naming every
    class; its solves, time and iterations count the ``screens`` run before too."""
    k_best = min(verdicts, key=lambda k: (verdicts[k].limit_multiple_needed, k))
    best = verdicts[k_best]
    best["n_rev_candidates"] = [{**candidate(k, r), "screen_only": True,
                                 "limit_multiple_needed": r.limit_multiple_needed} for k, r in sorted(verdicts.items())]
    work = [*verdicts.values(), *screens]
    best["n_solves"] = sum(int(r.get("n_solves", 1)) for r in work)
    best["search_iterations"] = sum(int(r.nit) for r in work)
    best["solve_time"] = sum(r.solve_time for r in work)
    best["class_results"] = dict(sorted(verdicts.items()))
    best["n_rev_class"] = k_best
    best["message"] = (f"{best.message} (every revolution class of {sorted(verdicts)} needs at least "
                       f"{best.limit_multiple_needed:.3g} x a_max, class {k_best} the least)")
    return best


def span_verdict(transfer: Transfer, shape: ShapeModel, options: SolverOptions,
                 classes: list[int]) -> ShapingResult | None:
    """The limit check once for every class of ``classes``: the bound's solve with the arrival
    azimuth free from the lowest class to the highest (a bound over that span holds for each
    class in it), posed on the first class. The verdict, when the limit is out of reach, lists
    every class with the multiple needed; None otherwise."""
    problem = ShapingProblem(replace(transfer, n_rev=classes[0]), shape, options)
    verdict = problem.limit_verdict(classes=(min(classes), max(classes)))
    if verdict is None:
        return None
    need = verdict.limit_multiple_needed
    verdict["n_solves"] = 1
    verdict["search_iterations"] = int(verdict.nit)
    verdict["n_rev_candidates"] = [{**candidate(k, verdict), "n_rev_flown": int(k), "screen_only": True,
                                    "limit_multiple_needed": need} for k in sorted(classes)]
    verdict["class_results"] = {k: verdict for k in sorted(classes)}
    verdict["n_rev_class"] = int(verdict.problem.boundary.n_rev)
    verdict["message"] = (f"{verdict.message} (one bound for every revolution class of {sorted(classes)}: each "
                          f"needs at least {need:.3g} x a_max)")
    return verdict


def batch_screens(transfer: Transfer, shape: ShapeModel, options: SolverOptions,
                  classes: list[int]) -> tuple[dict[int, ShapingResult], set[int]]:
    """The screens of ``classes`` (``options``: the screen's, capped iterations and no fallback
    start) by the batched solver, every class posed from its papers' guess in one batch: class
    -> result, for the classes the batch poses. A class the batch leaves unconverged but physical
    within :data:`shaping.solvers.batch_nlp.RETRY_RATIO` x a_max is screened by IPOPT from the
    batch's end and, where that does not converge, from the papers' guess (as ``screen="ipopt"``
    screens it), its iterations counting the batch's."""
    from ..solvers.batch_nlp import promising, solve_batch, supported

    problems = {k: ShapingProblem(replace(transfer, n_rev=k), shape, options) for k in classes}
    posed = [k for k, p in problems.items() if supported(p) is None]
    if not posed:
        return {}, set()
    retried = set()
    got = dict(zip(posed, solve_batch([problems[k] for k in posed], max_iter=options.max_iter), strict=True))
    for k, r in got.items():
        if r.success or not promising(r):
            continue
        again = problems[k].solve(r.x)
        if not again.success:
            again = problems[k].solve()
        again["nit"] = int(again.nit) + int(r.nit)
        again["solve_time"] = again.solve_time + r.solve_time
        again["n_solves"] = int(again.get("n_solves", 1)) + 1
        got[k] = again
        retried.add(k)
    return got, retried


# Long by design: the screens, the full solves and the per-class checks share the caches of the
# classes solved.
def search(transfer: Transfer, shape: ShapeModel, options: SolverOptions | None = None,
           classes: list[int] | None = None, screen: str = "batch") -> ShapingResult:
    """Solve the plausible revolution classes of ``transfer`` (its ``n_rev`` is ignored) and
    return the best feasible result, or the best failure when none is feasible.

    The result carries ``n_rev_candidates`` (one :func:`candidate` row per class tried, in
    class order) and ``class_results`` (class -> :class:`ShapingResult`, for the refinement
    pipeline). ``classes`` overrides the plausible set (tried in the order given, no early
    stop). ``screen``: ``"batch"`` (every class screened at once by the batched solver, IPOPT
    for what it leaves: :func:`batch_screens`) or ``"ipopt"`` (one class at a time).
    """
    if screen not in ("batch", "ipopt"):
        raise ValueError(f"screen: 'batch' or 'ipopt', got {screen!r}")
    options = options or SolverOptions()
    base = BoundaryModel(replace(transfer, n_rev="auto"))
    order = list(classes) if classes is not None else base.revolution_classes()
    if not order:
        raise ValueError("n_rev: no revolution class to try")
    # the limit check, once for every class the search may try; a class shown out of reach
    # later, by its own check, is not solved
    check = options.limit_check and transfer.max_accel is not None
    if check and not transfer.free_theta_f:
        verdict = span_verdict(transfer, shape, options, order)
        if verdict is not None:
            return verdict
    checked: dict[int, ShapingResult | None] = {}
    screen_opts = replace(options, max_iter=min(SCREEN_ITER, options.max_iter), fallback_starts=(),
                          tof_starts=(), limit_check=False)
    full_opts = replace(options, limit_check=False)  # for the classes checked already
    # a class shown out of reach counts as a failed screen and a failed full solve, unsolved
    screened: dict[int, ShapingResult] = {}
    results: dict[int, ShapingResult] = {}
    by_batch: set[int] = set()  # classes whose screen is the batch's own end point
    spent: list[ShapingResult] = []  # full solves not kept (a batch screen was better)

    def screen_one(k: int) -> ShapingResult:
        if k not in screened:
            so_far = budget.best_so_far({j: value(r) for j, r in screened.items()})
            budget.report("shape", f"screen of revolution class {k}{so_far}")
            screened[k] = ShapingProblem(replace(transfer, n_rev=k), shape, screen_opts).solve()
        return screened[k]

    def full(k: int) -> ShapingResult:
        if k not in results:
            r = screened.get(k)
            # a screen that converged within the limit with T off its bounds is what the full
            # solve's first start would return, and it would try no fallback start: reuse it
            # (IPOPT's screen only: the batch's path from the same start may end in another
            # local minimum, so its class gets IPOPT's full solve and keeps the better of the two)
            settled = (r is not None and k not in by_batch and r.status in SOLVED
                       and not r.problem.on_tof_bound(r.x) and not options.tof_starts
                       and r.nit < screen_opts.max_iter)
            opts = full_opts if k in checked else options
            if not settled:
                so_far = budget.best_so_far({j: value(r) for j, r in results.items()})
                budget.report("shape", f"full solve of revolution class {k}{so_far}")
            got = r if settled else ShapingProblem(replace(transfer, n_rev=k), shape, opts).solve()
            if k in by_batch and value(r) < value(got):
                spent.append(got)
                got = r
            results[k] = got
        return results[k]

    def value(r: ShapingResult) -> float:
        return r.delta_v if r.success else math.inf

    # 1. screen: one capped start per class, walking outward from eq. (5)'s class (the batch's
    # screens of every class first, when it poses them)
    if screen == "batch":
        budget.report("shape", f"screen of revolution classes {sorted(order)} by the batch")
        screens, retried = batch_screens(transfer, shape, screen_opts, order)
        screened.update(screens)
        by_batch.update(set(screens) - retried)
        if screens:
            so_far = budget.best_so_far({j: value(r) for j, r in screened.items()})
            budget.report("shape", f"screened {len(screens)} revolution classes{so_far}")
    if classes is not None:
        for k in order:
            if screened and budget.expired():
                break
            screen_one(k)
    else:
        start = order[0]
        screen_one(start)
        for step in (+1, -1):
            misses, k = 0, start + step
            while misses < PATIENCE and k in order and not budget.expired():
                best = min(value(r) for r in screened.values())
                prev = screened.get(k - step)
                r = screen_one(k)
                worse = not r.success or value(r) > best or (prev is not None and value(r) > value(prev))
                misses = misses + 1 if worse else 0
                k += step
    # 2. full solves (all starts) for the best screened classes; none feasible: every class
    ranked = sorted((k for k in screened if screened[k].success), key=lambda k: (value(screened[k]), k))
    if ranked:
        top = value(screened[ranked[0]])
        for k in ranked:
            if value(screened[k]) <= top * (1.0 + RUNNER_UP) and not (results and budget.expired()):
                full(k)
    # no screen feasible: each class's own check before its full solve
    if check and not ranked and not budget.expired():
        checked.update(limit_verdicts(transfer, shape, options, order))
        proven = {k: v for k, v in checked.items() if v is not None}
        if len(proven) == len(order):
            return out_of_reach(proven, tuple(r for k, r in screened.items() if r is not proven.get(k)))
        screened.update(proven)
        results.update(proven)
    if not any(r.success for r in results.values()):  # eq. (5)'s class, then the one closest to the limit
        closest = min(screened, key=lambda k: (screened[k].max_accel_ratio or math.inf, k))
        for k in dict.fromkeys([order[0], closest]):
            if budget.expired():
                break
            if full(k).success:
                break
    if not results:  # the time limit struck before any full solve: the screens are the result
        results.update(screened)
    feasible = [k for k, r in results.items() if r.success]
    if feasible:
        k_best = min(feasible, key=lambda k: (results[k].delta_v, k))
    else:  # the failure closest to the limit, for its message
        k_best = min(results, key=lambda k: (results[k].max_accel_ratio or math.inf, k))
    best = results[k_best]
    if not feasible and any(r.get("limit_multiple_needed") is None for r in results.values()):
        # a class was solved, not shown out of reach: the search proves no multiple (a class's
        # own verdict stays in class_results)
        best = copy.copy(best)
        best["limit_multiple_needed"] = None
    # the work done: every screen, and every full solve that was not a reused screen
    work = [*screened.values(), *(r for k, r in results.items() if r is not screened.get(k)), *spent]
    best["n_solves"] = sum(int(r.get("n_solves", 1)) for r in work)
    best["search_iterations"] = sum(int(r.nit) for r in work)
    tried = {**screened, **results}
    best["n_rev_candidates"] = [{**candidate(k, tried[k]), "screen_only": k not in results} for k in sorted(tried)]
    best["class_results"] = dict(sorted(tried.items()))
    best["n_rev_class"] = k_best
    if not feasible:
        best["message"] = f"{best.message} (no revolution class of {sorted(results)} is feasible)"
    if budget.was_cut():
        best = time_limited(best)
    return best
