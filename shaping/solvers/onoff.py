"""On/off thrust for the tangential-thrust models (Taheri 2014, chapter 3), as a structure found
from the continuous FFS and switch times solved with the structure fixed.

The dissertation writes eq. (3.1), ``T_a / T_a,max + sigma = 1``, at the discretisation points
with one slack sigma per thrust interval forced to {0, 1, 2} (full forward, coast, full
reverse), and enumerates the slacks with a generic mixed-integer solver (run times 3-4 orders of
magnitude above the continuous FFS). Written at the points, the structure does not constrain the
thrust between them (a smooth Fourier series cannot jump from T_a,max to 0; in our trial the
thrust swung to 30-44 times the limit between the points, docs/conventions.md). So the shape is
used for what it is good at, the structure, and the on/off trajectory is flown exactly:

1. **Relaxation and rounding.** The relaxation (:func:`relaxed`): thrust ``u_k T_a,max``
   along the velocity on equal intervals, ``|u_k| <= 1``, the L1 delta-V minimised subject to the
   arrival state, started from the continuous CFF's T_a / T_a,max; its optimum is bang-off-bang
   but for a few fractional intervals, which :func:`round_controls` splits into thrust and coast
   (they hold the freedom the arrival needs). The comparison variant
   (``OnOffOptions(structure="cff")``, :func:`structure`) rounds the continuous CFF's T_a directly.
2. **Switch times.** With the interval values fixed, the unknowns are the interval durations:
   a small NLP over them (their sum the time of flight; single shooting), with the model's
   forward equations (:meth:`Dynamics.rhs`, thrust of magnitude T_a,max along or against the
   velocity, the tangential model's :meth:`along_velocity`) integrated by CasADi's fixed-step
   Runge-Kutta integrator, the arrival state as equalities and the delta-V
   ``T_a,max * (total thrusting time)`` as the objective (:func:`_switch_times`). Every
   interval's thrust is exactly one of +T_a,max, 0, -T_a,max by construction; an interval may
   shrink to zero and is then dropped.
3. **Verification.** :func:`shaping.solvers.verify.verify` integrates the on/off thrust with DOP853
   (restarted at every switch) and reports the arrival miss; above ``VERIFY_TOL_DU`` the result
   is unsuccessful (status 7), as for the least-squares shapes.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..core.backend import CASADI, NUMPY
from .result import OfProblem
from .status import ipopt_options
from .verify import VERIFY_TOL_DU, verify


@dataclass(frozen=True)
class OnOffOptions:
    """Settings of :func:`solve_onoff`.

    threshold
        ``|T_a| / T_a,max`` above which a point of the continuous solution counts as thrusting.
    min_arc
        Intervals shorter than this fraction of the time of flight merge into their neighbours.
    samples
        Points of the dense grid the continuous solution is rounded on.
    steps_per_turn
        Runge-Kutta steps per 2 pi of the smallest orbit's angular motion (the step is
        ``2 pi r_min^1.5 / steps_per_turn`` in canonical time), at least ``min_steps`` per arc.
    intervals_per_turn
        Intervals of the relaxation per revolution of the continuous solution (``grid =
        "angle"``, default: equal steps of its polar angle) or per period of the lowest orbit
        (``grid = "time"``: equal times).
    structure
        ``"relaxed"`` (the relaxation rounded, default) or ``"cff"`` (the continuous solution
        rounded directly).
    pulse_per_turn, pulse_refine
        When the switch times from the relaxation fail: cells per period of the lowest orbit of
        the relaxation's pulse-width modulation (:func:`pulse_width`), and the factor on the
        Runge-Kutta steps of the solve that puts its durations on the arrival
        (:func:`_least_change`).
    """

    threshold: float = 0.5
    min_arc: float = 0.002
    samples: int = 2000
    steps_per_turn: int = 80
    min_steps: int = 4
    intervals_per_turn: float = 16.0
    full_tol: float = 1e-3
    split: str = "adjacent"
    structure: str = "relaxed"
    grid: str = "angle"
    pulse_per_turn: float = 32.0
    pulse_refine: float = 3.0
    tol: float = 1e-10
    max_iter: int = 500

    def __post_init__(self) -> None:
        if not 0.0 < self.threshold < 1.0:
            raise ValueError(f"on/off threshold: expected a value in (0, 1), got {self.threshold}")
        if not 0.0 <= self.min_arc < 0.5:
            raise ValueError(f"on/off min_arc: expected a fraction in [0, 0.5), got {self.min_arc}")
        if self.structure not in ("relaxed", "cff"):
            raise ValueError(f"on/off structure: expected 'relaxed' or 'cff', got {self.structure!r}")
        for name in ("pulse_per_turn", "pulse_refine"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"on/off {name}: expected a number > 0, got {v}")
        if self.grid not in ("time", "angle"):
            raise ValueError(f"on/off grid: expected 'time' or 'angle', got {self.grid!r}")
        for name in ("samples", "steps_per_turn", "min_steps", "max_iter"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"on/off {name}: expected a whole number >= 1, got {getattr(self, name)}")


def structure(continuous, options: OnOffOptions = OnOffOptions()) -> tuple[list[int], np.ndarray]:
    """The interval values (+1, 0, -1) and their edges (canonical time) rounded from a continuous
    tangential-thrust solution."""
    problem = continuous.problem
    dyn = problem.dynamics
    T = float(continuous.x[-1])
    a_max = problem.a_max
    tau = np.linspace(0.0, 1.0, options.samples + 1)
    st = problem.shape.states(problem.boundary.tau_conditions(T), continuous.x[:-1], tau)
    ratio = np.asarray(dyn.thrust_magnitude(st, T, NUMPY), dtype=float) / a_max
    mid = 0.5 * (ratio[1:] + ratio[:-1])  # one value per sample interval
    vals = np.where(mid > options.threshold, 1, np.where(mid < -options.threshold, -1, 0))
    signs, edges = _runs(vals, tau * T)
    return _merge(signs, edges, options.min_arc * T)


def _runs(vals: np.ndarray, t: np.ndarray) -> tuple[list[int], list[float]]:
    signs, edges = [int(vals[0])], [float(t[0])]
    for k in range(1, vals.size):
        if vals[k] != signs[-1]:
            signs.append(int(vals[k]))
            edges.append(float(t[k]))
    edges.append(float(t[-1]))
    return signs, edges


def _merge(signs: list[int], edges: list[float], shortest: float) -> tuple[list[int], np.ndarray]:
    """Drop intervals shorter than ``shortest`` (the shortest first), joining equal neighbours."""
    signs, edges = list(signs), list(edges)
    while len(signs) > 1:
        lengths = np.diff(edges)
        k = int(np.argmin(lengths))
        if lengths[k] >= shortest:
            break
        del signs[k]
        # the dropped interval's time goes half to each neighbour (all of it at an end)
        if k == 0:
            del edges[1]
        elif k == len(signs):
            del edges[-2]
        else:
            edges[k] = 0.5 * (edges[k] + edges[k + 1])
            del edges[k + 1]
        j = 1
        while j < len(signs):
            if signs[j] == signs[j - 1]:
                del signs[j]
                del edges[j]
            else:
                j += 1
    return signs, np.asarray(edges, dtype=float)


@dataclass
class OnOffResult(OfProblem):
    """An on/off tangential-thrust trajectory: interval values, durations and its verification."""

    success: bool
    status: int
    message: str
    signs: list[int]
    edges: np.ndarray  # canonical time, from 0 to T
    delta_v: float  # m/s
    tof: float  # s
    nit: int
    solve_time: float  # s: structure, NLP build and IPOPT
    continuous: object
    problem: object
    verification: object = None
    states: np.ndarray = field(default=None, repr=False)  # canonical [x, y, vx, vy] at the Runge-Kutta steps
    node_times: np.ndarray = field(default=None, repr=False)
    radius_min: float = math.nan  # m, at the Runge-Kutta steps

    def switch_edges(self) -> list[float]:
        """Interval edges in canonical time (the pieces :func:`shaping.solvers.verify.verify` restarts at)."""
        return [float(e) for e in self.edges]

    def sign(self, t) -> np.ndarray:
        """The interval value (+1, 0, -1) at times ``t`` (s)."""
        tc = np.atleast_1d(np.asarray(t, dtype=float)) / self.problem.units.TIME
        k = np.clip(np.searchsorted(self.edges, tc, side="right") - 1, 0, len(self.signs) - 1)
        return np.asarray(self.signs)[k]

    def state(self, t) -> np.ndarray:
        """Cartesian ``[x, y, z, vx, vy, vz]`` (m, m/s) at times ``t``, linear between the
        integrator's steps (for plots and the thrust direction)."""
        u = self.problem.units
        tc = np.atleast_1d(np.asarray(t, dtype=float)) / u.TIME
        X = np.column_stack([np.interp(tc, self.node_times, self.states[:, i]) for i in range(4)])
        zero = np.zeros(tc.size)
        return np.column_stack([X[:, 0] * u.L, X[:, 1] * u.L, zero, X[:, 2] * u.V, X[:, 3] * u.V, zero])

    def thrust(self, t) -> np.ndarray:
        """Cartesian thrust acceleration (m/s^2): T_a,max times the interval value along the
        velocity (the integrator realigns it with its own velocity)."""
        s = self.state(t)
        v = s[:, 3:]
        n = np.linalg.norm(v, axis=1)[:, None]
        return (self.sign(t) * self.problem.a_max * self.problem.units.A)[:, None] * v / n

    def thrust_magnitude(self, t) -> np.ndarray:
        """Signed T_a (m/s^2) at times ``t``."""
        return self.sign(t) * self.problem.a_max * self.problem.units.A

    def summary(self) -> dict:
        u = self.problem.units
        v = self.verification
        return {
            "thrust": "on-off",
            "success": bool(self.success), "status": int(self.status), "message": self.message,
            "delta_v_km_s": self.delta_v / 1e3, "tof_days": self.tof / 86400.0,
            "intervals": [{"value": int(s), "start_s": float(a * u.TIME), "end_s": float(b * u.TIME)}
                          for s, a, b in zip(self.signs, self.edges[:-1], self.edges[1:], strict=True)],
            "iterations": int(self.nit), "solve_time_s": self.solve_time,
            "radius_min_km": self.radius_min / 1e3 if math.isfinite(self.radius_min) else None,
            "central_body_radius_km": u.surface / 1e3,
            "verify": v.as_dict() if v is not None else None,
            "continuous_delta_v_km_s": self.continuous.delta_v / 1e3,
            "continuous_solve_time_s": self.continuous.solve_time,
        }


@dataclass
class Relaxed:
    """The relaxation's controls on its intervals and its trajectory (canonical)."""

    u: np.ndarray
    edges: np.ndarray
    nit: int
    success: bool
    states: np.ndarray
    times: np.ndarray


class _Shooting:
    """The on/off problem's pieces shared by the relaxation and the switch-time solve: boundary
    states (canonical planar Cartesian ``[x, y, vx, vy]``), the Runge-Kutta step and the flow of
    one arc of thrust ``s * T_a,max`` along the velocity over a duration ``d`` (CasADi's
    fixed-step ``rk`` integrator in the arc's own time, so the duration is a parameter)."""

    def __init__(self, continuous, options: OnOffOptions) -> None:
        problem = continuous.problem
        dyn, tr, u = problem.dynamics, problem.transfer, problem.units
        if not hasattr(dyn, "along_velocity"):
            raise ValueError(f"on/off thrust: the {dyn.name} model has no tangential thrust (use tangential-planar)")
        if problem.a_max is None:
            raise ValueError("on/off thrust: the transfer has no thrust-acceleration limit (max_accel)")
        if tr.free_theta_f:
            raise ValueError("on/off thrust: theta_f must be fixed (a rendezvous)")
        lo, hi = tr.tof_bounds
        if lo != hi:
            raise ValueError("on/off thrust: the time of flight must be fixed (tof_s / tof_tu)")
        self.continuous, self.problem, self.options = continuous, problem, options
        self.T = float(continuous.x[-1])
        self.a_max = float(problem.a_max)
        self.scale = np.array([u.L, u.L, u.V, u.V])
        dep = np.asarray(dyn.project(tr.departure.state_si(tr.departure_jd)), dtype=float)
        tgt = np.asarray(dyn.project(tr.arrival.state_si(tr.departure_jd + self.T * u.TIME / 86400.0)), dtype=float)
        self.x0 = dep[[0, 1, 3, 4]] / self.scale
        self.xf = tgt[[0, 1, 3, 4]] / self.scale
        # the step: a fraction of the period at the smallest radius of the continuous solution
        r_low = max(float(np.min(continuous.cylindrical(np.linspace(0, continuous.tof, 400))[:, 0])) / u.L,
                    u.surface_du, 0.05)
        self.period = 2.0 * math.pi * r_low**1.5
        self.h = self.period / options.steps_per_turn
        self.floor = max(u.surface_du, 1e-3) ** 2
        X, s, d = ca.SX.sym("X", 4), ca.SX.sym("s"), ca.SX.sym("d")
        pos, vel = (X[0], X[1], 0.0), (X[2], X[3], 0.0)
        rd, vd = dyn.rhs(pos, vel, dyn.along_velocity(vel, s * self.a_max, CASADI), CASADI, mu=1.0)
        self._dae = {"x": X, "p": ca.vertcat(s, d), "ode": ca.vertcat(rd[0], rd[1], vd[0], vd[1]) * d}
        self._flows: dict[int, ca.Function] = {}

    def flow(self, steps: int) -> ca.Function:
        if steps not in self._flows:
            self._flows[steps] = ca.integrator(f"arc{steps}", "rk", self._dae, 0.0, 1.0,
                                               {"number_of_finite_elements": steps, "simplify": True})
        return self._flows[steps]

    def guess_states(self, t: np.ndarray) -> np.ndarray:
        """The continuous solution's states at canonical times ``t``."""
        if len(t) == 0:
            return np.zeros((0, 4))
        return self.continuous.state(np.asarray(t) * self.problem.units.TIME)[:, [0, 1, 3, 4]] / self.scale

    def chain(self, arcs, starts, target=None) -> tuple[list, list, list]:
        """Continuity, arrival and radius rows of consecutive arcs ``(flow, s, d)`` (MX), the
        ``starts`` the shooting states after each arc but the last, the last arc ending on
        ``target`` (default: the arrival state)."""
        g, lbg, ubg = [], [], []
        cur = ca.MX(self.x0)
        for j, (F, sk, dk) in enumerate(arcs):
            end = F(x0=cur, p=ca.vertcat(sk, dk))["xf"]
            if j < len(starts):
                g.append(end - starts[j])
                cur = starts[j]
            elif j < len(arcs) - 1:  # single shooting past the last shooting state
                cur = end
                continue
            else:
                g.append(end - (ca.DM(self.xf) if target is None else target))
            lbg.append(np.zeros(4))
            ubg.append(np.zeros(4))
        if starts:
            g.append(ca.vertcat(*(S[0] ** 2 + S[1] ** 2 for S in starts)))
            lbg.append(np.full(len(starts), self.floor))
            ubg.append(np.full(len(starts), np.inf))
        return g, lbg, ubg

    def solver(self, w, f, g, p=None, hessian: str = "exact", extra: dict | None = None) -> ca.Function:
        nlp = {"x": w, "f": f, "g": ca.vertcat(*g), **({"p": p} if p is not None else {})}
        opts = ipopt_options(self.options.tol, self.options.max_iter, {"hessian_approximation": hessian,
                                                                        **(extra or {})})
        return ca.nlpsol("onoff", "ipopt", nlp, opts)

    def solve(self, w, f, g, lbg, ubg, w0, lbx, ubx) -> tuple[np.ndarray, dict]:
        solver = self.solver(w, f, g)
        sol = solver(x0=w0, lbx=lbx, ubx=ubx, lbg=np.concatenate(lbg), ubg=np.concatenate(ubg))
        return np.asarray(sol["x"]).ravel(), solver.stats()


def relaxed(continuous, options: OnOffOptions = OnOffOptions(), shooting: _Shooting | None = None):
    """The relaxation: thrust ``u_k T_a,max`` along the velocity on intervals (equal steps of
    the continuous solution's polar angle, ``intervals_per_turn`` per revolution; or equal times,
    :func:`_relaxation_edges`), ``u_k`` in [-1, 1], minimising the delta-V
    ``T_a,max sum h_k |u_k|`` (as ``u = u+ - u-``, both in [0, 1]) subject to the arrival
    state; started from the continuous solution's T_a / T_a,max. An L1 cost with a bounded
    control makes the optimum bang-off-bang where it is not singular, so rounding it is mild.
    Returns a :class:`Relaxed`."""
    sh = shooting or _Shooting(continuous, options)
    T = sh.T
    edges = _relaxation_edges(sh, continuous, options)
    n = edges.size - 1
    d = np.diff(edges)
    steps = [max(options.min_steps, int(math.ceil(dk / sh.h))) for dk in d]
    up, um = ca.MX.sym("up", n), ca.MX.sym("um", n)
    starts = [ca.MX.sym(f"S{k}", 4) for k in range(n - 1)]
    g, lbg, ubg = sh.chain([(sh.flow(steps[k]), up[k] - um[k], float(d[k])) for k in range(n)], starts)
    f = sh.a_max * ca.dot(ca.DM(d), up + um)
    problem = continuous.problem
    st = problem.shape.states(problem.boundary.tau_conditions(T), continuous.x[:-1], (edges[:-1] + d / 2) / T)
    u0 = np.clip(np.asarray(problem.dynamics.thrust_magnitude(st, T, NUMPY), float) / sh.a_max, -1.0, 1.0)
    w0 = np.concatenate([np.maximum(u0, 0.0), np.maximum(-u0, 0.0), sh.guess_states(edges[1:-1]).ravel()])
    lbx = np.concatenate([np.zeros(2 * n), np.full(4 * (n - 1), -np.inf)])
    ubx = np.concatenate([np.ones(2 * n), np.full(4 * (n - 1), np.inf)])
    w, stats = sh.solve(ca.vertcat(up, um, *starts), f, g, lbg, ubg, w0, lbx, ubx)
    uk = w[:n] - w[n:2 * n]
    states, times, _ = _dense(sh.flow, list(uk), d, [1] * n, steps, sh.x0, w[2 * n:].reshape(-1, 4))
    return Relaxed(uk, edges, int(stats["iter_count"]), bool(stats["success"]), states, times)


def _relaxation_edges(sh: _Shooting, continuous, options: OnOffOptions) -> np.ndarray:
    """Interval edges (canonical time) of the relaxation: ``options.grid == "time"``, equal
    intervals, about ``intervals_per_turn`` per period of the lowest orbit; ``"angle"``, equal
    steps of the continuous solution's polar angle, ``intervals_per_turn`` per revolution (a
    spiral's outer turns are slow: equal times spend most intervals there)."""
    T = sh.T
    if options.grid == "time":
        n = max(8, int(math.ceil(T / sh.period * options.intervals_per_turn)))
        return np.linspace(0.0, T, n + 1)
    t = np.linspace(0.0, T, 4001)
    th = continuous.cylindrical(t * sh.problem.units.TIME)[:, 1]
    th = np.maximum.accumulate(th - th[0])  # the angle flown (non-decreasing)
    n = max(8, int(math.ceil(th[-1] / (2.0 * math.pi) * options.intervals_per_turn)))
    edges = np.interp(np.linspace(0.0, th[-1], n + 1), th, t)
    edges[0], edges[-1] = 0.0, T
    return edges


def round_controls(u: np.ndarray, edges: np.ndarray, options: OnOffOptions = OnOffOptions()):
    """Interval values (+1, 0, -1) and edges from relaxed controls ``u`` on ``edges``.

    An interval whose ``|u|`` is within ``options.full_tol`` of 1 thrusts throughout, within it of
    0 coasts; a fractional one keeps its impulse: it thrusts for ``|u|`` of its length and coasts
    for the rest, the thrust on the side of the neighbour that thrusts more in the same direction
    (outside the flight counts as coasting). The fractional intervals are where the relaxation
    keeps its freedom (with an L1 cost at most as many as the arrival conditions, as at a vertex
    of a linear programme), so splitting them, not rounding them, keeps the switches the
    arrival needs (the 90-degree phasing's relaxation has a 0.64 interval inside a burn: a short
    coast, and two more switch times). Runs of equal value are joined and pieces shorter than
    ``options.min_arc`` of the flight are merged into their neighbours."""
    u = np.clip(np.asarray(u, dtype=float), -1.0, 1.0)

    def fractional(k, sgn, a, d):
        if options.split == "centred":
            return [(0, 0.5 * (1.0 - a) * d), (sgn, a * d), (0, 0.5 * (1.0 - a) * d)]
        left = sgn * u[k - 1] if k > 0 else 0.0
        right = sgn * u[k + 1] if k + 1 < u.size else 0.0
        burn, coast = (sgn, a * d), (0, (1.0 - a) * d)
        return [coast, burn] if right >= left else [burn, coast]

    signs, e = _pieces(u, edges, options.full_tol, fractional)
    return _merge(signs, e, options.min_arc * float(edges[-1]))


def solve_onoff(continuous, options: OnOffOptions = OnOffOptions()) -> OnOffResult:
    """The on/off trajectory from a continuous tangential-thrust solution of a fixed-time
    rendezvous (:meth:`shaping.ShapingProblem.solve` with a limit): the relaxation
    (:func:`relaxed`) rounded to interval values (:func:`round_controls`), then the switch
    times with the values fixed (or, with ``options.structure == "cff"``, the continuous
    solution rounded directly, :func:`structure`). When those switch times fail, the
    relaxation pulse-width modulated (:func:`pulse_width`) with its durations moved onto the
    arrival by the least change (:func:`_least_change`); the message says which flew."""
    t_start = time.perf_counter()
    sh = _Shooting(continuous, options)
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


def _result(sh: _Shooting, continuous, signs, dur, converged: bool, message: str, nit: int,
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
    states, times, _ = _dense(sh.flow, signs, dur, [1] * len(signs), steps, sh.x0, None)
    solve_time = time.perf_counter() - t_start
    dv = sh.a_max * float(np.sum(burning * dur)) * u.V
    res = OnOffResult(success=converged, status=0 if converged else 4, message=message,
                      signs=signs, edges=new_edges, delta_v=dv, tof=T * u.TIME, nit=nit,
                      solve_time=solve_time, continuous=continuous, problem=problem, states=states,
                      node_times=times, radius_min=float(np.min(np.hypot(states[:, 0], states[:, 1]))) * u.L)
    res.verification = verify(res)
    miss = res.verification.position_error_km
    tol_km = VERIFY_TOL_DU * u.L / 1e3
    if res.success and miss > tol_km:
        res.success, res.status = False, 7
        res.message = (f"the on/off trajectory misses the target by {miss:.4g} km when integrated (tolerance "
                       f"{tol_km:.4g} km)")
    elif res.success and res.radius_min < u.surface:
        res.success, res.status = False, 5
        res.message = f"the on/off trajectory passes {(u.surface - res.radius_min) / 1e3:.1f} km below the surface"
    return res


def _pieces(u, edges, tol: float, fractional) -> tuple[list[int], list[float]]:
    """Interval values and edges of relaxed controls ``u`` (clipped to [-1, 1]) on ``edges``: an
    interval within ``tol`` of full or of zero kept as it is, a fractional one as the ``(value,
    length)`` pieces ``fractional(k, sign, |u_k|, length)`` gives; runs of equal value joined."""
    pieces = []
    for k, uk in enumerate(np.clip(np.asarray(u, dtype=float), -1.0, 1.0)):
        d = float(edges[k + 1] - edges[k])
        a = abs(uk)
        if a >= 1.0 - tol or a <= tol:
            pieces.append((int(np.sign(uk)) if a > tol else 0, d))
        else:
            pieces.extend(fractional(k, int(np.sign(uk)), a, d))
    return _join(pieces, edges)


def _join(pieces, edges) -> tuple[list[int], list[float]]:
    """Interval values and edges of consecutive ``(value, length)`` pieces from ``edges[0]``,
    runs of equal value joined, the last edge set to ``edges[-1]`` exactly."""
    signs, e = [], [float(edges[0])]
    for v, d in pieces:
        if signs and signs[-1] == v:
            e[-1] += d
        else:
            signs.append(v)
            e.append(e[-1] + d)
    e[-1] = float(edges[-1])
    return signs, e


def pulse_width(u: np.ndarray, edges: np.ndarray, cell: float, options: OnOffOptions = OnOffOptions()):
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

    signs, e = _pieces(u, edges, options.full_tol, fractional)
    return signs, np.asarray(e)


def _least_change(sh: _Shooting, signs, dur0, refine: float) -> tuple[np.ndarray, dict, int]:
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


def _steps(sh: _Shooting, dur, margin: float = 1.25) -> list[int]:
    """Runge-Kutta steps per arc for durations ``dur`` (``margin`` over the step's share)."""
    return [max(sh.options.min_steps, int(math.ceil(margin * d / sh.h))) for d in dur]


#: IPOPT moves a start within ``bound_push`` (relative) of a bound inside: 1 % of the flight for
#: a duration near zero (1.5 TU on LEO-GEO), which wrecks a start made of many short arcs
_KEEP_START = {"bound_push": 1e-9, "bound_frac": 1e-9}


def _switch_times(sh: _Shooting, signs, dur0, steps) -> tuple[np.ndarray, dict, int]:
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
    _, _, ends = _dense(sh.flow, signs, dur0, [1] * len(signs), steps, sh.x0, None)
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


def _dense(flow, signs, dur, n_sub, n_steps, x0, starts):
    """The trajectory at every Runge-Kutta step (canonical), re-flown from each shooting node
    (``starts``; None: in one pass), and the state at the end of every sub-arc."""
    states, times, ends = [np.asarray(x0, float)], [0.0], []
    t, cur, j = 0.0, np.asarray(x0, float), 0
    step = flow(1)
    for sk, dk, m, n in zip(signs, dur, n_sub, n_steps, strict=True):
        for _ in range(m):
            x = cur
            for _ in range(n):
                x = np.asarray(step(x0=x, p=[float(sk), dk / m / n])["xf"]).ravel()
                t += dk / m / n
                states.append(x)
                times.append(t)
            ends.append(x)
            cur = starts[j] if starts is not None and j < len(starts) else x
            j += 1
    return np.asarray(states), np.asarray(times), np.asarray(ends)
