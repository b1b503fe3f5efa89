"""Initial radius profiles of Taheri (2014), section 2.3, for the shape NLP's first start.

The papers' default is the cubic polynomial in time for every coordinate (Taheri eqs. (2.16) -
(2.17) and appendix B.3, Fan et al. eqs. (18)-(19); :meth:`shaping.solvers.nlp.ShapingProblem.cubic_guess`).
Two more radius profiles serve other problem classes; theta stays the cubic (Taheri: "for the
polar angle Eq. (2.17) is used"):

* ``tanh`` (eqs. (2.14)-(2.15)): ``r = ((r_i + r_f) + (r_f - r_i) tanh((t - T/2) / omega)) / 2``,
  a gradual orbit change; the dissertation takes the width ``omega`` in [1, 3] TU/rad.
* ``two-cubic`` (eq. (2.18), appendix B.4): two cubics joined at ``t_m`` with zero slope there,
  from r_i to an extreme r_m and back to r_f, for phasing, where the radius returns to its
  initial value. The dissertation gives no r_m or t_m; the default is t_m = T/2 and r_m from
  the mean angular rate the phasing needs: the circular radius ``rbar = (dtheta / T)^(-2/3)`` of
  that rate (mu = 1), and r_m = 2 rbar - r_i, so that the mean radius of the two cubics (with
  zero end slopes, (r_i + r_m) / 2) is rbar (docs/conventions.md, "Planar FFS with tangential thrust").

Profiles take scaled time ``tau`` in [0, 1] and the radius conditions in scaled time,
``b = (r(0), r(1), r'(0), r'(1))`` with ``r' = T dr/dt``; the shape fit then forces the
boundary conditions exactly (Taheri eq. (4.19)), so a profile need not meet them itself.
"""

from __future__ import annotations

import math

import numpy as np

#: The radius profiles :class:`shaping.solvers.nlp.SolverOptions` ``guess`` accepts.
GUESSES = ("cubic", "tanh", "two-cubic")


def _hermite(s, y0, d0, y1, d1):
    """The cubic on s in [0, 1] with values y0, y1 and s-derivatives d0, d1 at its ends."""
    s2, s3 = s * s, s * s * s
    return (2 * s3 - 3 * s2 + 1) * y0 + (s3 - 2 * s2 + s) * d0 + (-2 * s3 + 3 * s2) * y1 + (s3 - s2) * d1


def tanh_profile(tau, b, T: float, omega: float = 2.0) -> np.ndarray:
    """Eq. (2.14) at scaled times ``tau`` (``omega`` in TU/rad, time unit of ``T``)."""
    if not (math.isfinite(omega) and omega > 0):
        raise ValueError(f"guess_width: the tanh width omega must be finite and > 0, got {omega!r}")
    tau = np.asarray(tau, float)
    r0, r1 = float(b[0]), float(b[1])
    return 0.5 * ((r0 + r1) + (r1 - r0) * np.tanh((tau - 0.5) * T / omega))


def phasing_extreme(r_i: float, dtheta: float, T: float) -> float:
    """The default r_m of the two-cubic profile: ``2 rbar - r_i``, ``rbar = (dtheta/T)^(-2/3)``."""
    if not (dtheta > 0 and T > 0):
        raise ValueError(f"guess: phasing needs a positive angle and time, got {dtheta!r}, {T!r}")
    return 2.0 * (dtheta / T) ** (-2.0 / 3.0) - r_i


def two_cubic_profile(tau, b, tau_m: float = 0.5, r_m: float | None = None) -> np.ndarray:
    """Eq. (2.18) at scaled times ``tau``: cubics (r_i, r_i') -> (r_m, 0) on [0, tau_m] and
    (r_m, 0) -> (r_f, r_f') on [tau_m, 1] (appendix B.4's conditions, in Hermite form)."""
    if not 0.0 < tau_m < 1.0:
        raise ValueError(f"guess_join: the join must lie strictly inside the flight (0 < tau_m < 1), got {tau_m!r}")
    if r_m is None or not math.isfinite(r_m) or r_m <= 0:
        raise ValueError(f"guess_extreme: need a finite radius r_m > 0, got {r_m!r}")
    tau = np.asarray(tau, float)
    r0, r1, d0, d1 = (float(v) for v in b)
    first = _hermite(tau / tau_m, r0, d0 * tau_m, r_m, 0.0)
    second = _hermite((tau - tau_m) / (1.0 - tau_m), r_m, 0.0, r1, d1 * (1.0 - tau_m))
    return np.where(tau <= tau_m, first, second)
