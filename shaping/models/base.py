"""The dynamics interface and the unit system a problem carries."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from ..core.constants import AU, MU_EARTH, MU_SUN, R_EARTH


@dataclass(frozen=True)
class Units:
    """A canonical unit system: length ``L`` (m) and time ``TIME`` (s) with the central body's
    gravitational parameter ``mu`` (m^3/s^2) equal to 1 (``TIME = sqrt(L^3 / mu)``)."""

    name: str
    L: float
    TIME: float
    mu: float
    #: The central body's radius (m): trajectories must stay above it (0: not checked).
    surface: float = 0.0

    @classmethod
    def canonical(cls, name: str, mu: float, length: float, surface: float = 0.0) -> Units:
        """The units in which a body of gravitational parameter ``mu`` (m^3/s^2) has mu = 1 at
        the length unit ``length`` (m); ``surface`` is the body's radius (m)."""
        if not (mu > 0 and length > 0 and math.isfinite(mu) and math.isfinite(length)):
            raise ValueError(f"units: mu and the length unit must be finite and > 0, got {mu!r}, {length!r}")
        if not (math.isfinite(surface) and surface >= 0):
            raise ValueError(f"units: the surface radius must be finite and >= 0, got {surface!r}")
        return cls(name, float(length), math.sqrt(length**3 / mu), float(mu), float(surface))

    @property
    def surface_du(self) -> float:
        """The central body's radius in length units."""
        return self.surface / self.L

    @property
    def V(self) -> float:
        """Velocity unit (m/s)."""
        return self.L / self.TIME

    @property
    def A(self) -> float:
        """Acceleration unit (m/s^2)."""
        return self.L / self.TIME**2



#: 1 AU and the Sun's mu = 1: 1 TIME = 58.13 days, a year is 2 pi.
HELIOCENTRIC = Units.canonical("heliocentric (AU, TU = year / 2 pi)", MU_SUN, AU)

#: The Earth's equatorial radius and mu = 1: 1 TIME = 806.8 s (Taheri 2014, section 2.4).
GEOCENTRIC = Units.canonical("geocentric (Earth radius, TU = 806.8 s)", MU_EARTH, R_EARTH, surface=R_EARTH)


@runtime_checkable
class Dynamics(Protocol):
    """A model of motion for shaping.

    ``coordinates`` are the shaped coordinates (one shape family each, in this order) and
    ``state_index`` their positions in the cylindrical state ``(r, theta, z)`` the boundary
    conditions and ephemerides give; ``controls`` names the components :meth:`control`
    returns. All quantities are canonical in ``units``.
    """

    name: str
    coordinates: tuple[str, ...]
    state_index: tuple[int, ...]
    controls: tuple[str, ...]
    units: Units
    residual_objective: bool  # the NLP minimises the residuals' squares instead of imposing them
    clockwise: bool  # a transfer may turn clockwise (a negative n_rev: a retrograde lunar orbit)

    def control(self, st, T, ops):
        """The control components a shaped trajectory needs (inverse dynamics): ``st`` holds
        the shaped coordinates and their first and second derivatives in scaled time tau,
        ``T`` the time of flight (canonical); any backend (numpy or CasADi, ``ops``)."""

    def control_cartesian(self, st, controls, ops):
        """The control as Cartesian (x, y, z) components at the shaped points."""

    def steer(self, vel, accel, ops=None):
        """The acceleration a forward integration applies at integrated velocity ``vel`` given
        the result's Cartesian thrust ``accel`` (the thrust itself when its direction is free;
        realigned with the velocity when the model fixes the direction): numbers, or on a
        symbolic backend ``ops`` its expression (the compiled flight's stages)."""

    def bodies(self) -> tuple:
        """``((centre, radius), ...)`` (m, the model's frame): solid bodies a flight stops at."""

    def flight_limits(self) -> list:
        """Functions of the integrated SI state that stay positive on a valid flight (the
        bodies' surfaces; a tangential-thrust model's velocity): the verification stops where
        one crosses zero."""

    def rhs(self, pos, vel, accel, ops, mu: float = 1.0):
        """Forward equations ``(r_dot, v_dot)`` of Cartesian position and velocity with the
        applied acceleration ``accel`` (the verification, the GPM's residual)."""

    def radius(self, st):
        """The distance to the central body at the shaped points (path constraint r >= R_MIN)."""

    def project(self, state):
        """A Cartesian state ``[x, y, z, vx, vy, vz]`` (the bodies') as the model sees it."""

    def residuals(self, st, T, ops) -> tuple:
        """Equality rows at the nodes where the control direction is constrained (e.g. thrust
        along the velocity); ``()`` when it is free."""
