"""Batched evaluation of one shape model over many transfers at once, in numpy.

The environments (and anything else that evaluates many shapes without solving) need the
thrust a shape requires, its delta-V and its peak over the limit for thousands of transfers per
second. :class:`BatchShape` holds what depends only on the shape model (the basis blocks of
:class:`shaping.shapes.shape.ShapeModel` at its nodes, the quadrature weights, and the papers' cubic
guess as a fixed linear map of the boundary conditions); :class:`BatchBoundary` holds the
boundary conditions of a batch of transfers from Earth-like departures to orbiting targets,
as arrays. Both evaluate the same kernels as the NLP (``ShapeModel`` blocks,
the 3D two-body model's ``control`` (:data:`shaping.models.TWO_BODY`),
:func:`shaping.shapes.boundary.arrival_cylindrical`),
with numpy arrays in place of CasADi symbols: no second copy of the dynamics.

Every array has the batch as its first axis; canonical units (DU, rad, TU).
"""

from __future__ import annotations

import numpy as np

from ..core.backend import MATH, NUMPY
from ..core.frames import cartesian_to_cylindrical
from ..core.kepler import TWO_PI
from ..core.nodes import lgl_nodes
from ..ephem.ephemeris import propagate_linear
from ..models import TWO_BODY
from .bezier import CUBIC
from .boundary import arrival_cylindrical, hohmann_tof_estimate
from .families import family_spec
from .shape import ShapedStates, ShapeModel


class BatchShape:
    """A shape model prepared for batched evaluation.

    Parameters
    ----------
    shape
        The shape model (Lobatto nodes, as :func:`shaping.solvers.nlp.build_shape` makes).
    n_app
        Points of the cubic-guess fit (as :class:`shaping.solvers.nlp.SolverOptions`).
    """

    def __init__(self, shape: ShapeModel, n_app: int = 300) -> None:
        self.shape = shape
        m = shape.nodes.size
        tau, w = lgl_nodes(m)
        if not np.allclose(tau, shape.nodes):
            raise ValueError("shape: batched evaluation needs a shape model on Lobatto nodes (build_shape)")
        self.weights = np.asarray(w)
        self.m = m
        self.n_free = shape.n_free
        self.sizes = shape.sizes
        edges = np.concatenate([[0], np.cumsum(shape.sizes)]).astype(int)
        self._slices = [slice(a, b) for a, b in zip(edges[:-1], edges[1:], strict=True)]
        # per coordinate one matrix [G_d | H_d] for d = 0, 1, 2 stacked: (3 m, 4 + n_q), so the
        # states of a batch are one product [b_q, X_q] M_q^T
        self._M = [np.ascontiguousarray(np.concatenate([np.concatenate([G, H], axis=1) for G, H in
                                                        zip(blk.G, blk.H, strict=True)], axis=0).T)
                   for blk in shape._blocks]
        # The papers' guess (shaping.solvers.nlp.ShapingProblem.cubic_guess) is linear in the four
        # boundary conditions of each coordinate: X_q = A_q b_q.
        tau_app = lgl_nodes(n_app)[0]
        cubic = CUBIC
        C = cubic.basis(tau_app) @ np.column_stack([cubic.coefficients(e, []) for e in np.eye(4)])
        self._A = []
        spec = family_spec(shape.method)
        for fam, coord in zip(shape.families, shape.coordinates, strict=True):
            if fam.n_free == 0 or not spec.fitted(coord):
                self._A.append(np.zeros((fam.n_free, 4)))
                continue
            G, H = fam.reduced(tau_app, 0)
            self._A.append(np.linalg.lstsq(H, C - G, rcond=None)[0])

    def paper_guess(self, cond: np.ndarray) -> np.ndarray:
        """Free coefficients of the papers' cubic guess, ``(B, n_free)``, from the conditions
        ``(B, 3, 4)`` (:meth:`BatchBoundary.conditions`)."""
        return np.concatenate([cond[:, q, :] @ A.T for q, A in enumerate(self._A)], axis=1)

    def split(self, X: np.ndarray) -> list[np.ndarray]:
        return [X[:, sl] for sl in self._slices]

    def states(self, cond: np.ndarray, X: np.ndarray) -> ShapedStates:
        """Shaped states ``(B, m)`` at the nodes."""
        out = []
        m = self.m
        for q, Xq in enumerate(self.split(X)):
            v = np.concatenate([cond[:, q, :], Xq], axis=1) @ self._M[q]
            out.extend(v[:, d * m:(d + 1) * m] for d in range(3))
        return ShapedStates(self.shape.coordinates, out)

    def evaluate(self, cond: np.ndarray, X: np.ndarray, T: np.ndarray) -> dict:
        """Thrust acceleration at the nodes ``(B, m)`` per component, |a| ``(B, m)``, delta-V
        ``(B,)`` (node quadrature, as the NLP) and whether each shape is physical (r > 0 and
        finite at every node), all canonical."""
        st = self.states(cond, X)
        Tc = np.asarray(T, dtype=float)[:, None]
        with np.errstate(all="ignore"):
            ar, ath, az = TWO_BODY.control(st, Tc, NUMPY)
            a = np.sqrt(ar * ar + ath * ath + az * az)
            dv = Tc[:, 0] * (a @ self.weights)
        physical = np.all(st.r > 0.0, axis=1) & np.all(np.isfinite(a), axis=1) & (Tc[:, 0] > 0)
        return {"a_r": ar, "a_theta": ath, "a_z": az, "accel": a, "delta_v": dv, "physical": physical,
                "r": st.r}


class BatchBoundary:
    """Boundary conditions of a batch of transfers to orbiting targets.

    Parameters
    ----------
    departure
        Cylindrical departure states ``(B, 6)``.
    target
        :func:`shaping.ephem.ephemeris.propagate_linear` parameters of the targets referred to each
        departure epoch, ``(B, 12)``.
    tof_bounds
        ``(B, 2)`` time-of-flight bounds (TU).
    tof_ref
        ``(B,)`` reference times of flight (TU) at which eq. (5) sets the revolution count.
    n_rev
        ``(B,)`` revolutions, or None for eq. (5) of Fan et al. (as
        :meth:`shaping.shapes.boundary.BoundaryModel.auto_n_rev`).
    """

    def __init__(self, departure, target, tof_bounds, tof_ref, n_rev=None) -> None:
        self.departure = np.asarray(departure, dtype=float)
        self.target = np.asarray(target, dtype=float)
        self.tof_bounds = np.asarray(tof_bounds, dtype=float)
        self.tof_ref = np.asarray(tof_ref, dtype=float)
        B = self.departure.shape[0]
        if self.departure.shape != (B, 6) or self.target.shape != (B, 12) or self.tof_bounds.shape != (B, 2):
            raise ValueError("batch: departure (B, 6), target (B, 12) and tof_bounds (B, 2) must agree")
        th_i = self.departure[:, 1]
        arr0 = self._arrival(np.zeros(B), self.tof_ref)
        self._arr_ref = np.column_stack(arr0)  # at tof_ref with no turns: reused by arrival(tof_ref)
        delta = arr0[1] - th_i
        if n_rev is None:
            th_f = th_i + np.mod(arr0[1] - th_i, TWO_PI)
            n = (th_i + 0.5 * (self.departure[:, 4] + arr0[4]) * self.tof_ref - th_f) / TWO_PI
            n_rev = np.maximum(0, np.rint(n)).astype(int)
        self.n_rev = np.asarray(n_rev, dtype=int)
        self._base_turns = TWO_PI * (-np.floor(delta / TWO_PI))

    def take(self, idx) -> BatchBoundary:
        """The sub-batch ``idx`` (an index array or slice), without recomputing anything."""
        out = object.__new__(BatchBoundary)
        for k in ("departure", "target", "tof_bounds", "tof_ref", "n_rev", "_base_turns", "_arr_ref"):
            setattr(out, k, getattr(self, k)[idx])
        return out

    def _arrival(self, turns, T):
        if self.target.shape[0] == 1:  # one problem: Python floats are ten times cheaper than arrays
            st = arrival_cylindrical("orbit", [float(v) for v in self.target[0]], float(np.asarray(turns).ravel()[0]),
                                     float(np.asarray(T).ravel()[0]), MATH)
            return tuple(np.array([v]) for v in st)
        return arrival_cylindrical("orbit", self.target.T, turns, T, NUMPY)

    def turns(self, n_rev=None) -> np.ndarray:
        """The 2 pi K added to the targets' azimuths for ``n_rev`` revolutions (default the set
        ones), as :class:`shaping.shapes.boundary.BoundaryModel`."""
        n = self.n_rev if n_rev is None else np.asarray(n_rev)
        return self._base_turns + TWO_PI * n

    def arrival(self, T, n_rev=None) -> np.ndarray:
        """Cylindrical arrival states ``(B, 6)`` at times of flight ``T`` ``(B,)``."""
        if T is self.tof_ref:
            out = self._arr_ref.copy()
            out[:, 1] += self.turns(n_rev)
            return out
        return np.stack(np.broadcast_arrays(*self._arrival(self.turns(n_rev), np.asarray(T, dtype=float))), axis=1)

    def conditions(self, T, n_rev=None) -> np.ndarray:
        """``(B, 3, 4)``: for r, theta, z the conditions ``[q(0), q(1), q'(0), q'(1)]`` in scaled
        time (as :meth:`shaping.shapes.boundary.BoundaryModel.tau_conditions`)."""
        T = np.asarray(T, dtype=float)
        d = self.departure
        a = self.arrival(T, n_rev)
        out = np.empty((d.shape[0], 3, 4))
        out[:, :, 0] = d[:, :3]
        out[:, :, 1] = a[:, :3]
        out[:, :, 2] = T[:, None] * d[:, 3:]
        out[:, :, 3] = T[:, None] * a[:, 3:]
        return out


def orbit_parameters(a, e, inc, raan, argp, M, epoch_offset_tu=0.0) -> np.ndarray:
    """``(B, 12)`` :func:`shaping.ephem.ephemeris.propagate_linear` parameters of two-body orbits
    (DU, rad) whose mean anomaly is ``M`` at the departure epoch (plus ``epoch_offset_tu``)."""
    a = np.asarray(a, dtype=float)
    n = a ** -1.5
    zero = np.zeros_like(a)
    M0 = np.asarray(M, dtype=float) + n * epoch_offset_tu
    return np.column_stack([a, zero, e, zero, inc, zero, raan, zero, argp, zero, M0, n])


def departure_states(params_j2000: np.ndarray, dt_tu) -> np.ndarray:
    """Cylindrical states ``(B, 6)`` of a body with :func:`propagate_linear` parameters
    ``params_j2000`` (12,) at ``dt_tu`` (B,) TU from their epoch."""
    pos, vel, _ = propagate_linear(params_j2000, np.asarray(dt_tu, dtype=float), NUMPY)
    return np.column_stack(cartesian_to_cylindrical(pos, vel, NUMPY))


def tof_reference(r1, r2, max_accel, bounds) -> np.ndarray:
    """T_APP of eq. (17) per transfer, clipped to its bounds ``(B, 2)`` (TU)."""
    return np.clip(hohmann_tof_estimate(r1, np.asarray(r2, float), np.asarray(max_accel, float)),
                   bounds[:, 0], bounds[:, 1])


__all__ = ["BatchShape", "BatchBoundary", "orbit_parameters", "departure_states", "tof_reference"]
