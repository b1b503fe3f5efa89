"""Cylindrical and Cartesian coordinates: states and vectors, for numpy, CasADi or floats
(:class:`shaping.core.backend.Ops`). The lowest layer the models of motion and the boundary
conditions share."""

from __future__ import annotations

from .backend import NUMPY, Ops


def cartesian_to_cylindrical(pos, vel, ops: Ops = NUMPY):
    """``(r, theta, z, r_dot, theta_dot, z_dot)`` of a Cartesian state (theta in (-pi, pi])."""
    x, y, z = pos
    vx, vy, vz = vel
    r2 = x * x + y * y
    r = ops.sqrt(r2)
    return r, ops.atan2(y, x), z, (x * vx + y * vy) / r, (x * vy - y * vx) / r2, vz


def cylindrical_to_cartesian(r, theta, z, r_dot, theta_dot, z_dot, ops: Ops = NUMPY):
    """Cartesian position and velocity (two 3-tuples) of a cylindrical state."""
    c, s = ops.cos(theta), ops.sin(theta)
    vt = r * theta_dot
    return (r * c, r * s, z), (r_dot * c - vt * s, r_dot * s + vt * c, z_dot)


def cylindrical_vector_to_cartesian(theta, v_r, v_theta, v_z, ops: Ops = NUMPY):
    """Rotate a vector with radial, transverse, axial components to Cartesian components."""
    c, s = ops.cos(theta), ops.sin(theta)
    return v_r * c - v_theta * s, v_r * s + v_theta * c, v_z
