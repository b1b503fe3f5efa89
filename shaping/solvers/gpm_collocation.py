"""Legendre-Gauss collocation for the GPM: Lagrange weights, differentiation and interpolation, the
LG points and weights of one segment (``Mesh``) and the layout of the decision vector (``Layout``).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.special import roots_legendre


def lagrange_weights(points: np.ndarray) -> np.ndarray:
    """Barycentric weights of a set of interpolation points."""
    diff = points[:, None] - points[None, :]
    np.fill_diagonal(diff, 1.0)
    return 1.0 / np.prod(diff, axis=1)


def differentiation_matrix(points: np.ndarray) -> np.ndarray:
    """D with D[i, j] = l_j'(points[i]) for the Lagrange basis of ``points``."""
    c = lagrange_weights(points)
    diff = points[:, None] - points[None, :]
    np.fill_diagonal(diff, 1.0)
    D = (c[None, :] / c[:, None]) / diff
    np.fill_diagonal(D, 0.0)
    np.fill_diagonal(D, -D.sum(axis=1))
    return D


def lagrange_interpolate(points: np.ndarray, values: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Values of the Lagrange interpolant through ``(points, values)`` (rows) at ``x``."""
    c = lagrange_weights(points)
    x = np.atleast_1d(np.asarray(x, dtype=float))
    d = x[:, None] - points[None, :]
    exact = np.isclose(d, 0.0, atol=1e-14)
    d[exact] = 1.0
    k = c[None, :] / d
    out = (k @ values) / k.sum(axis=1)[:, None]
    rows, cols = np.nonzero(exact)
    out[rows] = values[cols]
    return out


@dataclass(frozen=True)
class Layout:
    """Where each variable sits in the GPM's decision vector, shared by the graph, the packing
    of a guess and the unpacking of a solution: per segment the states (N + 1) x ns column-major,
    then per segment the controls N x 3, then the slacks N per segment, then T / T_ref and the
    departure offset."""

    K: int
    N: int
    ns: int
    P: int = 1  # duration variables (phases); one: the scaled time of flight

    @property
    def x_size(self) -> int:
        return (self.N + 1) * self.ns

    def x_start(self, k: int) -> int:
        return k * self.x_size

    @property
    def s_start(self) -> int:
        return self.K * self.x_size + self.K * self.N * 3

    @property
    def durations(self) -> slice:
        """The duration variables (T / T_ref, or each phase's duration / T_ref)."""
        return slice(-(self.P + 1), -1)

    def variables(self, Xv, Uv, Sv, Ts, dts):
        """``Ts``: the scaled time of flight, or a list of the phases' scaled durations."""
        Ts = list(Ts) if isinstance(Ts, list | tuple) else [Ts]
        return ca.vertcat(*[ca.vec(X) for X in Xv], *[ca.vec(U) for U in Uv], *Sv, *Ts, dts)

    def pack(self, Xs, Us, Ss, Ts, dts: float) -> np.ndarray:
        Ts = list(Ts) if isinstance(Ts, list | tuple) else [Ts]
        return np.concatenate([*(x.ravel(order="F") for x in Xs), *(u.ravel(order="F") for u in Us), *Ss, Ts, [dts]])

    def unpack(self, w: np.ndarray) -> tuple[list, list, list, float]:
        """``(X, U, Ts, dts)``: states and (scaled) controls per segment, the scaled durations
        (one: T / T_ref), the departure offset."""
        N, ns = self.N, self.ns
        X = [w[self.x_start(k):self.x_start(k) + self.x_size].reshape(N + 1, ns, order="F") for k in range(self.K)]
        u0 = self.K * self.x_size
        U = [w[u0 + k * N * 3:u0 + (k + 1) * N * 3].reshape(N, 3, order="F") for k in range(self.K)]
        return X, U, [float(v) for v in w[self.durations]], float(w[-1])


@dataclass(frozen=True)
class Mesh:
    """LG points of one segment on [-1, 1], with the start point -1 prepended for the state."""

    tau: np.ndarray
    w: np.ndarray
    D: np.ndarray  # (N, N + 1) on the points [-1, tau]
    state_points: np.ndarray

    @classmethod
    def build(cls, n: int) -> Mesh:
        tau, w = roots_legendre(n)
        pts = np.concatenate([[-1.0], tau])
        return cls(tau, w, differentiation_matrix(pts)[1:], pts)
