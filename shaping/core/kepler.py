"""Two-body kernels: Kepler's equation, elements <-> Cartesian state (canonical units, mu = 1).

Pure numerical code, no I/O. Every function that the NLP needs inside its expression graph takes
an ``ops`` backend (:mod:`shaping.core.backend`) so the same formula serves numpy and CasADi.
"""

from __future__ import annotations

import math

import numpy as np

from .backend import NUMPY, Ops

TWO_PI = 2.0 * math.pi

#: Newton steps used when the anomaly is symbolic (no convergence test is possible in a graph).
#: With Danby's starting value this is machine precision for every e <= 0.95 (see tests).
SYMBOLIC_NEWTON_STEPS = 12


def wrap_pi(angle, ops: Ops = NUMPY):
    """Angle reduced to [-pi, pi)."""
    return angle - TWO_PI * ops.floor((angle + math.pi) / TWO_PI)


def eccentric_anomaly(M, e, ops: Ops = NUMPY, *, tol: float = 1e-14, max_iter: int = 60):
    """Solve Kepler's equation ``M = E - e sin E`` for 0 <= e < 1.

    The result is continuous in ``M`` (it carries the same whole number of turns as ``M``).
    Newton's method from Danby's start ``E0 = M + 0.85 e sign(sin M)`` converges for every
    elliptic case; numerically it iterates to ``tol``, symbolically it takes
    :data:`SYMBOLIC_NEWTON_STEPS` steps.

    References
    ----------
    Danby, J. M. A., "The solution of Kepler's equation III", Celest. Mech. 40 (1987).
    """
    Mr = wrap_pi(M, ops)
    E = Mr + 0.85 * e * ops.sign(ops.sin(Mr))
    if ops.symbolic:
        for _ in range(SYMBOLIC_NEWTON_STEPS):
            E = E - (E - e * ops.sin(E) - Mr) / (1.0 - e * ops.cos(E))
        return E + (M - Mr)
    if ops.name == "math":  # one value, Python floats
        for _ in range(max_iter):
            dE = (E - e * math.sin(E) - Mr) / (1.0 - e * math.cos(E))
            E -= dE
            if abs(dE) < tol:
                return E + (M - Mr)
        raise RuntimeError("Kepler's equation did not converge")  # pragma: no cover
    Mr = np.asarray(Mr, dtype=float)
    e = np.asarray(e, dtype=float)
    E = np.asarray(E, dtype=float)
    for _ in range(max_iter):
        dE = (E - e * np.sin(E) - Mr) / (1.0 - e * np.cos(E))
        E = E - dE
        if np.all(np.abs(dE) < tol):
            break
    else:  # pragma: no cover - Newton from Danby's start does not fail for e < 1
        raise RuntimeError("Kepler's equation did not converge")
    return E + (np.asarray(M, dtype=float) - Mr)


def elements_to_state(a, e, inc, raan, argp, M, ops: Ops = NUMPY, mu: float = 1.0):
    """Cartesian position and velocity from classical elements (angles in rad).

    Returns two 3-tuples ``(x, y, z), (vx, vy, vz)`` of scalars/arrays/symbols.
    """
    E = eccentric_anomaly(M, e, ops)
    cE, sE = ops.cos(E), ops.sin(E)
    q = ops.sqrt(1.0 - e * e)
    xp = a * (cE - e)
    yp = a * q * sE
    rn = a * (1.0 - e * cE)
    vfac = ops.sqrt(mu * a) / rn
    vxp = -vfac * sE
    vyp = vfac * q * cE
    cO, sO = ops.cos(raan), ops.sin(raan)
    cw, sw = ops.cos(argp), ops.sin(argp)
    ci, si = ops.cos(inc), ops.sin(inc)
    # Columns of R3(raan) R1(inc) R3(argp): perifocal P and Q axes in the reference frame.
    Px = cO * cw - sO * sw * ci
    Py = sO * cw + cO * sw * ci
    Pz = sw * si
    Qx = -cO * sw - sO * cw * ci
    Qy = -sO * sw + cO * cw * ci
    Qz = cw * si
    pos = (Px * xp + Qx * yp, Py * xp + Qy * yp, Pz * xp + Qz * yp)
    vel = (Px * vxp + Qx * vyp, Py * vxp + Qy * vyp, Pz * vxp + Qz * vyp)
    return pos, vel


def state_to_elements(r, v, mu: float = 1.0) -> tuple[float, float, float, float, float, float]:
    """Classical elements ``(a, e, i, raan, argp, M)`` of an elliptic state (numpy only).

    Angles in rad, in [0, 2 pi). Raises ``ValueError`` for a non-elliptic state.
    """
    r = np.asarray(r, dtype=float)
    v = np.asarray(v, dtype=float)
    rn = np.linalg.norm(r)
    energy = 0.5 * v @ v - mu / rn
    if not np.isfinite(energy) or energy >= 0.0:
        raise ValueError("state is not on an elliptic orbit (energy >= 0)")
    a = -mu / (2.0 * energy)
    h = np.cross(r, v)
    hn = np.linalg.norm(h)
    evec = np.cross(v, h) / mu - r / rn
    e = float(np.linalg.norm(evec))
    inc = math.acos(np.clip(h[2] / hn, -1.0, 1.0))
    node = np.array([-h[1], h[0], 0.0])
    nn = np.linalg.norm(node)
    # Equatorial or circular orbits: take the undefined angles as zero and keep the longitude.
    raan = math.atan2(node[1], node[0]) if nn > 1e-12 * hn else 0.0
    p_axis = np.array([math.cos(raan), math.sin(raan), 0.0])
    q_axis = np.cross(h / hn, p_axis)
    if e > 1e-12:
        argp = math.atan2(evec @ q_axis, evec @ p_axis)
        e_axis = evec / e
    else:
        argp = 0.0
        e_axis = p_axis
    nu = math.atan2(np.cross(e_axis, r) @ (h / hn), e_axis @ r)
    E = 2.0 * math.atan2(math.sqrt(1.0 - e) * math.sin(nu / 2.0), math.sqrt(1.0 + e) * math.cos(nu / 2.0))
    M = E - e * math.sin(E)
    return a, e, inc, raan % TWO_PI, argp % TWO_PI, M % TWO_PI
