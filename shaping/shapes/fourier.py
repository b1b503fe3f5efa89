"""Finite Fourier series shape family (Taheri 2014, eqs. (4.6)-(4.16), Appendix C).

A coordinate with n terms is ``q(tau) = a_0 / 2 + sum_k (a_k cos(k pi tau) + b_k sin(k pi tau))``;
the coefficient vector is ``[a_0, a_1, b_1, ..., a_n, b_n]``. The boundary conditions eliminate
a_1, b_1, a_2, b_2, leaving the free vector ``[a_0, a_3, b_3, ..., a_n, b_n]`` (2n - 3 entries),
the layout of eq. (4.16). The elimination is done numerically by :class:`shaping.shapes.shape.ShapeFamily`
and reproduces the closed forms of eq. (4.12) (see tests).
"""

from __future__ import annotations

import numpy as np

from .shape import ShapeFamily


class Fourier(ShapeFamily):
    """Finite Fourier series with ``order`` terms (>= 2) for one coordinate."""

    method = "fourier"
    hull_bounded = False
    min_order = 2

    @staticmethod
    def n_coef_of(order: int) -> int:
        return 2 * int(order) + 1

    @property
    def fixed(self) -> tuple[int, int, int, int]:
        return (1, 2, 3, 4)

    @property
    def fixed_free_end(self) -> tuple[int, int, int]:
        """a_1, b_1, b_2 (Taheri's c_1, d_1, d_2 of eq. (B.6)): a_2 (c_2) joins the free vector."""
        return (1, 2, 4)

    def basis(self, tau, deriv: int = 0) -> np.ndarray:
        tau = np.atleast_1d(np.asarray(tau, dtype=float))
        out = np.zeros((tau.size, self.n_coef))
        if deriv == 0:
            out[:, 0] = 0.5
        k = np.arange(1, self.order + 1) * np.pi
        ph = k * tau[:, None]
        # d^d/dtau^d cos(k tau) = k^d cos(k tau + d pi/2); likewise for sin.
        shift = deriv * np.pi / 2.0
        out[:, 1::2] = k**deriv * np.cos(ph + shift)
        out[:, 2::2] = k**deriv * np.sin(ph + shift)
        return out
