"""Inverse dynamics: the thrust acceleration a shape needs (eq. (1) of Fan et al. 2020,
eqs. (4.1)-(4.3) of Taheri 2014), canonical units (mu = 1), any backend."""

from __future__ import annotations

from .backend import NUMPY, Ops
from .shape import ShapedStates


def thrust_acceleration(st: ShapedStates, T, ops: Ops = NUMPY, mu: float = 1.0):
    """Radial, transverse and axial thrust acceleration ``(a_r, a_theta, a_z)``.

    The states carry tau-derivatives; with ``d/dt = (1/T) d/dtau``:

        a_r     = (r'' - r theta'^2) / T^2 + mu r / s^3
        a_theta = (r theta'' + 2 r' theta') / T^2
        a_z     = z'' / T^2 + mu z / s^3,          s = sqrt(r^2 + z^2).
    """
    inv_t2 = 1.0 / (T * T)
    s2 = st.r * st.r + st.z * st.z
    grav = mu / (s2 * ops.sqrt(s2))
    a_r = (st.r2 - st.r * st.th1 * st.th1) * inv_t2 + grav * st.r
    a_th = (st.r * st.th2 + 2.0 * st.r1 * st.th1) * inv_t2
    a_z = st.z2 * inv_t2 + grav * st.z
    return a_r, a_th, a_z


def two_body_rhs(pos, vel, accel, ops: Ops = NUMPY, mu: float = 1.0):
    """Cartesian two-body equations with an applied acceleration: returns ``(r_dot, v_dot)``
    as 3-tuples. Used by the verification and by the optimal-control refinement."""
    x, y, z = pos
    r2 = x * x + y * y + z * z
    k = -mu / (r2 * ops.sqrt(r2))
    return tuple(vel), (k * x + accel[0], k * y + accel[1], k * z + accel[2])
