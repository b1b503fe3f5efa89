"""The planar circular restricted three-body problem of the Earth and the Moon in the rotating
frame, in polar coordinates about either primary: Taheri (2014), chapter 5, eqs. (5.1)-(5.12).

Units (:data:`EARTH_MOON`): 1 DU = 384,400 km, G (M_earth + M_moon) = 1, so 1 TU = 4.3425 d
(the dissertation: 4.3424 d) and the frame turns at 1 rad/TU. The mass ratio
``mu = M_moon / (M_earth + M_moon)`` is 0.0121506 from the DE421 gravitational parameters
(the dissertation: 0.01215). The Earth sits at ``(-mu, 0)`` and the Moon at ``(1 - mu, 0)`` from
the barycentre.

A model's polar coordinates are centred on one primary (``primary = "earth"``: the escape and
intermediate phases, Earth-centred polar rotating; ``"moon"``: the capture phase); the other
primary then lies at ``(s, 0)``, s = +1 seen from the Earth, -1 seen from the Moon. With ``m_c``
and ``m_o`` the mass fractions of the centre and the other primary, ``d`` the distance to the
other (``d^2 = r^2 - 2 s r cos(theta) + 1``), the inverse dynamics are::

    a_r     = r'' - r (1 + theta')^2 + s m_o cos(theta) + m_c / r^2 + m_o (r - s cos(theta)) / d^3
    a_theta = r theta'' + 2 r' (1 + theta') - s m_o sin(theta) (1 - 1 / d^3),

eqs. (5.1)-(5.2) for the Earth (s = 1, m_o = mu) and (5.3)-(5.4) for the Moon (s = -1,
m_o = 1 - mu), derived again here from the barycentric rotating frame (a test checks them
against the forward equations). The thrust is along or against the *rotating-frame* velocity
(eq. (5.5), gamma = atan(r_dot / (r theta_dot))), so, as in chapter 2, the shape meets one
residual per point, ``r (a_r r theta_dot - a_theta r_dot)`` (Appendix D.1's combined equation),
in least squares; T_a is eq. (5.10) / (5.12).

Boundary states are rotating-frame Cartesian states about the model's primary
(``FixedState(..., units=EARTH_MOON)``); :func:`to_barycentric` and :func:`from_barycentric`
convert between the primaries' frames; :func:`jacobi` is the Jacobi constant (conserved
without thrust: the check of the forward equations).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..core.backend import NUMPY, Ops
from ..core.constants import EARTH_MOON_DISTANCE, MU_EARTH, MU_MOON, R_EARTH, R_MOON
from .base import Units
from .tangential import TangentialPlanar
from .twobody import TwoBodyPlanar

#: Moon / (Earth + Moon) from the DE421 gravitational parameters (Taheri: 0.01215).
MU_RATIO = MU_MOON / (MU_EARTH + MU_MOON)

#: The Earth-Moon system's canonical units, Earth-centred (the Earth's surface kept).
EARTH_MOON = Units.canonical("Earth-Moon rotating (384,400 km, TU = 4.3425 d), Earth-centred", MU_EARTH + MU_MOON,
                             EARTH_MOON_DISTANCE, surface=R_EARTH)
#: The same units seen from the Moon (its surface kept).
EARTH_MOON_LUNAR = replace(EARTH_MOON, name="Earth-Moon rotating (384,400 km, TU = 4.3425 d), Moon-centred",
                           surface=R_MOON)


def _geometry(primary: str, mass_ratio: float) -> tuple[float, float, float]:
    """``(s, m_c, m_o)``: the side of the other primary and the two mass fractions."""
    if primary == "earth":
        return 1.0, 1.0 - mass_ratio, mass_ratio
    if primary == "moon":
        return -1.0, mass_ratio, 1.0 - mass_ratio
    raise ValueError(f"primary: expected 'earth' or 'moon', got {primary!r}")


@dataclass(frozen=True)
class CR3BPPlanar(TangentialPlanar):
    """Planar Earth-Moon CR3BP in the rotating frame, polar coordinates about ``primary``,
    the thrust along or against the rotating-frame velocity."""

    units: Units = EARTH_MOON
    name: str = "cr3bp-planar-earth"
    primary: str = "earth"
    mass_ratio: float = MU_RATIO
    clockwise: bool = True
    #: ``"tangential"`` (Taheri's eq. (5.5): along or against the rotating-frame velocity, the
    #: equations met in least squares) or ``"free"`` (the thrust the shape needs, in any
    #: direction: every shape flies exactly, as the heliocentric models)
    steering: str = "tangential"

    def __post_init__(self) -> None:
        _geometry(self.primary, self.mass_ratio)
        if not 0.0 < self.mass_ratio < 0.5:
            raise ValueError(f"mass_ratio: expected 0 < mu < 0.5, got {self.mass_ratio!r}")
        if self.steering not in ("tangential", "free"):
            raise ValueError(f"steering: expected 'tangential' or 'free', got {self.steering!r}")
        if self.steering == "free" and self.residual_objective:
            object.__setattr__(self, "residual_objective", False)

    @property
    def tangential(self) -> bool:
        return self.steering == "tangential"

    def control_cartesian(self, st, controls, ops: Ops = NUMPY):
        if self.tangential:
            return super().control_cartesian(st, controls, ops)
        return TwoBodyPlanar.control_cartesian(self, st, controls, ops)

    def steer(self, vel, accel, ops: Ops | None = None):
        return super().steer(vel, accel, ops) if self.tangential else accel

    def flight_limits(self) -> list:
        return super().flight_limits() if self.tangential else TwoBodyPlanar.flight_limits(self)

    def bodies(self) -> tuple:
        """The Earth and the Moon (centre in m in this model's frame, radius in m)."""
        s, _, _ = _geometry(self.primary, self.mass_ratio)
        own, other = (R_EARTH, R_MOON) if self.primary == "earth" else (R_MOON, R_EARTH)
        return (((0.0, 0.0, 0.0), own), ((s * self.units.L, 0.0, 0.0), other))

    def control(self, st, T, ops: Ops = NUMPY, mu: float = 1.0):
        """``(a_r, a_theta)`` in the rotating frame (eqs. (5.1)-(5.4); tau-derivatives / T)."""
        s, m_c, m_o = _geometry(self.primary, self.mass_ratio)
        inv = 1.0 / T
        r, th = st.r, st.th
        rd, rdd = st.r1 * inv, st.r2 * inv * inv
        w, thdd = 1.0 + st.th1 * inv, st.th2 * inv * inv
        c, sn = ops.cos(th), ops.sin(th)
        d2 = r * r - 2.0 * s * r * c + 1.0
        d3 = d2 * ops.sqrt(d2)
        a_r = rdd - r * w * w + s * m_o * c + m_c / (r * r) + m_o * (r - s * c) / d3
        a_th = r * thdd + 2.0 * rd * w - s * m_o * sn * (1.0 - 1.0 / d3)
        return a_r, a_th

    def residuals(self, st, T, ops: Ops = NUMPY, mu: float = 1.0) -> tuple:
        """``r (a_r r theta_dot - a_theta r_dot)``: thrust parallel to the rotating velocity
        (none with free steering)."""
        if not self.tangential:
            return ()
        a_r, a_th = self.control(st, T, ops)
        inv = 1.0 / T
        return (st.r * (a_r * st.r * st.th1 * inv - a_th * st.r1 * inv),)

    def rhs(self, pos, vel, accel, ops: Ops = NUMPY, mu: float = 1.0):
        """Rotating-frame Cartesian equations about the model's primary, in SI (as the
        verification integrates): ``(r_dot, v_dot)``; ``mu`` is ignored (the units' own)."""
        u = self.units
        s, m_c, m_o = _geometry(self.primary, self.mass_ratio)
        L, V, A = u.L, u.V, u.A
        x, y, z = (p / L for p in pos)
        vx, vy, vz = (v / V for v in vel)
        ax, ay, az = (a / A for a in accel)
        r3 = (x * x + y * y + z * z) ** 1.5
        dx = x - s
        d3 = (dx * dx + y * y + z * z) ** 1.5
        fx = 2.0 * vy + (x - s * m_o) - m_c * x / r3 - m_o * dx / d3 + ax
        fy = -2.0 * vx + y - m_c * y / r3 - m_o * y / d3 + ay
        fz = -m_c * z / r3 - m_o * z / d3 + az
        return tuple(vel), (fx * A, fy * A, fz * A)

    def gravity_jacobian(self, x, y) -> np.ndarray:
        """The planar 2 x 2 Jacobian of :meth:`rhs`'s position terms (gravity of both
        primaries and the centrifugal term; canonical, about the model's primary) at ``(x, y)``:
        the variational equations' lower-left block, for the state-transition matrix of a
        coasting arc (:func:`shaping.missions.earthmoon.arc_need`)."""
        s, m_c, m_o = _geometry(self.primary, self.mass_ratio)
        jac = np.eye(2)
        for px, m in ((x, m_c), (x - s, m_o)):
            r2 = px * px + y * y
            d = np.array([px, y])
            jac += m * (3.0 * np.outer(d, d) / r2**2.5 - np.eye(2) / r2**1.5)
        return jac


#: The escape and intermediate phases' model (Earth-centred polar rotating).
CR3BP_EARTH = CR3BPPlanar()
#: The capture phase's model (Moon-centred polar rotating).
CR3BP_MOON = CR3BPPlanar(units=EARTH_MOON_LUNAR, name="cr3bp-planar-moon", primary="moon")
#: Earth-centred, the thrust free in direction (the intermediate arc by default:
#: :mod:`shaping.missions.earthmoon`).
CR3BP_EARTH_FREE = CR3BPPlanar(name="cr3bp-planar-earth-free", steering="free")


def to_barycentric(state, primary: str, mass_ratio: float = MU_RATIO) -> np.ndarray:
    """A rotating-frame state ``[x, y, z, vx, vy, vz]`` (canonical) about ``primary`` as a
    barycentric rotating-frame state."""
    out = np.array(state, dtype=float)
    out[..., 0] += -mass_ratio if primary == "earth" else 1.0 - mass_ratio
    _geometry(primary, mass_ratio)
    return out


def from_barycentric(state, primary: str, mass_ratio: float = MU_RATIO) -> np.ndarray:
    """The inverse of :func:`to_barycentric`."""
    out = np.array(state, dtype=float)
    out[..., 0] -= -mass_ratio if primary == "earth" else 1.0 - mass_ratio
    _geometry(primary, mass_ratio)
    return out


def jacobi(state, primary: str = "earth", mass_ratio: float = MU_RATIO) -> np.ndarray:
    """The Jacobi constant ``C = X^2 + Y^2 + 2 (1 - mu) / r_1 + 2 mu / r_2 - v^2`` of rotating
    canonical states about ``primary`` (conserved without thrust)."""
    b = to_barycentric(state, primary, mass_ratio)
    X, Y, Z = b[..., 0], b[..., 1], b[..., 2]
    r1 = np.sqrt((X + mass_ratio) ** 2 + Y**2 + Z**2)
    r2 = np.sqrt((X - 1.0 + mass_ratio) ** 2 + Y**2 + Z**2)
    v2 = b[..., 3] ** 2 + b[..., 4] ** 2 + b[..., 5] ** 2
    return X**2 + Y**2 + 2.0 * (1.0 - mass_ratio) / r1 + 2.0 * mass_ratio / r2 - v2


def circular_orbit_state(radius_m: float, angle: float = 0.0, primary: str = "earth", prograde: bool = True,
                         mass_ratio: float = MU_RATIO) -> np.ndarray:
    """The rotating-frame state (canonical, about ``primary``) of a circular two-body orbit of
    ``radius_m`` about that primary at polar angle ``angle``: inertial speed sqrt(m_c / r), the
    frame's rotation removed (Taheri's initial and final orbits, section 5.9)."""
    _, m_c, _ = _geometry(primary, mass_ratio)
    surface = R_EARTH if primary == "earth" else R_MOON
    if not (isinstance(radius_m, int | float) and math.isfinite(radius_m)):
        raise ValueError(f"radius: expected a finite orbit radius in m about the {primary}, got {radius_m!r}")
    if radius_m <= surface:
        raise ValueError(f"radius: a {radius_m / 1e3:,.1f} km orbit lies below the {primary}'s surface "
                         f"({surface / 1e3:,.1f} km; altitude {(radius_m - surface) / 1e3:,.1f} km)")
    r = radius_m / EARTH_MOON_DISTANCE
    v = math.sqrt(m_c / r) * (1.0 if prograde else -1.0)
    thd = v / r - 1.0  # rotating-frame angular rate
    c, s = math.cos(angle), math.sin(angle)
    return np.array([r * c, r * s, 0.0, -r * thd * s, r * thd * c, 0.0])


__all__ = ["CR3BPPlanar", "CR3BP_EARTH", "CR3BP_EARTH_FREE", "CR3BP_MOON", "EARTH_MOON", "EARTH_MOON_LUNAR", "MU_RATIO",
           "circular_orbit_state", "from_barycentric", "jacobi", "to_barycentric"]
