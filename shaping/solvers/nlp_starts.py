"""The starts of one shaping solve: the first start (the papers' guess or the caller's), the
unconstrained least-squares optimum for a least-squares model, the limit check, the fallback
starts at fractions of the time-of-flight range; then the re-solves on an arrival body's
local model (DE421).
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..core import budget
from ..core.constants import DAY
from ..core.nodes import lgl_nodes
from ..shapes.bezier import CUBIC
from ..shapes.families import family_spec
from .limit_check import limit_verdict
from .nlp_outcome import flies, outcome, score
from .recentring import recentre_loop, recentred_transfer
from .result import ShapingResult
from .status import IPOPT_CONVERGED as _CONVERGED


def solve_from_starts(problem, x0=None) -> ShapingResult:
    if x0 is not None:
        x0 = np.asarray(x0, dtype=float)
        if x0.shape != (problem.n_x,):
            raise ValueError(f"x0: expected {problem.n_x} entries [X_r, X_theta, X_z, T], got shape {x0.shape}")
        if not np.all(np.isfinite(x0)):
            raise ValueError("x0: contains NaN or infinite entries")
    runs = []
    totals = {"time": 0.0, "iter": 0, "eval": 0, "solves": 0}
    free = problem.transfer.tof_free
    lo, hi = problem.transfer.tof_bounds

    def run(guess):
        xf, stats, dt = problem._run(guess, None if free else guess[-1])
        totals["solves"] += 1
        totals["time"] += dt
        totals["iter"] += int(stats.get("iter_count", 0))
        totals["eval"] += int(stats.get("n_call_nlp_f", 0))
        if xf is not None:
            runs.append((xf, stats))
        return xf, stats

    checked = not problem.options.limit_check
    if not checked and x0 is None and problem.a_max is not None:
        ratio0 = problem.evaluate(problem.x_paper)["max_accel_ratio"]
        if ratio0 is None or not ratio0 <= PRECHECK_RATIO:
            checked = True
            verdict = limit_verdict(problem, totals)
            if verdict is not None:
                verdict["n_solves"] = totals["solves"]
                return verdict
    xf, stats = run(problem.x_paper if x0 is None else x0)
    good = xf is not None and score(problem, xf)[0] and stats.get("return_status") in _CONVERGED
    if x0 is None and problem.dynamics.residual_objective and problem.a_max is not None \
            and not (good and flies(problem, xf)):
        # least squares with a limit (CFF) whose first point does not fly: the unconstrained
        # least-squares optimum (UFF), itself when it meets the limit, else as the start of
        # the constrained problem (Taheri 2014, section 2.4.3: "the UFF solution has the
        # capability to be used as an initial guess for the CFF method")
        xr, st_r = relaxed_optimum(problem, totals)
        if xr is not None and score(problem, xr)[0]:
            runs.append((xr, st_r))
        elif xr is not None:
            run(xr)
    if not good and not checked and problem.a_max is not None:
        verdict = limit_verdict(problem, totals)
        if verdict is not None:
            verdict["n_solves"] = totals["solves"]
            return verdict
    on_bound = xf is not None and problem.on_tof_bound(xf)
    fractions = list(problem.options.tof_starts)
    if free and (not good or on_bound):
        fractions += [f for f in problem.options.fallback_starts if f not in fractions]
    for f in fractions:
        if budget.expired():
            break
        run(problem.cubic_guess(lo + f * (hi - lo)))
    res = outcome(problem, runs, totals["time"], totals["iter"], totals["eval"], free)
    res["n_solves"] = totals["solves"]  # IPOPT runs, the limit check's included
    return res


def recentre(problem, res: ShapingResult) -> ShapingResult:
    """Solve again, from ``res``, on the arrival body's local model about the solved arrival
    epoch when the body offers one (:func:`shaping.solvers.recentring.recentre_loop`: the NLP's
    arrival is then DE421's state, not the window fit's). The result counts every solve's
    iterations and time; a re-solve that fails keeps ``res`` and says so."""

    def recentred(r):
        tr = r.problem.transfer
        return recentred_transfer(tr, {"arrival": tr.departure_jd + r.tof / DAY}) if r.success else None

    def resolve(r, transfer):
        t0 = time.perf_counter()
        p = type(problem)(transfer, problem.shape, problem.options, tof_ref=problem.boundary.tof_ref)
        new = solve_from_starts(p, r.x)
        setup = time.perf_counter() - t0 - new.solve_time
        if new.success:
            for key in ("nit", "nfev", "n_solves"):
                new[key] = new[key] + r[key]
            new["solve_time"] += r.solve_time
            new["setup_time"] = r.setup_time + setup
        return new

    return recentre_loop(res, recentred, resolve, ("state at the arrival epoch", "the arrival is the window fit's"))


def relaxed_optimum(problem, totals: dict):
    """The optimum of :meth:`relaxed` from the papers' guess and IPOPT's statistics (the
    point None unless it converged)."""
    rel = problem.relaxed()
    xr, st, dt = rel._run(rel.x_paper, None if problem.transfer.tof_free else rel.x_paper[-1])
    totals["solves"] += 1
    totals["time"] += dt
    totals["iter"] += int(st.get("iter_count", 0))
    totals["eval"] += int(st.get("n_call_nlp_f", 0))
    return (xr, st) if xr is not None and st.get("return_status") in _CONVERGED else (None, st)


#: Peak |a| / a_max of the papers' guess above which a solve checks, by one solve with the
#: limit removed, whether the limit can be met at all before its first start (below it, the
#: check runs only when the first start fails; :meth:`ShapingProblem.solve`).
PRECHECK_RATIO = 1000.0


def cubic_guess(problem, T: float) -> np.ndarray:
    """The cubic Bezier of eqs. (18)-(19) of Fan et al. (equal to Taheri's cubic polynomial,
    eq. (4.21)) at time of flight T, sampled at n_APP Lobatto points and fitted by least
    squares with the boundary conditions forced (Taheri eq. (4.19)). Fourier z coefficients
    start at zero, as Taheri section 4.3 does."""
    cond = problem.boundary.tau_conditions(T)
    if problem.transfer.free_theta_f:
        # theta_f is free: the guess flies N_rev whole turns (theta_0 = 0, Taheri appendix B.2)
        th = list(cond[1])
        th[1] = problem.boundary.departure[1] + 2.0 * math.pi * problem.boundary.n_rev
        cond = (cond[0], tuple(th), *cond[2:])
    tau_app = lgl_nodes(problem.options.n_app)[0]
    cubic = CUBIC
    samples = [cubic.basis(tau_app) @ cubic.coefficients(b, []) for b in cond]
    if problem.options.guess != "cubic":
        samples[0] = radius_profile(problem, tau_app, cond, T)
    spec = family_spec(problem.shape.method)
    samples = [q if spec.fitted(c) else None for q, c in zip(samples, problem.shape.coordinates, strict=True)]
    return np.concatenate([problem.shape.fit(tau_app, samples, cond), [T]])


def radius_profile(problem, tau, cond, T: float) -> np.ndarray:
    """The radius samples of a ``tanh`` or ``two-cubic`` first guess (:mod:`shaping.shapes.guesses`)."""
    from ..shapes import guesses

    o = problem.options
    if o.guess == "tanh":
        return guesses.tanh_profile(tau, cond[0], T, o.guess_width)
    r_m = o.guess_extreme
    if r_m is None:
        r_m = guesses.phasing_extreme(float(cond[0][0]), float(cond[1][1] - cond[1][0]), T)
    return guesses.two_cubic_profile(tau, cond[0], o.guess_join, r_m)
