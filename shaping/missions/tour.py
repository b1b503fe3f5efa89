"""Multi-asteroid low-thrust tours: legs solved by the shape NLP, a leg cache, the tour's
bookkeeping and two searches over it (greedy and beam).

A tour starts at Earth at a departure epoch and visits bodies of a small-body catalogue (the
shipped JPL SBDB near-Earth asteroid export, or any SBDB CSV) one after another: each step picks
the next body among the ``candidates`` nearest not yet visited, a time of flight from
``tof_days`` and a stay at the body from ``stay_days``. The leg is a rendezvous solved by the
shape NLP at a fixed time of flight (:func:`shaping.solvers.batch_nlp.solve_batch` for all the
legs asked at once, IPOPT for the ones the batch leaves unconverged near the limit), its
revolutions by eq. (5) of Fan et al. (2020).

Conventions (docs/rl.md, "Asteroid tours"):

* Every leg is solved at the acceleration the thruster gives the wet spacecraft,
  ``thrust / mass_kg``: conservative (a lighter spacecraft could thrust harder), and it makes a
  leg's delta-V independent of the mass, so one cached leg serves every tour that flies it.
* The propellant of a leg follows from the rocket equation at the tour's current mass; a leg
  that would leave less than the dry mass cannot be flown.
* Epochs lie on a lattice: the departure epoch is a multiple of ``epoch_step_days`` after the
  window's start, and times of flight and stays are multiples of it, so tours share legs.
* The nearest bodies are ranked by :func:`orbit_distance` (Edelbaum's delta-V between circular
  orbits of the two semi-major axes with the relative inclination, plus the mean circular
  speed times the difference of the eccentricity vectors): a cheap screen, not a bound.
* A tour's score is the bodies visited minus ``PROPELLANT_WEIGHT`` times the propellant used
  over the propellant the spacecraft carries: bodies first, the mass left as the tie-break
  (GTOC 5's objective).
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
from dataclasses import asdict, dataclass, field, replace
from importlib import resources
from pathlib import Path

import numpy as np

from ..config import read_catalogue
from ..core.constants import G0
from ..ephem.ephemeris import Body, KeplerianBody, get_body
from ..ephem.epochs import iso_to_jd, jd_to_iso
from ..shapes.boundary import Transfer, edelbaum_delta_v
from ..shapes.families import ShapeSpec
from ..solvers.batch_nlp import solve_batch
from ..solvers.nlp import ShapingProblem, SolverOptions

#: The shipped catalogue (60 numbered near-Earth asteroids, shaping/catalogues/README.md).
BUILTIN_CATALOGUE = "neas-sbdb"

#: Weight of the propellant fraction in a tour's score: below one body for any tour.
PROPELLANT_WEIGHT = 0.1

#: An unconverged batch leg this close to the limit (peak / a_max) goes to IPOPT.
RETRY_RATIO = 1.05

#: Version of the leg cache's file layout (a file of another version is not read).
CACHE_VERSION = 1


def _positive(name: str, value, *, zero: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"{name}: expected a finite number, got {value!r}")
    if value < 0 or (value == 0 and not zero):
        raise ValueError(f"{name}: must be {'>= 0' if zero else '> 0'}, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class TourSpacecraft:
    """The spacecraft of a tour: wet and dry mass (kg), thrust (N), specific impulse (s)."""

    mass_kg: float = 1500.0
    dry_mass_kg: float = 600.0
    thrust_n: float = 0.6
    isp_s: float = 3500.0

    def __post_init__(self) -> None:
        for key in ("mass_kg", "dry_mass_kg", "thrust_n", "isp_s"):
            _positive(f"spacecraft.{key}", getattr(self, key))
        if self.dry_mass_kg >= self.mass_kg:
            raise ValueError(f"spacecraft.dry_mass_kg: must be below mass_kg ({self.mass_kg}), got {self.dry_mass_kg}")

    @property
    def max_accel(self) -> float:
        """The legs' acceleration limit (m/s^2): the thrust over the wet mass."""
        return self.thrust_n / self.mass_kg

    @property
    def exhaust_velocity(self) -> float:
        return self.isp_s * G0

    @property
    def propellant_kg(self) -> float:
        return self.mass_kg - self.dry_mass_kg

    def final_mass(self, mass_kg: float, delta_v: float) -> float:
        """The mass after a leg of ``delta_v`` (m/s) from ``mass_kg`` (the rocket equation)."""
        return mass_kg * math.exp(-delta_v / self.exhaust_velocity)

    def delta_v_left(self, mass_kg: float) -> float:
        """The delta-V (m/s) the propellant left at ``mass_kg`` can give."""
        return self.exhaust_velocity * math.log(max(mass_kg, self.dry_mass_kg) / self.dry_mass_kg)


@dataclass(frozen=True)
class TourSettings:
    """What a tour may do and how its legs are solved (validated at construction; errors name
    the field)."""

    catalogue: str = BUILTIN_CATALOGUE
    departure_window: tuple[str, str] = ("2030-01-01", "2035-01-01")
    epoch_step_days: float = 10.0
    tof_days: tuple[float, ...] = (300.0, 500.0, 700.0, 900.0)
    stay_days: tuple[float, ...] = (30.0, 120.0)
    mission_days: float = 3650.0
    candidates: int = 8
    spacecraft: TourSpacecraft = field(default_factory=TourSpacecraft)
    shape: ShapeSpec = field(default_factory=lambda: ShapeSpec("bezier", (8, 8, 6), 40))
    n_app: int = 100
    max_iter: int = 300

    def __post_init__(self) -> None:
        object.__setattr__(self, "tof_days", tuple(float(t) for t in self.tof_days))
        object.__setattr__(self, "stay_days", tuple(float(t) for t in self.stay_days))
        object.__setattr__(self, "departure_window", tuple(self.departure_window))
        if isinstance(self.spacecraft, dict):
            object.__setattr__(self, "spacecraft", TourSpacecraft(**self.spacecraft))
        step = _positive("epoch_step_days", self.epoch_step_days)
        _positive("mission_days", self.mission_days)
        for key in ("tof_days", "stay_days"):
            values = getattr(self, key)
            if not values:
                raise ValueError(f"{key}: give at least one value")
            for v in values:
                _positive(key, v, zero=key == "stay_days")
                if abs(v / step - round(v / step)) > 1e-9:
                    raise ValueError(f"{key}: {v} is not a multiple of epoch_step_days ({step})")
        for key in ("candidates", "n_app", "max_iter"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{key}: expected a whole number >= 1, got {v!r}")
        if len(self.departure_window) != 2:
            raise ValueError(f"departure_window: expected (first, last), got {self.departure_window!r}")
        lo, hi = (iso_to_jd(d) for d in self.departure_window)
        if lo > hi:
            raise ValueError(f"departure_window: inverted {self.departure_window!r}")

    @property
    def window_jd(self) -> tuple[float, float]:
        lo, hi = (iso_to_jd(d) for d in self.departure_window)
        return lo, hi

    @property
    def departures(self) -> int:
        """How many lattice epochs the departure window holds."""
        lo, hi = self.window_jd
        return int(math.floor((hi - lo) / self.epoch_step_days + 1e-9)) + 1

    def catalogue_path(self) -> Path:
        if self.catalogue == BUILTIN_CATALOGUE:
            return Path(str(resources.files("shaping") / "catalogues" / "neas-sbdb.csv"))
        return Path(self.catalogue)

    def solver_key(self) -> str:
        """What a leg's solution depends on besides its bodies and epochs: the catalogue's
        content, the limit, the shape and the solver's settings (a cache key's prefix)."""
        text = json.dumps({"catalogue": hashlib.sha256(self.catalogue_path().read_bytes()).hexdigest()[:16],
                           "max_accel": self.spacecraft.max_accel, "shape": asdict(self.shape),
                           "n_app": self.n_app, "max_iter": self.max_iter}, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class Leg:
    """One rendezvous leg: from body ``origin`` at ``departure_jd`` to ``target`` in ``tof_days``."""

    origin: str
    target: str
    departure_jd: float
    tof_days: float

    @property
    def key(self) -> str:
        return f"{self.origin}|{self.target}|{self.departure_jd:.4f}|{self.tof_days:.4f}"


@dataclass(frozen=True)
class LegRecord:
    """What the cache keeps of a leg's :class:`shaping.solvers.result.ShapingResult` (a frozen,
    JSON-ready record, not a result of its own): whether it succeeded (``feasible``), its delta-V
    (m/s; inf when it has none), the solver's message, iterations, revolutions, decision vector
    (for a later refinement) and the forward flight's miss (km)."""

    feasible: bool
    delta_v: float
    message: str
    nit: int = 0
    n_rev: int | None = None
    x: tuple[float, ...] = ()
    flight_error_km: float | None = None

    def to_json(self) -> dict:
        d = asdict(self)
        d["delta_v"] = self.delta_v if math.isfinite(self.delta_v) else None
        d["x"] = list(self.x)
        return d

    @classmethod
    def from_json(cls, d: dict) -> LegRecord:
        d = dict(d)
        d["delta_v"] = math.inf if d.get("delta_v") is None else float(d["delta_v"])
        d["x"] = tuple(d.get("x") or ())
        return cls(**d)


def orbit_distance(a1, e1, h1, a2, e2, h2) -> np.ndarray:
    """A cheap ranking of how far orbit 2 is from orbit 1 (canonical speed): Edelbaum's delta-V
    between circular orbits of semi-major axes ``a1``, ``a2`` (DU) with the angle between the
    orbit normals ``h1``, ``h2`` as the plane change, plus the mean circular speed times
    ``|e1 - e2|`` (eccentricity vectors). Broadcasts over the second orbit."""
    h1 = np.asarray(h1, float) / np.linalg.norm(h1)
    h2 = np.asarray(h2, float) / np.linalg.norm(h2, axis=-1, keepdims=True)
    di = np.arccos(np.clip(h2 @ h1, -1.0, 1.0))
    a2 = np.asarray(a2, float)
    v_mean = 0.5 * (np.power(a1, -0.5) + np.power(a2, -0.5))
    de = np.linalg.norm(np.asarray(e2, float) - np.asarray(e1, float), axis=-1)
    return edelbaum_delta_v(a1, a2, di) + v_mean * de


def _orbit_vectors(state: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Semi-major axis, eccentricity vector and angular momentum of canonical states (..., 6)."""
    r, v = state[..., :3], state[..., 3:]
    rn = np.linalg.norm(r, axis=-1, keepdims=True)
    h = np.cross(r, v)
    e = np.cross(v, h) - r / rn
    a = 1.0 / (2.0 / rn[..., 0] - np.sum(v * v, axis=-1))
    return a, e, h


class LegSolver:
    """Solves tour legs and keeps every one it solved (``cache``: key -> :class:`LegRecord`),
    optionally in a JSON file (:meth:`save`, loaded at construction when it exists and was
    written for the same :meth:`TourSettings.solver_key`)."""

    def __init__(self, settings: TourSettings, cache_path: str | Path | None = None) -> None:
        self.settings = settings
        self.bodies: dict[str, Body] = {"earth": get_body("earth")}
        for b in read_catalogue(settings.catalogue_path(), key="tour.catalogue"):
            self.bodies[b.name] = b
        self.names = [n for n in self.bodies if n != "earth"]
        self.shape = settings.shape.build()
        self.options = SolverOptions(n_app=settings.n_app, max_iter=settings.max_iter, limit_check=False, graph="mx")
        self.key = settings.solver_key()
        self.cache: dict[str, LegRecord] = {}
        self.cache_path = None if cache_path is None else Path(cache_path)
        self.solved = 0  # legs this solver solved (cache misses)
        self.hits = 0
        self.solve_time = 0.0
        if self.cache_path is not None and self.cache_path.is_file():
            self.load(self.cache_path)
        self._states: dict[float, tuple] = {}

    # -- geometry -------------------------------------------------------------------------
    def _at(self, jd: float) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """The states at ``jd`` and their orbits, computed once per epoch (the last 4096 kept)."""
        jd = round(float(jd), 6)
        got = self._states.get(jd)
        if got is None:
            rows = []
            for name in ("earth", *self.names):
                pos, vel = self.bodies[name].state(jd)
                rows.append(np.concatenate([np.ravel(pos), np.ravel(vel)]).astype(float))
            st = np.array(rows)
            got = self._states[jd] = (st, _orbit_vectors(st))
            if len(self._states) > 4096:
                self._states.pop(next(iter(self._states)))
        return got

    def states(self, jd: float) -> np.ndarray:
        """Canonical states (len(names) + 1, 6) at ``jd``: Earth first, then the catalogue."""
        return self._at(jd)[0]

    def orbits(self, jd: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Semi-major axis (DU), eccentricity vector and angular momentum of every body's orbit
        through its state at ``jd`` (the rows of :meth:`states`)."""
        return self._at(jd)[1]

    def index(self, name: str) -> int:
        return 0 if name == "earth" else 1 + self.names.index(name)

    def nearest(self, origin: str, jd: float, exclude) -> list[str]:
        """The ``candidates`` bodies nearest ``origin``'s orbit at ``jd`` (:func:`orbit_distance`),
        the ones in ``exclude`` left out, nearest first."""
        a, e, h = self.orbits(jd)
        i0 = self.index(origin)
        d = orbit_distance(a[i0], e[i0], h[i0], a[1:], e[1:], h[1:])
        order = np.argsort(d, kind="stable")
        skip = set(exclude) | {origin}
        return [self.names[i] for i in order if self.names[i] not in skip][:self.settings.candidates]

    def distance(self, origin: str, target: str, jd: float) -> float:
        """:func:`orbit_distance` from ``origin``'s orbit to ``target``'s at ``jd`` (canonical speed)."""
        a, e, h = self.orbits(jd)
        i0, i1 = self.index(origin), self.index(target)
        return float(orbit_distance(a[i0], e[i0], h[i0], a[i1:i1 + 1], e[i1:i1 + 1], h[i1:i1 + 1])[0])

    # -- legs -----------------------------------------------------------------------------
    def transfer(self, leg: Leg) -> Transfer:
        if leg.origin not in self.bodies:
            raise ValueError(f"leg.origin: unknown body {leg.origin!r}")
        if leg.target not in self.bodies:
            raise ValueError(f"leg.target: unknown body {leg.target!r}")
        return Transfer(self.bodies[leg.origin], self.bodies[leg.target], leg.departure_jd,
                        (leg.tof_days, leg.tof_days), "auto", self.settings.spacecraft.max_accel,
                        name=f"{leg.origin} -> {leg.target}")

    def problem(self, leg: Leg) -> ShapingProblem:
        return ShapingProblem(self.transfer(leg), self.shape, self.options)

    def cached(self, leg: Leg) -> LegRecord | None:
        return self.cache.get(leg.key)

    def solve(self, legs) -> list[LegRecord]:
        """The results of ``legs`` (cached ones free; the rest solved together)."""
        legs = list(legs)
        out: list[LegRecord | None] = [self.cache.get(leg.key) for leg in legs]
        self.hits += sum(r is not None for r in out)
        todo: dict[str, Leg] = {}
        for leg, r in zip(legs, out, strict=True):
            if r is None:
                todo.setdefault(leg.key, leg)
        if todo:
            t0 = time.perf_counter()
            for leg, res in zip(todo.values(), self._solve_new(list(todo.values())), strict=True):
                self.cache[leg.key] = res
            self.solved += len(todo)
            self.solve_time += time.perf_counter() - t0
            out = [self.cache[leg.key] for leg in legs]
        return out  # type: ignore[return-value]

    def _solve_new(self, legs: list[Leg]) -> list[LegRecord]:
        problems = [self.problem(leg) for leg in legs]
        results = solve_batch(problems)
        done = []
        for p, r in zip(problems, results, strict=True):
            ratio = None if r is None else r.get("max_accel_ratio")
            if r is None or (not r.success and math.isfinite(r.delta_v) and ratio is not None and ratio <= RETRY_RATIO):
                r2 = p.solve(None if r is None else r.x)
                if r is None or r2.success:
                    r = r2
            done.append(_leg_result(p, r))
        return done

    # -- the cache file -------------------------------------------------------------------
    def save(self, path: str | Path | None = None) -> Path:
        """Write the cache (to ``path`` or the constructor's ``cache_path``) atomically."""
        path = Path(path or self.cache_path or "tour-legs.json")
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".part")
        payload = {"version": CACHE_VERSION, "solver_key": self.key,
                   "legs": {k: r.to_json() for k, r in self.cache.items()}}
        tmp.write_text(json.dumps(payload))
        os.replace(tmp, path)
        return path

    def load(self, path: str | Path) -> int:
        """Read the legs of a cache file written for the same settings; returns how many."""
        try:
            payload = json.loads(Path(path).read_text())
        except (OSError, json.JSONDecodeError) as exc:
            raise ValueError(f"tour.cache: cannot read {str(path)!r} ({exc})") from exc
        if payload.get("version") != CACHE_VERSION or payload.get("solver_key") != self.key:
            return 0
        for k, d in payload.get("legs", {}).items():
            self.cache[k] = LegRecord.from_json(d)
        return len(payload.get("legs", {}))


def _leg_result(problem: ShapingProblem, r) -> LegRecord:
    v = r.get("verification")
    miss = getattr(v, "position_error_km", None)
    try:
        n_rev = int(problem.boundary.n_rev)
    except (TypeError, ValueError):
        n_rev = None
    dv = float(r.delta_v) if math.isfinite(r.delta_v) else math.inf
    return LegRecord(bool(r.success), dv, str(r.message), int(r.nit), n_rev,
                     tuple(float(v) for v in np.asarray(r.x, float)), None if miss is None else float(miss))


# ---------------------------------------------------------------------------------------------
# The tour's bookkeeping
@dataclass(frozen=True)
class Visit:
    """One flown leg of a tour."""

    leg: Leg
    delta_v: float
    mass_before: float
    mass_after: float
    stay_days: float

    @property
    def propellant_kg(self) -> float:
        return self.mass_before - self.mass_after

    @property
    def arrival_jd(self) -> float:
        return self.leg.departure_jd + self.leg.tof_days


@dataclass(frozen=True)
class TourState:
    """Where a tour is: at ``body`` on ``jd`` (the epoch it may leave), with ``mass_kg``, after
    ``visits``; ``start_jd`` is the tour's departure epoch from Earth."""

    body: str
    jd: float
    mass_kg: float
    start_jd: float
    visits: tuple[Visit, ...] = ()
    failed: str | None = None

    @property
    def visited(self) -> tuple[str, ...]:
        return tuple(v.leg.target for v in self.visits)

    @property
    def bodies(self) -> int:
        return len(self.visits)

    def propellant_kg(self) -> float:
        return sum(v.propellant_kg for v in self.visits)


def start_state(settings: TourSettings, departure_index: int) -> TourState:
    """A tour at Earth at the ``departure_index``-th lattice epoch of the window."""
    if not 0 <= departure_index < settings.departures:
        raise ValueError(f"departure_index: expected 0..{settings.departures - 1}, got {departure_index}")
    jd = settings.window_jd[0] + departure_index * settings.epoch_step_days
    return TourState("earth", jd, settings.spacecraft.mass_kg, jd)


def score(settings: TourSettings, state: TourState) -> float:
    """Bodies visited minus :data:`PROPELLANT_WEIGHT` x the propellant used over the propellant
    carried (the sum of a tour's rewards in ``shaping/AsteroidTour-v0`` when no leg failed)."""
    return state.bodies - PROPELLANT_WEIGHT * state.propellant_kg() / settings.spacecraft.propellant_kg


def leg_reward(settings: TourSettings, visit: Visit) -> float:
    """A flown leg's reward: one body, less its share of the propellant."""
    return 1.0 - PROPELLANT_WEIGHT * visit.propellant_kg / settings.spacecraft.propellant_kg


def time_fits(settings: TourSettings, state: TourState, tof_days: float) -> bool:
    return state.jd + tof_days <= state.start_jd + settings.mission_days + 1e-9


def fly(settings: TourSettings, state: TourState, leg: Leg, result: LegRecord, stay_days: float) -> TourState:
    """The state after flying ``leg`` (``result``) and staying ``stay_days``; a leg that is not
    feasible, does not fit the mission time or needs more propellant than is left gives a state
    with ``failed`` set (the reason)."""
    sc = settings.spacecraft
    if not result.feasible:
        return replace(state, failed=f"leg {leg.origin} -> {leg.target} infeasible: {result.message}")
    if not time_fits(settings, state, leg.tof_days):
        return replace(state, failed=f"leg {leg.origin} -> {leg.target} arrives after the mission's end")
    m1 = sc.final_mass(state.mass_kg, result.delta_v)
    if m1 < sc.dry_mass_kg:
        return replace(state, failed=f"leg {leg.origin} -> {leg.target} needs {result.delta_v / 1e3:.2f} km/s, "
                                     f"more than the {sc.delta_v_left(state.mass_kg) / 1e3:.2f} km/s left")
    visit = Visit(leg, result.delta_v, state.mass_kg, m1, stay_days)
    return replace(state, body=leg.target, jd=leg.departure_jd + leg.tof_days + stay_days, mass_kg=m1,
                   visits=(*state.visits, visit))


def options(settings: TourSettings, solver: LegSolver, state: TourState) -> list[tuple[int, int, Leg]]:
    """The legs a tour may try next, as ``(candidate index, TOF index, leg)``: the nearest
    unvisited bodies at the times of flight that fit the mission."""
    out = []
    for k, name in enumerate(solver.nearest(state.body, state.jd, state.visited)):
        for j, tof in enumerate(settings.tof_days):
            if time_fits(settings, state, tof):
                out.append((k, j, Leg(state.body, name, state.jd, tof)))
    return out


# ---------------------------------------------------------------------------------------------
# Searches
def greedy(settings: TourSettings, solver: LegSolver, state: TourState) -> TourState:
    """The cheapest next leg (least propellant) among every candidate and time of flight, the
    shortest stay, until no leg can be flown."""
    stay = min(settings.stay_days)
    while True:
        legs = [leg for _, _, leg in options(settings, solver, state)]
        best = None
        for leg, res in zip(legs, solver.solve(legs), strict=True):
            nxt = fly(settings, state, leg, res, stay)
            if nxt.failed is None and (best is None or nxt.mass_kg > best.mass_kg):
                best = nxt
        if best is None:
            return state
        state = best


def promise(settings: TourSettings, state: TourState) -> float:
    """The beam's ranking of a partial tour: bodies visited plus half the sum of the fractions
    of delta-V and of mission time left (each in [0, 1]), so that of two tours with as many
    bodies the one with more of both left to spend ranks first. The propellant alone (the
    score's tie-break) would favour the cheap long legs that spend the mission's time."""
    sc = settings.spacecraft
    dv = sc.delta_v_left(state.mass_kg) / sc.delta_v_left(sc.mass_kg)
    t = max(0.0, 1.0 - (state.jd - state.start_jd) / settings.mission_days)
    return state.bodies + 0.5 * (dv + t)


def beam(settings: TourSettings, solver: LegSolver, state: TourState, width: int = 5) -> TourState:
    """Beam search: the ``width`` best partial tours by :func:`promise` (ties: the earlier
    epoch), each expanded by every feasible leg and stay; returns the best tour seen by
    :func:`score`."""
    if isinstance(width, bool) or not isinstance(width, int) or width < 1:
        raise ValueError(f"width: expected a whole number >= 1, got {width!r}")
    frontier, best = [state], state
    while frontier:
        expansions = [(s, options(settings, solver, s)) for s in frontier]
        legs = [leg for _, opts in expansions for _, _, leg in opts]
        results = iter(solver.solve(legs))
        children = {}
        for s, opts in expansions:
            for _, _, leg in opts:
                res = next(results)
                for stay in settings.stay_days:
                    nxt = fly(settings, s, leg, res, stay)
                    if nxt.failed is None:
                        key = (nxt.visited, round(nxt.jd, 4))
                        if key not in children or nxt.mass_kg > children[key].mass_kg:
                            children[key] = nxt
        ranked = sorted(children.values(), key=lambda s: (-promise(settings, s), s.jd))
        frontier = ranked[:width]
        for s in frontier:
            if score(settings, s) > score(settings, best):
                best = s
    return best


def tour_summary(settings: TourSettings, state: TourState) -> dict:
    """A JSON-ready account of a tour: its legs, dates, delta-V and propellant."""
    legs = []
    for v in state.visits:
        legs.append({"from": v.leg.origin, "to": v.leg.target, "departure": jd_to_iso(v.leg.departure_jd),
                     "departure_jd": v.leg.departure_jd, "tof_days": v.leg.tof_days,
                     "arrival": jd_to_iso(v.arrival_jd), "stay_days": v.stay_days,
                     "delta_v_km_s": v.delta_v / 1e3, "mass_before_kg": v.mass_before,
                     "mass_after_kg": v.mass_after, "propellant_kg": v.propellant_kg})
    return {"start": jd_to_iso(state.start_jd), "start_jd": state.start_jd, "bodies": state.bodies,
            "propellant_kg": state.propellant_kg(), "final_mass_kg": state.mass_kg,
            "score": score(settings, state), "legs": legs, "failed": state.failed,
            "duration_days": (state.visits[-1].arrival_jd - state.start_jd) if state.visits else 0.0}


def leg_scenario(solver: LegSolver, leg: Leg, result: LegRecord | None = None) -> str:
    """A scenario TOML of ``leg`` (the bodies as elements, the tour's shape and limit, the
    spacecraft), for ``shaping solve`` / ``shaping refine``."""
    settings = solver.settings

    def body(name: str) -> str:
        b = solver.bodies[name]
        if isinstance(b, KeplerianBody):
            deg = 180.0 / math.pi
            return (f'{{name = {json.dumps(b.name)}, elements = {{a_au = {b.a!r}, e = {b.e!r}, '
                    f'i_deg = {b.inc * deg!r}, raan_deg = {b.raan * deg!r}, argp_deg = {b.argp * deg!r}, '
                    f'M_deg = {b.M0 * deg!r}, epoch_jd = {b.epoch_jd!r}}}}}')
        return json.dumps(b.name)

    o = settings.shape.orders
    n_rev = result.n_rev if result is not None and result.n_rev is not None else '"auto"'
    sc = settings.spacecraft
    slug = "".join(c if c.isalnum() else "-" for c in f"{leg.origin}-{leg.target}".lower()).strip("-")
    return (f'name = "tour-leg-{slug}"\n'
            f'description = "Tour leg {leg.origin} -> {leg.target}, {jd_to_iso(leg.departure_jd)}, '
            f'{leg.tof_days:g} days (shaping.missions.tour)"\n\n'
            f'[transfer]\ndeparture = {body(leg.origin)}\narrival = {body(leg.target)}\n'
            f'departure_jd = {leg.departure_jd!r}\ntof_days = {leg.tof_days!r}\nn_rev = {n_rev}\n'
            f'max_accel_m_s2 = {sc.max_accel!r}\n\n'
            f'[shape]\nmethod = "{settings.shape.method}"\norder = {{r = {o[0]}, theta = {o[1]}, z = {o[2]}}}\n'
            f'nodes = {settings.shape.nodes}\nn_app = {settings.n_app}\n\n'
            f'[spacecraft]\nmass_kg = {sc.mass_kg!r}\nisp_s = {sc.isp_s!r}\nmax_thrust_n = {sc.thrust_n!r}\n')




def _tour_arrays(solver: LegSolver, state: TourState) -> tuple[dict, list, list, str]:
    from ..core.constants import AU, DAY
    from ..solvers.result import ShapingResult

    names = ["earth", *state.visited]
    orbits = {}
    for name in names:
        b = solver.bodies[name]
        period = 2.0 * math.pi * (b.semi_major_axis or 1.0) ** 1.5 * b.units.TIME / DAY
        orbits[name] = b.state_si(state.start_jd + np.linspace(0.0, period, 400))[:, :3] / AU
    start = solver.bodies["earth"].state_si(state.start_jd)[:3] / AU
    legs, marks = [], [("Earth " + jd_to_iso(state.start_jd)[:10], start)]
    for v in state.visits:
        res = solver.solve([v.leg])[0]
        if res.x:
            shaped = ShapingResult(problem=solver.problem(v.leg), x=np.asarray(res.x, float))
            xyz = shaped.position(np.linspace(0.0, v.leg.tof_days * DAY, 600)) / AU
        else:
            xyz = np.array([solver.bodies[v.leg.origin].state_si(v.leg.departure_jd)[:3],
                            solver.bodies[v.leg.target].state_si(v.arrival_jd)[:3]]) / AU
        legs.append((f"{v.leg.target.split(' (')[0]}: {v.delta_v / 1e3:.2f} km/s, {v.leg.tof_days:g} d", xyz))
        marks.append((f"{v.leg.target.split(' (')[0]} {jd_to_iso(v.arrival_jd)[:10]}", xyz[-1]))
    s = solver.settings
    title = (f"{state.bodies} bodies, {state.propellant_kg():.0f} kg propellant "
             f"(score {score(s, state):.3f})" + (f"; ended: {state.failed}" if state.failed else ""))
    return orbits, legs, marks, title


def tour_figure(solver: LegSolver, state: TourState) -> np.ndarray:
    """The tour so far as an RGB image (the environment's ``render``)."""
    from ..plots import figure_rgb, tour_axes

    return figure_rgb(tour_axes(*_tour_arrays(solver, state)))


def plot_tour(solver: LegSolver, state: TourState, path: str | Path) -> Path:
    """The tour's orbits, legs and visit dates in the ecliptic plane, as a PNG."""
    from ..plots import plot_tour as _plot

    orbits, legs, marks, title = _tour_arrays(solver, state)
    return _plot(orbits, legs, marks, path, title)
