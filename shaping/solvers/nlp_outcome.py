"""How a shaping solve's end points are judged: the best of the runs, its status and message
(physical, above the surface, resolved by its nodes, within the limit, converged), and a
least-squares model's shapes flown (with the flown trim) before they count.
"""

from __future__ import annotations

import math

import numpy as np

from ..core import budget
from .result import ShapingResult
from .status import ENDED, SOLVED, Status, within_limit
from .status import IPOPT_CONVERGED as _CONVERGED
from .status import TEXT as STATUS

#: Dense grid (points) on which the limit is checked after a solve.
DENSE_POINTS = 2001


def outcome(problem, runs, solve_time, nit, nfev, free, checks=None) -> ShapingResult:
    """The result of a solve's end points ``runs`` (``(x, IPOPT statistics)`` each): the best
    one, judged. ``checks`` (one run only) is that point's :meth:`ShapingProblem.evaluate` and
    :meth:`ShapingProblem.dense_check`, computed by the caller (the batch computes every point's
    at once); without it they are computed here."""
    if not runs:
        return ShapingResult(x=problem.x_paper.copy(), success=False, status=Status.SOLVER_FAILED,
                             message=f"{STATUS[Status.SOLVER_FAILED]}: no start produced a point", fun=math.inf,
                             nit=nit,
                             nfev=nfev, maxcv=math.inf, delta_v=math.inf,
                             tof=problem.x_paper[-1] * problem.units.TIME, n_rev=problem.boundary.n_rev,
                             max_accel_ratio=None,
                             max_accel_ratio_dense=None, peak_accel=math.inf, peak_accel_dense=math.inf,
                             delta_v_dense=math.inf,
                             solve_time=solve_time, setup_time=problem.setup_time, problem=problem,
                             ipopt_status="none", radius_min=math.nan)
    if checks is not None and len(runs) == 1:
        (x, stats), (ev, dense) = runs[0], checks
    else:
        x, stats = best_run(problem, runs)
        ev = problem.evaluate(x)
        dense = problem.dense_check(x) if ev["physical"] else None
    return judged(problem, x, stats, ev, dense, solve_time, nit, nfev)


def best_run(problem, runs):
    """The run to keep: within the limit first, then converged, then the lowest delta-V (a
    least-squares model's points that do not fly to the target last)."""
    scored = []
    # a least-squares model's points that do not fly to the target rank last
    check_flight = problem.dynamics.residual_objective and len(runs) > 1
    for i, (x, stats) in enumerate(runs):
        ok, val = score(problem, x)
        converged = stats.get("return_status") in _CONVERGED
        grounded = check_flight and problem.evaluate(x)["physical"] and not flies(problem, x)
        scored.append((grounded, not ok, not converged, val, i, x, stats))
    scored.sort(key=lambda s: s[:5])
    return scored[0][5], scored[0][6]


def judged(problem, x, stats, ev, dense, solve_time, nit, nfev) -> ShapingResult:
    """The result of point ``x``: its status and message from its evaluation ``ev`` and dense
    check ``dense`` (None where it is not physical)."""
    ipopt_status = str(stats.get("return_status", ""))
    ratio = ev["max_accel_ratio"]
    dense_peak, dense_dv, r_min, dense_ratio = dense if dense is not None else (math.inf, math.inf, math.nan,
                                                                                 math.inf)
    surface = problem.units.surface_du
    below = surface > 0 and not r_min > surface
    residual = problem.residual_max(x) if ev["physical"] else 0.0
    dense_ratio = None if ratio is None else dense_ratio
    limit_ok = within_limit(ratio)
    resolved = math.isfinite(dense_dv) and abs(dense_dv - ev["delta_v"]) <= RESOLUTION_TOL * max(dense_dv, 1.0)
    if not ev["physical"]:
        status, msg = Status.INVALID_SHAPE, STATUS[Status.INVALID_SHAPE]
    elif below:
        status = Status.INVALID_SHAPE
        msg = (f"{STATUS[Status.INVALID_SHAPE]}: the trajectory goes below the central body's surface (lowest altitude "
               f"{(r_min - surface) * problem.units.L / 1e3:.1f} km)")
    elif not resolved:
        status = Status.UNDER_RESOLVED
        msg = (f"{STATUS[Status.UNDER_RESOLVED]}: the nodes do not resolve the shape: delta-V is "
               f"{ev['delta_v'] / 1e3:.4f} km/s "
               f"on the nodes but {dense_dv / 1e3:.4f} km/s on a dense grid; use more nodes or lower orders")
    elif ipopt_status == "User_Requested_Stop" and not stats.get("screened"):
        status = Status.TIME_LIMIT
        msg = (f"{STATUS[Status.TIME_LIMIT]}: {budget.expiry_text()}; the last point, unconverged, needs "
               f"{'n/a' if ratio is None else format(ratio, '.3f')} x a_max")
    elif not limit_ok:
        status = Status.INFEASIBLE
        msg = (f"{STATUS[Status.INFEASIBLE]}: {NO_LIMIT}: the best point found still needs {ratio:.3f} x a_max "
               f"({ev['peak_accel']:.3e} m/s^2 against {problem.transfer.max_accel:.3e}); "
               "raise the limit, lengthen the time of flight or change N_rev")
        if stats.get("screened"):
            it, most = stats["screened"]
            msg += (f" (stopped by the screen at IPOPT's callback {it}: over {most:g} x a_max there, "
                    "SolverOptions.screen)")
    elif ipopt_status in ("Solve_Succeeded",):
        status, msg = Status.CONVERGED, f"{STATUS[Status.CONVERGED]}: {LIMIT_MET}"
    elif ipopt_status in ("Solved_To_Acceptable_Level",):
        status, msg = Status.ACCEPTABLE, f"{STATUS[Status.ACCEPTABLE]}: {LIMIT_MET}"
    elif ipopt_status == "Maximum_Iterations_Exceeded":
        status = Status.ITERATION_LIMIT
        msg = f"{STATUS[status]} ({problem.options.max_iter} iterations); the point meets the limit"
    else:
        status, msg = Status.SOLVER_FAILED, f"{STATUS[Status.SOLVER_FAILED]}: IPOPT says {ipopt_status}"
    T = float(x[-1])
    n_used = problem.n_rev_flown(x)
    if n_used != problem.boundary.n_rev and not problem.transfer.free_theta_f:
        msg += f" (note: {n_used} revolutions flown at this T; {problem.boundary.n_rev} were set)"
    maxcv = 0.0 if ratio is None else max(0.0, ev["peak_accel"] - problem.transfer.max_accel)
    res = ShapingResult(
        x=x, success=status in SOLVED, status=status, message=msg, fun=ev["delta_v"] / problem.units.V,
        nit=nit, nfev=nfev, maxcv=maxcv, delta_v=ev["delta_v"], tof=T * problem.units.TIME, n_rev=n_used,
        max_accel_ratio=ratio, max_accel_ratio_dense=dense_ratio, peak_accel=ev["peak_accel"],
        delta_v_dense=dense_dv,
        peak_accel_dense=dense_peak, solve_time=solve_time, setup_time=problem.setup_time,
        problem=problem, ipopt_status=ipopt_status, radius_min=r_min * problem.units.L, residual_max=residual,
    )
    if problem.dynamics.residual_objective and status in ENDED:
        fly(problem, res)
    return res


def fly(problem, res: ShapingResult) -> None:
    """Fly a least-squares shape as its model says (:func:`shaping.solvers.verify.verify`), with the
    flown correction of :mod:`shaping.solvers.trim` where the shape converged within the limit (the
    trim's thrust then is the result's); one that still misses the target by more than
    ``VERIFY_TOL_DU`` becomes status 7 (the result keeps the verification)."""
    from .verify import VERIFY_TOL_DU

    v = flight(problem, res.x)
    if res.status in SOLVED:
        from .trim import trim

        t = trim(res, v)
        res["trim"] = {"applied": t["applied"], "miss_before_km": t["miss_before_km"], "flights": t["flights"],
                       "peak_ratio": t["peak_ratio"], "shift": t.get("shift"), "reason": t["reason"],
                       "delta_v_flown_km_s": t["delta_v_flown"] / 1e3 if "delta_v_flown" in t else None,
                       "coefficients": [float(c) for c in t["coefficients"]]}
        if t["applied"]:
            res["thrust_trim"] = t["coefficients"]
            v = t["verification"]
    res["verification"] = v
    tol_km = VERIFY_TOL_DU * problem.units.L / 1e3
    if v.position_error_km > tol_km:
        note = "" if res.status in SOLVED else f" (and: {res.message})"
        res["success"], res["status"] = False, Status.DYNAMICS_NOT_MET
        res["message"] = (f"{STATUS[Status.DYNAMICS_NOT_MET]}: the {problem.dynamics.name} equations hold only in "
                          "least squares (largest "
                          f"residual {res.residual_max:.2e} at the nodes); flown as the model says the shape "
                          f"misses the target by {v.position_error_km:.4g} km (tolerance {tol_km:.4g} km); use "
                          f"more Fourier terms and points{note}")


def flight(problem, x):
    """:func:`shaping.solvers.verify.verify` of decision vector ``x`` flown as the model says, once
    per point (the start check, the ranking and the result ask for the same points)."""
    from .verify import verify

    cache = problem.__dict__.setdefault("_flights", {})
    key = np.asarray(x, float).tobytes()
    if key not in cache:
        cache[key] = verify(ShapingResult(x=x, problem=problem, tof=float(x[-1]) * problem.units.TIME))
    return cache[key]


def flies(problem, x) -> bool:
    """Whether ``x`` flown as the model says meets the target within ``VERIFY_TOL_DU``."""
    from .verify import VERIFY_TOL_DU

    return flight(problem, x).position_error_km <= VERIFY_TOL_DU * problem.units.L / 1e3


def score(problem, x) -> tuple[bool, float]:
    ev = problem.evaluate(x)
    ok = ev["physical"] and within_limit(ev["max_accel_ratio"])
    return ok, ev["delta_v"] if ok else ev["peak_accel"]


#: Largest relative gap between the node-quadrature and the dense-grid delta-V for a shape to
#: count as resolved by its nodes (too few nodes let the coefficients zero the thrust at the
#: nodes and do anything in between).
RESOLUTION_TOL = 0.02


NO_LIMIT = "the thrust-acceleration limit cannot be met"


LIMIT_MET = "thrust limit met at the nodes"
