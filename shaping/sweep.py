"""Launch-window and target screening: many shaping solves over a grid, on Dask, into Parquet.

A sweep file is TOML: a base scenario (its shape settings, spacecraft and departure body) and a
``[sweep]`` table with the grid.

.. code-block:: toml

    name = "earth-mars-window"
    scenario = "earth-mars-ffs"          # built-in name, or a path relative to this file
    [sweep]
    departure = {start = "2015-01-01", stop = "2030-01-01", step_days = 50}   # or a list of dates
    tof_days = {start = 500, stop = 2000, step = 50}  # or a list; omitted: the scenario's tof_days
    n_rev = [1, 2, 3, 4]                 # or "auto" (the revolution search per point)
    targets = ["mars"]                   # bodies (names or tables); omitted: the scenario's arrival
    catalogue = "../catalogues/neas-sbdb.csv"   # or a JPL SBDB CSV export (one body per row)
    methods = ["fourier"]                # omitted: the scenario's method
    max_accel_m_s2 = [1.5e-4]            # omitted: the scenario's limit
    max_iter = 300                       # IPOPT iterations per start
    points_per_task = 64                 # grid points per Dask task (whole TOF columns; default: the
                                         # smaller of 64 and 1/32 of the grid, so small grids spread)
    continuation = true                  # warm-start each point from its solved TOF neighbour
    screen_iter = 60                     # first iterations of a start; 0: every start runs to max_iter
    screen_ratio = 2.0                   # ... after which it goes on only if within this x a_max
    ipopt = {mumps_scaling = 77}         # IPOPT options over the sweep's SWEEP_IPOPT (77: MUMPS' own)

Every grid point (target x method x limit x n_rev x departure x TOF) is one shaping solve with the
time of flight fixed (or free over the scenario's range when ``tof_days`` is omitted and the
scenario's is a range). A task solves whole columns along the TOF axis in increasing order, each
point warm-started from its solved neighbour (continuation: the previous point's coefficients
with the new T), falling back to the papers' guess when that start fails; one CasADi graph per
shape model and worker process serves every point. Points stream into a Parquet dataset, one
file per task written atomically (``part-NNNNNN.parquet``), so a kill loses only the tasks in
flight and ``resume`` skips the tasks already stored; the grid is deterministic, so a resumed
sweep equals an uninterrupted one.

Public API: :func:`load_sweep`, :func:`run`, :func:`load`, :func:`best`, :func:`plot`,
:func:`read_catalogue`, and :func:`solve_transfers` for a list of problems that is not a grid
(the agents' behaviour-cloning data).
"""

from __future__ import annotations

import csv
import functools
import hashlib
import json
import math
import os
import re
import sys
import time
import tomllib
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path

import numpy as np

from .config import ConfigError, Scenario, load_scenario, number, parse_body, reject_unknown
from .core import budget
from .core.constants import DAY
from .core.io import atomic_path, write_text
from .ephem.ephemeris import Body, KeplerianBody
from .ephem.epochs import iso_to_jd, jd_to_iso
from .shapes.boundary import TOF_MAX_DAYS, TOF_MIN_DAYS
from .solvers.status import check_ipopt
from .strategies.starts import solve_point

_SWEEP_TOP = {"name", "description", "scenario", "sweep"}
_SWEEP_KEYS = {"departure", "tof_days", "n_rev", "targets", "catalogue", "methods", "max_accel_m_s2", "max_iter",
               "points_per_task", "continuation", "screen_iter", "screen_ratio", "ipopt"}
MANIFEST = "sweep.json"
_PART = re.compile(r"^part-(\d{6})\.parquet$")
_TMP = re.compile(r"^\..+\.tmp(\.[a-z]+)?$")  # our own unfinished writes (shaping.core.io and the parts)
LOCK = ".lock"  # the running sweep's pid, host and start, while it writes the folder
_DAMAGED = re.compile(r"^part-\d{6}\.parquet\.damaged$")  # a part that failed its check, kept aside

#: Largest grid a sweep file may define (a guard against a mistyped step).
MAX_POINTS = 5_000_000

#: IPOPT options of the grid's solves, on top of :func:`shaping.solvers.status.ipopt_options`: MUMPS
#: without its automatic scaling (ICNTL(8)) and permuting scaling (ICNTL(6)). On a shaping NLP's
#: KKT system (one to three hundred rows) they cost 8-20 % of a sweep's time and, on the grids
#: we measured, bought no robustness (the full Earth-Mars window: 2,325 feasible points with
#: them, 2,327 without; docs/conventions.md, "Sweeps"). They move IPOPT's path by
#: rounding, so the single solves (and the papers' tables) keep MUMPS' defaults.
SWEEP_IPOPT = {"mumps_scaling": 0, "mumps_permuting_scaling": 0}


@dataclass(frozen=True)
class SweepConfig:
    """A validated sweep: the base scenario and the grid axes (see the module docstring)."""

    name: str
    scenario: Scenario
    departures_jd: tuple[float, ...]
    tofs_days: tuple[tuple[float, float], ...]
    n_revs: tuple[int | str, ...]
    targets: tuple[Body, ...]
    methods: tuple[str, ...]
    limits: tuple[float | None, ...]
    max_iter: int = 300
    points_per_task: int | None = None
    continuation: bool = True
    screen_iter: int = 60
    screen_ratio: float = 2.0
    description: str = ""
    source: str = ""
    catalogue: str | None = field(default=None)
    #: IPOPT options of every solve, ``(name, value)`` pairs: :data:`SWEEP_IPOPT` updated by the
    #: file's ``[sweep.ipopt]`` table
    ipopt: tuple = tuple(sorted(SWEEP_IPOPT.items()))

    @property
    def ipopt_options(self) -> dict:
        return dict(self.ipopt)

    @property
    def n_points(self) -> int:
        return (len(self.targets) * len(self.methods) * len(self.limits) * len(self.n_revs)
                * len(self.departures_jd) * len(self.tofs_days))

    def fingerprint(self) -> str:
        """A hash of everything that defines the grid and its solves (not of comments or file
        names): a resumed sweep must match the stored one."""
        sc = self.scenario
        desc = {
            "departure": sc.transfer.departure.name,
            "departure_elements": _body_key(sc.transfer.departure),
            "targets": [[b.name, _body_key(b)] for b in self.targets],
            "methods": {m: [list(sc.shape_config(m).orders), sc.shape_config(m).nodes, sc.shape_config(m).n_app,
                            sc.shape_config(m).limit_nodes] for m in self.methods},
            "limits": list(self.limits), "n_revs": list(self.n_revs),
            "departures_jd": list(self.departures_jd), "tofs_days": [list(t) for t in self.tofs_days],
            "max_iter": self.max_iter, "points_per_task": self.points_per_task, "continuation": self.continuation,
            "screen": [self.screen_iter, self.screen_ratio],
            "ipopt": self.ipopt_options,  # the solver's settings move the rows: a resume must not mix them
        }
        return hashlib.sha256(json.dumps(desc, sort_keys=True).encode()).hexdigest()[:16]


def _body_key(body: Body) -> list:
    els = body.linear_elements(2451545.0)
    return [] if els is None else [round(float(v), 14) for v in els]


# ---------------------------------------------------------------------------- configuration
def _axis(value, key: str, *, dates: bool) -> list[float]:
    """A grid axis: a list of values or ``{start, stop, step[_days]}`` (``stop`` included when
    the steps land on it)."""
    def one(v, where):
        if dates:
            if isinstance(v, str):
                try:
                    return iso_to_jd(v)
                except ValueError as exc:
                    raise ConfigError(f"{where}: {exc}") from exc
            return number(v, where)  # a JD
        days = number(v, where, positive=True)
        if not TOF_MIN_DAYS <= days <= TOF_MAX_DAYS:
            raise ConfigError(f"{where}: a time of flight must lie within {TOF_MIN_DAYS:g}-{TOF_MAX_DAYS:g} days, "
                              f"got {days!r}")
        return days

    if isinstance(value, list):
        if not value:
            raise ConfigError(f"{key}: the list is empty")
        vals = [one(v, f"{key}[{i}]") for i, v in enumerate(value)]
    elif isinstance(value, dict):
        step_key = "step_days" if dates else "step"
        allowed = {"start", "stop", step_key}
        reject_unknown(value, allowed, key)
        for k in sorted(allowed):
            if k not in value:
                raise ConfigError(f"{key}.{k}: missing")
        lo, hi = one(value["start"], f"{key}.start"), one(value["stop"], f"{key}.stop")
        step = number(value[step_key], f"{key}.{step_key}", positive=True)
        if hi < lo:
            raise ConfigError(f"{key}: the range is inverted (start after stop)")
        n = int(math.floor((hi - lo) / step + 1e-9)) + 1
        if n > MAX_POINTS:
            raise ConfigError(f"{key}.{step_key}: {n} values; the step is too small")
        vals = [lo + k * step for k in range(n)]
    else:
        raise ConfigError(f"{key}: expected a list or a table {{start, stop, step}}, got {value!r}")
    if len(set(vals)) != len(vals):
        raise ConfigError(f"{key}: values repeat")
    return sorted(vals)


def builtin_sweeps() -> list[str]:
    """Names of the sweep files shipped with the package (``shaping/sweeps``)."""
    files = resources.files("shaping") / "sweeps"
    return sorted(p.name[:-5] for p in files.iterdir() if p.name.endswith(".toml"))


def load_sweep(name_or_path: str | Path) -> SweepConfig:
    """Read and validate a sweep file, by path or by built-in name (errors name the key, or
    the catalogue row)."""
    text = str(name_or_path)
    path = Path(text)
    if not (text.endswith(".toml") or path.exists()):
        if text not in builtin_sweeps():
            raise ConfigError(f"sweep: unknown sweep {text!r}; built-in sweeps are {', '.join(builtin_sweeps())} "
                              "(or give a .toml path)")
        path = Path(str(resources.files("shaping") / "sweeps" / f"{text}.toml"))
    if not path.is_file():
        raise ConfigError(f"sweep: no such file {text!r}")
    try:
        data = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: not valid TOML ({exc})") from exc
    return parse_sweep(data, source=str(path), base_dir=path.parent)


def parse_sweep(data: dict, source: str = "", base_dir: Path | None = None) -> SweepConfig:
    """Validate a parsed sweep document (see the module docstring)."""
    base_dir = base_dir or Path.cwd()
    reject_unknown(data, _SWEEP_TOP, "")
    if "scenario" not in data:
        raise ConfigError("scenario: missing (a built-in scenario name or a path)")
    ref = data["scenario"]
    if not isinstance(ref, str):
        raise ConfigError(f"scenario: expected a name or a path, got {ref!r}")
    candidate = base_dir / ref
    try:
        scenario = load_scenario(candidate if candidate.suffix == ".toml" and candidate.is_file() else ref)
    except ConfigError as exc:
        raise ConfigError(f"scenario: {exc}") from exc
    sw = data.get("sweep")
    if not isinstance(sw, dict):
        raise ConfigError("sweep: missing (a table with the grid)")
    reject_unknown(sw, _SWEEP_KEYS, "sweep")
    tr = scenario.transfer
    deps = _axis(sw["departure"], "sweep.departure", dates=True) if "departure" in sw else [tr.departure_jd]
    if "tof_days" in sw:
        tofs = [(t, t) for t in _axis(sw["tof_days"], "sweep.tof_days", dates=False)]
    else:
        tofs = [tuple(tr.tof_days)]
    n_rev = sw.get("n_rev", [tr.n_rev])
    if n_rev == "auto":
        n_revs = ["auto"]
    else:
        if not isinstance(n_rev, list) or not n_rev:
            raise ConfigError(f"sweep.n_rev: expected a non-empty list of whole numbers or 'auto', got {n_rev!r}")
        n_revs = []
        for i, k in enumerate(n_rev):
            if k != "auto" and (isinstance(k, bool) or not isinstance(k, int) or k < 0):
                raise ConfigError(f"sweep.n_rev[{i}]: expected a whole number >= 0 or 'auto', got {k!r}")
            n_revs.append(k)
        if len(set(n_revs)) != len(n_revs):
            raise ConfigError("sweep.n_rev: values repeat")
    if "targets" in sw and "catalogue" in sw:
        raise ConfigError("sweep.catalogue: give targets or a catalogue, not both")
    catalogue = None
    if "catalogue" in sw:
        if not isinstance(sw["catalogue"], str):
            raise ConfigError(f"sweep.catalogue: expected a path, got {sw['catalogue']!r}")
        catalogue = str((base_dir / sw["catalogue"]).resolve())
        targets = read_catalogue(catalogue)
    elif "targets" in sw:
        if not isinstance(sw["targets"], list) or not sw["targets"]:
            raise ConfigError(f"sweep.targets: expected a non-empty list of bodies, got {sw['targets']!r}")
        targets = [parse_body(b, f"sweep.targets[{i}]") for i, b in enumerate(sw["targets"])]
    else:
        targets = [tr.arrival]
    names = [b.name for b in targets]
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise ConfigError(f"sweep.targets: {dup!r} appears twice")
    methods = sw.get("methods", [scenario.method])
    if not isinstance(methods, list) or not methods:
        raise ConfigError(f"sweep.methods: expected a non-empty list, got {methods!r}")
    for i, m in enumerate(methods):
        try:
            scenario.shape_config(m)
        except ConfigError as exc:
            raise ConfigError(f"sweep.methods[{i}]: {exc}") from exc
    lim = sw.get("max_accel_m_s2", [tr.max_accel])
    if not isinstance(lim, list) or not lim:
        raise ConfigError(f"sweep.max_accel_m_s2: expected a non-empty list, got {lim!r}")
    limits = [None if v is None else number(v, f"sweep.max_accel_m_s2[{i}]", positive=True)
              for i, v in enumerate(lim)]
    max_iter = sw.get("max_iter", 300)
    if isinstance(max_iter, bool) or not isinstance(max_iter, int) or max_iter < 1:
        raise ConfigError(f"sweep.max_iter: expected a whole number >= 1, got {max_iter!r}")
    ppt = sw.get("points_per_task")
    if ppt is not None and (isinstance(ppt, bool) or not isinstance(ppt, int) or ppt < 1):
        raise ConfigError(f"sweep.points_per_task: expected a whole number >= 1, got {ppt!r}")
    cont = sw.get("continuation", True)
    if not isinstance(cont, bool):
        raise ConfigError(f"sweep.continuation: expected true or false, got {cont!r}")
    screen_iter = sw.get("screen_iter", 60)
    if isinstance(screen_iter, bool) or not isinstance(screen_iter, int) or screen_iter < 0:
        raise ConfigError(f"sweep.screen_iter: expected a whole number >= 0, got {screen_iter!r}")
    screen_ratio = number(sw.get("screen_ratio", 2.0), "sweep.screen_ratio", positive=True)
    if screen_ratio < 1.0:
        raise ConfigError(f"sweep.screen_ratio: must be >= 1 (a multiple of a_max), got {screen_ratio}")
    ipopt = sw.get("ipopt", {})
    if not isinstance(ipopt, dict):
        raise ConfigError(f"sweep.ipopt: expected a table of IPOPT options, got {ipopt!r}")
    for k, v in ipopt.items():
        if isinstance(v, bool) or not isinstance(v, (int, float, str)):
            name = k if str(k).isidentifier() else repr(k)
            raise ConfigError(f"sweep.ipopt.{name}: expected a number or a string, got {v!r}")
    ipopt = {**SWEEP_IPOPT, **ipopt}
    if "ipopt" in sw:
        try:
            check_ipopt(ipopt)
        except ValueError as exc:
            raise ConfigError(f"sweep.{exc}") from None
    cfg = SweepConfig(str(data.get("name", Path(source).stem or "sweep")), scenario, tuple(deps), tuple(tofs),
                      tuple(n_revs), tuple(targets), tuple(methods), tuple(limits), max_iter, ppt, cont,
                      min(screen_iter, max_iter), screen_ratio, str(data.get("description", "")), source, catalogue,
                      tuple(sorted(ipopt.items())))
    if cfg.n_points > MAX_POINTS:
        raise ConfigError(f"sweep: {cfg.n_points} points exceed {MAX_POINTS}; coarsen the grid")
    # every (target, TOF) must make a valid transfer: fail here, not in a worker
    for b in targets:
        try:
            replace(tr, arrival=b, tof_days=tofs[0])
        except ValueError as exc:
            raise ConfigError(f"sweep: the transfer to {b.name} is not valid ({exc})") from exc
    return cfg


_CAT_NAME = ("full_name", "name", "pdes")
_CAT_FIELDS = {"a": "a [au]", "e": "e", "i": "i [deg]", "om": "om (RAAN) [deg]", "w": "w (argp) [deg]",
               "ma": "ma (mean anomaly) [deg]"}


def read_catalogue(path: str | Path) -> list[KeplerianBody]:
    """Bodies from a small-body catalogue in the column layout of the JPL Small-Body Database
    CSV export: a header row, then one body per row with ``full_name`` (or ``name`` / ``pdes``),
    ``a`` (au), ``e``, ``i``, ``om`` (RAAN), ``w`` (argument of perihelion), ``ma`` (mean
    anomaly; degrees, ecliptic J2000) and ``epoch`` (JD, TDB) or ``epoch_mjd``; other columns are
    ignored. A malformed row raises :class:`ConfigError` naming the row and the column."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"sweep.catalogue: no such file {str(path)!r}")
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


# ---------------------------------------------------------------------------- the grid
@dataclass(frozen=True)
class Column:
    """One column of the grid: every TOF of one (target, method, limit, n_rev, departure)."""

    first_id: int
    target: int
    method: str
    limit: float | None
    n_rev: int | str
    departure_jd: float


def columns(cfg: SweepConfig) -> list[Column]:
    """The grid's columns in point order (point id = first_id + TOF index)."""
    out, k, n_t = [], 0, len(cfg.tofs_days)
    for ti in range(len(cfg.targets)):
        for m in cfg.methods:
            for lim in cfg.limits:
                for nr in cfg.n_revs:
                    for jd in cfg.departures_jd:
                        out.append(Column(k, ti, m, lim, nr, jd))
                        k += n_t
    return out


def tasks(cfg: SweepConfig) -> list[list[Column]]:
    """Columns grouped into tasks of about ``points_per_task`` points (whole columns, in order:
    deterministic, so a resumed sweep rebuilds the same tasks)."""
    ppt = cfg.points_per_task or max(1, min(64, cfg.n_points // 32))
    per = max(1, ppt // len(cfg.tofs_days))
    cols = columns(cfg)
    return [cols[i:i + per] for i in range(0, len(cols), per)]


def _options(cfg: SweepConfig, method: str, max_iter: int):
    from .solvers.nlp import SolverOptions

    sc = cfg.scenario.shape_config(method)
    # a grid point has its time of flight fixed; the limit check (a second solve without the
    # limit) is left out: a failing point still says how far over the limit it ended
    return SolverOptions(n_app=sc.n_app, limit_nodes=sc.limit_nodes, max_iter=max_iter, limit_check=False,
                         graph="mx", ipopt=cfg.ipopt_options)


@functools.lru_cache(maxsize=32)
def _shape(method: str, orders: tuple[int, ...], nodes: int):
    """The shape model of a method, orders and node count, built once per process (its basis
    matrices at the nodes and at the dense check's grid are then computed once, not per task)."""
    from .solvers.nlp import build_shape

    return build_shape(method, orders, nodes)


def _transfer(cfg: SweepConfig, col: Column, tof: tuple[float, float]):
    return replace(cfg.scenario.transfer, arrival=cfg.targets[col.target], departure_jd=col.departure_jd,
                   tof_days=tof, n_rev=col.n_rev, max_accel=col.limit)


def solve_task(cfg: SweepConfig, task: list[Column]) -> list[dict]:
    """Solve the points of one task (runs on a worker): the rows to store."""
    from .solvers.nlp import refresh_compiled
    from .strategies.revolutions import search

    refresh_compiled()  # a graph compiled since this worker built it (same results, faster)
    rows = []
    models: dict[str, tuple] = {}  # per method: the shape model (one per process) and the options
    for col in task:
        if col.method not in models:
            sc = cfg.scenario.shape_config(col.method)
            models[col.method] = (_shape(col.method, tuple(sc.orders), sc.nodes),
                                  _options(cfg, col.method, cfg.max_iter))
        shape, opts = models[col.method]
        target = cfg.targets[col.target]
        prev = None
        for i, tof in enumerate(cfg.tofs_days):
            t0 = time.perf_counter()
            tr = _transfer(cfg, col, tof)
            if col.n_rev == "auto":
                res, start = search(tr, shape, opts), "revolution search"
                iters = res["search_iterations"]
            else:
                starts = []
                if prev is not None and tof[0] == tof[1] and cfg.continuation:
                    x0 = prev.copy()
                    x0[-1] = tof[0] * DAY / tr.units.TIME
                    starts.append(("neighbour", x0))
                starts.append(("paper", None))
                res, start, iters = solve_point(tr, shape, opts, starts, cfg.screen_iter, cfg.screen_ratio)
                prev = res.x if res.success else None
            rows.append(_row(col.first_id + i, target.name, col.method, col.limit, col.n_rev, col.departure_jd, tof,
                             res, start, iters, time.perf_counter() - t0))
    return rows


def _finite(v) -> float | None:
    return float(v) if v is not None and math.isfinite(v) else None


def _row(pid: int, target: str, method: str, limit, n_rev, jd: float, tof, res, start: str, iters: int,
         wall: float) -> dict:
    """One stored point: its inputs, the outcome and the decision vector (the Parquet schema)."""
    ok = bool(res.success)
    return {
        "point_id": pid, "target": target, "method": method, "max_accel_m_s2": limit,
        "n_rev_set": None if n_rev == "auto" else int(n_rev), "departure_jd": jd,
        "departure_date": jd_to_iso(jd)[:10], "tof_min_days": float(tof[0]), "tof_max_days": float(tof[1]),
        "success": ok, "status": int(res.status), "message": str(res.message),
        "delta_v_km_s": _finite(res.delta_v / 1e3) if ok else None,
        "tof_days": float(res.tof / DAY), "n_rev": int(res.n_rev),
        "max_accel_ratio": _finite(res.max_accel_ratio), "max_accel_ratio_dense": _finite(res.max_accel_ratio_dense),
        "iterations": int(iters), "solve_time_s": float(res.solve_time), "wall_time_s": float(wall), "start": start,
        "x": [float(v) for v in res.x], "solves": int(res.get("n_solves", 1)),
    }


def _schema():
    import pyarrow as pa

    return pa.schema([
        ("point_id", pa.int64()), ("target", pa.string()), ("method", pa.string()),
        ("max_accel_m_s2", pa.float64()), ("n_rev_set", pa.int32()), ("departure_jd", pa.float64()),
        ("departure_date", pa.string()), ("tof_min_days", pa.float64()), ("tof_max_days", pa.float64()),
        ("success", pa.bool_()), ("status", pa.int32()), ("message", pa.string()), ("delta_v_km_s", pa.float64()),
        ("tof_days", pa.float64()), ("n_rev", pa.int32()), ("max_accel_ratio", pa.float64()),
        ("max_accel_ratio_dense", pa.float64()), ("iterations", pa.int32()), ("solve_time_s", pa.float64()),
        ("wall_time_s", pa.float64()), ("start", pa.string()), ("x", pa.list_(pa.float64())),
        ("solves", pa.int32()),
    ])


# ---------------------------------------------------------------------------- storage
class SweepStoreError(RuntimeError):
    """The output folder holds something a sweep must not touch (reported, never overwritten)."""


class _Store:
    """The Parquet dataset of one sweep: ``sweep.json`` (the manifest) and one part per task."""

    def __init__(self, out: Path, name: str, fingerprint: str, n_points: int, n_tasks: int, resume: bool,
                 source: str = "") -> None:
        self.out = out
        self.n_tasks = n_tasks
        self.locked = False
        manifest = out / MANIFEST
        if out.exists() and not out.is_dir():
            raise SweepStoreError(f"{out}: exists and is not a folder")
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise SweepStoreError(f"{out}: cannot create the output folder ({exc.strerror or exc})") from None
        self._lock()  # first: a folder another sweep is writing is refused before it is read
        try:
            self._open(manifest, name, fingerprint, n_points, n_tasks, resume, source)
        except BaseException:
            self.release()
            raise

    def _open(self, manifest: Path, name: str, fingerprint: str, n_points: int, n_tasks: int, resume: bool,
              source: str) -> None:
        out = self.out
        entries = sorted(p.name for p in out.iterdir() if p.name != LOCK)
        if entries and not manifest.is_file():
            raise SweepStoreError(f"{out}: holds files that are not a sweep's ({', '.join(entries[:3])}); "
                                  "choose another --out")
        if manifest.is_file():
            try:
                meta = json.loads(manifest.read_text())
                stored = meta["fingerprint"]
            except (ValueError, KeyError, TypeError) as exc:
                raise SweepStoreError(f"{manifest}: not a sweep manifest ({exc}); choose another --out") from exc
            if stored != fingerprint:
                raise SweepStoreError(f"{out}: holds the results of another sweep ({meta.get('name')!r}, a different "
                                      "grid or settings); choose another --out")
            if not resume:
                raise SweepStoreError(f"{out}: already holds this sweep's results; pass --resume to continue it, "
                                      "or choose another --out")
        foreign = [n for n in entries if n != MANIFEST and not _PART.match(n) and not _TMP.match(n)
                   and not _DAMAGED.match(n) and n not in _OUTPUTS]
        if foreign:
            raise SweepStoreError(f"{out}: holds files that are not this sweep's ({', '.join(foreign[:3])}); "
                                  "move them away or choose another --out")
        for n in entries:  # our own unfinished writes (a kill during a write)
            if _TMP.match(n):
                (out / n).unlink()
        self.done = self._check_parts()
        if not manifest.is_file():
            write_text(manifest, json.dumps({
                "name": name, "fingerprint": fingerprint, "source": source, "points": n_points,
                "tasks": n_tasks, "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
            }, indent=1))

    def _lock(self) -> None:
        """Take the folder for this process (``.lock``: pid, host, start), or refuse while another
        live sweep holds it; a lock left by a dead process of this host is taken over. Creating
        the lock is also the first write, so an unwritable folder is reported before the grid."""
        import socket

        lock = self.out / LOCK
        me = {"pid": os.getpid(), "host": socket.gethostname(), "started": time.strftime("%Y-%m-%dT%H:%M:%SZ",
                                                                                          time.gmtime())}
        for _ in range(2):
            try:
                fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                try:
                    owner = json.loads(lock.read_text())
                    pid, host = int(owner["pid"]), str(owner["host"])
                except (OSError, ValueError, KeyError, TypeError):
                    owner, pid, host = {}, -1, me["host"]  # unreadable: a write killed half way
                if host == me["host"] and pid > 0 and _alive(pid):
                    raise SweepStoreError(f"{self.out}: another sweep is writing this folder (pid {pid} on {host}, "
                                          f"since {owner.get('started', '?')}); wait for it to end or choose "
                                          "another --out") from None
                if host != me["host"]:
                    since = owner.get("started", "?")
                    raise SweepStoreError(f"{self.out}: a sweep on {host} (pid {pid}, since {since}) holds this "
                                          f"folder; if it has ended, remove {lock}") from None
                lock.unlink(missing_ok=True)  # its owner is gone
                continue
            except OSError as exc:
                raise SweepStoreError(f"{self.out}: cannot write there ({exc.strerror or exc}); nothing was "
                                      "solved") from None
            with os.fdopen(fd, "w") as fh:
                fh.write(json.dumps(me))
            self.locked = True
            return
        raise SweepStoreError(f"{self.out}: could not take {lock}; try again")

    def release(self) -> None:
        """Give the folder back (the lock removed if it is still this process's)."""
        if not self.locked:
            return
        self.locked = False
        lock = self.out / LOCK
        try:
            if json.loads(lock.read_text()).get("pid") == os.getpid():
                lock.unlink()
        except (OSError, ValueError, AttributeError):
            pass

    def _check_parts(self) -> set[int]:
        import pyarrow.parquet as pq

        done = set()
        schema = _schema()
        n_tasks = self.n_tasks
        for p in sorted(self.out.glob("part-*.parquet")):
            m = _PART.match(p.name)
            if not m:
                continue
            k = int(m.group(1))
            try:
                got = pq.read_schema(p)
                if k < n_tasks and got.equals(schema):
                    pq.read_table(p)  # the whole file, not only its footer: a damaged body fails here
            except Exception as exc:  # noqa: BLE001 (pyarrow raises several types for a damaged file)
                aside = p.with_name(p.name + ".damaged")
                os.replace(p, aside)
                print(f"sweep: {p.name} is damaged ({type(exc).__name__}); kept as {aside.name}, its points are "
                      "solved again", file=sys.stderr)
                continue
            if k >= n_tasks or not got.equals(schema):
                raise SweepStoreError(f"{p}: not a part of this sweep (task {k} of {n_tasks}, or another "
                                      "layout); move it away")
            done.add(k)
        return done

    def write(self, k: int, rows: list[dict]) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        table = pa.Table.from_pylist(rows, schema=_schema())
        final = self.out / f"part-{k:06d}.parquet"
        tmp = self.out / f".part-{k:06d}.parquet.{os.getpid()}.tmp"
        try:
            pq.write_table(table, tmp)
            os.replace(tmp, final)
        except OSError as exc:
            tmp.unlink(missing_ok=True)
            raise SweepStoreError(f"{final}: could not be written ({exc.strerror or exc}); the {len(self.done)} "
                                  f"tasks stored before are kept: free the space and run again with --resume") from None


_OUTPUTS = {"contour.png", "porkchop.png", "targets.png", "refined.json"}


def _alive(pid: int) -> bool:
    """Whether a process ``pid`` runs on this host."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True




# ---------------------------------------------------------------------------- running
class MissingExtraError(ImportError):
    """A sweep needs the ``sweep`` extra (Dask, pyarrow, pandas, tqdm)."""


def require_extra(dask: bool = False) -> None:
    """Raise :class:`MissingExtraError` with the install command when a package of the extra is missing."""
    import importlib.util

    names = ["pyarrow", "pandas", "tqdm"] + (["distributed"] if dask else [])
    missing = [n for n in names if importlib.util.find_spec(n) is None]
    if missing:
        raise MissingExtraError(f"sweep: needs {', '.join(missing)}; install them with "
                           "pip install 'lowthrust-shaping[sweep]' (or pip install -e \".[sweep]\")")


def default_out(cfg: SweepConfig) -> Path:
    return Path("out") / "sweeps" / cfg.name


def run(cfg: SweepConfig | str | Path, out: str | Path | None = None, client=None, workers: int | None = None,
        scheduler: str | None = None, resume: bool = False, progress: bool = True, plots: bool = True,
        compile_graphs: bool = True) -> Path:
    """Run a sweep into ``out`` (default ``out/sweeps/NAME``) and return that folder.

    Parameters
    ----------
    cfg
        A :class:`SweepConfig` or the path of a sweep file.
    client
        A ``dask.distributed.Client`` to use (then ``workers`` / ``scheduler`` are ignored).
    workers
        Worker processes of the local cluster (default: the number of cores); ``0`` solves in this
        process without Dask.
    scheduler
        Address of an existing Dask scheduler (``tcp://host:port``).
    resume
        Continue a sweep stored in ``out`` (its finished tasks are skipped); without it an
        existing sweep in ``out`` is an error, never overwritten.
    compile_graphs
        Compile the sweep's NLP graphs in the background when no compiled library is cached
        (:func:`schedule_compiles`); tasks switch to the library when it appears. The results do
        not depend on it. ``$SHAPING_GRAPH_CACHE`` (``off``, ``read``) overrides it.
    """
    if not isinstance(cfg, SweepConfig):
        cfg = load_sweep(cfg)
    require_extra(dask=client is not None or scheduler is not None or workers != 0)
    out = Path(out) if out is not None else default_out(cfg)
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 0):
        raise ValueError(f"workers: expected a whole number >= 0, got {workers!r}")
    all_tasks = tasks(cfg)
    n_workers = _worker_count(client, workers, scheduler)
    check_sweep_memory(cfg, n_workers)
    store = _Store(out, cfg.name, cfg.fingerprint(), cfg.n_points, len(all_tasks), resume, cfg.source)
    done_before = sum(len(all_tasks[k]) for k in store.done) * len(cfg.tofs_days)
    if compile_graphs and len(store.done) < len(all_tasks):
        started = schedule_compiles(cfg)
        if started and progress:
            how = "low priority" if cfg.n_points < LONG_SWEEP else "normal priority (a long sweep)"
            print(f"sweep: compiling {started} NLP graph(s) in the background at {how}, about 20 s of a core "
                  "each; tasks load them when they are ready, later sweeps from the start (shaping cache)",
                  file=sys.stderr)
    if len(store.done) < len(all_tasks) and progress and cfg.n_points - done_before >= ESTIMATE_POINTS:
        print(estimate_text(cfg, cfg.n_points - done_before, n_workers), file=sys.stderr, flush=True)
    try:
        _execute(solve_task, cfg, all_tasks, store, cfg.n_points, done_before, progress, client, workers, scheduler,
                 cfg.fingerprint())
        if budget.was_cut():
            print(f"sweep: {budget.expiry_text()}: {len(store.done)} of {len(all_tasks)} tasks are stored in {out}; "
                  "run again with --resume to continue", file=sys.stderr, flush=True)
    except KeyboardInterrupt:
        print(f"interrupted: {len(store.done)} of {len(all_tasks)} tasks are stored in {out}; "
              "run again with --resume to continue", file=sys.stderr)
        raise
    finally:
        store.release()
    if plots:
        try:
            plot(out)
        except Exception as exc:  # a picture must not cost the stored results
            print(f"sweep: the plots failed ({type(exc).__name__}: {exc}); the results are stored in {out}",
                  file=sys.stderr)
    return out


#: A sweep with at least this many points to solve says what it expects before it starts.
ESTIMATE_POINTS = 100

#: Grid points solved in this process to time a point before a sweep starts (:func:`estimate`).
ESTIMATE_SAMPLES = 3


def _worker_count(client, workers: int | None, scheduler: str | None) -> int:
    """The processes that will solve at once: a client's or scheduler's workers are not known
    before they are asked, so one is assumed (the estimate is then per worker)."""
    if client is not None or scheduler is not None:
        return 1
    return 1 if workers == 0 else (workers or os.cpu_count() or 1)


def check_sweep_memory(cfg: SweepConfig, n_workers: int) -> None:
    """Refuse a sweep whose workers would together build more NLP memory than the limit
    (:func:`shaping.core.resources.check_memory`, each worker builds every method's graph)."""
    from .core.resources import check_memory
    from .solvers.nlp import nlp_memory

    per = sum(nlp_memory(m, tuple(sc.orders), sc.nodes, sc.limit_nodes)
              for m in cfg.methods for sc in [cfg.scenario.shape_config(m)])
    check_memory("--workers", n_workers * per, f"{n_workers} workers building the sweep's NLPs "
                                               f"({per / 1024.0**2:.0f} MB each)")


def estimate(cfg: SweepConfig, n_points: int, n_workers: int, samples: int = ESTIMATE_SAMPLES) -> dict:
    """What a sweep of ``n_points`` points on ``n_workers`` workers is expected to take: a few
    grid points (first, middle and last column, middle time of flight) solved here as the tasks
    solve them, their median time per point times the points over the workers, and the workers'
    NLP memory. Points differ (an infeasible one costs several times a feasible one), so this
    is a guide, not a bound."""
    from .solvers.nlp import nlp_memory
    from .strategies.revolutions import search

    cols = columns(cfg)
    picks = sorted({round(i * (len(cols) - 1) / max(1, samples - 1)) for i in range(samples)})
    tof = cfg.tofs_days[len(cfg.tofs_days) // 2]
    times = []
    for i in picks:
        col = cols[i]
        sc = cfg.scenario.shape_config(col.method)
        shape, opts = _shape(col.method, tuple(sc.orders), sc.nodes), _options(cfg, col.method, cfg.max_iter)
        tr = _transfer(cfg, col, tof)

        def one(tr=tr, shape=shape, opts=opts, auto=col.n_rev == "auto"):
            if auto:
                search(tr, shape, opts)
            else:
                solve_point(tr, shape, opts, [("paper", None)], cfg.screen_iter, cfg.screen_ratio)

        t0 = time.perf_counter()  # the first sample builds the graphs too: the median leaves it out
        one()
        times.append(time.perf_counter() - t0)
    per_point = float(np.median(times))
    memory = n_workers * sum(nlp_memory(m, tuple(sc.orders), sc.nodes, sc.limit_nodes)
                             for m in cfg.methods for sc in [cfg.scenario.shape_config(m)])
    return {"points": int(n_points), "workers": int(n_workers), "samples": len(times), "per_point_s": per_point,
            "expected_s": per_point * n_points / n_workers, "memory_bytes": memory}


def estimate_text(cfg: SweepConfig, n_points: int, n_workers: int) -> str:
    e = estimate(cfg, n_points, n_workers)
    t = e["expected_s"]
    when = f"{t / 3600.0:.1f} h" if t >= 5400 else (f"{t / 60.0:.0f} min" if t >= 90 else f"{t:.0f} s")
    return (f"sweep: {e['points']} points to solve on {e['workers']} worker(s): expected about {when} "
            f"({e['per_point_s'] * 1e3:.0f} ms per point, the median of {e['samples']} points solved here first; "
            f"points differ several-fold) and about {e['memory_bytes'] / 1024.0**3:.1f} GB for the workers' NLPs")


#: from this many points a sweep compiles its graphs at normal priority: the compile (about 22 s of
#: a core) then finishes early in the run and the rest runs about 20 % faster; at the lowest
#: priority a sweep that keeps every core busy would starve it until its end. Smaller sweeps
#: compile at the lowest priority (at normal priority the 160-point benchmark grid took 25.8 s
#: on two workers against 11.8 s without the compile; docs/conventions.md, "Sweeps").
LONG_SWEEP = 2000


def schedule_compiles(cfg: SweepConfig) -> int:
    """Build the sweep's NLP graphs here (or take this process's) and start the background
    compile of each that has no compiled library yet (:mod:`shaping.solvers.graph_cache`; MX graphs,
    about 20 s of one core each); returns how many compiles were started. Nothing is compiled
    when ``$SHAPING_GRAPH_CACHE`` is ``off`` or ``read``, in mode ``off``, or without a C compiler.
    The compiled library does the virtual machine's operations in the same order, so a task gives
    the same rows with or without it."""
    from .solvers import graph_cache
    from .solvers.nlp import ShapingProblem

    env = os.environ.get(graph_cache.ENV_MODE, "").strip().lower()
    if (env and env != "on") or graph_cache.mode() == "off" or graph_cache.compiler() is None:
        return 0
    started, seen, graphs = 0, set(), set()
    for col in columns(cfg):
        if (col.method, col.target) in seen:
            continue
        seen.add((col.method, col.target))
        sc = cfg.scenario.shape_config(col.method)
        tr = _transfer(cfg, col, cfg.tofs_days[0])
        if col.n_rev == "auto":
            tr = replace(tr, n_rev=0)
        g = ShapingProblem(tr, _shape(col.method, tuple(sc.orders), sc.nodes),
                           _options(cfg, col.method, cfg.max_iter)).graph
        if id(g) in graphs:
            continue
        graphs.add(id(g))
        lib = g.library  # in this process's cache folder, whatever g was built with
        # a solver loaded from a library cannot write C code: the compile then builds its own
        if not lib.exists() and graph_cache.schedule(g.nlp, lib, None if g.compiled else g.solver,
                                                     low_priority=cfg.n_points < LONG_SWEEP):
            started += 1
    return started


def _execute(fn, payload, all_tasks, store, n_points, done_before, progress, client, workers, scheduler,
             key: str) -> None:
    """Run ``fn(payload, task)`` for every task not yet in ``store`` (in this process when
    ``workers == 0`` and no client or scheduler is given, else on Dask) and store each task's rows
    as it completes, with the progress bar."""
    todo = [k for k in range(len(all_tasks)) if k not in store.done]
    if not todo:
        return
    make_bar = lambda: _Progress(n_points, done_before, progress)  # noqa: E731
    if client is None and scheduler is None and workers == 0:
        bar = make_bar()
        try:
            for k in todo:
                if budget.expired():
                    break
                rows = fn(payload, all_tasks[k])
                store.write(k, rows)
                store.done.add(k)
                bar.update(rows)
        finally:
            bar.close()
        return
    _run_dask(fn, payload, all_tasks, todo, store, make_bar, client, workers, scheduler, key)


def _solver_friendly_spawn():
    """Dask's configuration for the local cluster's worker processes, less the
    ``MALLOC_TRIM_THRESHOLD_ = 65536`` its nannies set before a worker starts by default: with
    it, glibc hands freed memory back to the system at every 64 KiB, and IPOPT's and CasADi's
    many small allocations made the sweep benchmark's grid take 17.5 s in a worker against
    13.3-13.7 s without it (and 14-15 s in a plain process; docs/conventions.md,
    "Sweeps"). The rest of the setting (single-threaded BLAS) is kept."""
    import dask

    env = dict(dask.config.get("distributed.nanny.pre-spawn-environ", {}) or {})
    env.pop("MALLOC_TRIM_THRESHOLD_", None)
    return dask.config.set({"distributed.nanny.pre-spawn-environ": env})


def _run_dask(fn, payload, all_tasks, todo, store, make_bar, client, workers, scheduler, key: str) -> None:
    """Run ``fn(payload, task)`` for the tasks ``todo`` on Dask and store each task's rows as it
    completes."""
    from dask.distributed import Client, LocalCluster, as_completed

    own = client is None
    cluster = None
    if own:
        if scheduler:
            client = Client(scheduler)
        else:
            n = workers or os.cpu_count() or 1
            from .solvers import graph_cache

            # the workers read compiled graphs (never compile them: the client started what is needed)
            # unless this process reads none
            cache = "off" if graph_cache.mode() == "off" else "read"
            with _solver_friendly_spawn():
                cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                                       env={"OMP_NUM_THREADS": "1", graph_cache.ENV_MODE: cache})
            client = Client(cluster)
        print(f"dask: {len(client.scheduler_info()['workers'])} workers, dashboard {client.dashboard_link}",
              file=sys.stderr)
    bar = make_bar()
    try:
        payload_f = client.scatter(payload, broadcast=True)
        futures = {client.submit(fn, payload_f, all_tasks[k], key=f"sweep-{key}-{k}", pure=False): k for k in todo}
        for fut in _completed(as_completed(futures), client, futures):
            k = futures[fut]
            rows = fut.result()
            store.write(k, rows)
            store.done.add(k)
            bar.update(rows)
    finally:
        bar.close()
        if own:
            client.close()
            if cluster is not None:
                cluster.close()


#: How often a sweep under a time limit looks at the clock while no task completes (s).
POLL_S = 0.2


def _completed(ac, client, futures):
    """The futures of ``ac`` (a ``dask.distributed.as_completed``) as they complete; under a time
    limit (:mod:`shaping.core.budget`), polled so that at the deadline the tasks not yet finished are
    cancelled and the iteration ends (what was stored stays; ``--resume`` solves the rest)."""
    b = budget.current()
    if b is None or b.seconds is None:
        yield from ac
        return
    while not ac.is_empty():
        if budget.expired():
            client.cancel([f for f in futures if not f.done()])
            return
        batch = ac.next_batch(block=False)
        if not batch:
            time.sleep(POLL_S)
        yield from batch


@dataclass(frozen=True)
class TransferBatch:
    """A list of transfers to solve with one shape model and options (:func:`solve_transfers`)."""

    transfers: tuple
    method: str
    orders: tuple[int, int, int]
    nodes: int
    options: object  # shaping.solvers.nlp.SolverOptions
    starts: tuple = ()  # shaping.strategies.multistart.Start per row of a transfer; () = one solve (papers' guess)
    solver: str = "solve"  # without starts: "solve" (ShapingProblem.solve) or "search" (the revolution search)
    screen: tuple[int, float] = (60, 2.0)  # (screen_iter, screen_ratio) of the starts

    @property
    def rows_per_transfer(self) -> int:
        return max(1, len(self.starts))

    def fingerprint(self) -> str:
        desc = [self.method, list(self.orders), self.nodes, self.options.fingerprint(), self.solver,
                [repr(s) for s in self.starts],
                list(self.screen) if self.starts else None]
        for tr in self.transfers:
            desc.append([tr.departure.name, _body_key(tr.departure), tr.arrival.name, _body_key(tr.arrival),
                         tr.departure_jd, list(tr.tof_days), tr.n_rev, tr.max_accel])
        return hashlib.sha256(json.dumps(desc, sort_keys=True, default=str).encode()).hexdigest()[:16]


def _solve_transfers_task(batch: TransferBatch, ids: list[int]) -> list[dict]:
    from .solvers.nlp import ShapingProblem

    shape = _shape(batch.method, tuple(batch.orders), batch.nodes)
    rows = []
    for i in ids:
        tr = batch.transfers[i]
        if not batch.starts:
            t0 = time.perf_counter()
            if batch.solver == "search":
                from .strategies.revolutions import search

                res = search(tr, shape, batch.options)
                iters = res["search_iterations"]
            else:
                res = ShapingProblem(tr, shape, batch.options).solve()
                iters = res.nit
            rows.append(_row(i, tr.arrival.name, batch.method, tr.max_accel, tr.n_rev, tr.departure_jd, tr.tof_days,
                             res, batch.solver if batch.solver == "search" else "paper", iters,
                             time.perf_counter() - t0))
            continue
        from .strategies.multistart import eq5_n_rev, solve_start

        n0 = eq5_n_rev(tr)
        done: dict = {}  # (class, TOF fraction) -> row: a class clipped at 0 repeats a start, solved once
        for j, start in enumerate(batch.starts):
            key = (max(0, n0 + start.offset), start.tof)
            if key in done:  # the same solve: its row (and its cost) under this start's id and label
                rows.append({**done[key], "point_id": i * len(batch.starts) + j, "start": start.label})
                continue
            t0 = time.perf_counter()
            res, n_rev, iters = solve_start(tr, shape, batch.options, start, *batch.screen)
            rows.append(_row(i * len(batch.starts) + j, tr.arrival.name, batch.method, tr.max_accel, n_rev,
                             tr.departure_jd, tr.tof_days, res, start.label, iters, time.perf_counter() - t0))
            done[key] = rows[-1]
    return rows


def solve_transfers(transfers, method: str, orders, nodes: int, options=None, out: str | Path | None = None,
                    client=None, workers: int | None = 0, scheduler: str | None = None, resume: bool = False,
                    points_per_task: int = 16, progress: bool = True, starts=(), screen=(60, 2.0),
                    solver: str = "solve"):
    """Solve a list of transfers with the sweep runner: Dask when ``workers`` is not 0 or a
    ``client``/``scheduler`` is given, rows in the sweep's Parquet layout in ``out`` (resumable,
    as :func:`run`) or, without ``out``, only returned. Returns the DataFrame of the rows, in
    the order of ``transfers``.

    Without ``starts`` each transfer is one solve from the papers' guess (``ShapingProblem.solve``
    with ``options``; the agents' behaviour-cloning data), or with ``solver="search"`` the
    revolution search (:func:`shaping.strategies.revolutions.search`). With ``starts`` (a sequence of
    :class:`shaping.strategies.multistart.Start`) each transfer gives one row per start, ``point_id =
    transfer index x len(starts) + start index``, solved by
    :func:`shaping.strategies.multistart.solve_start` with the iteration ``screen`` (the multistart oracle
    and its labels)."""
    import tempfile

    from .solvers.nlp import SolverOptions

    require_extra(dask=client is not None or scheduler is not None or workers != 0)
    batch = TransferBatch(tuple(transfers), method, tuple(orders), int(nodes), options or SolverOptions(),
                          tuple(starts), solver, (int(screen[0]), float(screen[1])))
    if solver not in ("solve", "search"):
        raise ValueError(f"solver: 'solve' or 'search', got {solver!r}")
    if not batch.transfers:
        raise ValueError("transfers: the list is empty")
    ids = list(range(len(batch.transfers)))
    per = max(1, points_per_task // batch.rows_per_transfer)
    all_tasks = [ids[i:i + per] for i in range(0, len(ids), per)]
    tmp = None
    if out is None:
        tmp = tempfile.TemporaryDirectory()
        out = Path(tmp.name) / "transfers"
    out = Path(out)
    try:
        n_rows, k_rows = len(ids) * batch.rows_per_transfer, batch.rows_per_transfer
        store = _Store(out, "transfers", batch.fingerprint(), n_rows, len(all_tasks), resume)
        done_before = sum(len(all_tasks[k]) * k_rows for k in store.done)
        try:
            _execute(_solve_transfers_task, batch, all_tasks, store, n_rows, done_before, progress, client, workers,
                     scheduler, batch.fingerprint())
        finally:
            store.release()
        return load(out)
    finally:
        if tmp is not None:
            tmp.cleanup()


class _Progress:
    """Points done, feasible so far, points per second and ETA (tqdm on stderr)."""

    def __init__(self, total: int, done: int, enabled: bool) -> None:
        from tqdm import tqdm

        self.feasible = 0
        self.bar = tqdm(total=total, initial=done, unit="pt", disable=not enabled, file=sys.stderr,
                        dynamic_ncols=True, desc="sweep")

    def update(self, rows: list[dict]) -> None:
        self.feasible += sum(1 for r in rows if r["success"])
        self.bar.update(len(rows))
        self.bar.set_postfix(feasible=self.feasible, refresh=False)

    def close(self) -> None:
        self.bar.close()


# ---------------------------------------------------------------------------- reading back
def load(out: str | Path):
    """The stored points of a sweep folder as a pandas DataFrame, one row per point, ordered by
    ``point_id`` (raises :class:`SweepStoreError` on a damaged part)."""
    require_extra()
    import pandas as pd
    import pyarrow.parquet as pq

    out = Path(out)
    if not (out / MANIFEST).is_file():
        raise SweepStoreError(f"{out}: not a sweep folder (no {MANIFEST})")
    parts = sorted(p for p in out.glob("part-*.parquet") if _PART.match(p.name))
    if not parts:
        return pd.DataFrame({f.name: pd.Series(dtype=object) for f in _schema()})
    tables = []
    for p in parts:
        try:
            tables.append(pq.read_table(p, schema=_schema()))
        except Exception as exc:
            raise SweepStoreError(f"{p}: not a readable Parquet file ({exc})") from exc
    import pyarrow as pa

    df = pa.concat_tables(tables).to_pandas()
    return df.sort_values("point_id", kind="stable").reset_index(drop=True)


def best(df, per: str = "target", top: int = 1):
    """The ``top`` feasible points of lowest delta-V per value of ``per``."""
    ok = df[df["success"]].sort_values(["delta_v_km_s", "point_id"])
    return ok.groupby(per, sort=False).head(top).sort_values([per, "delta_v_km_s"]).reset_index(drop=True)


def summary(out: str | Path, top: int = 3) -> str:
    """A text table of the best points per target of a stored sweep."""
    df = load(out)
    meta = json.loads((Path(out) / MANIFEST).read_text())
    lines = [f"{meta.get('name')}: {len(df)} of {meta.get('points')} points stored, "
             f"{int(df['success'].sum()) if len(df) else 0} feasible"]
    b = best(df, top=top) if len(df) else df
    head = f"{'target':28s} {'dV [km/s]':>9s}  {'departure':10s} {'TOF [d]':>8s} {'N_rev':>5s} {'method':8s} start"
    lines += [head]
    for _, r in b.iterrows():
        lines.append(f"{r['target'][:28]:28s} {r['delta_v_km_s']:9.4f}  {r['departure_date']:10s} "
                     f"{r['tof_days']:8.1f} {int(r['n_rev']):5d} {r['method']:8s} {r['start']}")
    if len(df):
        failed = df[~df["success"]]
        if len(failed):
            lines.append(f"infeasible or failed: {len(failed)} (status counts "
                         + ", ".join(f"{k}: {v}" for k, v in failed["status"].value_counts().sort_index().items())
                         + ")")
    return "\n".join(lines)


def refine_best(out: str | Path, cfg: SweepConfig, k: int = 1, progress: bool = True) -> Path:
    """Refine the ``k`` best feasible points per target of a stored sweep by the GPM pipeline
    (:func:`shaping.strategies.pipeline.refine`, from the point's shape method and revolution class) and
    write ``refined.json`` (one entry per point: the shape's and the refined delta-V, final
    mass, route, arrival error, message)."""
    from .strategies.pipeline import refine

    out = Path(out)
    picks = best(load(out), top=k)
    rows = []
    for r in picks.itertuples():
        target = next(b for b in cfg.targets if b.name == r.target)
        sc = cfg.scenario.with_transfer(arrival=target, departure_jd=float(r.departure_jd),
                                        tof_days=(float(r.tof_min_days), float(r.tof_max_days)), n_rev=int(r.n_rev),
                                        max_accel=None if math.isnan(r.max_accel_m_s2) else float(r.max_accel_m_s2))
        res = refine(sc, r.method)
        v = res.get("verification")
        rows.append({"point_id": int(r.point_id), "target": r.target, "departure_date": r.departure_date,
                     "tof_days": float(r.tof_days), "n_rev": int(r.n_rev), "shape_delta_v_km_s": float(r.delta_v_km_s),
                     "problem": res.problem.options.problem, "success": bool(res.success),
                     "delta_v_km_s": _finite(res.delta_v / 1e3), "final_mass_kg": _finite(res.final_mass),
                     "route": res.get("route"), "message": str(res.message),
                     "arrival_error_km": None if v is None else _finite(v.position_error_km)})
        if progress:
            print(f"refined {r.target} {r.departure_date} {r.tof_days:.0f} d: "
                  f"{rows[-1]['delta_v_km_s'] or float('nan'):.4f} km/s ({res.message})", file=sys.stderr)
    path = out / "refined.json"
    write_text(path, json.dumps(rows, indent=1))
    return path


# ---------------------------------------------------------------------------- plots
def plot(out: str | Path) -> list[Path]:
    """Write the sweep's pictures into ``out``: the delta-V contour over departure date x TOF
    (best class per point, infeasible points marked; Taheri 2014 Figs. 4.1 / 4.6), the best
    class per point (a porkchop coloured by revolution count with delta-V contour lines), and
    for several targets a bar chart of the best transfer per target."""
    df = load(out)
    out = Path(out)
    files: list[Path] = []
    if not len(df):
        return files
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.dates as mdates
    import matplotlib.pyplot as plt

    first = df["target"].iloc[0]
    sub = df[(df["target"] == first) & (df["method"] == df["method"].iloc[0])]
    sub = sub[sub["max_accel_m_s2"].isna() if sub["max_accel_m_s2"].isna().all()
              else sub["max_accel_m_s2"] == sub["max_accel_m_s2"].iloc[0]]
    dates = np.sort(sub["departure_jd"].unique())
    tofs = np.sort(sub["tof_min_days"].unique())
    if len(dates) > 1 and len(tofs) > 1:
        dv = np.full((len(tofs), len(dates)), np.nan)
        cls = np.full_like(dv, np.nan)
        tried = np.zeros(dv.shape, bool)
        di = {v: i for i, v in enumerate(dates)}
        ti = {v: i for i, v in enumerate(tofs)}
        for r in sub.itertuples():
            i, j = ti[r.tof_min_days], di[r.departure_jd]
            tried[i, j] = True
            if r.success and (np.isnan(dv[i, j]) or r.delta_v_km_s < dv[i, j]):
                dv[i, j], cls[i, j] = r.delta_v_km_s, r.n_rev
        x = [mdates.date2num(np.datetime64(jd_to_iso(float(d))[:19])) for d in dates]
        X, Y = np.meshgrid(x, tofs)
        bad = tried & np.isnan(dv)
        lim = sub["max_accel_m_s2"]
        title = f"{first}: {sub['method'].iloc[0]}, " + (
            "unconstrained" if lim.isna().all() else f"a_max {lim.iloc[0]:.3g} m/s^2")
        for name, kind in (("contour.png", "dv"), ("porkchop.png", "class")):
            fig, ax = plt.subplots(figsize=(10, 5.5))
            if kind == "dv":
                finite = dv[np.isfinite(dv)]
                if finite.size >= 3:
                    cs = ax.contourf(X, Y, np.ma.masked_invalid(dv), levels=_levels(finite, 95, 21), extend="max",
                                     cmap="viridis")
                    fig.colorbar(cs, ax=ax, label="delta-V [km/s] (best revolution class)")
                elif finite.size:  # too few feasible points for a contour: mark them
                    sc = ax.scatter(X[np.isfinite(dv)], Y[np.isfinite(dv)], c=finite, cmap="viridis")
                    fig.colorbar(sc, ax=ax, label="delta-V [km/s] (best revolution class)")
                ax.set_title(f"delta-V contour, {title}")
            else:
                classes = np.unique(cls[np.isfinite(cls)]).astype(int)
                if classes.size:
                    cmap = plt.get_cmap("tab10", max(classes.size, 1))
                    idx = np.full_like(cls, np.nan)
                    for n, c in enumerate(classes):
                        idx[cls == c] = n
                    pm = ax.pcolormesh(X, Y, np.ma.masked_invalid(idx), cmap=cmap, vmin=-0.5,
                                       vmax=classes.size - 0.5, shading="nearest")
                    cb = fig.colorbar(pm, ax=ax, ticks=range(classes.size), label="best N_rev")
                    cb.ax.set_yticklabels([str(c) for c in classes])
                    finite = dv[np.isfinite(dv)]
                    if finite.size > 3 and np.ptp(finite) > 0:
                        cl = ax.contour(X, Y, np.ma.masked_invalid(dv), levels=_levels(finite, 90, 8), colors="k",
                                        linewidths=0.6)
                        ax.clabel(cl, fmt="%.1f", fontsize=7)
                ax.set_title(f"porkchop: best revolution class and delta-V [km/s], {title}")
            if bad.any():
                ax.plot(X[bad], Y[bad], "x", color="red", ms=3, mew=0.7, label="infeasible / failed")
                ax.legend(loc="upper right", fontsize=8)
            loc = mdates.AutoDateLocator()
            ax.xaxis.set_major_locator(loc)
            ax.xaxis.set_major_formatter(mdates.ConciseDateFormatter(loc))
            ax.set_xlabel("departure date")
            ax.set_ylabel("time of flight [days]")
            fig.tight_layout()
            files.append(_save(fig, out / name))
            plt.close(fig)
    if df["target"].nunique() > 1:
        b = best(df).sort_values("delta_v_km_s").head(40)
        if len(b):
            fig, ax = plt.subplots(figsize=(9, max(3.0, 0.28 * len(b) + 1)))
            ax.barh(range(len(b)), b["delta_v_km_s"], color="tab:blue")
            ax.set_yticks(range(len(b)), [f"{t} ({d}, {tof:.0f} d)" for t, d, tof in
                                          zip(b["target"], b["departure_date"], b["tof_days"], strict=True)],
                          fontsize=7)
            ax.invert_yaxis()
            ax.set_xlabel("best delta-V [km/s]")
            ax.set_title(f"best transfer per target ({len(b)} of {df['target'].nunique()} targets shown)")
            fig.tight_layout()
            files.append(_save(fig, out / "targets.png"))
            plt.close(fig)
    return files


def _levels(values: np.ndarray, upper_percentile: float, n: int) -> np.ndarray:
    """Increasing contour levels from the smallest value to a percentile (a small span when the
    values are all equal)."""
    lo, hi = float(np.min(values)), float(np.percentile(values, upper_percentile))
    if not hi > lo:
        hi = lo + max(1e-3, 1e-3 * abs(lo))
    return np.linspace(lo, hi, n)


def _save(fig, path: Path) -> Path:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    return path
