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

import math
from dataclasses import dataclass

import numpy as np

from ..core.backend import NUMPY, Ops
from ..core.frames import cylindrical_vector_to_cartesian
from .twobody import TwoBodyPlanar


@dataclass(frozen=True)
class TangentialPlanar(TwoBodyPlanar):
    """Planar two-body motion, thrust along or against the velocity (Taheri 2014, chapter 2)."""

    name: str = "tangential-planar"
    #: The shape NLP minimises the residuals' sum of squares at the nodes (Taheri's fsolve /
    #: fmincon on an over-determined system: fewer free coefficients than discretisation
    #: points) instead of imposing them as equalities; the limit stays a constraint.
    residual_objective: bool = True

    #: Below this speed (m/s) the thrust's direction (the velocity's) is undefined: a flight
    #: whose velocity vanishes stops there (its thrust would flip sign at every step).
    STALL_SPEED = 1e-3

    def flight_limits(self) -> list:
        """The solid bodies (:meth:`TwoBody.flight_limits`) and a vanishing velocity."""
        return [*super().flight_limits(), lambda y: float(np.linalg.norm(y[3:])) - self.STALL_SPEED]

    def thrust_magnitude(self, st, T, ops: Ops = NUMPY):
        """The signed thrust acceleration T_a of eq. (2.11), ``(2 r_dot theta_dot + r theta_ddot)
        / cos(gamma)`` with ``cos(gamma) = r theta_dot / v``: positive along the velocity,
        negative against it (canonical)."""
        _, a_th = self.control(st, T, ops)
        rthd = st.r * st.th1
        return a_th * ops.sqrt(st.r1 * st.r1 + rthd * rthd) / rthd

    def control_cartesian(self, st, controls, ops: Ops = NUMPY):
        """The thrust a tangential-thrust spacecraft flies: T_a of eq. (2.11) along the shaped
        velocity. Where eq. (2.10) holds this is the inverse dynamics' ``(a_r, a_theta)``;
        between the points (least squares) only its transverse part is kept."""
        _, a_th = controls
        rd, rthd = st.r1, st.r * st.th1
        tan_gamma = rd / rthd
        return cylindrical_vector_to_cartesian(st.th, a_th * tan_gamma, a_th, 0.0 * a_th, ops)

    def steer(self, vel, accel, ops: Ops | None = None):
        """The thrust magnitude along (or against) the integrated velocity (none where the
        thrust is square to it): ``sign(a . v) |a| v / |v|``. Numbers: three floats, with
        numpy's dot products (the same bits as the array expression); on a symbolic ``ops``
        (the compiled flight, :mod:`shaping.solvers.dop853`) the same expression."""
        if ops is not None:
            dot = accel[0] * vel[0] + accel[1] * vel[1] + accel[2] * vel[2]
            sa = ops.sign(dot) * ops.sqrt(accel[0] * accel[0] + accel[1] * accel[1] + accel[2] * accel[2])
            vn = ops.sqrt(vel[0] * vel[0] + vel[1] * vel[1] + vel[2] * vel[2])
            return tuple(sa * vel[i] / vn for i in range(3))
        v, a = np.asarray(vel, dtype=float), np.asarray(accel, dtype=float)
        dot = float(a @ v)
        if dot == 0.0:
            return (0.0, 0.0, 0.0)
        sa = math.copysign(math.sqrt(float(a @ a)), dot)
        vn = math.sqrt(float(v @ v))
        vx, vy, vz = v.tolist()
        return (sa * vx / vn, sa * vy / vn, sa * vz / vn)

    def along_velocity(self, vel, magnitude, ops: Ops = NUMPY):
        """A thrust of signed ``magnitude`` along the velocity (against it when negative)."""
        v = ops.sqrt(vel[0] * vel[0] + vel[1] * vel[1] + vel[2] * vel[2])
        return tuple(magnitude * vel[i] / v for i in range(3))

    def residuals(self, st, T, ops: Ops = NUMPY, mu: float = 1.0) -> tuple:
        """Eq. (2.10) at the shaped points, in canonical time."""
        inv = 1.0 / T
        rd, rdd = st.r1 * inv, st.r2 * inv * inv
        thd, thdd = st.th1 * inv, st.th2 * inv * inv
        r = st.r
        rthd = r * thd
        return (r * r * (thd * rdd - rd * thdd) + thd * (mu - 2.0 * r * rd * rd) - rthd * rthd * rthd,)


TANGENTIAL_PLANAR = TangentialPlanar()
