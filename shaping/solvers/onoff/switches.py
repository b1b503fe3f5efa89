"""The switch times with the interval values fixed (single shooting, the arrival as equalities),
the pulse-width fallback where they fail, and the on/off solve that chains them
(``solve_onoff``)."""

from __future__ import annotations

import math
import time

import casadi as ca
import numpy as np

from ..status import Status
from ..verify import VERIFY_TOL_DU, verify
from .options import DEFAULT_OPTIONS, OnOffOptions, OnOffResult
from .relaxation import Shooting, dense_grid, pieces, relaxed, round_controls, structure


def solve_onoff(continuous, options: OnOffOptions = DEFAULT_OPTIONS) -> OnOffResult:
    """The on/off trajectory from a continuous tangential-thrust solution of a fixed-time
    rendezvous (:meth:`shaping.ShapingProblem.solve` with a limit): the relaxation
    (:func:`relaxed`) rounded to interval values (:func:`round_controls`), then the switch
    times with the values fixed (or, with ``options.structure == "cff"``, the continuous
    solution rounded directly, :func:`structure`). When those switch times fail, the
    relaxation pulse-width modulated (:func:`pulse_width`) with its durations moved onto the
    arrival by the least change (:func:`_least_change`); the message says which flew."""
    t_start = time.perf_counter()
    sh = Shooting(continuous, options)
    nit_relaxed = 0
    if options.structure == "relaxed":
        rel = relaxed(continuous, options, sh)
        nit_relaxed = rel.nit
        signs, edges = round_controls(rel.u, rel.edges, options)
    else:
        signs, edges = structure(continuous, options)
    dur, stats, nit = np.diff(edges), {"success": False, "return_status": ""}, 0
    if options.structure == "relaxed" and not rel.success:  # rounding an unconverged relaxation is a guess
        stats["return_status"] = f"the relaxation did not converge in {rel.nit} iterations"
    elif len(signs) - 1 < 4:
        stats["return_status"] = (f"{len(signs)} intervals leave {len(signs) - 1} free switch times for the 4 "
                                  "arrival conditions")
    else:
        # the Runge-Kutta steps follow the durations: solved again when a duration outgrew its
        # steps; a re-solve that fails keeps the last solved durations (the verification judges them)
        solved = None
        for _ in range(4):
            steps = _steps(sh, dur)
            new_dur, stats, k = _switch_times(sh, signs, dur, steps)
            nit += k
            if not stats["success"]:
                if solved is not None:
                    dur, stats = solved
                    stats = {**stats, "return_status": f"{stats['return_status']} (a re-solve with more "
                                                      "Runge-Kutta steps failed; the verification judges it)"}
                else:
                    dur = new_dur
                break
            dur, solved = new_dur, (new_dur, stats)
            if all(n >= m for n, m in zip(steps, _steps(sh, dur, 1.0), strict=True)):
                break
    converged = bool(stats["success"])
    if converged:
        message = stats["return_status"] if stats["return_status"].startswith("switch") else "on/off structure solved"
    else:
        message = f"switch times: {stats['return_status']}"
    res = _result(sh, continuous, signs, dur, converged, message, nit_relaxed + nit, t_start)
    if not res.success and options.structure == "relaxed" and rel.success:
        # the switch times failed: the relaxation pulse-width modulated, its durations put on the
        # arrival by the least change, on a finer Runge-Kutta flow
        p_signs, p_edges = pulse_width(rel.u, rel.edges, sh.period / options.pulse_per_turn, options)
        p_dur, p_stats, k = _least_change(sh, p_signs, np.diff(p_edges), options.pulse_refine)
        nit += k
        how = (f"pulse-width modulated relaxation, {len(p_signs)} intervals, durations moved onto the arrival by the "
               f"least change (the switch times failed: {res.message})")
        pulsed = _result(sh, continuous, p_signs, p_dur, bool(p_stats["success"]),
                         how if p_stats["success"] else f"{how}; that solve failed: {p_stats['return_status']}",
                         nit_relaxed + nit, t_start)
        if pulsed.success:
            return pulsed
        res.message += f"; pulse-width modulated relaxation: {pulsed.message}"
    return res


def _result(sh: Shooting, continuous, signs, dur, converged: bool, message: str, nit: int,
            t_start: float) -> OnOffResult:
    """The on/off result of interval values ``signs`` and durations ``dur`` (canonical): its
    Runge-Kutta states for the plots, DOP853's verification for the verdict (a miss above
    ``VERIFY_TOL_DU`` is status 7, a pass below the surface status 5)."""
    problem, u, T = sh.problem, sh.problem.units, sh.T
    signs, dur = _prune(signs, dur, 1e-6 * T)
    steps = _steps(sh, dur, 1.0)
    new_edges = np.concatenate([[0.0], np.cumsum(dur)])
    new_edges[-1] = T
    burning = np.array([abs(v) for v in signs], dtype=float)
    states, times, _ = dense_grid(sh.flow, signs, dur, [1] * len(signs), steps, sh.x0, None)
    solve_time = time.perf_counter() - t_start
    dv = sh.a_max * float(np.sum(burning * dur)) * u.V
    res = OnOffResult(success=converged, status=Status.CONVERGED if converged else Status.SOLVER_FAILED,
                      message=message,
                      signs=signs, edges=new_edges, delta_v=dv, tof=T * u.TIME, nit=nit,
                      solve_time=solve_time, continuous=continuous, problem=problem, states=states,
                      node_times=times, radius_min=float(np.min(np.hypot(states[:, 0], states[:, 1]))) * u.L)
    res.verification = verify(res)
    miss = res.verification.position_error_km
    tol_km = VERIFY_TOL_DU * u.L / 1e3
    if res.success and miss > tol_km:
        res.success, res.status = False, Status.DYNAMICS_NOT_MET
        res.message = (f"the on/off trajectory misses the target by {miss:.4g} km when integrated (tolerance "
                       f"{tol_km:.4g} km)")
    elif res.success and res.radius_min < u.surface:
        res.success, res.status = False, Status.INVALID_SHAPE
        res.message = f"the on/off trajectory passes {(u.surface - res.radius_min) / 1e3:.1f} km below the surface"
    return res


def pulse_width(u: np.ndarray, edges: np.ndarray, cell: float, options: OnOffOptions = DEFAULT_OPTIONS):
    """Interval values and edges of relaxed controls ``u`` on ``edges`` by pulse-width
    modulation: each fractional interval is cut into cells no longer than ``cell`` (canonical
    time), each thrusting for ``|u|`` of its length and coasting for the rest, neighbouring
    cells' pulses back to back (burn-coast, coast-burn, ...); full and zero intervals are kept.
    Every cell keeps the relaxation's impulse, so the trajectory tends to the relaxation's as the
    cells shrink (as sum-up rounding does in mixed-integer optimal control), at the price of
    more switches. Runs of equal value are joined; nothing is merged by length."""

    def fractional(k, sgn, a, d):
        m = max(1, int(math.ceil(d / cell)))
        out = []
        for j in range(m):
            burn, coast = (sgn, a * d / m), (0, (1.0 - a) * d / m)
            out.extend([burn, coast] if j % 2 == 0 else [coast, burn])
        return out

    signs, e = pieces(u, edges, options.full_tol, fractional)
    return signs, np.asarray(e)


def _least_change(sh: Shooting, signs, dur0, refine: float) -> tuple[np.ndarray, dict, int]:
    """The durations nearest ``dur0`` (least squares, their sum the time of flight) whose
    interval values ``signs`` end on the arrival state, flown with ``refine`` times the
    Runge-Kutta steps of the switch-time solves (single shooting, quasi-Newton). From a
    pulse-width modulated relaxation, which already nearly arrives, this is a few Newton steps."""
    T = sh.T
    dur0 = np.asarray(dur0, dtype=float)
    steps = [max(sh.options.min_steps, int(math.ceil(refine * d / sh.h))) for d in dur0]
    D = ca.MX.sym("D", len(signs))
    arcs = [(sh.flow(n), float(sk), D[k] * T) for k, (sk, n) in enumerate(zip(signs, steps, strict=True))]
    g, lbg, ubg = sh.chain(arcs, [])
    g.append(ca.sum1(D))
    lbg, ubg = np.concatenate([*lbg, [1.0]]), np.concatenate([*ubg, [1.0]])
    f = ca.sumsqr(D - ca.DM(dur0 / T))
    solver = sh.solver(D, f, g, None, "limited-memory", _KEEP_START)
    sol = solver(x0=dur0 / T, lbx=np.zeros(len(signs)), ubx=np.ones(len(signs)), lbg=lbg, ubg=ubg)
    stats = solver.stats()
    return np.asarray(sol["x"]).ravel() * T, stats, int(stats["iter_count"])


def _prune(signs, dur, shortest: float) -> tuple[list[int], np.ndarray]:
    """Intervals the solve shrank to nothing removed, equal neighbours joined."""
    out_s, out_d = [], []
    for v, d in zip(signs, dur, strict=True):
        if d <= shortest:
            continue
        if out_s and out_s[-1] == v:
            out_d[-1] += d
        else:
            out_s.append(int(v))
            out_d.append(float(d))
    return out_s, np.asarray(out_d)


def _steps(sh: Shooting, dur, margin: float = 1.25) -> list[int]:
    """Runge-Kutta steps per arc for durations ``dur`` (``margin`` over the step's share)."""
    return [max(sh.options.min_steps, int(math.ceil(margin * d / sh.h))) for d in dur]


#: IPOPT moves a start within ``bound_push`` (relative) of a bound inside: 1 % of the flight for
#: a duration near zero (1.5 TU on LEO-GEO), which wrecks a start made of many short arcs
_KEEP_START = {"bound_push": 1e-9, "bound_frac": 1e-9}


def _switch_times(sh: Shooting, signs, dur0, steps) -> tuple[np.ndarray, dict, int]:
    """The arc durations (canonical) of the fixed interval values ``signs`` that end on the
    arrival state, from ``dur0``, minimising the delta-V: single shooting (each arc one
    fixed-step flow; multiple-shooting states made IPOPT fail on LEO-GEO). Feasibility first, the
    delta-V only a tie-breaker, with quasi-Newton steps (the exact Hessian of a long chain of
    burns and coasts is far from convex away from a solution: on LEO-GEO IPOPT's inertia
    correction reached 1e8 and the restoration failed even a sixty-fourth of the way from the
    rounded structure's own end); a homotopy on the arrival state (from where the structure
    flown with ``dur0`` ends) when the direct step fails; then the delta-V with the exact
    Hessian from the feasible durations (kept feasible when that polish fails)."""
    T = sh.T
    D = ca.MX.sym("D", len(signs))
    target, weight = ca.MX.sym("target", 4), ca.MX.sym("weight")
    arcs = [(sh.flow(n), float(sk), D[k] * T) for k, (sk, n) in enumerate(zip(signs, steps, strict=True))]
    g, lbg, ubg = sh.chain(arcs, [], target)
    g.append(ca.sum1(D))
    lbg, ubg = np.concatenate([*lbg, [1.0]]), np.concatenate([*ubg, [1.0]])
    burning = ca.DM([abs(v) for v in signs])
    f = weight * sh.a_max * T * ca.dot(burning, D)
    _, _, ends = dense_grid(sh.flow, signs, dur0, [1] * len(signs), steps, sh.x0, None)
    w = np.asarray(dur0, dtype=float) / T
    lbx, ubx = np.zeros(len(signs)), np.ones(len(signs))
    feasible = sh.solver(D, f, g, ca.vertcat(target, weight), "limited-memory", _KEEP_START)
    lam, step, start, nit, stats = 0.0, 1.0, ends[-1], 0, {}
    while lam < 1.0 and step >= 1.0 / 16:
        nxt = min(1.0, lam + step)
        sol = feasible(x0=w, p=np.concatenate([start + nxt * (sh.xf - start), [1e-6]]), lbx=lbx, ubx=ubx,
                       lbg=lbg, ubg=ubg)
        stats = feasible.stats()
        nit += int(stats["iter_count"])
        if stats["success"]:
            w, lam = np.asarray(sol["x"]).ravel(), nxt
            step = min(2.0 * step, 1.0)
        else:
            step /= 2.0
    if lam < 1.0:
        return w * T, {**stats, "success": False,
                       "return_status": f"the homotopy to the arrival stopped at {lam:.3f} of the way"}, nit
    polish = sh.solver(D, f, g, ca.vertcat(target, weight), extra=_KEEP_START)
    sol = polish(x0=w, p=np.concatenate([sh.xf, [1.0]]), lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
    pst = polish.stats()
    nit += int(pst["iter_count"])
    if pst["success"]:
        return np.asarray(sol["x"]).ravel() * T, pst, nit
    return w * T, {**stats, "success": True,
                   "return_status": f"switch times feasible; delta-V not minimised ({pst['return_status']})"}, nit
