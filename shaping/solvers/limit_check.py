"""The limit check of a shaping problem: the least-squares bound on the mean square thrust
acceleration over the shape family (``limit_bound``) and the verdict it gives
(``limit_verdict``), for one revolution class or a span of them.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np

from ..core.backend import NUMPY
from .nlp_outcome import NO_LIMIT, outcome
from .result import ShapingResult
from .status import IPOPT_CONVERGED as _CONVERGED
from .status import TEXT as STATUS
from .status import Status, within_limit


def limit_bound(problem, classes: tuple[int, int] | None = None
                ) -> tuple[float | None, np.ndarray | None, dict, float]:
    """The smallest root-mean-square thrust acceleration (over scaled time, canonical units)
    of any shape of this family within the time-of-flight bounds, the thrust limit removed:
    ``(rms, x, stats, seconds)``, ``rms`` None when the solve did not converge.

    A shape that meets the limit has |a| <= a_max everywhere, so its mean square is at most
    a_max^2: an ``rms`` above a_max shows the limit out of reach, and ``rms / a_max`` is a
    multiple the limit must at least be raised by. The mean square is a smooth least-squares
    objective (no slacks), so the solve takes a few dozen iterations, and it bounds the
    delta-V check's ``(integral |a| dt) / (a_max T)`` from above (Cauchy-Schwarz): it is the
    tighter test. ``classes = (k_lo, k_hi)`` frees the arrival azimuth over those revolution
    classes (:meth:`run`), so one solve bounds every class between them; ``x`` is then the
    point of the class its azimuth ended nearest (``stats["theta_shift"]`` the shift)."""
    free = problem.transfer.tof_free
    lbx, ubx = problem.bounds(None if free else problem.x_paper[-1])
    n = problem.n_x
    lbx, ubx = lbx[:n + 6], ubx[:n + 6]
    lbg, ubg = problem.graph.bound_rows(problem.r_floor)
    if classes is not None:
        lbg[1], ubg[1] = (2.0 * math.pi * (k - problem.boundary.n_rev) / problem.y_scale[1] for k in classes)
    xs0 = np.clip(problem.x_paper / problem.scale, lbx[:n], ubx[:n])
    arr0 = np.array([float(v) for v in problem.boundary.arrival_state(xs0[-1] * problem.scale[-1])]) / problem.y_scale
    solver = problem.graph.bound_solver
    t0 = time.perf_counter()
    try:
        sol = solver(x0=np.concatenate([xs0, arr0]), p=problem.params, lbx=lbx, ubx=ubx,
                                      lbg=lbg, ubg=ubg)
        stats = dict(solver.stats())
    except RuntimeError as exc:  # CasADi raises on NaN in evaluation, among others
        first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        return None, None, {"return_status": f"evaluation error: {first}", "iter_count": 0}, \
            time.perf_counter() - t0
    dt = time.perf_counter() - t0
    x = np.asarray(sol["x"]).ravel()[:n] * problem.scale
    if classes is not None:
        stats["theta_shift"] = float(sol["g"][1]) * problem.y_scale[1]
    f = float(sol["f"])
    if stats.get("return_status") not in _CONVERGED or not math.isfinite(f):
        return None, x, stats, dt
    return math.sqrt(max(f, 0.0)) * problem.a_ref, x, stats, dt


def limit_verdict(problem, totals: dict | None = None, classes: tuple[int, int] | None = None
                  ) -> ShapingResult | None:
    """The limit check: an unsuccessful result (status 2, ``limit_multiple_needed``) when
    :meth:`limit_bound` shows the limit out of reach, else None. ``totals`` gathers the
    solve's time, iterations and evaluations when given, and ``need``: the multiple of a_max
    the bound asks for (None when nothing was judged: the bound's solve did not converge).
    ``classes`` as in :meth:`limit_bound`: the verdict then holds for every class between.

    The papers' guess is a point of the bound's problem, so its mean square bounds the
    minimum from above: within a_max^2, the limit is within reach without a solve. The
    bound holds for the shape family at the solve's (local) minimum."""
    if totals is None:
        totals = {"time": 0.0, "iter": 0, "eval": 0, "solves": 0}
    T = float(problem.x_paper[-1])
    st = problem.shape.states(problem.conditions(problem.x_paper), problem.coefficients(problem.x_paper))
    a2 = sum(np.asarray(c, float) ** 2 for c in problem.dynamics.control(st, T, NUMPY))
    guess = math.sqrt(float(np.dot(problem.weights, a2) / np.sum(problem.weights)))
    if math.isfinite(guess) and within_limit(guess / problem.a_max):
        totals["need"] = guess / problem.a_max
        return None
    rms, x, stats, dt = limit_bound(problem, classes)
    totals["solves"] += 1
    totals["time"] += dt
    totals["iter"] += int(stats.get("iter_count", 0))
    totals["eval"] += int(stats.get("n_call_nlp_f", 0))
    totals["need"] = None
    if rms is None:
        return None
    need = totals["need"] = rms / problem.a_max
    if need <= VERDICT_MARGIN:  # within reach, or too close to call: the solves decide
        return None
    problem, where = problem, ""
    if classes is not None:  # the verdict on the class the bound's azimuth ended nearest
        k = problem.boundary.n_rev + round(stats["theta_shift"] / (2.0 * math.pi))
        k = min(max(k, classes[0]), classes[1])
        if k != problem.boundary.n_rev:
            problem = type(problem)(replace(problem.transfer, n_rev=k), problem.shape, problem.options)
        where = f" in any revolution class from {classes[0]} to {classes[1]}"
    res = outcome(problem, [(x, stats)], totals["time"], totals["iter"], totals["eval"], problem.transfer.tof_free)
    res["status"], res["success"] = Status.INFEASIBLE, False
    res["message"] = (f"{STATUS[Status.INFEASIBLE]}: {NO_LIMIT}: with the limit removed, no shape{where} flies a "
                      f"root-mean-square thrust acceleration below {rms * problem.units.A:.3g} m/s^2 within "
                      f"the time-of-flight bounds, and a shape within the limit flies at most a_max = "
                      f"{problem.transfer.max_accel:.3g} m/s^2: the limit must be at least {need:.3g} x a_max; "
                      "raise the limit or lengthen the time of flight")
    res["limit_multiple_needed"] = need
    return res


#: The limit check ends a solve only when its bound needs more than this multiple of a_max. The
#: bound holds at a local minimum of the shape family, and a shape solved just beyond it is a
#: better start for the refinement than the bound's least-squares shape (earth-encke, whose
#: classes need 1.12-2.4 x: ``shaping refine`` from the bound's shapes 567.5 kg, from the
#: solved shapes 572.2 kg).
VERDICT_MARGIN = 1.5
