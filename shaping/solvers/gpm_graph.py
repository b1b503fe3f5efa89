"""The GPM's CasADi graph: the collocation rows, the limit, the boundary rows and the objective of
one mesh (``build``), and a guess packed into the scaled decision vector with its bounds (``pack``).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from ..core.backend import CASADI
from ..core.constants import DAY
from ..core.frames import cartesian_to_cylindrical, cylindrical_vector_to_cartesian
from ..core.kepler import wrap_pi
from ..shapes.boundary import add_excess, arrival_cylindrical
from ..shapes.shape import ShapedStates
from . import graph_cache
from .gpm_collocation import lagrange_interpolate
from .gpm_objectives import sun_distance
from .gpm_options import Guess
from .status import ipopt_options


def build(problem, u_ref: float) -> None:
    problem.u_ref = u_ref  # the objective's rows read it
    N, K, ns = problem.options.nodes, problem.K, problem.ns
    mesh = problem.mesh
    Xv = [ca.SX.sym(f"X{k}", N + 1, ns) for k in range(K)]
    Uv = [ca.SX.sym(f"U{k}", N, 3) for k in range(K)]
    Sv = [ca.SX.sym(f"S{k}", N) for k in range(K)]
    if problem.phases is None:
        Ts = ca.SX.sym("Ts")
        T = Ts * problem.T_ref
    else:  # one duration per phase; T is their sum
        Ts = [ca.SX.sym(f"D{p}") for p in range(len(problem.phases))]
        T = ca.sum1(ca.vertcat(*Ts)) * problem.T_ref
    dts = ca.SX.sym("dt0")
    turns = ca.SX.sym("turns")
    dep = departure(problem, dts)
    arr = arrival_cylindrical(problem.boundary.kind, problem.boundary.target, turns, T + dts, CASADI)
    D = ca.DM(mesh.D)
    w = ca.DM(mesh.w)
    if problem.transfer.power is not None:
        law_u, law_x = (ca.DM(m) for m in law_matrices(mesh, N))
    g, lbg, ubg = [], [], []
    comp_rows = []

    def eq(expr):
        g.append(ca.vec(expr))
        n = g[-1].shape[0]
        lbg.append(np.zeros(n))
        ubg.append(np.zeros(n))

    def end_rows(state, body, end):
        """The spacecraft's ``state`` (a 1 x 6 row) at ``end`` against the body's: equal, or
        with the end's hyperbolic excess (fixed: added to the body's velocity; bounded: the
        positions equal and |v - v_body| within the bound, a row in units of the bound)."""
        ex = problem.transfer.excess(end)
        if ex is None:
            eq(state.T - ca.vertcat(*body))
        elif not ex.free:
            eq(state.T - ca.vertcat(*add_excess(body, [c / problem.units.V for c in ex.vector], CASADI)))
        else:
            eq(state[0, :3].T - ca.vertcat(*body[:3]))
            d = [state[0, 3 + i] - body[3 + i] for i in range(3)]
            vmax = ex.max_speed / problem.units.V
            g.append((d[0] * d[0] + (body[0] * d[1]) ** 2 + d[2] * d[2]) / vmax**2)
            lbg.append(np.array([-np.inf]))
            ubg.append(np.array([1.0]))

    end_rows(Xv[0][0, :6], dep, "departure")
    for row in problem.objective.initial_rows(Xv[0]):
        eq(row)
    obj = 0
    edges = problem.edges(T)
    h_uniform = T / K  # one expression for every segment of a uniform mesh
    for k in range(K):
        if problem.phases is not None:
            p = problem.segment_phase[k]
            h = Ts[p] * problem.T_ref / problem.phases[p].segments
        else:
            h = h_uniform if problem.uniform else edges[k + 1] - edges[k]
        X, U, S = Xv[k], Uv[k] * u_ref, Sv[k] * u_ref
        DX = ca.mtimes(D, X)
        q, qd, qdd = X[1:, 0:3], X[1:, 3:6], DX[:, 3:6] * (2.0 / h)
        eq(DX[:, 0:3] - h / 2 * qd)
        st = ShapedStates(problem.dynamics.coordinates, [q[:, 0], qd[:, 0], qdd[:, 0], q[:, 1], qd[:, 1], qdd[:, 1],
                                                      q[:, 2], qd[:, 2], qdd[:, 2]])
        need = ca.horzcat(*problem.dynamics.control(st, 1.0, CASADI))
        eq(h / 2 * (need - problem.objective.acceleration(U, X)))
        for row in problem.objective.segment_rows(DX, S, h, problem, X):
            eq(row)
        if problem.transfer.power is not None:  # s <= the thrust the array gives at each point
            top = 0.0 if math.isfinite(problem.u_limit) else np.inf
            g.append(Sv[k] - problem.objective.power_limit(problem, sun_distance(problem, X[1:, :])) / u_ref)
            lbg.append(np.full(N, -np.inf))
            ubg.append(np.full(N, top))
            # and the control's interpolant within the law between the LG points (the flight flies
            # the interpolant: a bang-bang switch inside a segment would otherwise overshoot)
            Ud = ca.mtimes(law_u, Uv[k])
            lim = problem.objective.power_limit(problem, sun_distance(problem, ca.mtimes(law_x, X))) / u_ref
            g.append(ca.sum2(Ud * Ud) - lim * lim)
            lbg.append(np.full(law_u.shape[0], -np.inf))
            ubg.append(np.full(law_u.shape[0], top))
        end = X[0, :] + ca.mtimes(w.T, DX)
        if k + 1 < K:
            eq(Xv[k + 1][0, :] - end)
        else:
            end_rows(end[:6], arr, "arrival")
            final = end
        g.append(ca.sqrt(ca.sum2(Uv[k] * Uv[k]) + problem.eps**2) - Sv[k])
        lbg.append(np.full(N, -np.inf))
        ubg.append(np.zeros(N))
        if problem.options.bound == "components":  # inertial components within +-limit (rows)
            g.append(ca.vec(ca.horzcat(*cylindrical_vector_to_cartesian(q[:, 1], *(Uv[k][:, i] for i in range(3)),
                                                                         CASADI))))
            bound = 1.0 if math.isfinite(problem.u_limit) else np.inf  # units of u_ref = the limit
            comp_rows.append((sum(gi.shape[0] for gi in g[:-1]), 3 * N))
            lbg.append(np.full(3 * N, -bound))
            ubg.append(np.full(3 * N, bound))
        if not problem.coasting[k]:
            obj = obj + h / 2 * ca.dot(w, S)
    if problem.phases is not None:  # the durations add up to a time of flight within its bounds
        lo, hi = problem.transfer.tof_bounds
        g.append(ca.sum1(ca.vertcat(*Ts)))
        lbg.append(np.array([lo / problem.T_ref]))
        ubg.append(np.array([hi / problem.T_ref]))
    f = problem.objective.cost(obj, final)
    wvars = problem.layout.variables(Xv, Uv, Sv, Ts, dts)
    problem.built = {
        "solver": graph_cache.nlpsol("gpm", {"x": wvars, "p": turns, "f": f, "g": ca.vertcat(*g)},
                                     ipopt_options(problem.options.tol, problem.options.max_iter)),
        "lbg": np.concatenate(lbg), "ubg": np.concatenate(ubg), "component_rows": comp_rows,
    }
    problem.u_ref = u_ref


#: A power-limited thruster's law is also enforced on the control's interpolant at this many
#: evenly spaced points per LG point of a segment (ends included).
LAW_POINTS_PER_NODE = 3


def law_matrices(mesh, N: int) -> tuple[np.ndarray, np.ndarray]:
    """Lagrange interpolation matrices from a segment's LG controls and from its state points to
    ``LAW_POINTS_PER_NODE * N`` evenly spaced points of the segment."""
    tau = np.linspace(-1.0, 1.0, LAW_POINTS_PER_NODE * N)
    return (lagrange_interpolate(mesh.tau, np.eye(N), tau),
            lagrange_interpolate(mesh.state_points, np.eye(N + 1), tau))


def pack(problem, guess: Guess, u_ref: float, limit: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    N, K, ns = problem.options.nodes, problem.K, problem.ns
    Xs = [np.asarray(x, float).reshape(N + 1, ns) for x in guess.X]
    Us = [np.asarray(u, float).reshape(N, 3) / u_ref for u in guess.U]
    Ss = [np.sqrt(np.sum(u * u, axis=1) + problem.eps**2) for u in Us]
    if math.isfinite(limit):
        Ss = [np.minimum(s, limit / u_ref) for s in Ss]
    lay = problem.layout
    scaled = [d / problem.T_ref for d in problem.durations_of(guess.T, guess.durations)]
    w0 = lay.pack(Xs, Us, Ss, scaled if problem.phases is not None else scaled[0], 0.0)
    n = w0.size
    lbx, ubx = np.full(n, -np.inf), np.full(n, np.inf)
    for k in range(K):  # radius off the axis; mass positive
        start = lay.x_start(k)
        lbx[start:start + N + 1] = problem.R_MIN
        problem.objective.lower_bounds(lbx, start, N)
    # Slack bound at eps / 2: never active at a feasible point (the cone gives s >= eps),
    # but it keeps IPOPT's barrier on s; a bound at 0 let IPOPT stall with s = 0 < eps on
    # Earth-1989ML, and no bound at all stalls every case.
    off = lay.s_start
    lbx[off:off + K * N] = 0.5 * problem.eps
    if math.isfinite(limit) and problem.options.bound == "magnitude":
        ubx[off:off + K * N] = limit / u_ref
    lo, hi = problem.transfer.tof_bounds
    if problem.phases is None:
        lbx[-2], ubx[-2] = lo / problem.T_ref, hi / problem.T_ref
    else:  # each phase at least 1e-4 of the reference time; their sum is a constraint row
        lbx[lay.durations], ubx[lay.durations] = 1e-4, hi / problem.T_ref
        u0 = K * lay.x_size
        for k in np.flatnonzero(problem.coasting):  # a coast arc: zero control, the slack at eps
            lbx[u0 + k * N * 3:u0 + (k + 1) * N * 3] = ubx[u0 + k * N * 3:u0 + (k + 1) * N * 3] = 0.0
            lbx[off + k * N:off + (k + 1) * N] = ubx[off + k * N:off + (k + 1) * N] = problem.eps
            w0[u0 + k * N * 3:u0 + (k + 1) * N * 3] = 0.0
            w0[off + k * N:off + (k + 1) * N] = problem.eps
    win = problem.options.departure_window_days
    t_unit = problem.units.TIME
    lbx[-1], ubx[-1] = (0.0, 0.0) if win is None else (win[0] * DAY / t_unit, win[1] * DAY / t_unit)
    return w0, lbx, ubx


def departure(problem, dts):
    """Cylindrical departure state (CasADi) at the departure offset ``dts`` (TU), theta kept
    continuous with the fixed-date departure azimuth."""
    jd = problem.transfer.departure_jd + dts * (problem.units.TIME / DAY)
    cyl = list(cartesian_to_cylindrical(*problem.transfer.departure.state(jd, CASADI), CASADI))
    th0 = problem.boundary.departure[1]
    cyl[1] = th0 + wrap_pi(cyl[1] - th0, CASADI)
    return cyl
