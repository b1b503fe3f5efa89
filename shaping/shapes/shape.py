"""The shape model: one linear basis per cylindrical coordinate with the boundary conditions
eliminated, evaluated as constant matrices at a node set.

Every family (Bezier, Fourier) is linear in its coefficients, ``q(tau) = Phi(tau) c``. The four
conditions ``b = [q(0), q(1), q'(0), q'(1)]`` are ``C c = b`` with ``C`` the basis rows at the
ends; splitting ``c`` into four fixed and the remaining free coefficients gives

    q(tau) = G(tau) b + H(tau) X,   G = Phi_fix C_fix^-1,   H = Phi_free - G C_free,

and the same for q' and q'' with the derivative bases. G and H depend on the node set only, not
on the time of flight or the boundary values, so they are computed once (this holds for the
Fourier series as well: its time-free case needs no matrix update either). The NLP, the
result sampling, the environment and the refinement all evaluate shapes through this module.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..core.backend import NUMPY, Ops

COORDS = ("r", "theta", "z")


#: The boundary conditions of a coordinate, in order: ``[q(0), q(1), q'(0), q'(1)]``. A family
#: with a free end (``free_end=True``) drops ``q(1)`` (the final value, e.g. theta_f of an
#: orbit-raising transfer, Taheri 2014, appendix B.2) and keeps one more free coefficient.
CONDITIONS = ("q(0)", "q(1)", "q'(0)", "q'(1)")


class ShapeFamily(ABC):
    """A linear basis for one coordinate with four coefficients fixed by the boundary conditions
    (three with ``free_end``: the final value is then free)."""

    method: str
    min_order: int
    hull_bounded: bool
    """Whether the curve lies within the range of its coefficients (Bezier: convex hull of the
    control points), so bounds on the coefficients bound the curve."""

    #: the highest order a family takes: beyond it the basis is numerically meaningless, and a
    #: typo would size arrays by it
    max_order = 200

    def __init__(self, order: int, free_end: bool = False) -> None:
        if isinstance(order, bool) or not isinstance(order, int | np.integer) or order < self.min_order:
            raise ValueError(f"order: {self.method} needs an integer order >= {self.min_order}, got {order!r}")
        if order > self.max_order:
            raise ValueError(f"order: {self.method} takes orders up to {self.max_order}, got {order!r}")
        self.order = int(order)
        self.free_end = bool(free_end)
        #: indices into :data:`CONDITIONS` the family imposes
        self.imposed = (0, 2, 3) if self.free_end else (0, 1, 2, 3)
        self.fixed_coefficients = self.fixed_free_end if self.free_end else self.fixed
        rows = np.vstack([self.basis([0.0, 1.0], 0), self.basis([0.0, 1.0], 1)])[list(self.imposed)]
        free = [j for j in range(self.n_coef) if j not in self.fixed_coefficients]
        self.free = tuple(free)
        cfix = rows[:, list(self.fixed_coefficients)]
        self._cfix_inv = np.linalg.inv(cfix)
        self._cfree = rows[:, free]

    @property
    def n_coef(self) -> int:
        """Number of coefficients of the full basis."""
        return self.n_coef_of(self.order)

    @staticmethod
    @abstractmethod
    def n_coef_of(order: int) -> int:
        """Number of coefficients of the full basis of ``order`` (nothing is built)."""

    @property
    @abstractmethod
    def fixed(self) -> tuple[int, int, int, int]:
        """Indices of the coefficients the boundary conditions fix."""

    @property
    def fixed_free_end(self) -> tuple[int, int, int]:
        """Indices of the three coefficients the conditions fix when the final value is free."""
        raise ValueError(f"free_end: the {self.method} family does not support a free final value")

    @abstractmethod
    def basis(self, tau, deriv: int = 0) -> np.ndarray:
        """Full basis (or its tau-derivative of order ``deriv``) at ``tau``: (len(tau), n_coef)."""

    @property
    def n_free(self) -> int:
        return self.n_coef - len(self.fixed_coefficients)

    def reduced(self, tau, deriv: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """``(G, H)`` so that ``q^(deriv)(tau) = G b + H X``; ``b`` always has the four entries of
        :data:`CONDITIONS` (a free end's column of G is zero: its final value is not used)."""
        phi = self.basis(tau, deriv)
        G_imp = phi[:, list(self.fixed_coefficients)] @ self._cfix_inv
        H = phi[:, list(self.free)] - G_imp @ self._cfree
        if not self.free_end:
            return G_imp, H
        G = np.zeros((phi.shape[0], 4))
        G[:, list(self.imposed)] = G_imp
        return G, H

    def coefficients(self, b, X) -> np.ndarray:
        """Full coefficient vector from the four boundary values ``b`` and free coefficients ``X``."""
        X = np.asarray(X, dtype=float)
        b = np.asarray(b, dtype=float)[list(self.imposed)]
        c = np.empty(self.n_coef)
        c[list(self.free)] = X
        c[list(self.fixed_coefficients)] = self._cfix_inv @ (b - self._cfree @ X)
        return c

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.order}{', free_end=True' if self.free_end else ''})"


@dataclass
class _Block:
    G: tuple[np.ndarray, np.ndarray, np.ndarray]
    H: tuple[np.ndarray, np.ndarray, np.ndarray]


class ShapedStates:
    """Values and first and second tau-derivatives of the shaped coordinates.

    Attributes per coordinate, by its short name (``r``, ``th`` for theta, ``z``; any other
    coordinate by its own name): ``r, r1, r2, th, th1, th2, z, z1, z2`` for the 3D model, no z
    for a planar one. ``coordinates`` names them in order; :meth:`of` reads them back.
    """

    SHORT = {"theta": "th"}

    def __init__(self, coordinates: tuple[str, ...], values) -> None:
        values = list(values)
        if len(values) != 3 * len(coordinates):
            raise ValueError(f"states: need value, first and second derivative of {coordinates}, got {len(values)}")
        self.coordinates = tuple(coordinates)
        for k, name in enumerate(self.coordinates):
            short = self.SHORT.get(name, name)
            q, d1, d2 = values[3 * k:3 * k + 3]
            setattr(self, short, q)
            setattr(self, short + "1", d1)
            setattr(self, short + "2", d2)

    def of(self, name: str, deriv: int = 0):
        """Coordinate ``name``'s value (``deriv`` 0) or tau-derivative (1, 2)."""
        short = self.SHORT.get(name, name)
        return getattr(self, short if deriv == 0 else f"{short}{deriv}")


class ShapeModel:
    """One shape family per shaped coordinate (r, theta, z for the 3D model; the model's
    ``coordinates``) and their reduced matrices at a node set.

    The free-coefficient vector is ``X = [X_r, X_theta, X_z]`` (one block per coordinate) in the
    order of each family's free coefficients (Bezier: P_2 .. P_{n-2}; Fourier: a_0, a_3, b_3,
    ..., a_n, b_n).

    Parameters
    ----------
    families
        The families for r, theta and z.
    nodes
        Scaled times at which the matrices are stored.
    """

    def __init__(self, families: tuple[ShapeFamily, ...], nodes, coordinates: tuple[str, ...] | None = None) -> None:
        coordinates = tuple(coordinates) if coordinates is not None else COORDS[:len(families)]
        if len(families) != len(coordinates) or not families:
            raise ValueError(f"shape: need one family for each of {', '.join(coordinates)}, got {len(families)}")
        self.coordinates = coordinates
        self.families = tuple(families)
        self.nodes = np.asarray(nodes, dtype=float)
        self.sizes = tuple(f.n_free for f in self.families)
        self.n_free = int(sum(self.sizes))
        self._slices = []
        start = 0
        for n in self.sizes:
            self._slices.append(slice(start, start + n))
            start += n
        self._blocks = self._matrices(self.nodes)
        self._grids: dict[bytes, list[_Block]] = {}  # matrices at other time grids, by their bytes

    @property
    def method(self) -> str:
        return self.families[0].method

    @property
    def orders(self) -> tuple[int, ...]:
        return tuple(f.order for f in self.families)

    @property
    def free_ends(self) -> tuple[str, ...]:
        """The coordinates whose final value is free (theta of an orbit-raising transfer)."""
        return tuple(q for q, f in zip(self.coordinates, self.families, strict=True) if f.free_end)

    def _matrices(self, tau) -> list[_Block]:
        blocks = []
        for f in self.families:
            gh = [f.reduced(tau, d) for d in range(3)]
            blocks.append(_Block(tuple(g for g, _ in gh), tuple(h for _, h in gh)))
        return blocks

    #: Other time grids whose matrices are kept (the dense check's grid, the plots' samples).
    GRID_CACHE = 4

    def _grid(self, tau: np.ndarray) -> list[_Block]:
        """The matrices at ``tau``, computed once per grid (a solve's dense check and a result's
        sampling reuse the same grids)."""
        key = tau.tobytes()
        blocks = self._grids.get(key)
        if blocks is None:
            if len(self._grids) >= self.GRID_CACHE:
                self._grids.pop(next(iter(self._grids)))
            blocks = self._grids[key] = self._matrices(tau)
        return blocks

    def split(self, X):
        """Per coordinate views ``(X_r, X_theta, X_z)`` of a free-coefficient vector."""
        return tuple(X[s] for s in self._slices)

    def states(self, conditions, X, tau=None, ops: Ops = NUMPY) -> ShapedStates:
        """Shaped states at the stored nodes (``tau=None``) or at any scaled times.

        ``conditions`` is the output of :meth:`shaping.shapes.boundary.BoundaryModel.tau_conditions`.
        With ``ops=CASADI`` the result is a CasADi expression of symbolic conditions and X.
        """
        blocks = self._blocks if tau is None else self._grid(np.atleast_1d(np.asarray(tau, float)))
        out = []
        for blk, b, Xc in zip(blocks, conditions, self.split(X), strict=True):
            if ops.symbolic:
                bvec = ca.vertcat(*b)
                vals = [ca.mtimes(ca.DM(G), bvec) + (ca.mtimes(ca.DM(H), Xc) if H.shape[1] else 0)
                        for G, H in zip(blk.G, blk.H, strict=True)]
            else:
                bvec = np.array([np.asarray(v, dtype=float) for v in b])
                Xc = np.asarray(Xc, dtype=float)
                vals = [G @ bvec + H @ Xc for G, H in zip(blk.G, blk.H, strict=True)]
            out.extend(vals)
        return ShapedStates(self.coordinates, out)

    def fit(self, tau, samples, conditions, weights=None) -> np.ndarray:
        """Least-squares free coefficients reproducing ``samples = (r, theta, z)`` at ``tau`` while
        meeting the boundary conditions exactly (the boundary-forced fit of Taheri 2014, eq. (4.19)).
        A coordinate whose samples are ``None`` gets zero free coefficients.

        A coordinate's samples may also be a tuple ``(q, q', q'')`` of the value and its first two
        tau-derivatives, fitted together with ``weights[k] = (w0, w1, w2)`` (numbers or arrays per
        sample): a fit that must reproduce the motion, not only the path (a spiral's thrust is a
        fraction of a per cent of gravity, set by its derivatives)."""
        X = []
        tau = np.atleast_1d(np.asarray(tau, dtype=float))
        blocks = self._grid(tau)  # every start of a sweep fits on the same n_APP points
        for k, (f, q, b) in enumerate(zip(self.families, samples, conditions, strict=True)):
            if f.n_free == 0:
                continue
            if q is None:
                X.append(np.zeros(f.n_free))
                continue
            parts = q if isinstance(q, tuple) else (q,)
            w = (1.0, 1.0, 1.0) if weights is None or weights[k] is None else weights[k]
            rows, rhs = [], []
            for d, qd in enumerate(parts):
                G, H = blocks[k].G[d], blocks[k].H[d]
                wd = np.broadcast_to(np.asarray(w[d], dtype=float), tau.shape)[:, None]
                rows.append(wd * H)
                rhs.append(wd[:, 0] * (np.asarray(qd, dtype=float) - G @ np.asarray(b, dtype=float)))
            X.append(np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)[0])
        return np.concatenate(X) if X else np.zeros(0)

    def __repr__(self) -> str:
        return f"ShapeModel({self.method}, orders={self.orders}, nodes={self.nodes.size})"
