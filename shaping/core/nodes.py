"""Discretisation nodes and quadrature weights on the scaled time tau in [0, 1]."""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.special import eval_legendre, roots_jacobi


@lru_cache(maxsize=64)
def lgl_nodes(m: int) -> tuple[np.ndarray, np.ndarray]:
    """Legendre-Gauss-Lobatto nodes and weights mapped to [0, 1].

    The nodes include both ends, as eq. (12) of Fan et al. (2020) asks (``tau_1 = 0``,
    ``tau_m = 1``); the paper calls them Legendre-Gauss, which cannot contain the ends, so we
    read them as Lobatto points. The interior nodes are the roots of P'_{m-1}, i.e. of the Jacobi
    polynomial P^(1,1)_{m-2}; the weights are 2 / (m (m - 1) P_{m-1}(x)^2), halved for [0, 1].
    The rule integrates polynomials of degree 2m - 3 exactly.
    """
    if not isinstance(m, int | np.integer) or m < 3:
        raise ValueError(f"nodes: need at least 3 nodes, got {m!r}")
    interior = roots_jacobi(m - 2, 1.0, 1.0)[0]
    x = np.concatenate(([-1.0], interior, [1.0]))
    w = 2.0 / (m * (m - 1) * eval_legendre(m - 1, x) ** 2)
    x.setflags(write=False)
    tau = (x + 1.0) / 2.0
    wt = w / 2.0
    tau.setflags(write=False)
    wt.setflags(write=False)
    return tau, wt
