"""The shaping NLP of many transfers solved at once: a primal-dual interior-point method over
arrays of problems (:func:`solve_batch`).

The problem is the one :class:`shaping.solvers.nlp.ShapingProblem` hands IPOPT, at a fixed time
of flight: the free coefficients ``xs`` (scaled as the problem scales them) and the slacks
``sigma`` (|a| / a_ref at the nodes), minimise ``T a_ref sum_k w_k sigma_k`` subject to
``|a_k|^2 / a_ref^2 - sigma_k^2 <= 0`` and ``0 <= sigma_k <= 1`` (the limit). The auxiliary
arrival variables of the IPOPT graph are not needed: at a fixed time the arrival is a number.

Structure, not a sparse solver per point: the thrust at node k depends on the shaped states at
that node only, ``u_k = G_k b + H_k X`` (value and two tau-derivatives of each coordinate, the
shape model's own blocks), so the derivatives are the dynamics' own (``transfer.dynamics.control``
written once, differentiated by CasADi at one node, evaluated over every node of every problem
at once) chained with the shape's matrices. The Newton system is condensed onto the free
coefficients (the slacks, the constraint slacks and the bound multipliers eliminated: they are
diagonal), one dense ``n x n`` system per problem, solved for every problem at once
(``numpy.linalg``). Each problem keeps its own barrier parameter, step, merit and status;
finished problems drop out of the arrays. Whether a condensed matrix is positive definite is
LAPACK's Cholesky of that matrix, so a problem takes the same steps alone as in any batch (up
to rounding). The line search is IPOPT's filter search with its second-order correction of a
rejected full step (the constraints' curvature at an active limit, where plain backtracking
stalls); the trial steps after the first are evaluated several at a time.

A shape whose radius may leave its coefficients' range (a Fourier series) carries radius rows
``r_k >= r_floor`` at the nodes in IPOPT's problem; the batch solves without them and keeps a
point only where every node's radius meets the floor (the rows are then inactive, and a point
that is optimal without them is optimal with them); a point below it is returned unsuccessful
and its message says so, for IPOPT to solve with the rows.

A point the method does not converge is left to IPOPT by the caller (:func:`solve_batch` returns
its status); the outcome of every point is judged by the same :func:`shaping.solvers.nlp_outcome.outcome`
as a single solve, so results have the same fields and status meanings.
"""

from __future__ import annotations

import functools
import math
import time

import casadi as ca
import numpy as np
from scipy.linalg.lapack import dpotrf

try:  # numpy's stacked Cholesky (the gufunc behind np.linalg.cholesky): a failed matrix gives NaN
    from numpy.linalg._umath_linalg import cholesky_lo as _cholesky
except ImportError:  # pragma: no cover - another numpy's layout
    _cholesky = None

from ..core.backend import CASADI, NUMPY
from ..shapes.boundary import arrival_cylindrical, conditions
from ..shapes.shape import ShapedStates, ShapeModel
from . import graph_cache
from .batch_settings import (
    ACCEPTABLE_ITER,
    ACCEPTABLE_TOL,
    ARMIJO,
    BACKTRACKS,
    BOUND_PUSH,
    FILTER,
    FILTER_RESETS,
    GAMMA_PH,
    GAMMA_TH,
    KAPPA_EPS,
    KAPPA_MU,
    KKT_ITERS,
    KKT_RED,
    MONOTONE_FACTOR,
    MU_ADAPTIVE,
    MU_INIT,
    S_MAX,
    S_PHI,
    S_THETA,
    SOC,
    TAU_MIN,
    THETA_MU,
)
from .nlp_outcome import DENSE_POINTS, outcome
from .status import TEXT as STATUS
from .status import Status

#: Nodes per call of the compiled node function.
CHUNK = 256
#: Trial steps of the line search evaluated together after the first; a problem that needs
#: more has every remaining one evaluated at once (the same step is taken: the longest acceptable).
LS_BLOCK = 6
#: Problems per block of the dense check.
CHECK_BLOCK = 64


#: An unconverged batch point this close to the limit (peak / a_max) is worth IPOPT's solve:
#: where the batch's line search stalls near an optimum, IPOPT's restoration phase finishes it.
RETRY_RATIO = 1.02


def promising(res) -> bool:
    """Whether an unconverged batch point is worth IPOPT's solve: physical and within
    :data:`RETRY_RATIO` x a_max (the sweeps' finish, the oracle's, the revolution search's screen)."""
    ratio = res.get("max_accel_ratio")
    return math.isfinite(res.delta_v) and (ratio is None or ratio <= RETRY_RATIO)


def supported(problem) -> str | None:
    """Why ``problem`` is not one the batch solves (None: it is): a
    limit, a model with the thrust free in direction, no extra limit points, no hyperbolic
    excess, a constant limit (the radius rows are checked after the solve: the module's
    docstring)."""
    if problem.a_max is None:
        return "no thrust limit"
    if problem.dynamics.residual_objective or problem.graph.residual_rows:
        return "the model constrains the thrust's direction"
    if problem.options.limit_nodes:
        return "limit_nodes is set"
    if problem.n_v:
        return "a hyperbolic excess at an end"
    if problem.transfer.power is not None:
        return "a power-limited thruster (the limit varies with distance)"
    return None


def _node_expressions(dynamics, coordinates: tuple[str, ...]):
    """|a|^2 at one node from its shaped states ``u`` (value, first and second tau-derivative per
    coordinate) and T, with its gradient and Hessian in ``u``: the model's own ``control``."""
    nu = 3 * len(coordinates)
    u = ca.SX.sym("u", nu)
    T = ca.SX.sym("T")
    st = ShapedStates(coordinates, [u[i] for i in range(nu)])
    a = dynamics.control(st, T, CASADI)
    psi = sum(c * c for c in a[1:]) + a[0] * a[0]
    H, g = ca.hessian(psi, u)
    return u, T, psi, g, H


@functools.lru_cache(maxsize=32)
def _node_function(dynamics, coordinates: tuple[str, ...], free_T: bool = False) -> ca.Function:
    """The node function: psi, its gradient (dense) and the Hessian's entries that are not
    structurally zero (in the order of :func:`_hessian_pattern`); with ``free_T`` also psi's
    derivative in T, the T-column of its Hessian in ``u`` and its second derivative in T."""
    u, T, psi, g, H = _node_expressions(dynamics, coordinates)
    out = [psi, ca.densify(g), ca.vertcat(*H.nonzeros())]
    if free_T:
        g_T = ca.gradient(psi, T)
        out += [g_T, ca.densify(ca.jacobian(g, T)), ca.densify(ca.jacobian(g_T, T))]
    return ca.Function("node_psi_t" if free_T else "node_psi", [u, T], out)


@functools.lru_cache(maxsize=32)
def _conditions_function(dynamics, kind: str, order: int = 2) -> ca.Function:
    """A problem's boundary conditions (n_coord * 4, as :meth:`BoundaryModel.tau_conditions`
    orders them) and their first two derivatives in T, from its parameters ``[departure (6),
    target, turns]`` (:meth:`ShapingProblem.parameters`' first entries) and T: the boundary
    model's own :func:`arrival_cylindrical` and :func:`conditions` (``order`` 0: the conditions
    alone)."""
    n_q = 12 if kind == "orbit" else 6
    P = ca.SX.sym("p", 7 + n_q)
    T = ca.SX.sym("T")
    arrival = arrival_cylindrical(kind, P[6:6 + n_q], P[6 + n_q], T, CASADI)
    c = ca.vertcat(*(v for row in conditions(dynamics, [P[k] for k in range(6)], arrival, T) for v in row))
    dc = ca.jacobian(c, T)
    outs = (c, dc, ca.jacobian(dc, T))[:order + 1]
    return ca.Function(f"tau_conditions_{order}", [P, T], [ca.densify(v) for v in outs])


#: Problems per call of the compiled conditions' function (a few: a batch of one pays for all).
COND_CHUNK = 8


@functools.lru_cache(maxsize=32)
def _compiled_conditions(dynamics, kind: str, order: int = 2):
    """:func:`_conditions_function` over many problems at once (:class:`_Nodes`)."""
    fn = _conditions_function(dynamics, kind, order)
    return _Nodes(fn, fn.size1_in(0), COND_CHUNK)


@functools.lru_cache(maxsize=16)
def _hessian_pattern(dynamics, coordinates: tuple[str, ...]) -> tuple[np.ndarray, np.ndarray]:
    """The rows and columns of the node Hessian's entries that are not structurally zero, in
    the order the node function returns them."""
    *_, H = _node_expressions(dynamics, coordinates)
    rows, cols = H.sparsity().get_triplet()
    return np.asarray(rows, dtype=int), np.asarray(cols, dtype=int)


class _Nodes:
    """The node function over many nodes at once: CasADi's ``map`` of it compiled to C and called
    on numpy's memory (no copies), in chunks of :data:`CHUNK` nodes; without a compiler,
    CasADi's own evaluation."""

    def __init__(self, fn: ca.Function, nu: int, chunk: int = CHUNK) -> None:
        self.nu, self.chunk = nu, chunk
        self.sizes = [fn.size1_out(i) for i in range(fn.n_out())]
        self.mapped = fn.map(chunk, "serial")
        self._c = None
        ins = self.mapped.mx_in()
        name = f"batch_{fn.name()}"
        lib = graph_cache.compiled_function(ca.Function(name, ins, self.mapped.call(ins)))
        if lib is not None:
            import ctypes

            dll = ctypes.CDLL(str(lib))
            f = getattr(dll, name)
            work = getattr(dll, f"{name}_work")
            n = [ctypes.c_longlong() for _ in range(4)]
            work(*(ctypes.byref(v) for v in n))
            self._arg = (ctypes.c_void_p * max(2, n[0].value))()
            self._res = (ctypes.c_void_p * max(len(self.sizes), n[1].value))()
            self._iw = (ctypes.c_longlong * max(1, n[2].value))()
            self._w = (ctypes.c_double * max(1, n[3].value))()
            self._c, self._dll = f, dll

    def __call__(self, u: np.ndarray, T: np.ndarray):
        """The node function's outputs at the nodes ``u`` (N, nu) and times ``T`` (N,): psi
        (N,), its gradient (N, nu), the Hessian's entries (N, nnz) and (a free-T function) the
        T-derivatives (N,), (N, nu), (N,)."""
        N, nu = u.shape
        chunk = self.chunk
        n_chunks = -(-N // chunk)
        pad = n_chunks * chunk
        U = np.zeros((pad, nu))
        U[:N] = u
        U[N:, 0] = 1.0  # padding nodes: a harmless physical point
        Tp = np.ones(pad)
        Tp[:N] = T
        outs = [np.empty((pad, k)) for k in self.sizes]
        if self._c is not None:  # each chunk's blocks by their addresses in the C-ordered arrays
            arrays = (U, Tp, *outs)
            bases = [v.ctypes.data for v in arrays]
            strides = [chunk * v.strides[0] for v in arrays]
            arg, res, n_res = self._arg, self._res, len(outs)
            for c in range(n_chunks):
                arg[0], arg[1] = bases[0] + c * strides[0], bases[1] + c * strides[1]
                for i in range(n_res):
                    res[i] = bases[2 + i] + c * strides[2 + i]
                if self._c(arg, res, self._iw, self._w, 0):
                    raise RuntimeError("the compiled node function failed")
        else:
            for c in range(n_chunks):
                sl = slice(c * chunk, (c + 1) * chunk)
                got = self.mapped(U[sl].T, Tp[sl][None, :])
                for o, v in zip(outs, got, strict=True):
                    o[sl] = np.asarray(v).T
        return [o[:N, 0] if k == 1 else o[:N] for o, k in zip(outs, self.sizes, strict=True)]


@functools.lru_cache(maxsize=32)
def _compiled_nodes(dynamics, coordinates: tuple[str, ...], free_T: bool = False) -> _Nodes:
    return _Nodes(_node_function(dynamics, coordinates, free_T), 3 * len(coordinates))


class _Maps:
    """A shape model's maps at its nodes (or at the times ``tau``): ``u_k = U0_k + H_k X`` with
    ``H`` of shape (m, nu, n_free)."""

    def __init__(self, shape: ShapeModel, tau: np.ndarray | None = None) -> None:
        blocks = shape._blocks if tau is None else shape._grid(np.asarray(tau, dtype=float))
        m, n = (shape.nodes.size if tau is None else len(tau)), shape.n_free
        nc = len(shape.coordinates)
        self.m, self.n, self.nu = m, n, 3 * nc
        H = np.zeros((m, 3 * nc, n))
        self.G = []
        start = 0
        for q, blk in enumerate(blocks):
            size = shape.sizes[q]
            for d in range(3):
                H[:, 3 * q + d, start:start + size] = blk.H[d]
            self.G.append(np.stack(blk.G, axis=1))  # (m, 3, 4)
            start += size
        self.H = H
        self.Hflat = np.ascontiguousarray(H.reshape(m * 3 * nc, n))
        # the offsets' map of every coordinate's conditions at once: (n_coord * 4, m * nu)
        Gall = np.zeros((nc, 4, m, nc, 3))
        for q, G in enumerate(self.G):
            Gall[q, :, :, q, :] = G.transpose(2, 0, 1)
        self.Gall = Gall.reshape(nc * 4, m * 3 * nc)
        self.cols = [slice(int(a), int(b)) for a, b in zip(np.cumsum([0, *shape.sizes[:-1]]), np.cumsum(shape.sizes),
                                                              strict=True)]

    def pairs(self, pattern: tuple[np.ndarray, np.ndarray]) -> list[tuple]:
        """The blocks of the Hessian in X, one per pair of coordinates p <= q: the positions in
        ``pattern`` (the node Hessian's entries that are not structurally zero, as rows and
        columns) of the entries (i, j) with i a state of p and j of q, and the matrix ``N``
        (m * entries, n_p * n_q) of the products of the two coordinates' rows of ``H`` at each
        node, so that the block is one product of the batch's entries with N."""
        out = []
        nc = len(self.cols)
        for p in range(nc):
            for q in range(p, nc):
                pos = [k for k, (i, j) in enumerate(zip(*pattern, strict=True)) if i // 3 == p and j // 3 == q]
                if not pos:
                    continue
                hp, hq = self.H[:, :, self.cols[p]], self.H[:, :, self.cols[q]]
                N = np.stack([(hp[:, pattern[0][k], :, None] * hq[:, pattern[1][k], None, :]).reshape(self.m, -1)
                              for k in pos], axis=1)
                out.append((p, q, np.array(pos), np.ascontiguousarray(N.reshape(self.m * len(pos), -1))))
        return out

    def offsets(self, cond: np.ndarray) -> np.ndarray:
        """``U0`` (B, m, nu) from the conditions (B, n_coord, 4)."""
        B = cond.shape[0]
        return (cond.reshape(B, -1) @ self.Gall).reshape(B, self.m, self.nu)


@functools.lru_cache(maxsize=16)
def _maps(shape: ShapeModel, points: int | None = None) -> _Maps:
    """The maps at the nodes, or at ``points`` evenly spaced times (the dense check's grid)."""
    return _Maps(shape, None if points is None else np.linspace(0.0, 1.0, points))


@functools.lru_cache(maxsize=16)
def _evaluator(shape: ShapeModel, dynamics) -> _Evaluator:
    """The evaluator of a shape model and a model of motion, built once."""
    return _Evaluator(shape, dynamics)


class _Evaluator:
    """|a|^2 / a_ref^2 at every node of every problem, with derivatives in ``xs`` on request."""

    def __init__(self, shape: ShapeModel, dynamics) -> None:
        self.maps = _maps(shape)
        self.maps_shape = shape
        self.pairs = self.maps.pairs(_hessian_pattern(dynamics, tuple(shape.coordinates)))
        self.fn = _node_function(dynamics, tuple(shape.coordinates))
        self.dynamics = dynamics
        self.coordinates = tuple(shape.coordinates)
        self.nodes = _compiled_nodes(dynamics, self.coordinates)

    def values(self, U0, X, T, inv_a2):
        """psi (B, m) and whether each problem's shape is physical (r > 0, finite)."""
        u = U0 + (X @ self.maps.Hflat.T).reshape(U0.shape)
        nu = self.maps.nu
        st = ShapedStates(self.coordinates, [u[:, :, i] for i in range(nu)])
        with np.errstate(all="ignore"):
            a = self.dynamics.control(st, T[:, None], NUMPY)
            psi = sum(c * c for c in a) * inv_a2[:, None]
        ok = np.all(st.r > 0, axis=1) & np.all(np.isfinite(psi), axis=1)
        return psi, ok

    def checks(self, ps, cond, U0, X, T) -> list[tuple[dict, tuple | None]]:
        """Each problem's :meth:`ShapingProblem.evaluate` and :meth:`ShapingProblem.dense_check`
        at its point (``X`` its free coefficients): the same numbers, for every problem at once
        (the dense grid in blocks of :data:`CHECK_BLOCK` problems)."""
        from scipy.integrate import simpson

        B = X.shape[0]
        units = [p.units for p in ps]
        A = np.array([u.A for u in units])
        V = np.array([u.V for u in units])
        a_max = np.array([p.transfer.max_accel for p in ps], dtype=float)
        psi, _ = self.values(U0, X, T, np.ones(B))
        u = U0 + (X @ self.maps.Hflat.T).reshape(U0.shape)
        st = ShapedStates(self.coordinates, [u[:, :, i] for i in range(self.maps.nu)])
        r = np.asarray(self.dynamics.radius(st), dtype=float)
        with np.errstate(all="ignore"):
            a_c = np.sqrt(psi)
            a = a_c * A[:, None]
            physical = np.all(r > 0.0, axis=1) & np.all(np.isfinite(a), axis=1) & (T > 0)
            dv = T * (a_c @ np.asarray(ps[0].weights)) * V
            peak = a.max(axis=1)
        dense = _maps(self.maps_shape, DENSE_POINTS)
        tau = np.linspace(0.0, 1.0, DENSE_POINTS)
        d_peak, d_dv, d_r = (np.full(B, np.nan) for _ in range(3))
        for lo in range(0, B, CHECK_BLOCK):
            sl = slice(lo, min(B, lo + CHECK_BLOCK))
            ud = dense.offsets(cond[sl]) + (X[sl] @ dense.Hflat.T).reshape(-1, dense.m, dense.nu)
            sd = ShapedStates(self.coordinates, [ud[:, :, i] for i in range(dense.nu)])
            with np.errstate(all="ignore"):
                ad = np.sqrt(sum(c * c for c in self.dynamics.control(sd, T[sl, None], NUMPY)))
                d_peak[sl] = ad.max(axis=1) * A[sl]
                d_dv[sl] = simpson(ad, x=tau, axis=1) * T[sl] * V[sl]
                d_r[sl] = np.min(np.asarray(self.dynamics.radius(sd), dtype=float), axis=1)
        out = []
        for j, p in enumerate(ps):
            ok = bool(physical[j])
            pk = float(peak[j]) if ok else math.inf
            ev = {"accel": a[j], "delta_v": float(dv[j]) if ok else math.inf,
                  "tof_days": T[j] * p.units.TIME / 86400.0, "peak_accel": pk,
                  "max_accel_ratio": None if p.transfer.max_accel is None else pk / a_max[j],
                  "physical": ok, "r": r[j]}
            dn = None
            if ok:
                dn = (float(d_peak[j]), float(d_dv[j]), float(d_r[j]),
                      None if p.transfer.max_accel is None else float(d_peak[j]) / a_max[j])
            out.append((ev, dn))
        return out

    def hessian(self, A: np.ndarray) -> np.ndarray:
        """``sum_k H_k^T A_k H_k`` (b, n, n) for node matrices ``A_k`` of the node Hessian's
        pattern, given as their entries ``A`` (b, m, nnz) in the pattern's order: one product
        per pair of coordinates (:meth:`_Maps.pairs`)."""
        b, n, cols = A.shape[0], self.maps.n, self.maps.cols
        W = np.zeros((b, n, n))
        for p, q, pos, N in self.pairs:
            blk = (A[:, :, pos].reshape(b, -1) @ N).reshape(b, cols[p].stop - cols[p].start, -1)
            W[:, cols[p], cols[q]] = blk
            if p != q:
                W[:, cols[q], cols[p]] = blk.transpose(0, 2, 1)
        return W

    def radii(self, U0, X):
        """The shaped radius (B, m) at the nodes."""
        u = U0 + (X @ self.maps.Hflat.T).reshape(U0.shape)
        return ShapedStates(self.coordinates, [u[:, :, i] for i in range(self.maps.nu)]).r

    def derivatives(self, U0, X, T, inv_a2, free_T: bool = False):
        """psi (B, m) and its gradient (B, m, nu) in ``u``, and the Hessian's entries (B, m, nnz)
        of |a|^2 (not yet divided by a_ref^2: the caller folds that into the multipliers); with
        ``free_T`` also psi's T-derivative (B, m), and the T-column (B, m, nu) and T-entry
        (B, m) of |a|^2's Hessian (not divided either)."""
        B, m, nu = X.shape[0], self.maps.m, self.maps.nu
        u = U0 + (X @ self.maps.Hflat.T).reshape(U0.shape)
        nodes = _compiled_nodes(self.dynamics, self.coordinates, True) if free_T else self.nodes
        psi, g, H, *rest = nodes(u.reshape(B * m, nu), np.repeat(T, m))
        s = np.repeat(inv_a2, m)
        out = [(psi * s).reshape(B, m), (g * s[:, None]).reshape(B, m, nu), H.reshape(B, m, -1)]
        if free_T:
            g_T, H_uT, H_TT = rest
            out += [(g_T * s).reshape(B, m), H_uT.reshape(B, m, nu), H_TT.reshape(B, m)]
        return out

    def hessian_times(self, entries: np.ndarray, w: np.ndarray) -> np.ndarray:
        """``A_k w_k`` (b, m, nu) for the node Hessians ``A_k`` given as their entries (b, m, nnz)
        in the pattern's order and vectors ``w`` (b, m, nu): one product with the pattern's
        0/1 row matrix."""
        rows, cols = _hessian_pattern(self.dynamics, self.coordinates)
        R = self.__dict__.get("_rows")
        if R is None:
            R = self.__dict__["_rows"] = np.eye(self.maps.nu)[rows]  # (nnz, nu)
        return (entries * w[:, :, cols]) @ R


class _Times:
    """The batch's times of flight. Fixed: ``T`` (B,) and the offsets ``U0`` (B, m, nu) of the
    boundary conditions. Free (``params`` given): T is the NLP's last variable, scaled by the
    problems' scales, within ``lo``..``hi`` (scaled), and the offsets and their T-derivatives
    come from :func:`_conditions_function` at each point."""

    def __init__(self, maps: _Maps, T, U0=None, params=None, fn=None, lo=None, hi=None, fn0=None) -> None:
        self.maps, self.T, self.U0 = maps, T, U0
        self.free = params is not None
        self.params, self.fn, self.lo, self.hi = params, fn, lo, hi
        self.fn0 = fn if fn0 is None else fn0  # the conditions alone (the line search's trial points)

    def conditions(self, rows, T, order: int = 0):
        """The conditions (b, n_coord, 4) of problems ``rows`` at times ``T`` (b,) and (order
        1, 2) their T-derivatives."""
        fn = self.fn if order else self.fn0
        got = fn(self.params[rows], T)
        nc = len(self.maps.G)
        return [v.reshape(-1, nc, 4) for v in got[:order + 1]]

    def at(self, rows, Zp, order: int = 0):
        """The coefficients ``X`` (b, n), times ``T`` (b,) and offsets (b, m, nu) of problems
        ``rows`` at points ``Zp`` (unscaled variables); ``order`` 2 (free T) adds the offsets'
        first and second T-derivatives."""
        if not self.free:
            return Zp, self.T[rows], self.U0[rows], None, None
        n = self.maps.n
        X, T = Zp[:, :n], Zp[:, n]
        offs = [self.maps.offsets(c) for c in self.conditions(rows, T, order)]
        return (X, T, *offs, *([None] * (2 - order)))


def _newton(W, J, d_s, rhs_s, rho_c, r_x, sg, la, ta, delta_last, e=None):
    """The Newton step condensed onto the variables: the constraint rows eliminated (pivots
    -t/lam), then the slacks (pivots ``P = d_s + 4 sigma^2 lam / t``, positive for the right
    inertia); the condensed matrix must be positive definite, else the Hessian is regularised
    by ``delta`` (IPOPT's inertia correction, from a third of the last one). ``e`` (b, m): the
    objective's second derivatives in the last variable (a free T) and each slack, whose
    elimination adds a rank-one coupling to that variable's row and column. Returns ``dX,
    dlam, dsigma``, the problems without a step, the ``delta`` used and the condensed system
    (:func:`_step` solves it again for another right-hand side: the second-order correction)."""
    b, n = r_x.shape
    m = sg.shape[1]
    q = la / ta
    delta = np.zeros(b)
    K_all, P_all, dsr_all = np.zeros((b, n, n)), np.ones((b, m)), np.zeros((b, m))
    no_step = np.ones(b, dtype=bool)
    diag = np.arange(n)
    for _ in range(20):
        k = np.flatnonzero(no_step)
        pick = _rows(k, b)
        dsr = pick(d_s) + delta[k, None]
        sk, Jk, qk = pick(sg), pick(J), pick(q)
        P = dsr + 4.0 * sk ** 2 * qk
        K = np.matmul(Jk.transpose(0, 2, 1), Jk * (qk * dsr / P)[:, :, None])
        K += pick(W)
        if np.any(delta[k]):
            K[:, diag, diag] += delta[k, None]
        if e is not None:
            ek = pick(e)
            v = 2.0 * np.matmul((sk * qk * ek / P)[:, None, :], Jk)[:, 0, :]
            K[:, :, -1] += v
            K[:, -1, :] += v
            K[:, -1, -1] -= (ek * ek / P).sum(1)
        good = (P.min(1) > 0) & _positive_definite(K)
        if good.any():
            kk = k[good]
            K_all[kk], P_all[kk], dsr_all[kk] = K[good], P[good], dsr[good]
            no_step[kk] = False
        if not no_step.any():
            break
        delta = np.where(no_step, np.maximum(np.maximum(1e-4, delta_last / 3.0), 8.0 * delta), delta)
    system = (K_all, P_all, dsr_all, q, e)
    dX, dl, ds = _step(system, J, sg, rhs_s, rho_c, r_x, ~no_step)
    return dX, dl, ds, no_step, delta, system


def _step(system, J, sg, rhs_s, rho_c, r_x, rows):
    """``dX, dlam, dsigma`` of the condensed system of :func:`_newton` for the right-hand side
    ``rhs_s``, ``rho_c``, ``r_x``, at the problems ``rows`` (a mask; zero elsewhere)."""
    K, P, dsr, q, e = system
    b, n = r_x.shape
    m = sg.shape[1]
    dX, dl, ds = np.zeros((b, n)), np.zeros((b, m)), np.zeros((b, m))
    kk = np.flatnonzero(rows)
    if kk.size:
        pick = _rows(kk, b)
        Jk, qk, Pk, sk, rck, rsk = (pick(v) for v in (J, q, P, sg, rho_c, rhs_s))
        w_ = (qk / Pk) * (pick(dsr) * rck + 2.0 * sk * rsk)
        rhs = -pick(r_x) + np.matmul(w_[:, None, :], Jk)[:, 0, :]
        if e is not None:
            ek = pick(e)
            rhs[:, -1] -= (ek * (rsk - 2.0 * sk * qk * rck) / Pk).sum(1)
        dXk = np.linalg.solve(pick(K), rhs[:, :, None])[:, :, 0]
        JdX = np.matmul(Jk, dXk[:, :, None])[:, :, 0]
        num = rsk + 2.0 * sk * qk * (JdX - rck)
        if e is not None:
            num -= ek * dXk[:, -1:]
        dsk = num / Pk
        dX[kk], ds[kk] = dXk, dsk
        dl[kk] = qk * (JdX - 2.0 * sk * dsk - rck)
    return dX, dl, ds


def _rows(k: np.ndarray, b: int):
    """The rows ``k`` (sorted indices) of arrays of ``b`` rows: the arrays themselves where ``k``
    is every row (no copy), else their rows ``k``."""
    if k.size == b:
        return lambda v: v
    return lambda v: v[k]


def _max_step(v, dv, tau):
    """The largest step in (0, 1] that keeps ``v + alpha dv >= (1 - tau) v`` (fraction to the boundary)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(dv < 0, -tau * v / dv, np.inf)
    return np.minimum(1.0, r.min(1))


def _primal_step(t, sg, tau, dt, ds, time_bounds=None):
    """The largest primal step (fraction to the boundary) of the slacks ``t`` and ``sigma`` and,
    with ``time_bounds`` ``(T - lo, hi - T, dT)`` (a free time, scaled), of T."""
    out = [_max_step(t, dt, tau), _max_step(sg, ds, tau), _max_step(1.0 - sg, -ds, tau)]
    if time_bounds is not None:
        dlo, dhi, dT = time_bounds
        out += [_max_step(dlo[:, None], dT[:, None], tau), _max_step(dhi[:, None], -dT[:, None], tau)]
    return np.minimum.reduce(out)


def _barrier_rhs(mu, cs, la, sg, c, r_x, time_bounds=None):
    """The right-hand sides of the Newton system at barrier parameter ``mu`` (b,): the slacks'
    and the constraints' rows and the variables' (with ``time_bounds`` ``(T - lo, hi - T)``
    T's barrier added)."""
    r_n = r_x
    if time_bounds is not None:
        dlo, dhi = time_bounds
        r_n = r_x.copy()
        r_n[:, -1] += mu / dhi - mu / dlo
    m_ = mu[:, None]
    return -cs + 2.0 * la * sg + m_ / sg - m_ / (1.0 - sg), -c - m_ / la, r_n


def _average_complementarity(la, t, zl, zu, sg, time_bounds):
    """The average of the complementarity products (constraint slacks, the slacks' bounds and, with
    ``time_bounds`` ``(zTl, zTu, T - lo, hi - T)``, T's bounds) of each problem."""
    total = (la * t).sum(1) + (zl * sg).sum(1) + (zu * (1.0 - sg)).sum(1)
    zTl, zTu, dlo, dhi = time_bounds
    return (total + zTl * dlo + zTu * dhi) / (3 * sg.shape[1] + 2)


def _t_duals(mu, zTl, zTu, dlo, dhi, dT):
    """The Newton steps of the multipliers of T's bounds (primal-dual, as the slacks' bounds)."""
    return (mu - zTl * dlo - zTl * dT) / dlo, (mu - zTu * dhi + zTu * dT) / dhi


def _barrier(cs, mu, t, s):
    """The barrier objective: the slacks' cost and the logarithmic barriers of t, s and 1 - s."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return (cs * s).sum(1) - mu * (np.log(t).sum(1) + np.log(s).sum(1) + np.log(1.0 - s).sum(1))


def _solve_arrays(ev: _Evaluator, tm: _Times, Z0, scale, cw, inv_a2, tol: float, max_iter: int,
                  start_psi: float = math.inf):
    # Long by design: one iteration of every problem at once (errors, barrier update, step, filter search, update)
    """The interior-point iterations over every problem at once. ``Z0`` the solver's variables
    (B, nz), scaled: the free coefficients ``Z0[:, :n] * scale[:, :n]`` and, with the time free
    (``tm.free``), T ``Z0[:, n] * scale[:, n]`` between ``tm.lo`` and ``tm.hi``; ``cw`` the
    objective's slack coefficients per unit of T (B, m), the objective ``T sum_k cw_k sigma_k``.
    Returns the final scaled ``Z``, the iterations and a status per problem (0 converged, 1
    acceptable, 3 iteration limit, 4 failed: no acceptable step or a non-physical point, 5 not
    solved: its start's largest node value of |a|^2 / a_ref^2 exceeds ``start_psi``)."""
    B, nz = Z0.shape
    maps = ev.maps
    m, n = maps.m, maps.n
    free = tm.free
    Z = Z0.copy()
    Xp, T, U0, _, _ = tm.at(np.arange(B), Z * scale)
    psi, ok = ev.values(U0, Xp, T, inv_a2)
    sig = np.clip(np.sqrt(np.maximum(psi, 0.0)), 0.0, 1.0)
    sig = np.clip(sig, BOUND_PUSH, 1.0 - BOUND_PUSH)
    c = psi - sig * sig
    t = np.maximum(-c, BOUND_PUSH * np.maximum(1.0, np.abs(c)))
    mu = np.full(B, MU_INIT)
    lam = mu[:, None] / t
    zl = mu[:, None] / sig
    zu = mu[:, None] / (1.0 - sig)
    zTl = zTu = None
    if free:  # the bounds of T and their multipliers
        zTl, zTu = mu / (Z[:, -1] - tm.lo), mu / (tm.hi - Z[:, -1])
    f_th = np.full((B, FILTER), -np.inf)  # each problem's filter: (theta, phi) pairs, -inf empty
    f_ph = np.zeros((B, FILTER))
    f_next = np.zeros(B, dtype=int)
    delta_last = np.zeros(B)
    resets = np.zeros(B, dtype=int)
    adaptive = free and MU_ADAPTIVE
    free_mode = np.full(B, adaptive)  # the barrier parameter chosen by the probing oracle (else monotone)
    err_hist = np.full((B, KKT_ITERS), np.inf)
    acc_count = np.zeros(B, dtype=int)
    last_err = np.full(B, np.inf)
    status = np.where(ok, -1, 4)
    status[ok & (psi.max(axis=1) > start_psi)] = 5  # screened: the start is too far over the limit
    iters = np.zeros(B, dtype=int)
    active = np.flatnonzero(status < 0)
    for it in range(max_iter + 1):
        if active.size == 0:
            break
        a = active
        Za, s2, sc = Z[a], inv_a2[a], scale[a]
        Xp, Ta, U0a, U1, U2 = tm.at(a, Za * sc, 2 if free else 0)
        psi, g, Hu, *d_T = ev.derivatives(U0a, Xp, Ta, s2, free)
        J = np.empty((a.size, m, nz))  # (b, m, nz): the scaled variables' columns, then (free T) T's
        np.multiply(_per_node(g[:, :, None, :], maps.H)[:, :, 0, :], sc[:, None, :n], out=J[:, :, :n])
        sg, ta, la, zla, zua, mua, cwa = sig[a], t[a], lam[a], zl[a], zu[a], mu[a], cw[a]
        ca_ = Ta[:, None] * cwa  # the objective's slack coefficients
        r_x = np.matmul(la[:, None, :], J[:, :, :n])[:, 0, :]
        comps = [np.abs(la * ta).max(1), np.abs(zla * sg).max(1), np.abs(zua * (1 - sg)).max(1)]
        mult = np.abs(la).sum(1) + zla.sum(1) + zua.sum(1)
        if free:
            sT = sc[:, -1]
            J[:, :, n] = ((g * U1).sum(2) + d_T[0]) * sT[:, None]
            gfT = sT * (cwa * sg).sum(1)  # the objective's T-derivative
            r_x = np.concatenate([r_x, (np.matmul(la[:, None, :], J[:, :, -1:])[:, 0, 0] + gfT)[:, None]], axis=1)
            dlo, dhi, zTla, zTua = Za[:, -1] - tm.lo[a], tm.hi[a] - Za[:, -1], zTl[a], zTu[a]
            r_xd = r_x.copy()
            r_xd[:, -1] += zTua - zTla
            comps += [np.abs(zTla * dlo), np.abs(zTua * dhi)]
            mult = mult + zTla + zTua
        else:
            r_xd = r_x
        c = psi - sg * sg
        r_s = ca_ - 2.0 * la * sg - zla + zua
        r_c = c + ta
        # the errors (IPOPT's scaled optimality error)
        s_d = np.maximum(S_MAX, mult / (3 * m + 2 * free)) / S_MAX
        dual = np.maximum(np.abs(r_xd).max(1), np.abs(r_s).max(1)) / s_d
        prim = np.abs(r_c).max(1)
        err0 = np.maximum.reduce([dual, prim, np.maximum.reduce(comps) / s_d])
        done = err0 <= tol
        near = err0 <= ACCEPTABLE_TOL
        acc_count[a] = np.where(near, acc_count[a] + 1, 0)
        last_err[a] = err0
        enough = ~done & (acc_count[a] >= ACCEPTABLE_ITER)
        status[a[enough]] = 1
        done = done | enough
        status[a[done & (status[a] < 0)]] = 0
        if it == max_iter:
            status[a[~done]] = 3
            break
        fm = free_mode[a]
        if adaptive:
            # the free mode ends where the optimality error has not fallen by KKT_RED over the
            # last KKT_ITERS iterations (IPOPT's kkt-error globalization): monotone from 0.8 x
            # the average complementarity
            hist = err_hist[a]
            avg = _average_complementarity(la, ta, zla, zua, sg, (zTla, zTua, dlo, dhi))
            stalled = fm & np.isfinite(hist).all(1) & (err0 > KKT_RED * hist.max(1))
            if stalled.any():
                mua = np.where(stalled, np.maximum(tol / 10, MONOTONE_FACTOR * avg), mua)
                free_mode[a[stalled]] = False
                fm = fm & ~stalled
            err_hist[a] = np.where(fm[:, None], np.concatenate([hist[:, 1:], err0[:, None]], axis=1), np.inf)
            if fm.any():  # the LOQO rule (IPOPT's mu_oracle = loqo): from the complementarity's spread
                low = np.minimum.reduce([(la * ta).min(1), (zla * sg).min(1), (zua * (1 - sg)).min(1),
                                         zTla * dlo, zTua * dhi])
                with np.errstate(divide="ignore", invalid="ignore"):
                    xi = low / avg
                    loqo = 0.1 * np.minimum(0.05 * (1 - xi) / xi, 2.0) ** 3 * avg
                mua = np.where(fm & np.isfinite(loqo), np.clip(loqo, tol / 10, MU_INIT), mua)
        # the barrier parameter: down while the barrier problem is solved to its own tolerance
        for _ in range(4):
            mc = mua[:, None]
            compm = [np.abs(la * ta - mc).max(1), np.abs(zla * sg - mc).max(1), np.abs(zua * (1 - sg) - mc).max(1)]
            if free:
                compm += [np.abs(zTla * dlo - mua), np.abs(zTua * dhi - mua)]
            errm = np.maximum.reduce([dual, prim, np.maximum.reduce(compm) / s_d])
            down = (errm <= KAPPA_EPS * mua) & (mua > tol / 10) & ~fm
            if not down.any():
                break
            mua = np.where(down, np.maximum(tol / 10, np.minimum(KAPPA_MU * mua, mua ** THETA_MU)), mua)
            if adaptive:  # a barrier problem solved in the monotone mode: back to the free mode
                free_mode[a[down]] = True
        keep = ~done
        if not keep.any():
            active = a[keep]
            continue
        pick = _rows(np.flatnonzero(keep), keep.size)
        a, J, g, Hu, psi, c, sg, ta, la, zla, zua, mua, ca_, cwa, r_x, Za, sc, Ta, fm, s2 = (
            pick(v) for v in (a, J, g, Hu, psi, c, sg, ta, la, zla, zua, mua, ca_, cwa, r_x, Za, sc, Ta, fm, s2))
        # the Hessian of the Lagrangian: sum_k lam_k d2 psi_k, chained with the shape's maps
        lw = la * s2[:, None]
        W_X = ev.hessian(Hu * lw[:, :, None]) * sc[:, :n, None] * sc[:, None, :n]
        e = None
        r_n = r_x
        if free:
            U1, U2, gfT, dlo, dhi, zTla, zTua, sT, g_T, H_uT, H_TT = (
                pick(v) for v in (U1, U2, gfT, dlo, dhi, zTla, zTua, sT, *d_T))
            v = ev.hessian_times(Hu, U1) + H_uT
            b_ = a.size
            W = np.zeros((b_, nz, nz))
            W[:, :n, :n] = W_X
            W_XT = ((lw[:, :, None] * v).reshape(b_, -1) @ maps.Hflat) * sc[:, :n] * sT[:, None]
            W[:, :n, n] = W[:, n, :n] = W_XT
            W_TT = (lw * ((U1 * v).sum(2) + (H_uT * U1).sum(2) + H_TT)).sum(1) + (la * (g * U2).sum(2)).sum(1)
            W[:, n, n] = W_TT * sT * sT + zTla / dlo + zTua / dhi
            e = sT[:, None] * cwa
        else:
            W = W_X
        d_s = -2.0 * la + zla / sg + zua / (1.0 - sg)

        rhs_s, rho_c, r_n = _barrier_rhs(mua, ca_, la, sg, c, r_x, (dlo, dhi) if free else None)
        dX, dl, ds, no_step, delta, system = _newton(W, J, d_s, rhs_s, rho_c, r_n, sg, la, ta, delta_last[a], e)
        delta_last[a] = np.where(delta > 0, delta, delta_last[a])
        reset = mua != mu[a]  # a new barrier problem: its filter starts empty
        f_th[a[reset]], f_ph[a[reset]] = -np.inf, 0.0
        mu[a] = mua
        dt = (mua[:, None] - la * ta - ta * dl) / la
        dzl = (mua[:, None] - zla * sg - zla * ds) / sg
        dzu = (mua[:, None] - zua * (1.0 - sg) + zua * ds) / (1.0 - sg)
        tau = np.maximum(TAU_MIN, 1.0 - mua)[:, None]

        a_p = _primal_step(ta, sg, tau, dt, ds, (dlo, dhi, dX[:, -1]) if free else None)
        duals = [_max_step(la, dl, tau), _max_step(zla, dzl, tau), _max_step(zua, dzu, tau)]
        if free:
            dzTl, dzTu = _t_duals(mua, zTla, zTua, dlo, dhi, dX[:, -1])
            duals += [_max_step(zTla[:, None], dzTl[:, None], tau), _max_step(zTua[:, None], dzTu[:, None], tau)]
        a_d = np.minimum.reduce(duals)
        # IPOPT's filter line search (Waechter and Biegler 2006): the barrier objective phi and
        # the infeasibility theta = ||c + t||_1, each trial point acceptable to the filter and
        # either an Armijo decrease of phi (a step that mainly optimises) or a sufficient
        # decrease of theta or phi; the filter gains the point of every step of the second kind

        th0 = np.abs(c + ta).sum(1)
        ph0 = _barrier(ca_, mua, ta, sg)
        dphi = (ca_ * ds).sum(1) - mua * ((dt / ta).sum(1) + (ds / sg).sum(1) - (ds / (1.0 - sg)).sum(1))
        if free:
            ph0 = ph0 - mua * (np.log(dlo) + np.log(dhi))
            dphi = dphi + dX[:, -1] * (gfT - mua / dlo + mua / dhi)
        th_max = 1e4 * np.maximum(1.0, th0)
        th_min = 1e-4 * np.maximum(1.0, th0)
        fa_th, fa_ph = f_th[a], f_ph[a]

        ls = {"sg": sg, "ta": ta, "Za": Za, "sc": sc, "cw": cwa, "mu": mua, "th_max": th_max, "th_min": th_min,
              "f_th": fa_th, "f_ph": fa_ph, "dphi": dphi, "th0": th0, "ph0": ph0}
        alpha = a_p.copy()
        accepted = np.zeros(a.size, dtype=bool)
        f_type = np.zeros(a.size, dtype=bool)
        corrected = np.zeros(a.size, dtype=bool)
        tried = 0
        while tried < BACKTRACKS:  # the first trial for all, then LS_BLOCK halvings, then the rest
            todo = ~accepted & ~no_step
            if not todo.any():
                break
            k = 1 if tried == 0 else LS_BLOCK if tried == 1 else BACKTRACKS - tried
            i = np.flatnonzero(todo)
            trial = alpha[i, None] * 0.5 ** np.arange(k)[None, :]  # (len(i), k)
            ii, al = np.repeat(i, k), trial.reshape(-1, 1)
            resid, tht, ok_f, ok = _judge(ev, tm, ls, inv_a2, a, ii, dX[ii], ds[ii], dt[ii], al, al[:, 0])
            ok_f, ok = ok_f.reshape(-1, k), ok.reshape(-1, k)
            first = np.argmax(ok, axis=1)  # the longest acceptable trial step, as one halving at a time finds it
            rows = np.arange(i.size)
            accepted[i] = ok[rows, first]
            f_type[i] = ok_f[rows, first] & accepted[i]
            alpha[i] = np.where(accepted[i], trial[rows, first], alpha[i] * 0.5 ** k)
            if tried == 0 and SOC:
                # IPOPT's second-order correction: a full step rejected without lowering theta
                # is corrected once for the constraints' curvature (the same condensed system,
                # the constraint residual of the trial point added), and the corrected point is
                # judged as the full step would be
                bad = ~accepted[i] & ~no_step[i] & np.isfinite(tht) & (tht >= th0[i])
                if bad.any():
                    sel = np.zeros(a.size, dtype=bool)
                    sel[i[bad]] = True
                    c_soc = np.zeros_like(c)
                    c_soc[i[bad]] = a_p[i[bad], None] * (c[i[bad]] + ta[i[bad]]) + resid[bad]
                    rho_soc = -c_soc - mua[:, None] / la + ta
                    dXs, dls, dss = _step(system, J, sg, rhs_s, rho_soc, r_n, sel)
                    dts = (mua[:, None] - la * ta - ta * dls) / la
                    j = np.flatnonzero(sel)
                    a_s = _primal_step(ta[j], sg[j], tau[j], dts[j], dss[j],
                                       (dlo[j], dhi[j], dXs[j, -1]) if free else None)[:, None]
                    _, _, okf, take = _judge(ev, tm, ls, inv_a2, a, j, dXs[j], dss[j], dts[j], a_s, a_p[j])
                    if take.any():
                        jt = j[take]
                        dX[jt], dl[jt], ds[jt], dt[jt] = dXs[jt], dls[jt], dss[jt], dts[jt]
                        accepted[jt], f_type[jt], alpha[jt] = True, okf[take], a_s[take, 0]
                        corrected[jt] = True
            tried += k
        grow = accepted & ~f_type  # the filter keeps the point of an h-type step
        if grow.any():
            rows = a[grow]
            slot = f_next[rows] % FILTER
            f_th[rows, slot] = (1 - GAMMA_TH) * th0[grow]
            f_ph[rows, slot] = ph0[grow] - GAMMA_PH * th0[grow]
            f_next[rows] += 1
        if corrected.any():  # the corrected steps' bound multipliers and dual step length
            jc = np.flatnonzero(corrected)
            dzl[jc] = (mua[jc, None] - zla[jc] * sg[jc] - zla[jc] * ds[jc]) / sg[jc]
            dzu[jc] = (mua[jc, None] - zua[jc] * (1.0 - sg[jc]) + zua[jc] * ds[jc]) / (1.0 - sg[jc])
            duals = [_max_step(la[jc], dl[jc], tau[jc]), _max_step(zla[jc], dzl[jc], tau[jc]),
                     _max_step(zua[jc], dzu[jc], tau[jc])]
            if free:
                dzTl[jc], dzTu[jc] = _t_duals(mua[jc], zTla[jc], zTua[jc], dlo[jc], dhi[jc], dX[jc, -1])
                duals += [_max_step(zTla[jc, None], dzTl[jc, None], tau[jc]),
                          _max_step(zTua[jc, None], dzTu[jc, None], tau[jc])]
            a_d[jc] = np.minimum.reduce(duals)
        failed = ~accepted | no_step
        alpha = np.where(failed, 0.0, alpha)
        al = alpha[:, None]
        Z[a] = Za + al * dX
        sig[a] = sg + al * ds
        t[a] = ta + al * dt
        ad = np.where(failed, 0.0, np.minimum(a_d, 1.0))[:, None]
        lam[a] = la + ad * dl
        zl[a] = zla + ad * dzl
        zu[a] = zua + ad * dzu
        # keep the bound multipliers near their barrier values (IPOPT's kappa_Sigma safeguard)
        k_s = 1e10
        zl[a] = np.clip(zl[a], mua[:, None] / (k_s * sig[a]), k_s * mua[:, None] / sig[a])
        zu[a] = np.clip(zu[a], mua[:, None] / (k_s * (1 - sig[a])), k_s * mua[:, None] / (1 - sig[a]))
        lam[a] = np.clip(lam[a], mua[:, None] / (k_s * t[a]), k_s * mua[:, None] / t[a])
        if free:
            lo_n, hi_n = Z[a, -1] - tm.lo[a], tm.hi[a] - Z[a, -1]
            zTl[a] = np.clip(zTla + ad[:, 0] * dzTl, mua / (k_s * lo_n), k_s * mua / lo_n)
            zTu[a] = np.clip(zTua + ad[:, 0] * dzTu, mua / (k_s * hi_n), k_s * mua / hi_n)
        iters[a] += 1
        # a step that finds no acceptable point: the problem's filter is reset (IPOPT's filter
        # reset heuristic, at most FILTER_RESETS times) and the iteration taken again; after
        # that it ends: acceptable where its last point was (IPOPT's acceptable level), else failed
        stuck = failed & ~no_step & (resets[a] < (FILTER_RESETS if free else 0))
        if stuck.any():
            rows = a[stuck]
            f_th[rows], f_ph[rows] = -np.inf, 0.0
            resets[rows] += 1
            failed = failed & ~stuck
        status[a[failed]] = np.where(last_err[a[failed]] <= ACCEPTABLE_TOL, 1, 4)
        active = a[~failed]
    return Z, iters, status


def _judge(ev, tm: _Times, ls: dict, inv_a2, a, rows, dX, ds, dt, step, alpha_0):
    """The trial points ``step`` along ``(dX, ds, dt)`` of the active problems ``rows`` (``a``
    their indices in the batch, ``ls`` the iteration's line-search arrays): their constraint
    residuals and theta, and whether each is acceptable as an f-type step (the switching
    condition at step ``alpha_0`` and Armijo) and at all (IPOPT's filter tests)."""
    g = {k: v[rows] for k, v in ls.items()}
    st, tt = g["sg"] + step * ds, g["ta"] + step * dt
    Zt = g["Za"] + step * dX
    Xp, T, U0, _, _ = tm.at(a[rows], Zt * g["sc"])
    pt, okt = ev.values(U0, Xp, T, inv_a2[a[rows]])
    resid = pt - st * st + tt
    tht = np.abs(resid).sum(1)
    with np.errstate(divide="ignore", invalid="ignore"):
        pht = _barrier(T[:, None] * g["cw"], g["mu"], tt, st)
        if tm.free:
            pht = pht - g["mu"] * (np.log(Zt[:, -1] - tm.lo[a[rows]]) + np.log(tm.hi[a[rows]] - Zt[:, -1]))
    th0, ph0, dphi = g["th0"], g["ph0"], g["dphi"]
    fin = okt & np.isfinite(pht) & np.isfinite(tht) & (tht <= g["th_max"])
    in_filter = np.any((tht[:, None] >= (1 - GAMMA_TH) * g["f_th"])
                       & (pht[:, None] >= g["f_ph"] - GAMMA_PH * g["f_th"]), axis=1)
    switch = (dphi < 0) & (alpha_0 * np.maximum(-dphi, 0.0) ** S_PHI > th0 ** S_THETA) & (th0 <= g["th_min"])
    armijo = pht <= ph0 + ARMIJO * alpha_0 * dphi + 1e-14 * np.abs(ph0)
    decrease = (tht <= (1 - GAMMA_TH) * th0) | (pht <= ph0 - GAMMA_PH * th0)
    ok_f = fin & ~in_filter & switch & armijo
    return resid, tht, ok_f, ok_f | (fin & ~in_filter & ~switch & decrease)


def _per_node(A: np.ndarray, H: np.ndarray) -> np.ndarray:
    """``A[b, k] @ H[k]`` for every problem b and node k: one stacked matrix product over the
    nodes, each of the whole batch's rows. ``A`` (B, m, r, nu), ``H`` (m, nu, n) -> (B, m, r, n)."""
    B, m, r, nu = A.shape
    out = np.matmul(A.transpose(1, 0, 2, 3).reshape(m, B * r, nu), H)
    return out.reshape(m, B, r, -1).transpose(1, 0, 2, 3)


def _positive_definite(K: np.ndarray) -> np.ndarray:
    """Whether each matrix of the stack is positive definite: whether LAPACK's Cholesky
    factorisation of it succeeds, the same test for a matrix alone or in any stack (numpy's
    stacked Cholesky, whose failed matrices come back as NaN; without it, one factorisation of
    the whole stack and, where that fails somewhere, one of each matrix)."""
    if _cholesky is not None:
        with np.errstate(invalid="ignore", over="ignore", divide="ignore", under="ignore"):
            L = _cholesky(K, signature="d->d")
        return ~np.isnan(L[:, :, 0]).any(axis=1)
    try:
        np.linalg.cholesky(K)
        return np.ones(K.shape[0], dtype=bool)
    except np.linalg.LinAlgError:
        return np.array([dpotrf(k, lower=1, clean=0)[1] == 0 for k in K], dtype=bool)


def _start(problem, x0) -> np.ndarray:
    """The free coefficients a problem starts from: ``x0``'s (checked) or the papers' guess."""
    if x0 is None:
        return problem.x_paper[:-1]
    x0 = np.asarray(x0, dtype=float)
    if x0.shape != (problem.n_x,) or not np.all(np.isfinite(x0)):
        raise ValueError(f"x0s: expected {problem.n_x} finite entries [X_r, X_theta, X_z, T]")
    return x0[:-1]


def solve_batch(problems, x0s=None, tol: float | None = None, max_iter: int | None = None,
                guess_ratio: float | None = None, backend: str = "numpy") -> list:
    """Solve ``problems`` (:class:`ShapingProblem` s of one shape model and model of motion) at
    once, each from its ``x0s`` entry (a decision vector; None or no ``x0s``: its papers'
    guess). A problem's time of flight is fixed or free as its transfer says; with it free, T is
    a variable within the transfer's bounds (the start's T clipped into them), as in
    :meth:`ShapingProblem.run`.

    Returns one entry per problem: the :class:`shaping.solvers.result.ShapingResult` of the
    batch's end point, judged by :func:`shaping.solvers.nlp_outcome.outcome` as a single solve's
    (``ipopt_status`` says how the batch ended: IPOPT's names, ``Restoration_Failed`` where no
    step was acceptable); None for a problem the batch does not pose (:func:`supported`). The
    caller solves again with IPOPT what it wants to (:func:`shaping.sweep.grid.solve_task`:
    the unconverged points within the screen's ratio). A problem whose start or boundary
    conditions are not finite numbers gets an unsuccessful result whose message names it
    (``problem i: ...``); the rest of the batch solves.

    ``guess_ratio``: a problem whose start needs more than this multiple of a_max at a node is
    not solved (``Not_Solved``; its result is its start's, infeasible, and its message says
    so): the sweeps' screen of the points no start that far off has led to (None: solve every
    problem).

    ``backend``: ``"numpy"`` (these arrays, the reference) or ``"jax"`` (the same iterations
    compiled whole, :mod:`shaping.solvers.batch_jax`, the ``batch`` extra: seconds to compile
    once per shape model, model of motion and kind of time in a process, then a few
    milliseconds a solve)."""
    backend = _backend(backend)
    if guess_ratio is not None and not (isinstance(guess_ratio, int | float) and guess_ratio >= 1.0):
        raise ValueError(f"guess_ratio: expected a number >= 1 (a multiple of a_max) or None, got {guess_ratio!r}")
    problems = list(problems)
    out = [None] * len(problems)
    idx = [i for i, p in enumerate(problems) if supported(p) is None]
    if not idx:
        return out
    shape, dyn = problems[idx[0]].shape, problems[idx[0]].dynamics
    if any(problems[i].shape is not shape or problems[i].dynamics != dyn for i in idx):
        raise ValueError("problems: a batch shares one shape model and one model of motion")
    starts = [None] * len(problems) if x0s is None else list(x0s)
    if len(starts) != len(problems):
        raise ValueError(f"x0s: expected one start per problem ({len(problems)}), got {len(starts)}")
    t0 = time.perf_counter()
    ev = _evaluator(shape, dyn)
    # each problem's numbers, checked one by one: a bad one is refused alone, the rest solve
    groups: dict[tuple, list] = {}
    for i in idx:
        p = problems[i]
        try:
            row = _prepare(p, starts[i])
        except ValueError as exc:
            out[i] = outcome(p, [], 0.0, 0, 0, False)
            out[i]["message"] = f"{STATUS[Status.SOLVER_FAILED]}: problem {i}: {exc}"
            continue
        key = (p.transfer.tof_free, p.boundary.kind if p.transfer.tof_free else None)
        groups.setdefault(key, []).append((i, row))
    n_solved = sum(len(g) for g in groups.values())
    solved = []
    for (free, kind), group in groups.items():
        ids = [i for i, _ in group]
        solved.append((ids, _solve_group(ev, [problems[i] for i in ids], [r for _, r in group], free, kind, tol,
                                         max_iter, guess_ratio, backend)))
    elapsed = (time.perf_counter() - t0) / max(1, n_solved)
    names = {0: "Solve_Succeeded", 1: "Solved_To_Acceptable_Level", 3: "Maximum_Iterations_Exceeded",
             4: "Restoration_Failed", 5: "Not_Solved"}
    for ids, (xs, iters, status, checked, r_low) in solved:
        for j, i in enumerate(ids):
            p = problems[i]
            stats = {"return_status": names[int(status[j])], "iter_count": int(iters[j])}
            out[i] = outcome(p, [(xs[j], stats)], elapsed, int(iters[j]), int(iters[j]), False, checks=checked[j])
            out[i]["n_solves"] = 1
            if status[j] == 5:
                out[i]["n_solves"] = 0
                out[i]["message"] += f" (not solved: its start needs more than {guess_ratio:g} x a_max)"
            if p.graph.guard_rows and out[i].success and not r_low[j] >= p.r_floor:
                out[i]["success"], out[i]["status"] = False, Status.SOLVER_FAILED
                out[i]["message"] = (f"{STATUS[Status.SOLVER_FAILED]}: the batch's point goes below the radius floor "
                                     f"({r_low[j]:.4f} < {p.r_floor:.4f} DU at a node); IPOPT poses the radius rows")
    return out


BACKENDS = ("numpy", "jax")


def _backend(backend) -> str:
    if backend not in BACKENDS:
        raise ValueError(f"backend: expected one of {', '.join(BACKENDS)}, got {backend!r}")
    if backend == "jax":
        from . import batch_jax

        if not batch_jax.available():
            raise ValueError('backend: "jax" needs JAX (pip install "lowthrust-shaping[batch]")')
    return backend


def _prepare(p, x0) -> tuple:
    """A problem's start ``(X0, T0)`` and, with the time fixed, its conditions; ValueError where
    a number is not finite."""
    X0 = _start(p, x0)
    T0 = float(p.x_paper[-1]) if x0 is None else float(x0[-1])
    if p.transfer.tof_free:
        lo, hi = (float(v) for v in p.transfer.tof_bounds)
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
            raise ValueError(f"tof_days: expected finite bounds 0 < min < max, got {p.transfer.tof_days!r}")
        push = min(BOUND_PUSH * max(1.0, lo / p.scale[-1]), BOUND_PUSH * (hi - lo) / p.scale[-1]) * p.scale[-1]
        T0 = min(max(T0, lo + push), hi - push)
        if not np.all(np.isfinite(p.parameters())):
            raise ValueError("the boundary conditions are not finite numbers")
        return X0, T0, None
    cond = np.asarray(p.boundary.tau_conditions(T0), dtype=float)
    if not (np.all(np.isfinite(cond)) and math.isfinite(T0) and T0 > 0):
        raise ValueError("the boundary conditions or the time of flight are not finite numbers")
    return X0, T0, cond


def _solve_group(ev: _Evaluator, ps: list, rows: list, free: bool, kind: str | None, tol, max_iter, guess_ratio,
                 backend: str = "numpy"):
    """Solve problems ``ps`` of one kind (all fixed-T, or all free-T with one arrival kind) from
    their :func:`_prepare` rows: their decision vectors, iterations, statuses, checks and the
    lowest radii at the nodes."""
    T = np.array([r[1] for r in rows])
    X0 = np.stack([r[0] for r in rows])
    scale = np.stack([p.scale[:-1] for p in ps])
    a_ref = np.array([p.a_ref for p in ps])
    inv_a2 = 1.0 / a_ref**2
    cw = a_ref[:, None] * np.asarray(ps[0].weights)[None, :]
    tol = ps[0].options.tol if tol is None else tol
    max_iter = ps[0].options.max_iter if max_iter is None else max_iter
    start_psi = math.inf if guess_ratio is None else float(guess_ratio) ** 2  # a_ref is a_max here
    if free:
        sT = np.array([p.scale[-1] for p in ps])
        bounds = np.array([p.transfer.tof_bounds for p in ps], dtype=float) / sT[:, None]
        n_q = 12 if kind == "orbit" else 6
        params = np.stack([p.parameters()[:7 + n_q] for p in ps])
        tm = _Times(ev.maps, None, params=params, fn=_compiled_conditions(ev.dynamics, kind),
                    lo=bounds[:, 0], hi=bounds[:, 1], fn0=_compiled_conditions(ev.dynamics, kind, 0))
        Z0 = np.concatenate([X0 / scale, (T / sT)[:, None]], axis=1)
        scale = np.concatenate([scale, sT[:, None]], axis=1)
    else:
        cond = np.stack([r[2] for r in rows])
        tm = _Times(ev.maps, T, U0=ev.maps.offsets(cond))
        Z0 = X0 / scale
    if backend == "jax":
        from . import batch_jax

        Zs, iters, status = batch_jax.solve_arrays(ev, tm, kind, Z0, scale, cw, inv_a2, tol, max_iter, start_psi)
    else:
        Zs, iters, status = _solve_arrays(ev, tm, Z0, scale, cw, inv_a2, tol, max_iter, start_psi)
    finite = np.all(np.isfinite(Zs), axis=1)
    Zp = np.where(finite[:, None], Zs, Z0) * scale
    Xs, T, U0, _, _ = tm.at(np.arange(len(ps)), Zp)
    cond = tm.conditions(np.arange(len(ps)), T)[0] if free else cond
    with np.errstate(all="ignore"):
        r_low = ev.radii(U0, Xs).min(axis=1)
    checked = ev.checks(ps, cond, U0, Xs, T)
    xs = [np.concatenate([Xs[j], [T[j]]]) for j in range(len(ps))]
    return xs, iters, status, checked, r_low


__all__ = ["solve_batch", "supported"]
