"""Heliocentric ecliptic J2000 ephemerides of planets and small bodies.

* Planets (Mercury..Neptune, the Earth meaning the Earth-Moon barycentre) from JPL's
  "Keplerian Elements for Approximate Positions of the Major Planets" (Standish), Table 1
  (J2000 elements with per-century rates, valid 1800-2050 AD). Velocities are the two-body
  velocities of the osculating elements (the rates are ignored there, as JPL's own recipe does).
* Small bodies from osculating elements at an epoch, propagated as two-body orbits: 1989ML,
  Tempel-1 and Dionysus carry the elements of Table 4.1 of Taheri (2014).
* Fixed Cartesian states (a point that does not move).

Every body evaluates in canonical units through the same kernel with numpy or CasADi
(:mod:`shaping.core.backend`), so the NLP differentiates the arrival state in the time of flight.
:meth:`Body.state_si` gives SI states for users.
"""

from __future__ import annotations

import math
import re
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from ..core.backend import NUMPY, Ops
from ..core.constants import DAY, JD_J2000, MJD_OFFSET
from ..core.kepler import elements_to_state, state_to_elements
from ..models.base import HELIOCENTRIC

#: The unit system of every body here: heliocentric, 1 AU and the Sun's mu = 1.
UNITS = HELIOCENTRIC

DEG = math.pi / 180.0

#: JPL approximate elements, Table 1 (1800 AD - 2050 AD): for each body the values at J2000 and
#: their rates per Julian century of a [au], e, I [deg], L [deg], long. perihelion [deg],
#: long. ascending node [deg].
JPL_TABLE1: dict[str, tuple[tuple[float, ...], tuple[float, ...]]] = {
    "mercury": (
        (0.38709927, 0.20563593, 7.00497902, 252.25032350, 77.45779628, 48.33076593),
        (0.00000037, 0.00001906, -0.00594749, 149472.67411175, 0.16047689, -0.12534081),
    ),
    "venus": (
        (0.72333566, 0.00677672, 3.39467605, 181.97909950, 131.60246718, 76.67984255),
        (0.00000390, -0.00004107, -0.00078890, 58517.81538729, 0.00268329, -0.27769418),
    ),
    "earth": (
        (1.00000261, 0.01671123, -0.00001531, 100.46457166, 102.93768193, 0.0),
        (0.00000562, -0.00004392, -0.01294668, 35999.37244981, 0.32327364, 0.0),
    ),
    "mars": (
        (1.52371034, 0.09339410, 1.84969142, -4.55343205, -23.94362959, 49.55953891),
        (0.00001847, 0.00007882, -0.00813131, 19140.30268499, 0.44441088, -0.29257343),
    ),
    "jupiter": (
        (5.20288700, 0.04838624, 1.30439695, 34.39644051, 14.72847983, 100.47390909),
        (-0.00011607, -0.00013253, -0.00183714, 3034.74612775, 0.21252668, 0.20469106),
    ),
    "saturn": (
        (9.53667594, 0.05386179, 2.48599187, 49.95424423, 92.59887831, 113.66242448),
        (-0.00125060, -0.00050991, 0.00193609, 1222.49362201, -0.41897216, -0.28867794),
    ),
    "uranus": (
        (19.18916464, 0.04725744, 0.77263783, 313.23810451, 170.95427630, 74.01692503),
        (-0.00196176, -0.00004397, -0.00242939, 428.48202785, 0.40805281, 0.04240589),
    ),
    "neptune": (
        (30.06992276, 0.00859048, 1.77004347, -55.12002969, 44.96476227, 131.78422574),
        (0.00026291, 0.00005105, 0.00035372, 218.45945325, -0.32241464, -0.00508664),
    ),
}

#: Taheri (2014), Table 4.1: a [AU], e, i, raan, argp, M [deg], epoch [MJD].
TAHERI_TABLE_4_1: dict[str, tuple[float, float, float, float, float, float, float]] = {
    "1989ml": (1.2721, 0.13649, 4.3782, 104.3571, 183.3249, 117.36689, 53900.0),
    "tempel-1": (3.14009, 0.51159, 10.5025, 68.8818, 179.3031, 203.23760, 56717.0),
    "dionysus": (2.2, 0.542, 13.6, 82.2, 204.2, 114.4232, 53400.0),
}


def _tu_since(jd, epoch_jd: float, units=UNITS):
    return (jd - epoch_jd) * (DAY / units.TIME)


def propagate_linear(p, dt, ops: Ops = NUMPY):
    """State of a body whose elements vary linearly in time.

    ``p = [a, a_dot, e, e_dot, i, i_dot, raan, raan_dot, argp, argp_dot, M, M_dot]`` (DU, rad,
    rates per TU) at ``dt = 0``; returns ``(pos, vel, mean_longitude)`` at ``dt`` TU. JPL's
    approximate planets (rates per century) and two-body orbits (only M moves) are both of
    this form, so one kernel serves every orbiting body, numerically and inside the NLP.
    """
    a, e, inc, raan, argp, M = (p[2 * k] + p[2 * k + 1] * dt for k in range(6))
    pos, vel = elements_to_state(a, e, inc, raan, argp, M, ops)
    return pos, vel, raan + argp + M


class Body(ABC):
    """A body with a heliocentric ecliptic J2000 trajectory (canonical units inside: ``units``).

    ``jd`` may be a float, a numpy array or a CasADi expression.
    """

    name: str
    units = UNITS

    @abstractmethod
    def linear_elements(self, jd0: float) -> np.ndarray | None:
        """The :func:`propagate_linear` parameters referred to ``jd0`` (``None`` for a fixed point)."""

    def state(self, jd, ops: Ops = NUMPY):
        """Position (DU) and velocity (DU/TU) as two 3-tuples."""
        pos, vel, _ = propagate_linear(self.linear_elements(self.ref_jd), _tu_since(jd, self.ref_jd, self.units), ops)
        return pos, vel

    @property
    def ref_jd(self) -> float:
        return JD_J2000

    def recentred(self, jd: float) -> Body | None:
        """A more exact model of this body about epoch ``jd`` for a re-solve there, or None
        (the default: the body's model is exact everywhere it is used; DE421 planets override it,
        :meth:`shaping.ephem.de421.DE421Body.recentred`)."""
        return None

    @property
    def semi_major_axis(self) -> float | None:
        """Semi-major axis in DU if the body is on an orbit, else ``None``."""
        return None

    def state_si(self, jd) -> np.ndarray:
        """State ``[x, y, z, vx, vy, vz]`` in m and m/s (shape (6,) or (len(jd), 6))."""
        pos, vel = self.state(np.asarray(jd, dtype=float))
        out = np.stack([np.broadcast_to(c, np.shape(jd)) for c in (*pos, *vel)], axis=-1)
        return out * np.array([self.units.L] * 3 + [self.units.V] * 3)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r})"


@dataclass(frozen=True, repr=False)
class JPLPlanet(Body):
    """A planet from JPL's approximate elements (Table 1)."""

    name: str

    def __post_init__(self) -> None:
        if self.name not in JPL_TABLE1:
            raise ValueError(f"body: no JPL approximate elements for {self.name!r}")

    def linear_elements(self, jd0: float) -> np.ndarray:
        base, rate = (np.asarray(v, dtype=float) for v in JPL_TABLE1[self.name])
        cy = (jd0 - JD_J2000) / 36525.0
        v = base + rate * cy
        per_tu = rate / (36525.0 * DAY / UNITS.TIME)
        a, e, inc, L, varpi, node = v
        da, de, dinc, dL, dvarpi, dnode = per_tu
        return np.array([a, da, e, de, inc * DEG, dinc * DEG, node * DEG, dnode * DEG,
                         (varpi - node) * DEG, (dvarpi - dnode) * DEG, (L - varpi) * DEG, (dL - dvarpi) * DEG])

    def elements(self, jd: float) -> tuple[float, ...]:
        """``(a [DU], e, i, raan, argp, M)`` at ``jd`` (angles in rad)."""
        return tuple(float(v) for v in self.linear_elements(float(jd))[::2])

    @property
    def semi_major_axis(self) -> float:
        return JPL_TABLE1[self.name][0][0]


@dataclass(frozen=True, repr=False)
class KeplerianBody(Body):
    """A body on a fixed two-body orbit given by osculating elements at ``epoch_jd``.

    Parameters are in DU and rad (of ``units``: heliocentric by default, 1 DU = 1 AU; a
    geocentric orbit takes ``units=shaping.models.GEOCENTRIC``, 1 DU = the Earth's radius); use
    :meth:`from_elements` for AU and degrees.
    """

    name: str
    a: float
    e: float
    inc: float
    raan: float
    argp: float
    M0: float
    epoch_jd: float
    units: object = UNITS

    def __post_init__(self) -> None:
        values = {"a": self.a, "e": self.e, "i": self.inc, "raan": self.raan, "argp": self.argp,
                  "M": self.M0, "epoch": self.epoch_jd}
        for key, value in values.items():
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise ValueError(f"elements.{key}: must be a finite number, got {value!r}")
        if self.a <= 0.0:
            raise ValueError(f"elements.a: must be > 0, got {self.a}")
        if not 0.0 <= self.e < 1.0:
            raise ValueError(f"elements.e: must satisfy 0 <= e < 1, got {self.e}")

    @classmethod
    def from_elements(cls, name: str, a_au: float, e: float, i_deg: float, raan_deg: float,
                      argp_deg: float, M_deg: float, epoch_jd: float) -> KeplerianBody:
        """Build from a [AU], e and angles in degrees at ``epoch_jd``."""
        return cls(name, a_au, e, i_deg * DEG, raan_deg * DEG, argp_deg * DEG, M_deg * DEG, epoch_jd)

    @classmethod
    def from_state(cls, name: str, state_si, epoch_jd: float) -> KeplerianBody:
        """The two-body orbit through a Cartesian state (m, m/s) at ``epoch_jd``."""
        s = np.asarray(state_si, dtype=float)
        if s.shape != (6,) or not np.all(np.isfinite(s)):
            raise ValueError(f"state: expected 6 finite numbers [x, y, z, vx, vy, vz], got {state_si!r}")
        try:
            a, e, inc, raan, argp, M = state_to_elements(s[:3] / UNITS.L, s[3:] / UNITS.V)
        except ValueError as exc:
            raise ValueError(f"state: {exc}") from exc
        return cls(name, a, e, inc, raan, argp, M, epoch_jd)

    @property
    def ref_jd(self) -> float:
        return self.epoch_jd

    def linear_elements(self, jd0: float) -> np.ndarray:
        n = math.sqrt(1.0 / self.a**3)
        M = self.M0 + n * _tu_since(jd0, self.epoch_jd, self.units)
        return np.array([self.a, 0.0, self.e, 0.0, self.inc, 0.0, self.raan, 0.0, self.argp, 0.0, M, n])

    @property
    def semi_major_axis(self) -> float:
        return self.a


@dataclass(frozen=True, repr=False)
class FixedState(Body):
    """A fixed point in space with a fixed velocity: the same state at every epoch."""

    name: str
    position: tuple[float, float, float]
    """Position in DU."""
    velocity: tuple[float, float, float]
    """Velocity in DU/TU."""
    units: object = UNITS
    """The unit system (and frame) of the state (heliocentric by default)."""

    @classmethod
    def from_si(cls, name: str, state_si, units=UNITS) -> FixedState:
        s = np.asarray(state_si, dtype=float)
        if s.shape != (6,) or not np.all(np.isfinite(s)):
            raise ValueError(f"state: expected 6 finite numbers [x, y, z, vx, vy, vz], got {state_si!r}")
        if np.hypot(s[0], s[1]) <= 0.0:
            raise ValueError("state: the position must be off the z axis (cylindrical r > 0)")
        return cls(name, tuple(s[:3] / units.L), tuple(s[3:] / units.V), units)

    def linear_elements(self, jd0: float) -> None:
        return None

    def state(self, jd, ops: Ops = NUMPY):
        zero = 0.0 * jd
        return tuple(p + zero for p in self.position), tuple(v + zero for v in self.velocity)


def _key(name: str) -> str:
    return re.sub(r"[\s_]+", "-", name.strip().lower())


_ALIASES = {
    "emb": "earth", "earth-moon-barycenter": "earth", "earth-moon-barycentre": "earth",
    "tempel1": "tempel-1", "9p/tempel": "tempel-1", "9p-tempel-1": "tempel-1",
    "1989-ml": "1989ml", "10302": "1989ml", "3671": "dionysus",
}


def builtin_bodies() -> list[str]:
    """Names of the built-in bodies."""
    return [*JPL_TABLE1, *TAHERI_TABLE_4_1]


def get_body(name: str) -> Body:
    """A built-in body by name (case-insensitive; ``earth`` is the Earth-Moon barycentre)."""
    if not isinstance(name, str):
        raise ValueError(f"body: expected a name, got {name!r}")
    key = _ALIASES.get(_key(name), _key(name))
    if key in JPL_TABLE1:
        return JPLPlanet(key)
    if key in TAHERI_TABLE_4_1:
        a, e, i, raan, argp, M, mjd = TAHERI_TABLE_4_1[key]
        return KeplerianBody.from_elements(key, a, e, i, raan, argp, M, mjd + MJD_OFFSET)
    raise ValueError(f"body: unknown body {name!r}; built-in bodies are {', '.join(builtin_bodies())}")

