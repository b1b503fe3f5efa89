"""The starts of one shaping solve as composable steps (:class:`Starts`): the limit's
pre-check, the first start (the papers' guess or the caller's), the unconstrained
least-squares optimum for a least-squares model, the limit check after a failed first start,
the fallback starts at fractions of the time-of-flight range; then the re-solves on an arrival
body's local model (DE421). The problem (:class:`shaping.solvers.nlp.ShapingProblem`) is the
transcription and its one IPOPT run; these decide which runs it makes.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, replace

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


class Attempt:
    """One solve in progress: the problem, the caller's start, IPOPT's end points so far and
    their totals, what the first start gave and whether the limit was checked. The steps of
    :class:`Starts` read and extend it."""

    def __init__(self, problem, x0) -> None:
        self.problem, self.x0 = problem, x0
        self.runs: list = []
        self.totals = {"time": 0.0, "iter": 0, "eval": 0, "solves": 0}
        self.first = (None, {})
        self.good = False
        self.checked = not problem.options.limit_check

    def run(self, guess):
        """One IPOPT run from ``guess`` (T free when the transfer allows), its end point kept."""
        free = self.problem.transfer.tof_free
        xf, stats, dt = self.problem.run(guess, None if free else guess[-1])
        self.totals["solves"] += 1
        self.totals["time"] += dt
        self.totals["iter"] += int(stats.get("iter_count", 0))
        self.totals["eval"] += int(stats.get("n_call_nlp_f", 0))
        if xf is not None:
            self.runs.append((xf, stats))
        return xf, stats

    def verdict(self):
        """The limit check's unsuccessful result when the limit is out of reach (else None)."""
        self.checked = True
        verdict = limit_verdict(self.problem, self.totals)
        if verdict is not None:
            verdict["n_solves"] = self.totals["solves"]
        return verdict


@dataclass(frozen=True)
class LimitPrecheck:
    """Before the first start: when the papers' guess needs more than ``ratio`` x a_max, check
    by one solve without the limit whether it can be met at all (an unreachable limit ends the
    solve with the multiple of a_max it needs)."""

    ratio: float = 1000.0

    def __call__(self, at: Attempt):
        p = at.problem
        if at.checked or at.x0 is not None or p.a_max is None:
            return None
        ratio0 = p.evaluate(p.x_paper)["max_accel_ratio"]
        if ratio0 is None or not ratio0 <= self.ratio:
            return at.verdict()
        return None


class FirstStart:
    """The first start: the caller's ``x0`` or the papers' guess."""

    def __call__(self, at: Attempt):
        p = at.problem
        xf, stats = at.run(p.x_paper if at.x0 is None else at.x0)
        at.first = (xf, stats)
        at.good = xf is not None and score(p, xf)[0] and stats.get("return_status") in _CONVERGED
        return None


class RelaxedRestart:
    """A least-squares model with a limit whose first point does not fly: the unconstrained
    least-squares optimum (UFF), itself when it meets the limit, else as the start of the
    constrained problem (Taheri 2014, section 2.4.3: "the UFF solution has the capability to be
    used as an initial guess for the CFF method")."""

    def __call__(self, at: Attempt):
        p = at.problem
        xf = at.first[0]
        if at.x0 is None and p.dynamics.residual_objective and p.a_max is not None \
                and not (at.good and flies(p, xf)):
            xr, st_r = relaxed_optimum(p, at.totals)
            if xr is not None and score(p, xr)[0]:
                at.runs.append((xr, st_r))
            elif xr is not None:
                at.run(xr)
        return None


class LimitCheckOnFailure:
    """When the first start fails and the limit was not checked before it: the same check."""

    def __call__(self, at: Attempt):
        if not at.good and not at.checked and at.problem.a_max is not None:
            return at.verdict()
        return None


class FallbackStarts:
    """The cubic guess redone at ``SolverOptions.tof_starts`` always and, time free, at
    ``fallback_starts`` when the first start failed or ended on a time-of-flight bound
    (fractions of the range), each solved with T free."""

    def __call__(self, at: Attempt):
        p = at.problem
        free = p.transfer.tof_free
        lo, hi = p.transfer.tof_bounds
        xf = at.first[0]
        on_bound = xf is not None and p.on_tof_bound(xf)
        fractions = list(p.options.tof_starts)
        if free and (not at.good or on_bound):
            fractions += [f for f in p.options.fallback_starts if f not in fractions]
        for f in fractions:
            if budget.expired():
                break
            at.run(p.cubic_guess(lo + f * (hi - lo)))
        return None


@dataclass(frozen=True)
class Starts:
    """How one shaping solve is started: its ``steps`` in order (each may end the solve with a
    result, as the limit check does), the best end point judged (:func:`outcome`), then, with
    ``recentre``, the re-solves on the arrival body's local model (:func:`recentre`). A caller
    composes its own (``ShapingProblem.solve(starts=Starts((FirstStart(),), recentre=False))``:
    one IPOPT run from the start given); :data:`DEFAULT_STARTS` is what ``solve()`` uses."""

    steps: tuple = (LimitPrecheck(), FirstStart(), RelaxedRestart(), LimitCheckOnFailure(), FallbackStarts())
    recentre: bool = True

    def solve(self, problem, x0=None) -> ShapingResult:
        if x0 is not None:
            x0 = np.asarray(x0, dtype=float)
            if x0.shape != (problem.n_x,):
                raise ValueError(f"x0: expected {problem.n_x} entries [X_r, X_theta, X_z, T], got shape {x0.shape}")
            if not np.all(np.isfinite(x0)):
                raise ValueError("x0: contains NaN or infinite entries")
        at = Attempt(problem, x0)
        res = None
        for step in self.steps:
            res = step(at)
            if res is not None:
                break
        if res is None:
            t = at.totals
            res = outcome(problem, at.runs, t["time"], t["iter"], t["eval"], problem.transfer.tof_free)
            res["n_solves"] = t["solves"]  # IPOPT runs, the limit check's included
        return recentre(problem, res, replace(self, recentre=False)) if self.recentre else res


#: The starts of ``ShapingProblem.solve()``.
DEFAULT_STARTS = Starts()


def recentre(problem, res: ShapingResult, starts: Starts) -> ShapingResult:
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
        new = starts.solve(p, r.x)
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
    xr, st, dt = rel.run(rel.x_paper, None if problem.transfer.tof_free else rel.x_paper[-1])
    totals["solves"] += 1
    totals["time"] += dt
    totals["iter"] += int(st.get("iter_count", 0))
    totals["eval"] += int(st.get("n_call_nlp_f", 0))
    return (xr, st) if xr is not None and st.get("return_status") in _CONVERGED else (None, st)


@functools.lru_cache(maxsize=8)
def _cubic_basis(n_app: int) -> np.ndarray:
    """The cubic's basis at the n_APP Lobatto points (every guess samples the same points)."""
    basis = CUBIC.basis(lgl_nodes(n_app)[0])
    basis.setflags(write=False)
    return basis


def cubic_guess(problem, T: float) -> np.ndarray:
    """The cubic Bezier of eqs. (18)-(19) of Fan et al. (equal to Taheri's cubic polynomial,
    eq. (4.21)) at time of flight T, sampled at n_APP Lobatto points and fitted by least
    squares with the boundary conditions forced (Taheri eq. (4.19)). Fourier z coefficients
    start at zero, as Taheri section 4.3 does."""
    v0 = problem.excess_start()
    cond = problem.boundary.tau_conditions(T, excess=v0 if v0.size else None)
    if problem.transfer.free_theta_f:
        # theta_f is free: the guess flies N_rev whole turns (theta_0 = 0, Taheri appendix B.2)
        th = list(cond[1])
        th[1] = problem.boundary.departure[1] + 2.0 * math.pi * problem.boundary.n_rev
        cond = (cond[0], tuple(th), *cond[2:])
    tau_app = lgl_nodes(problem.options.n_app)[0]
    basis = _cubic_basis(problem.options.n_app)
    samples = [basis @ CUBIC.coefficients(b, []) for b in cond]
    if problem.options.guess != "cubic":
        samples[0] = radius_profile(problem, tau_app, cond, T)
    spec = family_spec(problem.shape.method)
    samples = [q if spec.fitted(c) else None for q, c in zip(samples, problem.shape.coordinates, strict=True)]
    return np.concatenate([problem.shape.fit(tau_app, samples, cond), v0, [T]])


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
