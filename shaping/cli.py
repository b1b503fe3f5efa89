"""The ``shaping`` command.

``shaping refine [SCENARIO|CONFIG.toml] [--from bezier|fourier|naive] [--problem min-dv|min-fuel]
[--n-rev N] [--nodes N] [--segments K] [--bound magnitude|components] [--json] [--out DIR]``
refines by the Gauss pseudospectral method (``shaping solve --refine`` does the same from the
solve's method).

``shaping solve [SCENARIO|CONFIG.toml] [--method bezier|fourier] [--n-rev N] [--out DIR] [--json]``
solves a scenario (default: the built-in Earth-Mars case of Fan et al. 2020), prints a table
(or one JSON object with ``--json``) and writes ``result.json`` and two PNG plots into ``--out``
(default ``out/<scenario>/``). With ``--json`` the plots are written only when ``--plots`` asks
for them (a JSON caller is a script that waits for the object; plots cost about a second).
``shaping list`` shows the built-in scenarios; ``shaping cache [--clear]`` the compiled NLP
graphs that ``solve`` and ``refine`` keep for later processes (``shaping.solvers.graph_cache``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

from .config import METHODS, ConfigError, builtin_scenarios, load_scenario
from .core.io import clean_json, write_json
from .ephem.epochs import jd_to_iso
from .solvers.refine import BOUNDS, PROBLEMS
from .solvers.status import Status
from .tables import earth_moon_table, refine_table, shaping_table

DEFAULT_SCENARIO = "earth-mars"

#: Exit status of a run the time limit stopped (its result is written; 1: unsuccessful, 2: bad input).
TIME_LIMIT_EXIT = 3


def parse_n_rev(text) -> int | str:
    """``--n-rev``: a whole number >= 0 or ``auto``; anything else names the option."""
    if isinstance(text, int) and not isinstance(text, bool):
        value = text
    elif isinstance(text, str) and text.strip().lower() == "auto":
        return "auto"
    else:
        try:
            value = int(str(text).strip())
        except ValueError:
            raise ValueError(f"n-rev: expected a whole number >= 0 or 'auto', got {text!r}") from None
    if value < 0:
        raise ValueError(f"n-rev: expected a whole number >= 0 or 'auto', got {text!r}")
    return value


def _load(scenario_name: str, n_rev: int | str | None, ephemeris: str | None = None):
    """A scenario, with its revolutions replaced when ``n_rev`` is given (``--n-rev``) and its
    planets from ``ephemeris`` (``--ephemeris``)."""
    from .config import with_ephemeris

    scenario = load_scenario(scenario_name)
    if ephemeris is not None:
        scenario = scenario.with_transfer(**_bodies(with_ephemeris(scenario.transfer, ephemeris)))
    if n_rev is None:
        return scenario
    return scenario.with_transfer(n_rev=parse_n_rev(n_rev))


def _ephemeris_of(transfer) -> str:
    from .ephem.de421 import DE421Body

    return "de421" if any(isinstance(b, DE421Body) for b in (transfer.departure, transfer.arrival)) else "approx"


def _bodies(transfer) -> dict:
    return {"departure": transfer.departure, "arrival": transfer.arrival}


def _shaping_payload(scenario, result) -> dict:
    """The JSON payload of a shaping result (verified when it has a finite delta-V)."""
    from .solvers.verify import verify

    payload = result.summary()
    payload["scenario"] = scenario.name
    payload["departure_date"] = jd_to_iso(scenario.transfer.departure_jd)
    if math.isfinite(result.delta_v):
        payload["verify"] = (result.get("verification") or verify(result)).as_dict()
        from .ephem.de421 import endpoints_km, offsets_km

        off = offsets_km(scenario.transfer, float(result.tof))
        if off:  # the approximate elements' distance from DE421 at the two ends
            payload["verify"]["approx_vs_de421"] = off
        ends = endpoints_km(result)
        if ends:  # solved on DE421: the shape's ends against DE421's states
            payload["verify"]["de421_endpoints"] = ends
        if scenario.transfer.power is not None:
            from .solvers.verify import power_check

            payload["verify"]["power"] = power_check(result)
    else:
        payload["verify"] = {"position_error_km": None, "velocity_error_m_s": None}
    ref = scenario.reference.get(result.problem.shape.method)
    if ref:
        payload["reference"] = ref
    return clean_json(payload)


def _graph_cache(args: argparse.Namespace) -> None:
    """Compiled NLP graphs (``shaping.solvers.graph_cache``): read when present; ``--compile-graphs``
    also compiles the ones built here in the background for later processes (minutes of one
    core and several GB of memory per graph, so only when asked), ``--no-graph-cache`` neither
    reads nor compiles; ``$SHAPING_GRAPH_CACHE`` overrides both."""
    from .solvers import graph_cache

    graph_cache.set_mode("off" if args.no_graph_cache else ("on" if args.compile_graphs else "read"))
    if getattr(args, "export", None):  # a bad format is named before any work starts
        _export_formats(args.export)


def cmd_solve(args: argparse.Namespace) -> int:
    _graph_cache(args)
    from .missions.earthmoon import is_case

    if is_case(args.scenario):
        return cmd_earth_moon(args)
    if args.refine:
        args.source = args.method or load_scenario(args.scenario).method
        return cmd_refine(args)
    from .strategies.pipeline import refinable, shape

    scenario = _load(args.scenario, args.n_rev, args.ephemeris)
    result = shape(scenario, args.method)
    if not result.success and not args.on_off and not args.shape_only and result.status != Status.TIME_LIMIT \
            and refinable(scenario, result):
        note = (f"the thrust-limited shape failed ({result.message}); refined by the GPM, as `shaping refine` "
                "does (--shape-only stops at the shape)")
        print(f"shaping: {note}", file=sys.stderr, flush=True)
        args.source = args.method or scenario.method
        return cmd_refine(args, shaped=result, note=note)
    payload = _shaping_payload(scenario, result)
    payload["source"] = args.scenario
    payload["ephemeris"] = args.ephemeris or _ephemeris_of(result.transfer)
    onoff = None
    if args.on_off:
        from .solvers.onoff import solve_onoff

        onoff = solve_onoff(result)
        payload["on_off"] = clean_json(onoff.summary())
    out = Path(args.out) if args.out else Path("out") / payload["scenario"]
    files = []
    write_json(out / "result.json", payload)
    files.append(out / "result.json")
    if _want_plots(args) and math.isfinite(result.delta_v):
        from .plots import plot_onoff, plot_thrust, plot_trajectory

        files.append(plot_trajectory(result, out / "trajectory.png"))
        files.append(plot_thrust(result, out / "thrust.png"))
        if onoff is not None:
            files.append(plot_onoff(onoff, out / "onoff.png"))
    files += _exports(args, onoff if onoff is not None else result, out, "trajectory")
    if onoff is not None:  # the on/off result decides the exit status
        payload = {**payload, "success": payload["on_off"]["success"]}
    return _emit(args, payload, shaping_table, files)


def cmd_earth_moon(args: argparse.Namespace) -> int:
    """``shaping solve earth-moon-1``: the three-phase CR3BP transfer (:mod:`shaping.missions.earthmoon`)."""
    from .missions.earthmoon import load_case, solve

    for opt in ("refine", "on_off", "method", "n_rev", "ephemeris", "time_limit"):
        if getattr(args, opt, None):
            raise ConfigError(f"--{opt.replace('_', '-')}: not available for the Earth-Moon CR3BP scenarios")
    formats = _export_formats(args.export) if getattr(args, "export", None) else []
    if set(formats) - {"csv", "oem"}:
        raise ConfigError(f"--export: an Earth-Moon flight exports as csv or oem, got {args.export!r}")
    case = load_case(args.scenario)
    # the outer level takes from half a minute (case 1) to about an hour (case 4): say where it is
    # (stderr, table mode only: --json prints one object and nothing else)
    result = solve(case, progress=None if args.json else (lambda line: print(line, file=sys.stderr, flush=True)))
    payload = clean_json(result.summary())
    payload["scenario"] = case.name
    payload["reference"] = case.reference
    out = Path(args.out) if args.out else Path("out") / case.name
    files = [write_json(out / "result.json", payload)]
    if _want_plots(args) and all(math.isfinite(r.tof) for r in result.phases.values()):
        from .plots import plot_earth_moon

        files += plot_earth_moon(result, out)
    from .export import write_earth_moon_csv, write_earth_moon_oem
    from .missions.earthmoon import EPOCH

    for name, flight in result.flights.items():
        if not flight.success:
            continue
        files.append(write_json(out / f"flight-{name}.json", {"kind": EARTH_MOON_FLIGHT, "scenario": case.name,
                                                               "problem": name, "epoch_jd_tdb": EPOCH,
                                                               **flight.record()}))
        if "csv" in formats:
            files.append(write_earth_moon_csv(flight, out / f"flight-{name}.csv", EPOCH, args.export_step))
        if "oem" in formats:
            files.append(write_earth_moon_oem(flight, out / f"flight-{name}.oem", EPOCH, case.name, args.export_step))
    return _emit(args, payload, earth_moon_table, files)


def _exports(args: argparse.Namespace, result, out: Path, stem: str) -> list[Path]:
    """``--export csv,oem,oem-xml``: the trajectory files (``shaping.export``) beside the JSON."""
    if not getattr(args, "export", None):
        return []
    from .export import SUFFIXES, ExportError, export

    if not math.isfinite(float(result.tof)) or not result.success:
        return []
    try:
        return [export(result, out / f"{stem}{SUFFIXES[f]}", f, args.export_step) for f in _export_formats(args.export)]
    except ExportError as exc:
        raise ConfigError(str(exc)) from None


def _export_formats(text: str, option: str = "--export") -> list[str]:
    from .export import FORMATS

    fmts = [f.strip().lower() for f in str(text).split(",") if f.strip()]
    bad = [f for f in fmts if f not in FORMATS]
    if bad or not fmts:
        raise ConfigError(f"{option}: expected a comma-separated list of {', '.join(FORMATS)}, got {text!r}")
    return fmts


def cmd_export(args: argparse.Namespace) -> int:
    """``shaping export RESULT.json --format csv|oem|oem-xml [--step S] [--out FILE]``: the shape
    a ``shaping solve`` wrote, rebuilt from its decision vector and scenario, as a file."""
    import numpy as np

    from .export import SUFFIXES, ExportError, export
    from .solvers.nlp import ShapingProblem, build_shape
    from .solvers.result import ShapingResult

    fmts = _export_formats(args.format, "--format")
    path = Path(args.result)
    try:
        payload = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ConfigError(f"result: cannot read {path}: {exc}") from None
    if not isinstance(payload, dict):
        raise ConfigError(f"result: {path} is not a `shaping solve` result.json (not a JSON object)")
    if payload.get("kind") == EARTH_MOON_FLIGHT:
        return _export_earth_moon(args, payload, path, fmts)
    missing = [k for k in ("x", "method", "orders", "nodes", "n_rev") if k not in payload]
    if missing or "source" not in payload and "scenario" not in payload:
        raise ConfigError(f"result: {path} is not a `shaping solve` result.json "
                          f"(missing {', '.join(missing) or 'source'})")
    fields = _result_fields(payload)
    try:
        scenario = _load(fields["source"], fields["n_rev"], fields["ephemeris"])
    except ConfigError as exc:
        raise ConfigError(f"result.source: {exc}") from None
    tr = scenario.transfer
    try:
        shape = build_shape(fields["method"], fields["orders"], fields["nodes"],
                            free_ends=("theta",) if tr.free_theta_f else ())
    except ValueError as exc:
        raise ConfigError(f"result.{exc}") from None
    problem = ShapingProblem(tr, shape, scenario.shape_config(fields["method"]).options())
    x = fields["x"]
    if x.size != problem.n_x:
        raise ConfigError(f"result.x: its decision vector has {x.size} values, the scenario's shape {problem.n_x}")
    with np.errstate(all="ignore"):  # a hand-edited vector may overflow: it is refused, not warned about
        physical = x[-1] > 0 and problem.evaluate(x)["physical"]
    if not physical:
        raise ConfigError("result.x: the shape it describes leaves the physical domain (r <= 0, a time of flight "
                          "<= 0 or non-finite states)")
    result = ShapingResult(x=x, problem=problem, tof=float(x[-1]) * tr.units.TIME, success=True)
    try:
        for f in fmts:
            target = Path(args.out) if args.out and len(fmts) == 1 else path.with_suffix(SUFFIXES[f])
            print(f"wrote {export(result, target, f, args.step)}")
    except ExportError as exc:
        print(f"shaping: error: {exc}", file=sys.stderr)
        return 2
    return 0


#: The ``kind`` of the file ``shaping solve earth-moon-N`` writes per continuous flight.
EARTH_MOON_FLIGHT = "earth-moon-flight"


def _export_earth_moon(args: argparse.Namespace, payload: dict, path: Path, fmts: list[str]) -> int:
    """``shaping export flight-<problem>.json``: an Earth-Moon continuous flight, rebuilt from its
    record and sampled again, as CSV or OEM (errors name the field)."""
    from .export import write_earth_moon_csv, write_earth_moon_oem
    from .solvers.cr3bp_flight import from_record

    if set(fmts) - {"csv", "oem"}:
        raise ConfigError(f"--format: an Earth-Moon flight exports as csv or oem, got {args.format!r}")
    try:
        flight = from_record(payload)
    except ValueError as exc:
        raise ConfigError(f"result.{exc}") from None
    epoch = payload.get("epoch_jd_tdb")
    if isinstance(epoch, bool) or not isinstance(epoch, int | float) or not math.isfinite(epoch):
        raise ConfigError(f"result.epoch_jd_tdb: expected a Julian date (TDB), got {epoch!r}")
    if not flight.success:
        raise ConfigError(f"result.success: {path} holds a flight that does not reach the lunar orbit")
    try:
        for f in fmts:
            target = Path(args.out) if args.out and len(fmts) == 1 else path.with_suffix(f".{f}")
            if f == "csv":
                print(f"wrote {write_earth_moon_csv(flight, target, float(epoch), args.step)}")
            else:
                name = str(payload.get("scenario") or "earth-moon")
                print(f"wrote {write_earth_moon_oem(flight, target, float(epoch), name, args.step)}")
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    return 0


def _result_fields(payload: dict) -> dict:
    """The fields ``shaping export`` reads from a result.json, checked (errors name the field)."""
    import numpy as np

    def whole(key, value, low):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise ConfigError(f"result.{key}: expected a whole number >= {low}, got {value!r}")
        return value

    key = "source" if payload.get("source") is not None else "scenario"
    source = payload.get(key)
    if not isinstance(source, str) or not source:
        raise ConfigError(f"result.{key}: expected a scenario name or path, got {source!r}")
    method = payload["method"]
    if method not in METHODS:
        raise ConfigError(f"result.method: expected one of {', '.join(METHODS)}, got {method!r}")
    orders = payload["orders"]
    if not isinstance(orders, list) or not 2 <= len(orders) <= 3:
        raise ConfigError(f"result.orders: expected a list of two or three orders, got {orders!r}")
    ephemeris = payload.get("ephemeris")
    if ephemeris not in (None, "approx", "de421"):
        raise ConfigError(f"result.ephemeris: expected 'approx' or 'de421', got {ephemeris!r}")
    x = payload["x"]
    if not isinstance(x, list) or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in x):
        raise ConfigError("result.x: expected a list of numbers (the decision vector)")
    x = np.asarray(x, dtype=float)
    if not np.all(np.isfinite(x)):
        raise ConfigError("result.x: contains NaN or infinite entries")
    return {"source": source, "n_rev": whole("n_rev", payload["n_rev"], 0), "method": method,
            "orders": tuple(whole(f"orders[{i}]", o, 1) for i, o in enumerate(orders)),
            "nodes": whole("nodes", payload["nodes"], 3), "ephemeris": ephemeris, "x": x}


def _want_plots(args: argparse.Namespace) -> bool:
    """Plots are written for the table output unless ``--no-plots``; JSON mode stays lean (one
    object on stdout, the JSON file) unless ``--plots`` asks for them."""
    if args.no_plots:
        return False
    return args.plots or not args.json


def _emit(args: argparse.Namespace, payload: dict, table, files) -> int:
    """Print the JSON object or the table and the written files; exit 0 on success."""
    if args.json:
        print(json.dumps(payload, allow_nan=False))
    else:
        print(table(payload))
        print("wrote " + ", ".join(str(f) for f in files))
    if payload["success"]:
        return 0
    return TIME_LIMIT_EXIT if payload.get("status") == Status.TIME_LIMIT else 1


def refine_payload(scenario_name: str, source: str, problem: str | None, nodes: int | None,
                   segments: int | None, bound: str | None = None,
                   n_rev: int | str | None = None, ephemeris: str | None = None,
                   shaped=None) -> tuple[dict, object, object]:
    """Shape (unless ``source`` is naive, or ``shaped`` is that shape already), refine by the
    GPM pipeline (:func:`shaping.strategies.pipeline.refine`: relaxed route, homotopies, revolution
    classes, adaptive mesh), verify; return the payload, the refined result and the shape
    behind its start (None for naive)."""
    from .strategies.pipeline import refine

    scenario = _load(scenario_name, n_rev, ephemeris).with_refine(problem=problem, nodes=nodes, segments=segments,
                                                                  bound=bound)
    refined = refine(scenario, source, shaped)
    shaped = refined.get("shaped")
    payload: dict = {}
    if shaped is not None:
        payload["guess"] = _shaping_payload(scenario, shaped)
    payload.update(refined.summary())
    payload["scenario"] = scenario.name
    payload["from"] = source
    v = refined.get("verification")
    payload["verify"] = v.as_dict() if v is not None else {"position_error_km": None, "velocity_error_m_s": None}
    if v is not None:
        from .ephem.de421 import endpoints_km

        ends = endpoints_km(refined)
        if ends:  # refined on DE421: the trajectory's ends against DE421's states
            payload["verify"]["de421_endpoints"] = ends
        if refined.transfer.power is not None:
            from .solvers.verify import power_check

            payload["verify"]["power"] = power_check(refined)
    ref = (scenario.reference.get("gpm" if scenario.refine.problem == "min-dv" else "gpops")
           or scenario.reference.get("gpm") or scenario.reference.get("indirect"))
    if ref:
        payload["reference"] = ref
    return clean_json(payload), refined, shaped


def cmd_refine(args: argparse.Namespace, shaped=None, note: str | None = None) -> int:
    """``shaping refine``; ``shaped`` and ``note`` when ``shaping solve`` goes on to the
    refinement (the failed shape it starts from, and the line saying why)."""
    _graph_cache(args)
    source = getattr(args, "source", None) or args.method or load_scenario(args.scenario).method
    payload, refined, shaped = refine_payload(args.scenario, source, args.problem, args.nodes, args.segments,
                                               args.bound, args.n_rev, args.ephemeris, shaped)
    if note:
        payload = {"solved_by": "refine", "note": note, **payload}
    out = Path(args.out) if args.out else Path("out") / payload["scenario"]
    write_json(out / "refine.json", payload)
    files = [out / "refine.json"]
    if _want_plots(args) and math.isfinite(refined.delta_v):
        from .plots import plot_refined

        files.append(plot_refined(refined, shaped, out / "refined.png"))
    files += _exports(args, refined, out, "refined")
    return _emit(args, payload, refine_table, files)


def cmd_sweep(args: argparse.Namespace) -> int:
    from . import sweep

    try:
        return _sweep(args, sweep)
    except (sweep.SweepStoreError, sweep.MissingExtraError) as exc:
        print(f"shaping: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


def _sweep(args: argparse.Namespace, sweep) -> int:
    if args.summary:
        print(sweep.summary(args.summary, top=args.top))
        return 0
    if not args.config:
        raise ConfigError("sweep: give a sweep file or a built-in sweep name "
                          f"({', '.join(sweep.builtin_sweeps())}), or --summary DIR")
    if args.refine < 0:
        raise ConfigError(f"--refine: expected a whole number >= 0, got {args.refine}")
    if args.workers is not None and args.workers < 0:
        raise ConfigError(f"--workers: expected a whole number >= 0, got {args.workers}")
    cfg = sweep.load_sweep(args.config)
    if args.no_graph_cache:
        from .solvers import graph_cache

        graph_cache.set_mode("off")
    out = sweep.run(cfg, args.out, workers=args.workers, scheduler=args.scheduler, resume=args.resume,
                    progress=not args.no_progress, plots=not args.no_plots, compile_graphs=not args.no_graph_cache)
    from .core.budget import was_cut

    if args.refine and not was_cut():
        sweep.refine_best(out, cfg, args.refine)
    print(sweep.summary(out, top=args.top))
    print(f"wrote {out}")
    return TIME_LIMIT_EXIT if was_cut() else 0


def cmd_cache(args: argparse.Namespace) -> int:
    from .solvers import graph_cache

    if args.clear:
        n = graph_cache.clear()
        print(f"removed {n} files from {graph_cache.cache_dir().parent}")
        return 0
    libs = graph_cache.entries()
    print(f"{graph_cache.cache_dir()}: {len(libs)} compiled graphs, "
          f"{sum(f.stat().st_size for f in libs) / 1e6:.1f} MB (mode {graph_cache.mode()}; "
          "`--compile-graphs` or SHAPING_GRAPH_CACHE=on compiles)")
    for f in libs:
        print(f"  {f.name}  {f.stat().st_size / 1e6:.1f} MB")
    objs = graph_cache.jit_entries()
    if objs:
        print(f"{graph_cache.jit_folder()}: {len(objs)} objects of CasADi's JIT compiles, "
              f"{sum(f.stat().st_size for f in objs) / 1e6:.1f} MB (the continuous Earth-Moon flight's)")
    return 0


def listing() -> list[dict]:
    """Every built-in scenario, the Earth-Moon cases included: name, description and, where a
    solve takes long, its expected whole-process time on one core (s)."""
    from .missions.earthmoon import builtin_cases, load_case

    rows = []
    for name in builtin_scenarios():
        sc = load_scenario(name)
        rows.append({"name": name, "description": sc.description, "expected_time_s": sc.expected_time_s})
    for name in builtin_cases():
        case = load_case(name)
        rows.append({"name": name, "description": case.description, "expected_time_s": case.expected_time_s})
    return rows


#: ``shaping list`` says how long a scenario takes when it is longer than this (s).
SLOW_S = 60.0


def cmd_list(args: argparse.Namespace) -> int:
    rows = listing()
    if args.json:
        print(json.dumps(rows))
        return 0
    width = max(len(r["name"]) for r in rows)
    for r in rows:
        t = r["expected_time_s"]
        slow = f" [slow: about {t / 60.0:.0f} min on one core]" if t is not None and t > SLOW_S else ""
        print(f"{r['name']:<{width}}  {r['description']}{slow}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="shaping", description="Shape-based low-thrust trajectory design.")
    sub = parser.add_subparsers(dest="command", required=True)
    ps = sub.add_parser("solve", help="solve a scenario (default: earth-mars of Fan et al. 2020)")
    ps.add_argument("scenario", nargs="?", default=DEFAULT_SCENARIO,
                    help="a built-in scenario name or a path to a .toml file")
    ps.add_argument("--method", choices=METHODS, help="shape method (default: the scenario's)")
    ps.add_argument("--n-rev", help="whole revolutions of the transfer, or 'auto' for the revolution search "
                                    "(default: the scenario's)")
    ps.add_argument("--out", help="output folder (default: out/<scenario>/)")
    ps.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    ps.add_argument("--no-plots", action="store_true", help="write result.json only")
    ps.add_argument("--plots", action="store_true", help="write the plots with --json too")
    ps.add_argument("--refine", action="store_true", help="refine the shaped trajectory by the GPM (as `refine`)")
    ps.add_argument("--shape-only", action="store_true",
                    help="report a failed shape as it is (default: where the GPM can pose the problem and the "
                         "limit is within reach, a failed shape goes on to the refinement)")
    ps.add_argument("--on-off", action="store_true",
                    help="tangential-thrust models: on/off thrust from the solution (shaping.solvers.onoff; "
                         "Taheri ch. 3)")
    _refine_args(ps)
    ps.set_defaults(func=cmd_solve)
    pr = sub.add_parser("refine", help="refine a scenario by the Gauss pseudospectral method")
    pr.add_argument("scenario", nargs="?", default=DEFAULT_SCENARIO)
    pr.add_argument("--from", dest="source", choices=(*METHODS, "naive"),
                    help="warm start: a shaping method or the naive guess (default: the scenario's method)")
    pr.add_argument("--n-rev", help="whole revolutions of the transfer, or 'auto' (default: the scenario's)")
    pr.add_argument("--out", help="output folder (default: out/<scenario>/)")
    pr.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    pr.add_argument("--no-plots", action="store_true", help="write refine.json only")
    pr.add_argument("--plots", action="store_true", help="write the plot with --json too")
    pr.set_defaults(func=cmd_refine, method=None)
    _refine_args(pr)
    pw = sub.add_parser("sweep", help="screen a grid of departure dates, flight times, revolutions and targets "
                                      "(Dask, Parquet results that resume)")
    pw.add_argument("config", nargs="?", help="a sweep file (.toml) or a built-in sweep name")
    pw.add_argument("--out", help="output folder (default: out/sweeps/<name>/)")
    grp = pw.add_mutually_exclusive_group()
    grp.add_argument("--workers", type=int, help="local worker processes, forked from this one on Linux, a local "
                                                 "Dask cluster elsewhere (default: the number of cores; 0: solve in "
                                                 "this process)")
    grp.add_argument("--scheduler", help="address of a running Dask scheduler (tcp://host:port)")
    pw.add_argument("--resume", action="store_true", help="continue the sweep stored in --out")
    pw.add_argument("--refine", type=int, metavar="K", default=0,
                    help="refine the best K points per target by the GPM pipeline afterwards (refined.json)")
    pw.add_argument("--summary", metavar="DIR", help="print the best points per target of a stored sweep")
    pw.add_argument("--top", type=int, default=3, help="points per target in the summary (default 3)")
    pw.add_argument("--no-plots", action="store_true", help="write no PNGs")
    pw.add_argument("--no-progress", action="store_true", help="no progress bar")
    pw.add_argument("--time-limit", type=float, metavar="SECONDS",
                    help="stop submitting points after SECONDS, keep every point solved (--resume continues; "
                         f"exit {TIME_LIMIT_EXIT})")
    pw.add_argument("--no-graph-cache", action="store_true",
                    help="neither compile the sweep's NLP graphs nor load compiled ones (shaping.solvers.graph_cache)")
    pw.set_defaults(func=cmd_sweep)
    pe = sub.add_parser("export", help="write a solve's result.json as CSV or CCSDS OEM (KVN / XML)")
    pe.add_argument("result", help="a result.json written by `shaping solve`, or an Earth-Moon case's "
                                   "flight-<problem>.json")
    pe.add_argument("--format", default="oem", help="csv, oem, oem-xml or spk (comma-separated for several)")
    pe.add_argument("--step", type=float, help="sample step in seconds (default: 2001 even samples)")
    pe.add_argument("--out", help="output file (one format only; default: beside the JSON)")
    pe.set_defaults(func=cmd_export)
    pc = sub.add_parser("cache", help="list (or --clear) the compiled NLP graphs kept between processes")
    pc.add_argument("--clear", action="store_true", help="remove every compiled graph")
    pc.set_defaults(func=cmd_cache)
    pl = sub.add_parser("list", help="list the built-in scenarios")
    pl.add_argument("--json", action="store_true",
                    help="one JSON list: name, description, expected_time_s (one core; null where short)")
    pl.set_defaults(func=cmd_list)
    return parser


def _time_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--time-limit", type=float, metavar="SECONDS",
                   help="stop after SECONDS of wall time with the best result so far (status 'time limit', "
                        f"exit {TIME_LIMIT_EXIT})")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")


def _refine_args(p: argparse.ArgumentParser) -> None:
    _time_args(p)
    p.add_argument("--ephemeris", choices=("approx", "de421"),
                   help="planets from JPL's approximate elements or DE421 (default: the scenario's)")
    p.add_argument("--export", metavar="FORMATS",
                   help="also write the trajectory as csv, oem, oem-xml and/or spk (comma-separated; shaping.export)")
    p.add_argument("--export-step", type=float, metavar="S", help="sample step of --export in seconds")
    p.add_argument("--compile-graphs", action="store_true",
                   help="compile the NLPs built here in the background so later runs load them "
                        "(shaping.solvers.graph_cache)")
    p.add_argument("--no-graph-cache", action="store_true",
                   help="neither load nor compile cached NLP graphs ($SHAPING_GRAPH_CACHE=off|read|on)")
    p.add_argument("--problem", choices=PROBLEMS, help="GPM problem (default: the scenario's)")
    p.add_argument("--nodes", type=int, help="LG points per segment (default: the scenario's)")
    p.add_argument("--segments", type=int, help="mesh segments (default: the scenario's)")
    p.add_argument("--bound", choices=BOUNDS,
                   help="control limit on |u| or on each inertial component (default: the scenario's)")


def _budget(args: argparse.Namespace):
    """The run's :class:`shaping.core.budget.Budget`: ``--time-limit`` and progress on stderr (lines
    once the run has taken ``quiet_s`` seconds; none with ``--quiet``)."""
    from .core.budget import Budget

    limit = getattr(args, "time_limit", None)
    if limit is not None and not (math.isfinite(limit) and limit > 0):
        raise ConfigError(f"--time-limit: expected a number of seconds > 0, got {limit!r}")
    quiet = getattr(args, "quiet", False)
    return Budget(limit, None if quiet else (lambda line: print(f"shaping: {line}", file=sys.stderr, flush=True)))


def main(argv: list[str] | None = None) -> int:
    from .core.budget import active

    args = build_parser().parse_args(argv)
    try:
        with active(_budget(args)):
            return args.func(args)
    except ConfigError as exc:
        print(f"shaping: error: {exc}", file=sys.stderr)
        return 2
    except ValueError as exc:
        print(f"shaping: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
