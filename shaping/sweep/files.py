"""Sweep files: the grid's axes, targets (names, tables or an SBDB catalogue), methods, limits and
solver settings, validated with errors that name the key.
"""

from __future__ import annotations

import hashlib
import json
import math
import tomllib
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path

from ..config import ConfigError, Scenario, load_scenario, number, parse_body, read_catalogue, reject_unknown
from ..ephem.ephemeris import Body
from ..ephem.epochs import iso_to_jd
from ..shapes.boundary import TOF_MAX_DAYS, TOF_MIN_DAYS
from ..solvers.status import check_ipopt

_SWEEP_TOP = {"name", "description", "scenario", "sweep"}


_SWEEP_KEYS = {"departure", "tof_days", "n_rev", "targets", "catalogue", "methods", "max_accel_m_s2", "max_iter",
               "points_per_task", "continuation", "screen_iter", "screen_ratio", "ipopt", "solver",
               "guess_ratio"}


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
    #: ``"batch"``: the points the batched interior-point method poses are solved together
    #: (:mod:`shaping.solvers.batch_nlp`), IPOPT for the rest and for the unconverged points
    #: within the screen's ratio; ``"ipopt"``: every point by IPOPT
    solver: str = "batch"
    #: The batch leaves unsolved a point whose papers' guess needs more than this multiple of
    #: a_max at a node (None: it solves every point it poses); docs/conventions.md, "Sweeps"
    guess_ratio: float | None = 100.0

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
            "departure_elements": body_key(sc.transfer.departure),
            "targets": [[b.name, body_key(b)] for b in self.targets],
            "methods": {m: [list(sc.shape_config(m).orders), sc.shape_config(m).nodes, sc.shape_config(m).n_app,
                            sc.shape_config(m).limit_nodes] for m in self.methods},
            "limits": list(self.limits), "n_revs": list(self.n_revs),
            "departures_jd": list(self.departures_jd), "tofs_days": [list(t) for t in self.tofs_days],
            "max_iter": self.max_iter, "points_per_task": self.points_per_task, "continuation": self.continuation,
            "screen": [self.screen_iter, self.screen_ratio],
            "ipopt": self.ipopt_options,  # the solver's settings move the rows: a resume must not mix them
            "solver": self.solver, "guess_ratio": self.guess_ratio,
        }
        return hashlib.sha256(json.dumps(desc, sort_keys=True).encode()).hexdigest()[:16]


def body_key(body: Body) -> list:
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


# Long by design: one pass over the sweep table's keys in order, each checked where it is read, so the
# error names the first bad field.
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
        targets = read_catalogue(catalogue, key="sweep.catalogue")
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
    solver = sw.get("solver", "batch")
    if solver not in ("batch", "ipopt"):
        raise ConfigError(f"sweep.solver: expected 'batch' or 'ipopt', got {solver!r}")
    guess_ratio = sw.get("guess_ratio", 100.0)
    if guess_ratio is False:
        guess_ratio = None
    else:
        guess_ratio = number(guess_ratio, "sweep.guess_ratio", positive=True)
        if guess_ratio < 1.0:
            raise ConfigError(f"sweep.guess_ratio: must be >= 1 (a multiple of a_max) or false, got {guess_ratio}")
    cfg = SweepConfig(str(data.get("name", Path(source).stem or "sweep")), scenario, tuple(deps), tuple(tofs),
                      tuple(n_revs), tuple(targets), tuple(methods), tuple(limits), max_iter, ppt, cont,
                      min(screen_iter, max_iter), screen_ratio, str(data.get("description", "")), source, catalogue,
                      tuple(sorted(ipopt.items())), solver, guess_ratio)
    if cfg.n_points > MAX_POINTS:
        raise ConfigError(f"sweep: {cfg.n_points} points exceed {MAX_POINTS}; coarsen the grid")
    # every (target, TOF) must make a valid transfer: fail here, not in a worker
    for b in targets:
        try:
            replace(tr, arrival=b, tof_days=tofs[0])
        except ValueError as exc:
            raise ConfigError(f"sweep: the transfer to {b.name} is not valid ({exc})") from exc
    return cfg
