"""The structure of an on/off trajectory: the relaxation of the interval values on equal steps of
the polar angle (multiple shooting, ``relaxed``), its rounding (``round_controls``), or the
rounding of the continuous CFF's thrust (``structure``)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ...core.backend import CASADI, NUMPY
from ..status import ipopt_options
from .options import DEFAULT_OPTIONS, OnOffOptions


def structure(continuous, options: OnOffOptions = DEFAULT_OPTIONS) -> tuple[list[int], np.ndarray]:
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
class Relaxed:
    """The relaxation's controls on its intervals and its trajectory (canonical)."""

    u: np.ndarray
    edges: np.ndarray
    nit: int
    success: bool
    states: np.ndarray
    times: np.ndarray


class Shooting:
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


def relaxed(continuous, options: OnOffOptions = DEFAULT_OPTIONS, shooting: Shooting | None = None):
    """The relaxation: thrust ``u_k T_a,max`` along the velocity on intervals (equal steps of
    the continuous solution's polar angle, ``intervals_per_turn`` per revolution; or equal times,
    :func:`_relaxation_edges`), ``u_k`` in [-1, 1], minimising the delta-V
    ``T_a,max sum h_k |u_k|`` (as ``u = u+ - u-``, both in [0, 1]) subject to the arrival
    state; started from the continuous solution's T_a / T_a,max. An L1 cost with a bounded
    control makes the optimum bang-off-bang where it is not singular, so rounding it is mild.
    Returns a :class:`Relaxed`."""
    sh = shooting or Shooting(continuous, options)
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
    states, times, _ = dense_grid(sh.flow, list(uk), d, [1] * n, steps, sh.x0, w[2 * n:].reshape(-1, 4))
    return Relaxed(uk, edges, int(stats["iter_count"]), bool(stats["success"]), states, times)


def _relaxation_edges(sh: Shooting, continuous, options: OnOffOptions) -> np.ndarray:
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


def round_controls(u: np.ndarray, edges: np.ndarray, options: OnOffOptions = DEFAULT_OPTIONS):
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

    signs, e = pieces(u, edges, options.full_tol, fractional)
    return _merge(signs, e, options.min_arc * float(edges[-1]))


def pieces(u, edges, tol: float, fractional) -> tuple[list[int], list[float]]:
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
    return join_pieces(pieces, edges)


def dense_grid(flow, signs, dur, n_sub, n_steps, x0, starts):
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


def join_pieces(pieces, edges) -> tuple[list[int], list[float]]:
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
