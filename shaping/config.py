"""Scenario files: TOML with a ``[transfer]`` and a ``[shape]`` table, validated once at load
time with errors that name the key.

.. code-block:: toml

    name = "earth-mars"
    [transfer]
    departure = "earth"                  # a body name, {elements = {...}} or {state = [...]}
    arrival = "mars"
    departure_jd = 2461102.0             # one of departure_date / _jd / _mjd2000 (ESA) / _j2000_days
    tof_days = [500, 1500]               # a number: fixed; [min, max]: free
    n_rev = 1                            # whole revolutions, or "auto" (eq. (5) of Fan et al.)
    max_accel_m_s2 = 1.5e-4              # omitted: unconstrained
    departure_c3_max_km2_s2 = 4.0        # optional: a launch C3 (direction free), or
                                         # departure_vinf_km_s = [vx, vy, vz] (fixed, ecliptic J2000)
    arrival_vinf_max_km_s = 1.0          # optional: an arrival excess bound, or arrival_vinf_km_s
    [shape]
    method = "bezier"
    order = {r = 12, theta = 12, z = 8}
    nodes = 90
    n_app = 300                          # points of the cubic initial-guess fit
    limit_nodes = 400                    # optional: also enforce the limit on this many points
    [refine]                             # optional: the GPM of `shaping refine`
    nodes = 10                           # LG points per segment of the starting mesh
    segments = 8                         # omitted: 4 per revolution plus one, at least 8
    problem = "min-dv"                   # or "min-fuel" (needs [spacecraft])
    departure_window_days = [-30, 30]    # optional: free departure date around departure_jd
    bound = "magnitude"                  # or "components": each inertial component <= the limit
    mesh_tol_km = 5.0                    # adaptive mesh: arrival error to reach (rounds, max_segments)
    [spacecraft]                         # optional: mass_kg, isp_s, max_thrust_n
    power_1au_kw = 10.0                  # optional: a solar-electric thruster (shaping.core.power)
    power_law = "inverse-square"         # or "solar-array" with array_coefficients = [c1, ..., c5]
    power_max_kw = 7.36                  # optional cap; bus_power_kw (0) is taken first
    thruster = "next"                    # "constant" (efficiency, isp_s), "polynomial"
                                         # (thrust_coefficients_n, mass_flow_coefficients_kg_s: P in kW)
    throttle_kw = [0.64, 7.36]           # the thruster's input-power range (the fit's by default)
    [shape.fourier]                      # per-method overrides of order / nodes / n_app
    order = {r = 6, theta = 6, z = 4}

Planar and geocentric problems (Taheri 2014, chapter 2) name the model and the central body and
may give circular orbits by radius:

.. code-block:: toml

    [transfer]
    model = "tangential-planar"          # shaping.models.MODELS; default "two-body" (3D)
    central_body = "earth"               # "sun" (default: AU, TU = year / 2 pi) or "earth"
                                         # (Earth radius, TU = 806.8 s; trajectories stay above it)
    departure = {circular_km = 6570}     # or circular_au; theta_deg: the angle at departure (0)
    arrival = {circular_km = 42160, theta_f_rad = 47.123}   # where it is at the end of a fixed TOF
    theta_f = "free"                     # instead: orbit raising, the final angle free
    tof_s = 120000                       # or tof_days, or tof_tu (canonical): exactly one
    max_accel_du_tu2 = 0.0153            # or max_accel_m_s2
    [shape]
    method = "fourier"
    order = {r = 2, theta = 3}           # the model's coordinates: no z for a planar model
    guess = "two-cubic"                  # radius profile of the first start: cubic, tanh, two-cubic
                                         # (guess_width, guess_join, guess_extreme: shaping.shapes.guesses)

A body table: ``{elements = {a_au, e, i_deg, raan_deg, argp_deg, M_deg, epoch}}`` (``epoch``
an ISO date, or ``epoch_jd`` / ``epoch_mjd2000`` (ESA: JD - 2451544.5) / ``epoch_j2000_days``),
or ``{state = [x, y, z, vx, vy, vz]}`` in m
and m/s: a fixed point, or with an epoch key the two-body orbit through that state. An optional
``name`` labels it. ``[reference]`` holds published values for the benchmarks.
"""

from __future__ import annotations

import csv
import math
import tomllib
import warnings
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path
from typing import Any

from .core.constants import AU
from .core.resources import ResourceError, check_memory
from .ephem.ephemeris import Body, FixedState, KeplerianBody, get_body
from .ephem.epochs import iso_to_jd, j2000_days_to_jd, mjd2000_to_jd
from .shapes.boundary import Excess, Transfer
from .shapes.families import FAMILIES, METHODS, ShapeSpec
from .solvers.nlp import ShapingProblem, SolverOptions, nlp_memory
from .solvers.refine import BOUNDS, PROBLEMS, GPMProblem, RefineOptions, Spacecraft

_TOP_KEYS = {"name", "description", "expected_time_s", "transfer", "shape", "reference", "spacecraft", "refine"}
_SPACECRAFT_KEYS = {"mass_kg", "isp_s", "max_thrust_n", "power_1au_kw", "power_law", "array_coefficients",
                    "power_max_kw", "bus_power_kw", "thruster", "efficiency", "throttle_kw",
                    "thrust_coefficients_n", "mass_flow_coefficients_kg_s"}
_POWER_KEYS = _SPACECRAFT_KEYS - {"mass_kg", "isp_s", "max_thrust_n"}
#: ``[spacecraft] thruster`` values: a model, or a published fit by name (shaping.core.power).
THRUSTERS = ("constant", "polynomial", "next")
_REFINE_KEYS = {"nodes", "segments", "problem", "departure_window_days", "bound", "mesh_tol_km", "mesh_rounds",
                "max_segments"}
_TRANSFER_KEYS = {"departure", "arrival", "departure_date", "departure_jd", "departure_mjd2000", "departure_j2000_days",
                  "tof_days", "tof_s", "tof_tu", "n_rev", "max_accel_m_s2", "max_accel_du_tu2", "model",
                  "central_body", "theta_f", "ephemeris", "departure_vinf_km_s", "departure_c3_max_km2_s2",
                  "arrival_vinf_km_s", "arrival_vinf_max_km_s"}
_GUESS_KEYS = {"guess", "guess_width", "guess_join", "guess_extreme"}
_SHAPE_KEYS = {"method", "order", "nodes", "n_app", "limit_nodes", *_GUESS_KEYS, *METHODS}
_METHOD_KEYS = {"order", "nodes", "n_app", "limit_nodes"}
_CIRCULAR_KEYS = {"name", "circular_km", "circular_au", "theta_deg", "theta_f_rad"}
#: Departure epoch of problems given by circular orbits without a date (J2000.0; only phases matter).
CIRCULAR_EPOCH_JD = 2451545.0
_ELEMENT_KEYS = {"a_au", "e", "i_deg", "raan_deg", "argp_deg", "M_deg"}
_EPOCH_KEYS = ("epoch", "epoch_jd", "epoch_mjd2000", "epoch_j2000_days")


class ConfigError(ValueError):
    """A scenario file or table is malformed; the message names the key."""


@dataclass(frozen=True)
class ShapeConfig:
    """One shape method's settings: the shape itself (``spec``: method, orders, nodes) and how
    its NLP is discretised and started."""

    spec: ShapeSpec
    n_app: int
    limit_nodes: int | None = None
    guess: dict = field(default_factory=dict)  # SolverOptions' guess keys given in [shape]

    @property
    def method(self) -> str:
        return self.spec.method

    @property
    def orders(self) -> tuple[int, ...]:
        return self.spec.orders

    @property
    def nodes(self) -> int:
        return self.spec.nodes

    def options(self, **changes) -> SolverOptions:
        """The :class:`SolverOptions` of these settings."""
        return SolverOptions(n_app=self.n_app, limit_nodes=self.limit_nodes, **{**self.guess, **changes})


@dataclass(frozen=True)
class Scenario:
    """A named transfer with the shape settings of each method and reference values."""

    name: str
    transfer: Transfer
    shapes: dict[str, ShapeConfig]
    method: str
    description: str = ""
    reference: dict[str, Any] = field(default_factory=dict)
    source: str = ""
    spacecraft: Spacecraft | None = None
    refine: RefineOptions = field(default_factory=RefineOptions)
    expected_time_s: float | None = None
    """Whole-process time of ``shaping solve`` on one core, where it is long enough to say
    (``shaping list`` shows it)."""

    def shape_config(self, method: str | None = None) -> ShapeConfig:
        method = method or self.method
        if method not in METHODS:
            raise ConfigError(f"method: unknown shape method {method!r}; choose from {', '.join(METHODS)}")
        if method not in self.shapes:
            raise ConfigError(f"shape.{method}.order: the scenario {self.name!r} gives no {method} orders")
        return self.shapes[method]

    def problem(self, method: str | None = None, options: SolverOptions | None = None) -> ShapingProblem:
        """The :class:`ShapingProblem` of this scenario with ``method``'s shape settings."""
        sc = self.shape_config(method)
        shape = replace(sc.spec, free_ends=("theta",) if self.transfer.free_theta_f else ()).build()
        opts = options or sc.options()
        return ShapingProblem(self.transfer, shape, opts)

    def gpm_problem(self, problem: str | None = None, nodes: int | None = None,
                    segments: int | None = None, bound: str | None = None) -> GPMProblem:
        """The :class:`shaping.solvers.refine.GPMProblem` of this scenario (its ``[refine]`` settings,
        overridden by the arguments)."""
        sc = self.with_refine(problem=problem, nodes=nodes, segments=segments, bound=bound)
        return GPMProblem(sc.transfer, sc.refine, sc.spacecraft)

    def with_refine(self, **changes) -> Scenario:
        """A copy with ``[refine]`` settings replaced (``None`` values keep the scenario's)."""
        changes = {k: v for k, v in changes.items() if v is not None}
        return replace(self, refine=replace(self.refine, **changes)) if changes else self

    def with_transfer(self, **changes) -> Scenario:
        """A copy with fields of the transfer replaced (validated again)."""
        return replace(self, transfer=replace(self.transfer, **changes))


def builtin_scenarios() -> list[str]:
    """Names of the scenarios shipped with the package."""
    files = resources.files("shaping") / "scenarios"
    return sorted(p.name[:-5] for p in files.iterdir() if p.name.endswith(".toml"))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A built-in scenario by name, or a scenario file by path."""
    text = str(name_or_path)
    path = Path(text)
    if text.endswith(".toml") or path.exists():
        if not path.is_file():
            raise ConfigError(f"scenario: no such file {text!r}")
        return parse_scenario(read_toml(path), source=str(path), default_name=path.stem)
    if text not in builtin_scenarios():
        raise ConfigError(f"scenario: unknown scenario {text!r}; built-in scenarios are "
                          f"{', '.join(builtin_scenarios())} (or give a .toml path)")
    res = resources.files("shaping") / "scenarios" / f"{text}.toml"
    return parse_scenario(tomllib.loads(res.read_text(encoding="utf-8")), source=f"builtin:{text}",
                          default_name=text)


def read_toml(path: Path) -> dict:
    try:
        return tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from exc


def reject_unknown(table: dict, allowed: set, where: str) -> None:
    """Raise :class:`ConfigError` naming the first key of ``table`` not in ``allowed`` (quoted when
    it is not a plain name, so the field stays readable)."""
    extra = sorted(set(table) - allowed, key=str)
    if extra:
        name = str(extra[0])
        name = name if name.isidentifier() else repr(name)
        key = f"{where}.{name}" if where else name
        raise ConfigError(f"{key}: unknown key (allowed: {', '.join(sorted(allowed))})")


def subtable(data: dict, key: str, allowed: set, required: bool) -> dict:
    """``data[key]`` checked to be a table with only ``allowed`` keys (``{}`` if absent and optional)."""
    if key not in data and not required:
        return {}
    table = data.get(key)
    if not isinstance(table, dict):
        raise ConfigError(f"{key}: missing [{key}] table" if table is None else f"{key}: expected a table")
    reject_unknown(table, allowed, key)
    return table


def _choice(value, choices, key: str, what: str) -> str:
    if value not in choices:
        raise ConfigError(f"{key}: unknown {what} {value!r}; choose from {', '.join(choices)}")
    return value


def number(value, key: str, *, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ConfigError(f"{key}: expected a finite number, got {value!r}")
    if positive and value <= 0:
        raise ConfigError(f"{key}: must be > 0, got {value!r}")
    return float(value)


def _int(value, key: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ConfigError(f"{key}: expected an integer >= {minimum}, got {value!r}")
    return value


def _epoch(table: dict, keys: tuple[str, ...], where: str, required: bool = True) -> float | None:
    """An epoch as a JD from the one of ``keys`` given: ``*_date`` / ``epoch`` an ISO string,
    ``*_jd`` a Julian date, ``*_mjd2000`` ESA's MJD2000 (JD - 2451544.5), ``*_j2000_days`` days
    from J2000.0 (JD - 2451545.0)."""
    given = [k for k in keys if k in table]
    if len(given) > 1:
        raise ConfigError(f"{where}.{given[1]}: give exactly one of {', '.join(keys)}")
    if not given:
        if required:
            raise ConfigError(f"{where}.{keys[0]}: missing; give exactly one of {', '.join(keys)}")
        return None
    key = given[0]
    value = table[key]
    if key == keys[0]:
        if not isinstance(value, str):
            raise ConfigError(f"{where}.{key}: expected an ISO date string, got {value!r}")
        try:
            return iso_to_jd(value)
        except ValueError as exc:
            raise ConfigError(f"{where}.{key}: {exc}") from exc
    days = number(value, f"{where}.{key}")
    if key.endswith("_jd"):
        return days
    return j2000_days_to_jd(days) if key.endswith("_j2000_days") else mjd2000_to_jd(days)


def _circular(value: dict, key: str, units, jd0: float) -> Body:
    """A circular orbit in the plane, ``{circular_km | circular_au, theta_deg}`` (the angle at
    ``jd0``); ``theta_f_rad`` is placed later (:func:`place_theta_f`)."""
    reject_unknown(value, _CIRCULAR_KEYS, key)
    given = [k for k in ("circular_km", "circular_au") if k in value]
    if len(given) != 1:
        raise ConfigError(f"{key}.circular_km: give exactly one of circular_km, circular_au")
    radius = number(value[given[0]], f"{key}.{given[0]}", positive=True) * (1e3 if given[0] == "circular_km"
                                                                             else AU)
    if "theta_deg" in value and "theta_f_rad" in value:
        raise ConfigError(f"{key}.theta_f_rad: give theta_deg or theta_f_rad, not both")
    theta = math.radians(number(value.get("theta_deg", 0.0), f"{key}.theta_deg"))
    name = value.get("name", key.rsplit(".", 1)[-1])
    if not isinstance(name, str):
        raise ConfigError(f"{key}.name: expected a string, got {name!r}")
    try:
        return KeplerianBody(name, radius / units.L, 0.0, 0.0, 0.0, 0.0, theta, jd0, units=units)
    except ValueError as exc:
        raise ConfigError(f"{key}.{exc}") from exc


EPHEMERIDES = ("approx", "de421")
#: planets whose approximate elements pass 1e5 km of error against DE421 over 2020-2040 (issue 15)
APPROX_BEYOND_1E5_KM = ("jupiter", "saturn", "uranus", "neptune", "pluto")


def with_ephemeris(transfer, ephemeris: str):
    """The transfer with its named planets from ``ephemeris``: ``"approx"`` (JPL's approximate
    elements, as built) or ``"de421"`` (:class:`shaping.ephem.de421.DE421Body`, the departure planet
    fitted at the departure epoch, the arrival planet over the time-of-flight window). Small
    bodies (elements, states) and circular orbits are kept."""
    from dataclasses import replace

    from .ephem.ephemeris import JPLPlanet

    if ephemeris not in EPHEMERIDES:
        raise ConfigError(f"ephemeris: expected one of {', '.join(EPHEMERIDES)}, got {ephemeris!r}")
    if ephemeris == "approx":
        for body in (transfer.departure, transfer.arrival):
            if isinstance(body, JPLPlanet) and body.name in APPROX_BEYOND_1E5_KM:
                warnings.warn(f"{body.name}: JPL's approximate elements are 1e5-1e6 km off DE421 for the planets "
                              "beyond Mars (no correction terms for 1800-2050); use ephemeris = \"de421\"",
                              UserWarning, stacklevel=2)
        return transfer
    from .ephem.de421 import DE421Body, EphemerisUnavailableError

    jd0 = transfer.departure_jd
    lo, hi = transfer.tof_days
    try:
        dep, arr = transfer.departure, transfer.arrival
        if isinstance(dep, JPLPlanet):
            dep = DE421Body(dep.name, (jd0, jd0))
        if isinstance(arr, JPLPlanet):
            arr = DE421Body(arr.name, (jd0 + lo, jd0 + hi))
    except (EphemerisUnavailableError, ValueError) as exc:
        raise ConfigError(f"transfer.ephemeris: {exc}") from exc
    return replace(transfer, departure=dep, arrival=arr)


def parse_body(value, key: str, units=None, jd0: float | None = None) -> Body:
    """A body from a config value: a name, ``{elements = {...}}``, ``{state = [...]}`` or a
    circular orbit ``{circular_km = ...}`` (in ``units``, at epoch ``jd0``)."""
    if isinstance(value, dict) and ("circular_km" in value or "circular_au" in value):
        from .models import HELIOCENTRIC

        return _circular(value, key, units or HELIOCENTRIC, CIRCULAR_EPOCH_JD if jd0 is None else jd0)
    if units is not None and units != _heliocentric():
        raise ConfigError(f"{key}: a {units.name} problem takes circular orbits ({{circular_km = ...}}); named "
                          f"bodies, elements and states are heliocentric")
    if isinstance(value, str):
        try:
            return get_body(value)
        except ValueError as exc:
            raise ConfigError(f"{key}: {exc}") from exc
    if not isinstance(value, dict):
        raise ConfigError(f"{key}: expected a body name or a table with elements or state, got {value!r}")
    reject_unknown(value, {"name", "elements", "state", *_EPOCH_KEYS}, key)
    name = value.get("name", key.rsplit(".", 1)[-1])
    if not isinstance(name, str):
        raise ConfigError(f"{key}.name: expected a string, got {name!r}")
    if ("elements" in value) == ("state" in value):
        raise ConfigError(f"{key}: give exactly one of elements or state")
    try:
        if "elements" in value:
            el = value["elements"]
            where = f"{key}.elements"
            if not isinstance(el, dict):
                raise ConfigError(f"{where}: expected a table, got {el!r}")
            reject_unknown(el, _ELEMENT_KEYS | set(_EPOCH_KEYS), where)
            missing = sorted(_ELEMENT_KEYS - set(el))
            if missing:
                raise ConfigError(f"{where}.{missing[0]}: missing")
            nums = {k: number(el[k], f"{where}.{k}") for k in _ELEMENT_KEYS}
            epoch = _epoch(el, _EPOCH_KEYS, where)
            return KeplerianBody.from_elements(name, nums["a_au"], nums["e"], nums["i_deg"], nums["raan_deg"],
                                               nums["argp_deg"], nums["M_deg"], epoch)
        st = value["state"]
        if not isinstance(st, list) or len(st) != 6:
            raise ConfigError(f"{key}.state: expected [x, y, z, vx, vy, vz] (6 numbers), got {st!r}")
        nums = [number(v, f"{key}.state[{i}]") for i, v in enumerate(st)]
        epoch = _epoch(value, _EPOCH_KEYS, key, required=False)
        if epoch is None:
            return FixedState.from_si(name, nums)
        return KeplerianBody.from_state(name, nums, epoch)
    except ConfigError:
        raise
    except ValueError as exc:  # the body classes prefix their messages with the field name
        raise ConfigError(f"{key}.{exc}") from exc


def _heliocentric():
    from .models import HELIOCENTRIC

    return HELIOCENTRIC


def _central_units(value):
    from .models import GEOCENTRIC, HELIOCENTRIC

    bodies = {"sun": HELIOCENTRIC, "earth": GEOCENTRIC}
    return bodies[_choice(value, tuple(bodies), "transfer.central_body", "central body")]


def place_theta_f(body: KeplerianBody, theta_f: float, T: float) -> KeplerianBody:
    """The circular body moved so that its accumulated angle is ``theta_f`` at T (TU) after its
    epoch: the rendezvous angle of Taheri's tables (Table 2.2: theta_f = 47.123 rad)."""
    return replace(body, M0=(theta_f - body.a ** -1.5 * T) % (2.0 * math.pi))


def _tof(tr: dict, units) -> tuple[float, float]:
    """Time-of-flight bounds in days from exactly one of tof_days / tof_s / tof_tu."""
    given = [k for k in ("tof_days", "tof_s", "tof_tu") if k in tr]
    if len(given) != 1:
        raise ConfigError(f"transfer.tof_days: {'missing; give' if not given else 'give'} exactly one of tof_days, "
                          "tof_s, tof_tu")
    key = given[0]
    per_day = {"tof_days": 1.0, "tof_s": 1.0 / 86400.0, "tof_tu": units.TIME / 86400.0}[key]
    tof = tr[key]
    if isinstance(tof, list):
        if len(tof) != 2:
            raise ConfigError(f"transfer.{key}: expected a number or [min, max], got {tof!r}")
        lo, hi = (number(v, f"transfer.{key}", positive=True) for v in tof)
        if lo > hi:
            raise ConfigError(f"transfer.{key}: bounds are inverted (min {lo} > max {hi})")
    else:
        lo = hi = number(tof, f"transfer.{key}", positive=True)
    return lo * per_day, hi * per_day


_EXCESS_KEYS = {"departure": ("departure_vinf_km_s", "departure_c3_max_km2_s2"),
                "arrival": ("arrival_vinf_km_s", "arrival_vinf_max_km_s")}


def _excess(tr: dict, end: str) -> Excess | None:
    """The hyperbolic excess of one end from ``[transfer]``: a fixed vector (km/s) or a bound
    (a C3 in km^2/s^2 at departure, a speed in km/s at arrival)."""
    fixed, bound = _EXCESS_KEYS[end]
    if fixed in tr and bound in tr:
        raise ConfigError(f"transfer.{bound}: give {fixed} or {bound}, not both")
    if fixed in tr:
        v = tr[fixed]
        if not isinstance(v, list) or len(v) != 3:
            raise ConfigError(f"transfer.{fixed}: expected [vx, vy, vz] in km/s, got {v!r}")
        return Excess(vector=tuple(1e3 * number(c, f"transfer.{fixed}[{i}]") for i, c in enumerate(v)))
    if bound in tr:
        value = number(tr[bound], f"transfer.{bound}")
        if value < 0.0:
            raise ConfigError(f"transfer.{bound}: must be >= 0, got {value!r}")
        return Excess(max_speed=1e3 * (math.sqrt(value) if bound.endswith("c3_max_km2_s2") else value))
    return None


def _orders(value, where: str, coords: tuple[str, ...] = ("r", "theta", "z")) -> tuple[int, ...]:
    if not isinstance(value, dict):
        raise ConfigError(f"{where}: expected a table {{{', '.join(c + ' = ..' for c in coords)}}}, got {value!r}")
    reject_unknown(value, set(coords), where)
    out = []
    for c in coords:
        if c not in value:
            raise ConfigError(f"{where}.{c}: missing")
        out.append(_int(value[c], f"{where}.{c}", 1))
    return tuple(out)


# Long by design: one pass over the document's tables in order, each key checked where it is read, so
# the error names the first bad field.
def parse_scenario(data: dict, source: str = "", default_name: str = "scenario") -> Scenario:
    """Validate a parsed TOML document and build the :class:`Scenario`."""
    if not isinstance(data, dict):
        raise ConfigError("scenario: expected a table")
    reject_unknown(data, _TOP_KEYS, "")
    name = data.get("name", default_name)
    if not isinstance(name, str):
        raise ConfigError(f"name: expected a string, got {name!r}")
    tr = subtable(data, "transfer", _TRANSFER_KEYS, required=True)
    for k in ("departure", "arrival"):
        if k not in tr:
            raise ConfigError(f"transfer.{k}: missing")
    from .models import TWO_BODY, get_model

    try:
        model = get_model(tr.get("model", TWO_BODY.name))
    except ValueError as exc:
        raise ConfigError(f"transfer.model: {exc}") from exc
    central = "central_body" in tr
    units = _central_units(tr["central_body"]) if central else model.units
    if units != model.units:
        model = replace(model, units=units)
    circular = [isinstance(tr[k], dict) and ("circular_km" in tr[k] or "circular_au" in tr[k])
                for k in ("departure", "arrival")]
    jd0 = _epoch(tr, ("departure_date", "departure_jd", "departure_mjd2000", "departure_j2000_days"), "transfer",
                 required=not all(circular))
    jd0 = CIRCULAR_EPOCH_JD if jd0 is None else jd0
    lo, hi = _tof(tr, units)
    dep = parse_body(tr["departure"], "transfer.departure", units if central else None, jd0)
    arr = parse_body(tr["arrival"], "transfer.arrival", units if central else None, jd0)
    theta_f = tr.get("theta_f", "fixed")
    _choice(theta_f, ("fixed", "free"), "transfer.theta_f", "final-angle setting")
    n_rev = tr.get("n_rev", "auto")
    if n_rev != "auto":
        n_rev = _int(n_rev, "transfer.n_rev", 0)
    if isinstance(tr["arrival"], dict) and "theta_f_rad" in tr["arrival"]:
        where = "transfer.arrival.theta_f_rad"
        thf = number(tr["arrival"]["theta_f_rad"], where)
        if lo != hi:
            raise ConfigError(f"{where}: placing the target by its final angle needs a fixed time of flight")
        if theta_f == "free":
            raise ConfigError(f"{where}: the final angle is free (transfer.theta_f); give no theta_f_rad")
        T = lo * 86400.0 / units.TIME
        arr = place_theta_f(arr, thf, T)
        if n_rev == "auto":  # the whole turns in the given angle
            th_i = dep.M0 if isinstance(dep, KeplerianBody) else 0.0
            n_rev = max(0, int(math.floor((thf - th_i) / (2.0 * math.pi))))
    given = [k for k in ("max_accel_m_s2", "max_accel_du_tu2") if k in tr]
    if len(given) > 1:
        raise ConfigError("transfer.max_accel_du_tu2: give max_accel_m_s2 or max_accel_du_tu2, not both")
    amax = None
    if given:
        amax = number(tr[given[0]], f"transfer.{given[0]}", positive=True)
        if given[0] == "max_accel_du_tu2":
            amax *= units.A
    excess = {end: _excess(tr, end) for end in ("departure", "arrival")}
    try:
        transfer = Transfer(dep, arr, jd0, (lo, hi), n_rev, amax, name=name, dynamics=model,
                            free_theta_f=theta_f == "free", departure_vinf=excess["departure"],
                            arrival_vinf=excess["arrival"])
    except ValueError as exc:
        raise ConfigError(f"transfer.{exc}") from exc
    ephemeris = _choice(tr.get("ephemeris", "approx"), EPHEMERIDES, "transfer.ephemeris", "ephemeris")
    transfer = with_ephemeris(transfer, ephemeris)

    sh = subtable(data, "shape", _SHAPE_KEYS, required=True)
    method = _choice(sh.get("method", "bezier"), METHODS, "shape.method", "shape method")
    shapes = {}
    for m in METHODS:
        sub = sh.get(m, {})
        if not isinstance(sub, dict):
            raise ConfigError(f"shape.{m}: expected a table, got {sub!r}")
        reject_unknown(sub, _METHOD_KEYS, f"shape.{m}")
        merged = {k: sh[k] for k in _METHOD_KEYS if k in sh}
        merged.update(sub)
        if "order" not in merged:
            continue
        where = f"shape.{m}" if m in sh else "shape"
        orders = _orders(merged["order"], f"{where}.order", model.coordinates)
        fam_min = FAMILIES[m].min_order
        if m != method and m not in sh and min(orders) < fam_min:
            continue  # the shared orders are too low for this other method: it is simply not configured
        fam_max = FAMILIES[m].family.max_order
        for c, o in zip(model.coordinates, orders, strict=True):
            if o < fam_min:
                raise ConfigError(f"{where}.order.{c}: {m} needs an order >= {fam_min}, got {o}")
            if o > fam_max:
                raise ConfigError(f"{where}.order.{c}: {m} takes orders up to {fam_max}, got {o}")
        nodes = _int(merged.get("nodes", 90), f"{where}.nodes", 3)
        limit = merged.get("limit_nodes")
        if limit is not None:
            limit = _int(limit, f"{where}.limit_nodes", 3)
        try:  # before anything is built: a typo in the nodes must not take the machine's memory
            check_memory(f"{where}.nodes", nlp_memory(ShapeSpec(m, orders, nodes), limit),
                         f"the {m} NLP on {nodes} nodes")
        except ResourceError as exc:
            raise ConfigError(str(exc)) from None
        n_app = _int(merged.get("n_app", max(300, nodes + 1)), f"{where}.n_app", nodes + 1)
        guess = {k: sh[k] for k in _GUESS_KEYS if k in sh}
        try:
            SolverOptions(n_app=n_app, **guess)
        except ValueError as exc:
            raise ConfigError(f"shape.{exc}") from exc
        shapes[m] = ShapeConfig(ShapeSpec(m, orders, nodes), n_app, limit, guess)
    if method not in shapes:
        raise ConfigError(f"shape.order: missing for the method {method!r}")
    ref = data.get("reference", {})
    if not isinstance(ref, dict):
        raise ConfigError("reference: expected a table")
    spacecraft = None
    if "spacecraft" in data:
        sp = subtable(data, "spacecraft", _SPACECRAFT_KEYS, required=True)
        power = _power(sp)
        for k in ("mass_kg",) if power is not None else ("mass_kg", "isp_s"):
            if k not in sp:
                raise ConfigError(f"spacecraft.{k}: missing")
        vals = {k: number(sp[k], f"spacecraft.{k}", positive=True) for k in ("mass_kg", "isp_s", "max_thrust_n")
                if k in sp}
        if power is None:
            spacecraft = Spacecraft(vals["mass_kg"], vals["isp_s"], vals.get("max_thrust_n"))
        else:
            if "max_thrust_n" in sp:
                raise ConfigError("spacecraft.max_thrust_n: the power-limited thruster sets the thrust; give none")
            if "max_accel_m_s2" in tr or "max_accel_du_tu2" in tr:
                raise ConfigError("transfer.max_accel_m_s2: the power-limited thruster of [spacecraft] sets the "
                                  "limit; give none")
            limit = _power_limit(sp, vals["mass_kg"])
            top = limit.thruster.throttle_kw[1]
            spacecraft = Spacecraft(vals["mass_kg"], float(limit.thruster.isp(top)), limit.max_thrust_n)
            try:
                transfer = replace(transfer, power=limit)
            except ValueError as exc:
                raise ConfigError(f"spacecraft.{exc}") from exc
    rf = subtable(data, "refine", _REFINE_KEYS, required=False)
    # only the keys given: every default is RefineOptions' own
    opts: dict = {}
    if "problem" in rf:
        opts["problem"] = _choice(rf["problem"], PROBLEMS, "refine.problem", "problem")
    if "bound" in rf:
        opts["bound"] = _choice(rf["bound"], BOUNDS, "refine.bound", "control bound")
    window = rf.get("departure_window_days")
    if window is not None:
        if not isinstance(window, list) or len(window) != 2:
            raise ConfigError(f"refine.departure_window_days: expected [lo, hi] in days, got {window!r}")
        window = tuple(number(v, "refine.departure_window_days") for v in window)
        if window[0] > window[1]:
            raise ConfigError(f"refine.departure_window_days: bounds are inverted {list(window)!r}")
        opts["departure_window_days"] = window
    if "mesh_tol_km" in rf:
        opts["mesh_tol_km"] = number(rf["mesh_tol_km"], "refine.mesh_tol_km", positive=True)
    for k, lo in (("nodes", 4), ("segments", 1), ("mesh_rounds", 0), ("max_segments", 1)):
        if k in rf:
            opts[k] = _int(rf[k], f"refine.{k}", lo)
    refine = RefineOptions(**opts)
    return Scenario(name, transfer, shapes, method, data.get("description", ""), ref, source, spacecraft, refine,
                    expected_time(data))


def _power(sp: dict) -> dict | None:
    """The power keys of ``[spacecraft]`` checked for what they need (None: no power model)."""
    given = {k: sp[k] for k in _POWER_KEYS if k in sp}
    if not given:
        return None
    if "power_1au_kw" not in given:
        raise ConfigError(f"spacecraft.{sorted(given)[0]}: a power model needs spacecraft.power_1au_kw (the array's "
                          "power at 1 AU)")
    if "thruster" not in given:
        raise ConfigError(f"spacecraft.thruster: a power model needs a thruster ({', '.join(THRUSTERS)})")
    _choice(given["thruster"], THRUSTERS, "spacecraft.thruster", "thruster")
    return given


def _numbers(value, key: str, n: int | None = None) -> tuple[float, ...]:
    if not isinstance(value, list) or (n is not None and len(value) != n) or not value:
        raise ConfigError(f"{key}: expected a list of {n or 'one or more'} numbers, got {value!r}")
    return tuple(number(v, f"{key}[{i}]") for i, v in enumerate(value))


def _power_limit(sp: dict, mass_kg: float):
    """The :class:`shaping.core.power.PowerLimit` of ``[spacecraft]``'s power keys."""
    from .core import power as pw

    where = "spacecraft"
    try:
        law = _choice(sp.get("power_law", "inverse-square"), pw.LAWS, f"{where}.power_law", "power law")
        coef = pw.INVERSE_SQUARE
        if "array_coefficients" in sp:
            coef = _numbers(sp["array_coefficients"], f"{where}.array_coefficients", 5)
        elif law == "solar-array":
            coef = pw.GMAT_ARRAY
        array = pw.SolarArray(number(sp["power_1au_kw"], f"{where}.power_1au_kw", positive=True), law, coef,
                              None if "power_max_kw" not in sp else number(sp["power_max_kw"], f"{where}.power_max_kw",
                                                                           positive=True),
                              number(sp.get("bus_power_kw", 0.0), f"{where}.bus_power_kw"))
        kind = sp["thruster"]
        throttle = None
        if "throttle_kw" in sp:
            throttle = _numbers(sp["throttle_kw"], f"{where}.throttle_kw", 2)
        if kind == "next":
            for k in ("efficiency", "thrust_coefficients_n", "mass_flow_coefficients_kg_s"):
                if k in sp:
                    raise ConfigError(f"{where}.{k}: the NEXT fit has its own; give none")
            thruster = pw.Thruster(throttle or pw.NEXT_THROTTLE_KW, "polynomial",
                                   thrust_coefficients=pw.NEXT_THRUST, mass_flow_coefficients=pw.NEXT_MASS_FLOW,
                                   source="NEXT (GMAT ElectricThruster ThrustMassPolynomial)")
        else:
            if throttle is None:
                raise ConfigError(f"{where}.throttle_kw: missing; give the thruster's [p_min, p_max] in kW")
            if kind == "constant":
                for k in ("efficiency", "isp_s"):
                    if k not in sp:
                        raise ConfigError(f"{where}.{k}: the constant thruster needs it")
                thruster = pw.Thruster(throttle, "constant", number(sp["efficiency"], f"{where}.efficiency"),
                                       number(sp["isp_s"], f"{where}.isp_s", positive=True))
            else:
                for k in ("thrust_coefficients_n", "mass_flow_coefficients_kg_s"):
                    if k not in sp:
                        raise ConfigError(f"{where}.{k}: the polynomial thruster needs it")
                thruster = pw.Thruster(throttle, "polynomial",
                                       thrust_coefficients=_numbers(sp["thrust_coefficients_n"],
                                                                    f"{where}.thrust_coefficients_n"),
                                       mass_flow_coefficients=_numbers(sp["mass_flow_coefficients_kg_s"],
                                                                       f"{where}.mass_flow_coefficients_kg_s"))
        return pw.PowerLimit(array, thruster, mass_kg)
    except ValueError as exc:
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(f"{where}.{exc}") from exc


def expected_time(data: dict) -> float | None:
    """A scenario file's optional ``expected_time_s`` (seconds, > 0)."""
    if "expected_time_s" not in data:
        return None
    return number(data["expected_time_s"], "expected_time_s", positive=True)


_CAT_NAME = ("full_name", "name", "pdes")


_CAT_FIELDS = {"a": "a [au]", "e": "e", "i": "i [deg]", "om": "om (RAAN) [deg]", "w": "w (argp) [deg]",
               "ma": "ma (mean anomaly) [deg]"}


def read_catalogue(path: str | Path, key: str = "catalogue") -> list[KeplerianBody]:
    """Bodies from a small-body catalogue in the column layout of the JPL Small-Body Database
    CSV export: a header row, then one body per row with ``full_name`` (or ``name`` / ``pdes``),
    ``a`` (au), ``e``, ``i``, ``om`` (RAAN), ``w`` (argument of perihelion), ``ma`` (mean
    anomaly; degrees, ecliptic J2000) and ``epoch`` (JD, TDB) or ``epoch_mjd``; other columns are
    ignored. A malformed row raises :class:`ConfigError` naming the row and the column (``key``:
    the setting that named the file, for the message)."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{key}: no such file {str(path)!r}")
    with path.open(newline="") as fh:
        reader = csv.DictReader(fh)
        header = reader.fieldnames or []
        missing = [c for c in _CAT_FIELDS if c not in header]
        if not any(c in header for c in _CAT_NAME):
            missing.insert(0, "full_name")
        if "epoch" not in header and "epoch_mjd" not in header:
            missing.append("epoch")
        if missing:
            raise ConfigError(f"{path.name}: header lacks the column {missing[0]!r} (JPL SBDB CSV layout: "
                              f"full_name, a, e, i, om, w, ma, epoch)")
        bodies, seen = [], set()
        for row_no, row in enumerate(reader, start=2):
            where = f"{path.name} row {row_no}"
            name = next((row[c].strip() for c in _CAT_NAME if c in row and row[c] and row[c].strip()), "")
            if not name:
                raise ConfigError(f"{where}: no name (full_name)")
            where += f" ({name})"
            vals = {}
            for col, label in _CAT_FIELDS.items():
                text = (row.get(col) or "").strip()
                try:
                    vals[col] = float(text)
                except ValueError:
                    raise ConfigError(f"{where}: column {col} ({label}) is not a number: {text!r}") from None
                if not math.isfinite(vals[col]):
                    raise ConfigError(f"{where}: column {col} ({label}) is not finite")
            if row.get("epoch", "").strip():
                epoch_col, offset = "epoch", 0.0
            else:
                epoch_col, offset = "epoch_mjd", 2400000.5
            try:
                epoch = float(row.get(epoch_col, "")) + offset
            except ValueError:
                raise ConfigError(f"{where}: column {epoch_col} is not a number: {row.get(epoch_col)!r}") from None
            try:
                body = KeplerianBody.from_elements(name, vals["a"], vals["e"], vals["i"], vals["om"], vals["w"],
                                                   vals["ma"], epoch)
            except ValueError as exc:
                raise ConfigError(f"{where}: {exc}") from exc
            if name in seen:
                raise ConfigError(f"{where}: the name appears twice")
            seen.add(name)
            bodies.append(body)
    if not bodies:
        raise ConfigError(f"{path.name}: no bodies")
    return bodies
