"""Bezier shape family (Fan et al. 2020, eqs. (6)-(13)).

A coordinate of order n is ``q(tau) = sum_j B_{n,j}(tau) P_j`` with the Bernstein polynomials
``B_{n,j} = C(n, j) tau^j (1 - tau)^(n - j)`` (eq. (7)). The boundary conditions fix
P_0, P_1, P_{n-1}, P_n (eq. (11), with the time of flight in it: P_1 = q_i + T q_dot_i / n);
P_2 .. P_{n-2} are free. Order 3 has no free point: the analytic cubic case.
"""

from __future__ import annotations

import numpy as np
from scipy.special import comb

from .shape import ShapeFamily


def bernstein(n: int, tau: np.ndarray) -> np.ndarray:
    """Bernstein basis of degree ``n`` at ``tau``: shape (len(tau), n + 1); zeros for n < 0."""
    tau = np.asarray(tau, dtype=float)
    if n < 0:
        return np.zeros((tau.size, 0))
    j = np.arange(n + 1)
    return comb(n, j) * tau[:, None] ** j * (1.0 - tau[:, None]) ** (n - j)


class Bezier(ShapeFamily):
    """Bezier curve of a given order (>= 3) for one coordinate."""

    method = "bezier"
    hull_bounded = True
    min_order = 3

    @staticmethod
    def n_coef_of(order: int) -> int:
        return int(order) + 1

    @property
    def fixed(self) -> tuple[int, int, int, int]:
        n = self.order
        return (0, 1, n - 1, n)

    @property
    def fixed_free_end(self) -> tuple[int, int, int]:
        """P_0, P_1 and P_{n-1}: the last control point P_n (the final value) is free."""
        n = self.order
        return (0, 1, n - 1)

    def basis(self, tau, deriv: int = 0) -> np.ndarray:
        n = self.order
        tau = np.atleast_1d(np.asarray(tau, dtype=float))
        if deriv == 0:
            return bernstein(n, tau)
        # d/dtau of B_{n,j} = n (B_{n-1,j-1} - B_{n-1,j}); apply it `deriv` times.
        low = bernstein(n - deriv, tau)
        out = np.zeros((tau.size, n + 1))
        scale = 1.0
        for k in range(deriv):
            scale *= n - k
        for i in range(deriv + 1):  # finite-difference stencil of the control points
            coef = (-1.0) ** (deriv - i) * comb(deriv, i)
            out[:, i:i + low.shape[1]] += coef * low
        return scale * out


#: The papers' cubic (Fan et al. eqs. (18)-(19), Taheri's cubic polynomial, eq. (4.21)): the
#: order-3 curve through the four boundary conditions of a coordinate, which the first guess of
#: the NLP (:meth:`shaping.solvers.nlp.ShapingProblem.cubic_guess`) and the batched kernel
#: (:class:`shaping.shapes.batch.BatchShape`) both sample.
CUBIC = Bezier(3)
