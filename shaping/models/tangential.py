"""Planar two-body motion with the thrust along (or against) the velocity: Taheri (2014),
chapter 2, eqs. (2.5)-(2.11).

The shaped coordinates are r and theta (as :class:`shaping.models.TwoBodyPlanar`); the thrust the
shape needs, ``(a_r, a_theta)`` from eq. (2.5), must be parallel to the velocity
``(r_dot, r theta_dot)`` (eq. (2.9), the steering angle equal to the flight-path angle, eq. (2.6)).
That is one equality per node, the combined equation of motion (2.10)::

    f = r^2 (theta_dot r_ddot - r_dot theta_ddot) + theta_dot (mu - 2 r r_dot^2) - (r theta_dot)^3 = 0,

which is ``r (a_r r theta_dot - a_theta r_dot)``, the cross product of thrust and velocity times r.
The dissertation's systems have fewer free coefficients than discretisation points (Earth-Mars:
8 against 22), so the equations hold in least squares: the NLP minimises their sum of squares
subject to the limit (UFF without it, CFF with it). Where it holds,
``|a| = sqrt(a_r^2 + a_theta^2)`` is the tangential thrust magnitude T_a of eq. (2.11), so the
limit rows (|a| <= a_max) are eq. (2.11)'s without change. The residual is written in canonical
time (each tau-derivative divided by T), so it is of order one.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..backend import NUMPY, Ops
from .twobody import TwoBodyPlanar


@dataclass(frozen=True)
class TangentialPlanar(TwoBodyPlanar):
    """Planar two-body motion, thrust along or against the velocity (Taheri 2014, chapter 2)."""

    name: str = "tangential-planar"
    #: The shape NLP minimises the residuals' sum of squares at the nodes (Taheri's fsolve /
    #: fmincon on an over-determined system: fewer free coefficients than discretisation
    #: points) instead of imposing them as equalities; the limit stays a constraint.
    residual_objective: bool = True

    def residuals(self, st, T, ops: Ops = NUMPY, mu: float = 1.0) -> tuple:
        """Eq. (2.10) at the shaped points, in canonical time."""
        inv = 1.0 / T
        rd, rdd = st.r1 * inv, st.r2 * inv * inv
        thd, thdd = st.th1 * inv, st.th2 * inv * inv
        r = st.r
        rthd = r * thd
        return (r * r * (thd * rdd - rd * thdd) + thd * (mu - 2.0 * r * rd * rd) - rthd * rthd * rthd,)


TANGENTIAL_PLANAR = TangentialPlanar()
