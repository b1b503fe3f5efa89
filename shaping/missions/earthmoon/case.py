"""The Earth-Moon cases of Taheri 2014, Table 5.6: the phases' shape settings, a case read from
``scenarios/earth-moon/*.toml``, one outer point and its phases' cache keys, and the outer
level's grids and the continuous flight's problems."""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

from ...core.constants import MU_EARTH, MU_MOON, R_EARTH, R_MOON
from ...models.cr3bp import (
    EARTH_MOON,
)
from ..perkins import nondimensional_acceleration, spiral
from .settings import SETTINGS

TWO_PI = 2.0 * math.pi


logger = logging.getLogger(__name__)


#: The rotating frame's rate (rad/s).
OMEGA = 1.0 / EARTH_MOON.TIME


#: The reference epoch of the phases' transfers (the CR3BP is autonomous; it only labels).
EPOCH = 2451545.0


@dataclass(frozen=True)
class PhaseShape:
    """A phase's Fourier terms and nodes: ``ppr`` points per revolution of the spiral's
    largest revolution count (eq. (5.19)) or a fixed number of ``points``."""

    n_r: int
    n_theta: int
    ppr: float | None = None
    points: int | None = None

    def __post_init__(self) -> None:
        for key in ("n_r", "n_theta"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int) or v < 2:
                raise ValueError(f"{key}: expected a whole number of Fourier terms >= 2, got {v!r}")
        if (self.ppr is None) == (self.points is None):
            raise ValueError("ppr: give either points per revolution (ppr) or a number of points")
        v = self.ppr if self.ppr is not None else self.points
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
            raise ValueError(f"{'ppr' if self.ppr is not None else 'points'}: expected a number > 0, got {v!r}")

    @property
    def n_free(self) -> int:
        return 2 * (self.n_r + self.n_theta) - 6

    def nodes(self, n_rev_max: int) -> int:
        """Eq. (5.19)'s points, and never fewer than ``SETTINGS.nodes_per_free`` per free coefficient:
        with fewer nodes than coefficients (the dissertation's intermediate arcs: 20 points for
        34 coefficients) the equations hold at the nodes and nowhere between them."""
        m = int(self.points) if self.points is not None else int(round((n_rev_max + 1) * self.ppr))
        return max(m, SETTINGS.nodes_per_free * self.n_free)


@dataclass(frozen=True)
class EarthMoonCase:
    """A transfer from a circular Earth orbit to a circular lunar orbit (Table 5.6's inputs)."""

    name: str
    h_initial_km: float
    h_final_km: float
    max_accel: float
    """Thrust-acceleration limit (m/s^2), every phase."""
    prograde: bool = True
    """Whether the final lunar orbit is prograde."""
    escape: PhaseShape = PhaseShape(6, 8, ppr=10)
    intermediate: PhaseShape = PhaseShape(10, 10, points=20)
    capture: PhaseShape = PhaseShape(4, 6, ppr=10)
    theta_fc_deg: float = 270.0
    margin: float = 0.95
    """The spirals of the end conditions fly at this fraction of the limit."""
    tm_days: tuple[float, float] = (3.0, 10.0)
    intermediate_steering: str = "free"
    """The intermediate arc's thrust: ``"free"`` in direction (default; it flies exactly) or
    ``"tangential"`` as the dissertation (least squares: docs/conventions.md)."""
    verify_tol_km: float = 100.0
    """A phase counts only if its CR3BP flight ends within this of the next phase's start (or
    the lunar orbit): the issue's bar; Table 5.6's long spirals (cases 3-4) set the package's
    1e-3 DU (384.4 km) in their scenarios."""
    spirals_in: str = "cr3bp"
    """Where the spirals of the end conditions are flown: ``"cr3bp"`` (default: the model's own
    equations, the other primary's pull included) or ``"two-body"`` (about the central body
    alone, as Perkins' mean path the dissertation reads them from)."""
    reference: dict = field(default_factory=dict)
    """The dissertation's numbers for the case (reports only)."""
    description: str = ""
    expected_time_s: float | None = None
    """Whole-process time of ``shaping solve`` on one core (``shaping list`` shows it)."""

    def __post_init__(self) -> None:
        for key in ("h_initial_km", "h_final_km", "max_accel", "margin", "theta_fc_deg", "verify_tol_km"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ValueError(f"{key}: expected a finite number, got {v!r}")
        if not self.max_accel > 0:
            raise ValueError(f"max_accel: the thrust-acceleration limit must be > 0 m/s^2, got {self.max_accel!r}")
        if not self.verify_tol_km > 0:
            raise ValueError(f"verify_tol_km: expected a tolerance > 0 km, got {self.verify_tol_km!r}")
        if not 0.0 < self.margin <= 1.0:
            raise ValueError(f"margin: expected a fraction in (0, 1], got {self.margin!r}")
        if self.spirals_in not in ("cr3bp", "two-body"):
            raise ValueError(f"spirals_in: expected 'cr3bp' or 'two-body', got {self.spirals_in!r}")
        if self.intermediate_steering not in ("free", "tangential"):
            raise ValueError(f"intermediate_steering: expected 'free' or 'tangential', "
                             f"got {self.intermediate_steering!r}")
        if self.h_initial_km <= 0:
            raise ValueError(f"h_initial_km: the initial orbit's altitude must be above the Earth's surface, "
                             f"got {self.h_initial_km!r} km")
        if self.h_final_km <= 0:
            raise ValueError(f"h_final_km: the final orbit's altitude must be above the Moon's surface, "
                             f"got {self.h_final_km!r} km")
        lo, hi = self.tm_days
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi):
            raise ValueError(f"tm_days: expected 0 < min <= max days for the intermediate arc, got {self.tm_days!r}")

    @property
    def r_initial(self) -> float:
        return R_EARTH + self.h_initial_km * 1e3

    @property
    def r_final(self) -> float:
        return R_MOON + self.h_final_km * 1e3

    def spirals(self):
        """The escape and capture spirals at ``margin`` x the limit (:func:`shaping.missions.perkins.spiral`)."""
        a_e = nondimensional_acceleration(self.margin * self.max_accel, MU_EARTH, self.r_initial)
        a_c = nondimensional_acceleration(self.margin * self.max_accel, MU_MOON, self.r_final)
        return spiral(a_e), spiral(a_c)

    def escape_times(self) -> tuple[float, float]:
        """The spirals' escape times TE (s): the upper bounds of eq. (5.26)."""
        se, sc = self.spirals()
        return se.escape_time_s(self.r_initial, MU_EARTH), sc.escape_time_s(self.r_final, MU_MOON)

    def n_rev_max(self) -> tuple[int, int]:
        """Eq. (5.20): whole turns of each spiral to escape (inertial)."""
        se, sc = self.spirals()
        return (int(se.at(se.t_escape)["angle"][0] // TWO_PI), int(sc.at(sc.t_escape)["angle"][0] // TWO_PI))


@dataclass(frozen=True)
class Outer:
    """The outer level's variables: the spirals' times (s) and the escape's final angle (rad)."""

    T_e: float
    T_c: float
    theta_fe: float
    T_m: float | None = None
    """The intermediate arc's time (s); None: free within ``EarthMoonCase.tm_days``."""
    theta_fc: float | None = None
    """The capture's final polar angle (rad, Moon-centred rotating frame); None: the case's
    ``theta_fc_deg`` (the dissertation's fixed 270 deg)."""

    def fc(self, case: EarthMoonCase) -> float:
        """theta_f,c (rad) of this point for ``case``."""
        return math.radians(case.theta_fc_deg) if self.theta_fc is None else float(self.theta_fc)


def wrap_angle(angle: float) -> float:
    return (angle + math.pi) % TWO_PI - math.pi


PHASES = ("escape", "intermediate", "capture")


def _angle_key(angle: float) -> float:
    """An angle as a cache key: wrapped to [-pi, pi) and rounded to 1e-12 rad, so that the same
    direction written as 195 deg or -165 deg is one key."""
    return round(wrap_angle(float(angle)), 12)


def phase_keys(outer: Outer, case: EarthMoonCase) -> dict:
    """The cache keys of the phases' results (the capture depends on T_c and theta_f,c, the
    escape on T_e and theta_f,e; the intermediate on all of them and T_m); the angles as
    :func:`_angle_key`, an unset theta_f,c as the case's."""
    fe, fc = _angle_key(outer.theta_fe), _angle_key(outer.fc(case))
    return {"escape": ("escape", outer.T_e, fe), "capture": ("capture", outer.T_c, fc),
            "intermediate": ("intermediate", outer.T_e, fe, outer.T_m, outer.T_c, fc)}


def _case_dir():
    from importlib import resources

    return resources.files("shaping") / "scenarios" / "earth-moon"


def builtin_cases() -> list[str]:
    """The built-in Earth-Moon scenarios (Table 5.6: ``earth-moon-1`` .. ``earth-moon-4``)."""
    return sorted(p.name[:-5] for p in _case_dir().iterdir() if p.name.endswith(".toml"))


def is_case(name_or_path: str) -> bool:
    """Whether ``name_or_path`` is a built-in Earth-Moon scenario or a file with an
    ``[earth_moon]`` table."""
    from pathlib import Path

    text = str(name_or_path)
    if text in builtin_cases():
        return True
    path = Path(text)
    if path.is_file() and path.suffix == ".toml":
        import tomllib

        try:
            return "earth_moon" in tomllib.loads(path.read_text(encoding="utf-8"))
        except (tomllib.TOMLDecodeError, UnicodeDecodeError, OSError):
            return False
    return False


_CASE_KEYS = {"h_initial_km", "h_final_km", "max_accel_m_s2", "prograde", "escape", "intermediate", "capture",
              "theta_fc_deg", "margin", "tm_days", "intermediate_steering", "spirals_in", "verify_tol_km"}


_PHASE_KEYS = {"n_r", "n_theta", "ppr", "points"}


_CASE_TOP_KEYS = {"description", "expected_time_s", "earth_moon", "reference"}


def load_case(name_or_path: str) -> EarthMoonCase:
    """An Earth-Moon scenario by built-in name or TOML path (``[earth_moon]`` and an optional
    ``[reference]`` table); a bad key or value is named (``earth_moon.escape.n_r: ...``)."""
    import tomllib
    from pathlib import Path

    from ...config import ConfigError, expected_time, read_toml, reject_unknown, subtable

    text = str(name_or_path)
    if text in builtin_cases():
        raw = (_case_dir() / f"{text}.toml").read_text(encoding="utf-8")
        data, name = tomllib.loads(raw), text
    else:
        path = Path(text)
        if not path.is_file():
            raise ConfigError(f"scenario: no such file {text!r}")
        data, name = read_toml(path), path.stem
    reject_unknown(data, _CASE_TOP_KEYS, "")
    table = subtable(data, "earth_moon", _CASE_KEYS, required=True)
    for key in ("h_initial_km", "h_final_km", "max_accel_m_s2"):
        if key not in table:
            raise ConfigError(f"earth_moon.{key}: required")
    kwargs = {"name": name, "h_initial_km": table["h_initial_km"], "h_final_km": table["h_final_km"],
              "max_accel": table["max_accel_m_s2"], "reference": dict(data.get("reference", {})),
              "description": str(data.get("description", "")),
              "expected_time_s": expected_time(data)}
    for key in ("prograde", "theta_fc_deg", "margin", "intermediate_steering", "spirals_in", "verify_tol_km"):
        if key in table:
            kwargs[key] = table[key]
    if "tm_days" in table:
        tm = table["tm_days"]
        if not (isinstance(tm, list) and len(tm) == 2):
            raise ConfigError(f"earth_moon.tm_days: expected [min, max] days, got {tm!r}")
        kwargs["tm_days"] = tuple(tm)
    for phase in PHASES:
        if phase not in table:
            continue
        spec = table[phase]
        if not isinstance(spec, dict):
            raise ConfigError(f"earth_moon.{phase}: expected a table {{ n_r, n_theta, ppr | points }}")
        reject_unknown(spec, _PHASE_KEYS, f"earth_moon.{phase}")
        try:
            kwargs[phase] = PhaseShape(**spec)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"earth_moon.{phase}.{exc}") from None
    try:
        return EarthMoonCase(**kwargs)
    except ValueError as exc:
        key = str(exc).split(":")[0]
        raise ConfigError(f"earth_moon.{key.replace('max_accel', 'max_accel_m_s2')}{str(exc)[len(key):]}") from None


#: The two problems of a case: Taheri's (tangential thrust in every phase, eq. (5.26)'s spiral
#: times) and the free-steering variant (the outer search's spiral fractions).
PROBLEMS = {"dissertation": ("tangential", (0.8, 1.0)), "free-steering": ("free", None)}
