"""Screened starts: one transfer solved from a sequence of starts, each first capped at a few
IPOPT iterations and continued only when its point looks flyable (the sweeps' grid points and
the multistart oracle's starts)."""

from __future__ import annotations

import math
from dataclasses import replace

from ..solvers.nlp import ShapingProblem


def better(a, b) -> bool:
    """Whether result ``a`` beats ``b``: feasible first, then the lower delta-V, then (both
    infeasible) the smaller peak over the limit."""
    if a.success != b.success:
        return bool(a.success)
    if a.success:
        return a.delta_v < b.delta_v
    ra, rb = a.max_accel_ratio or math.inf, b.max_accel_ratio or math.inf
    return ra < rb


def solve_point(transfer, shape, options, starts, screen_iter: int = 60, screen_ratio: float = 2.0):
    """Solve one grid point from its starts in order (``None``: the papers' guess) and return
    ``(result, start label, iterations)``.

    Each start first runs ``screen_iter`` IPOPT iterations; one that has not converged goes on
    (from where it stopped, up to ``max_iter`` in all) only if its point is physical and within
    ``screen_ratio`` x a_max (``screen_iter = 0``: no screen). Most of a launch-window grid
    cannot be flown in its revolution class at all (the peak thrust of those points ends tens of
    times over the limit), and a full solve of each costs ``max_iter`` iterations; converged points need a median of 40
    (docs/conventions.md, "Sweeps")."""
    screen = screen_iter if 0 < screen_iter < options.max_iter else 0
    screener = ShapingProblem(transfer, shape, replace(options, max_iter=screen) if screen else options)
    best, label, iters, solves = None, "paper", 0, 0
    for name, x0 in starts:
        r = screener.solve(x0)
        iters += r.nit
        solves += r["n_solves"]
        if screen and not r.success and r.ipopt_status == "Maximum_Iterations_Exceeded" and math.isfinite(r.delta_v):
            ratio = r.max_accel_ratio
            if ratio is None or ratio <= screen_ratio:
                rest = ShapingProblem(transfer, shape, replace(options, max_iter=options.max_iter - screen),
                                      tof_ref=screener.boundary.tof_ref)
                r2 = rest.solve(r.x)
                iters += r2.nit  # the continuation of the same start: not another solve
                r = r2 if r2.success or not r.success else r
        if best is None or better(r, best):
            best, label = r, name
        if best.success:
            break
    best["n_solves"] = solves
    return best, label, iters
