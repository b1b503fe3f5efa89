"""The shaping NLP's CasADi graph, built once per shape, kind, options and model and kept for the
process (``GRAPHS``): the expressions of the inverse dynamics at the nodes, the solver, the
limit check's own solver, the compiled library when the graph cache has one.
"""

from __future__ import annotations

import functools
from functools import reduce
from pathlib import Path

import casadi as ca
import numpy as np

from ..core import budget
from ..core.backend import CASADI
from ..core.constants import AU, R_MIN
from ..core.nodes import lgl_nodes
from ..shapes.boundary import add_excess, arrival_cylindrical, conditions
from ..shapes.shape import ShapeModel
from . import graph_cache
from .status import ipopt_options

GRAPHS: dict = {}


def graph_for(key: tuple, shape: ShapeModel, kind: str, weights: np.ndarray, options, dynamics,
              excess: tuple = (), power=None) -> Graph:
    """The process's graph for ``key`` (the shape, kind, options, model, excess layout and
    power limit it is built from), built on first use."""
    if key not in GRAPHS:
        GRAPHS[key] = Graph(shape, kind, weights, options, dynamics, excess, power)
    return GRAPHS[key]


def refresh_compiled() -> int:
    """Load the compiled libraries that have appeared for this process's graphs since they were
    built (a sweep compiles its graphs in the background while its tasks run); returns how many
    graphs switched."""
    return sum(g.refresh() for g in GRAPHS.values())


class Graph:
    """The CasADi graph and IPOPT solver of one shape model and arrival kind, built once per
    process and shared by every problem of that shape (the problem enters as parameters).

    NLP variables ``[xs, y, sigma]``: scaled decision vector, the arrival cylindrical state as
    auxiliary variables (tied to the ephemeris by six equalities, so the Kepler solve in T stays
    out of the per-node expressions and the Hessian stays small) and the slacks.

    With ``options.graph == "mx"`` the NLP is an MX graph: the per-node states are matrix
    products (basis matrices times coefficients) and the inverse dynamics elementwise vector
    operations, so the graph has a few hundred nodes whatever the node count and ``nlpsol``
    builds it in about 0.05 s; in SX (the default) the Hessian of the Lagrangian alone has
    472,000 scalar nodes for Earth-Mars and takes 0.5 s to build (docs/conventions.md, "The
    shaping NLP"). :attr:`eval_fn`, called per evaluation by the problems and the
    environments, is an SX function either way (CasADi's scalar virtual machine evaluates it
    fastest), so evaluations do not depend on the choice.
    """

    def __init__(self, shape: ShapeModel, kind: str, weights: np.ndarray, options,
                 dynamics, excess: tuple = (), power=None) -> None:
        self.kind = kind
        self._shape, self._weights, self._dynamics, self._excess = shape, weights, dynamics, excess
        n_q = 12 if kind == "orbit" else 6
        eval_ex = expressions(ca.SX, shape, kind, weights, n_q, dynamics, excess)
        xs, P = eval_ex["xs"], eval_ex["P"]
        self.eval_fn = ca.Function("shaping_eval", [xs, P], [*eval_ex["accel"], eval_ex["r"], eval_ex["delta_v"]])

        ex = eval_ex if options.graph == "sx" else expressions(ca.MX, shape, kind, weights, n_q, dynamics, excess)
        xs, y, sig, P = ex["xs"], ex["y"], ex["sig"], ex["P"]
        a_ref, a_max = P[-2], P[-1]
        a2 = squares(ex["accel_y"])
        s = sig * a_ref
        # r >= R_MIN at the nodes keeps IPOPT's trial points out of the singular r <= 0 region of
        # the inverse dynamics; the rows are linear in (xs, y), so nothing enters the Hessian.
        # A Bezier radius stays within the range of its control points, which IPOPT keeps far
        # from zero in every case we have, and the rows (or bounds) perturb its barrier path at a
        # cost of 30-200 % more iterations (docs/conventions.md), so hull-bounded families skip it;
        # a non-physical end point is still caught (status 5) and triggers the fallback starts.
        g = [y - ca.vertcat(*ex["arrival"]) / ex["y_scale"], (a2 - s * s) / a_ref**2]
        self.guard_rows = not shape.families[0].hull_bounded or options.radius_floor is not None
        if self.guard_rows:
            g.append(ex["r_y"])
        # a model whose control direction is constrained (tangential thrust) has residuals at the
        # nodes: equality rows, or (``residual_objective``: Taheri's over-determined system, fewer
        # free coefficients than nodes) the objective, their sum of squares
        res = ca.vertcat(*ex["residual_y"]) if ex["residual_y"] else None
        least_squares = res is not None and dynamics.residual_objective
        self.residual_rows = res is not None and not least_squares
        if self.residual_rows:
            g.append(res)
        if options.limit_nodes:
            dense = ShapeModel(shape.families, lgl_nodes(options.limit_nodes)[0], shape.coordinates)
            st_dense, acc_dense = ex["accel_at"](dense)
            if power is None:
                g.append(squares(acc_dense) / a_max**2 - 1.0)
            else:  # |a|^2 <= a_lim(R)^2 in units of the peak limit
                lim = power_limit(power, st_dense, dynamics)
                g.append((squares(acc_dense) - lim * lim) / a_max**2)
        # a bounded hyperbolic excess: |v / scale|^2 <= (v_max / scale)^2, one row per such end
        self.excess_rows = len(ex["excess_rows"])
        if self.excess_rows:
            g.append(ca.vertcat(*ex["excess_rows"]))
        # a power-limited thruster: s_k <= a_lim(R_k), the acceleration the array and thruster
        # give at the node's distance from the Sun at the initial mass (units of a_ref)
        self.power_rows = power is not None
        if self.power_rows:
            g.append(sig - power_limit(power, ex["states_y"], dynamics) / a_ref)
        self.sizes = [int(gi.shape[0]) for gi in g]
        self.dense_rows = bool(options.limit_nodes)
        objective = ca.sumsqr(res) if least_squares else ex["T"] * ca.dot(ca.DM(weights), s)
        nlp = {"x": ca.vertcat(xs, y, sig), "p": P, "f": objective, "g": ca.vertcat(*g)}
        self.nlp = nlp
        self._solver_options = ipopt_options(options.tol, options.max_iter, options.ipopt)
        # the NLP's own solver: its iteration callback sees the iterate (SolverOptions.screen)
        self._main_options = {**self._solver_options,
                              "iteration_callback": budget.watcher(int(nlp["x"].shape[0]))}
        self.solver, self._key, self.compiled = graph_cache.solver("shaping", nlp, self._main_options)

    @functools.cached_property
    def bound_solver(self) -> ca.Function:
        """IPOPT on the limit check's problem (:meth:`ShapingProblem.limit_bound`): minimise the
        mean square of |a| / a_ref over the nodes, variables ``[xs, y]``, rows: the arrival tie,
        the radius guard and the model's residual equalities as in the NLP (a least-squares
        model's residuals are left out: fewer conditions only lower the minimum, so the bound
        stays valid). An MX graph (a few dozen iterations: its build, 0.2 s, is what counts),
        built on first use."""
        ex = self._bound_ex
        nlp = {"x": ca.vertcat(ex["xs"], ex["y"]), "p": ex["P"], "f": ex["f"], "g": ca.vertcat(*ex["g"])}
        return graph_cache.solver("shaping_bound", nlp, self._solver_options)[0]

    def bound_rows(self, r_floor: float) -> tuple[np.ndarray, np.ndarray]:
        """Row bounds of :attr:`bound_solver`'s problem (copies)."""
        sizes = [int(g.shape[0]) for g in self._bound_ex["g"]]
        lbg, ubg = np.zeros(sum(sizes)), np.zeros(sum(sizes))
        if self.guard_rows:
            lbg[6:6 + sizes[1]], ubg[6:6 + sizes[1]] = r_floor, np.inf
        return lbg, ubg

    @functools.cached_property
    def _bound_ex(self) -> dict:
        ex = expressions(ca.MX, self._shape, self.kind, self._weights, 12 if self.kind == "orbit" else 6,
                          self._dynamics, self._excess)
        a_ref = ex["P"][-2]
        f = ca.dot(ca.DM(self._weights), squares(ex["accel_y"])) / (float(np.sum(self._weights)) * a_ref**2)
        g = [ex["y"] - ca.vertcat(*ex["arrival"]) / ex["y_scale"]]
        if self.guard_rows:
            g.append(ex["r_y"])
        if self.residual_rows:
            g.append(ca.vertcat(*ex["residual_y"]))
        return {**ex, "f": f, "g": g}

    @property
    def library(self) -> Path:
        """Where this graph's compiled solver is kept in the current cache folder (the key is
        computed once, on the first call when the graph was built with the cache off)."""
        if self._key is None:
            self._key = graph_cache.graph_key(self.nlp)
        return graph_cache.library("shaping", self._key)

    def refresh(self) -> bool:
        """Switch to the compiled library of this graph if one has appeared since the build
        (the same operations in the same order: results do not change); True if it did."""
        if self.compiled or graph_cache.mode() == "off":
            return False
        loaded = graph_cache.load("shaping", self.library, self._main_options)
        if loaded is None:
            return False
        self.solver, self.compiled = loaded, True
        return True

    def constraint_bounds(self, limited: bool, r_floor: float = R_MIN,
                          excess_bounds=()) -> tuple[np.ndarray, np.ndarray]:
        n = sum(self.sizes)
        lbg = np.full(n, -np.inf)
        ubg = np.zeros(n)
        lbg[:6] = 0.0
        sizes = iter(self.sizes[2:])
        start = 6 + self.sizes[1]
        if self.guard_rows:
            k = next(sizes)
            lbg[start:start + k] = r_floor
            ubg[start:start + k] = np.inf
            start += k
        if self.residual_rows:
            k = next(sizes)
            lbg[start:start + k] = 0.0
            start += k
        if self.dense_rows:
            k = next(sizes)
            if not limited:
                ubg[start:start + k] = np.inf
            start += k
        if self.excess_rows:
            k = next(sizes)
            ubg[start:start + k] = np.asarray(excess_bounds, dtype=float)
            start += k
        if self.power_rows and not limited:
            ubg[start:start + next(sizes)] = np.inf
        return lbg, ubg


def power_limit(power, st, dynamics):
    """The acceleration (canonical) a power-limited thruster gives at the shaped points ``st``
    (:class:`shaping.core.power.PowerLimit`, its distance R = sqrt(r^2 + z^2) in AU)."""
    u = dynamics.units
    R = ca.sqrt(st.r * st.r + st.z * st.z) * (u.L / AU)
    return power.accel(R, CASADI) / u.A


def squares(components):
    """``c_1 * c_1 + c_2 * c_2 + ...`` left to right (the order the graphs were built with)."""
    return reduce(lambda s, c: s + c * c, components[1:], components[0] * components[0])


def expressions(sym, shape: ShapeModel, kind: str, weights: np.ndarray, n_q: int, dynamics,
                excess: tuple = ()) -> dict:
    """The shaping NLP's symbols and expressions in ``sym`` (``ca.SX`` or ``ca.MX``): one
    definition for the evaluation function and the solver's graph. ``excess`` is
    :meth:`ShapingProblem.excess_key` (the ends with a hyperbolic excess and which are bounded)."""
    ends, bounded = excess if excess else ((), ())
    n_c = shape.n_free
    n_x, m = n_c + 3 * len(ends) + 1, shape.nodes.size
    xs = sym.sym("xs", n_x)
    y = sym.sym("y", 6)
    sig = sym.sym("sigma", m)
    P = sym.sym("p", 6 + n_q + 1 + n_x + 6 + 2)
    dep, q = P[:6], P[6:6 + n_q]
    turns = P[6 + n_q]
    scale = P[7 + n_q:7 + n_q + n_x]
    y_scale = P[7 + n_q + n_x:13 + n_q + n_x]
    x = xs * scale
    y_phys = y * y_scale
    T = x[-1]
    arrival = arrival_cylindrical(kind, q, turns, T, CASADI)

    v = [x[n_c + 3 * k:n_c + 3 * k + 3] for k in range(len(ends))]

    def accel(arr, model):
        d, a = dep, arr
        for end, vk in zip(ends, v, strict=True):
            if end == "departure":
                d = add_excess(d, vk, CASADI)
            else:
                a = add_excess(a, vk, CASADI)
        st = model.states(conditions(dynamics, d, a, T), x[:n_c], ops=CASADI)
        return st, dynamics.control(st, T, CASADI)

    vs = [xs[n_c + 3 * k:n_c + 3 * k + 3] for k in range(len(ends))]
    excess_rows = [ca.sumsqr(vk) for vk, b in zip(vs, bounded, strict=True) if b]

    st, acc = accel(arrival, shape)
    sty, acc_y = accel([y_phys[k] for k in range(6)], shape)
    return {"xs": xs, "y": y, "sig": sig, "P": P, "T": T, "y_scale": y_scale, "arrival": arrival,
            "accel": acc, "r": dynamics.radius(st), "delta_v": T * ca.dot(ca.DM(weights), ca.sqrt(squares(acc))),
            "accel_y": acc_y, "r_y": dynamics.radius(sty), "excess_rows": excess_rows, "states_y": sty,
            "residual_y": tuple(dynamics.residuals(sty, T, CASADI)),
            "accel_at": lambda model: accel([y_phys[k] for k in range(6)], model)}
