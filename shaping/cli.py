"""The ``shaping`` command.

``shaping solve [SCENARIO|CONFIG.toml] [--method bezier|fourier] [--out DIR] [--json]``
solves a scenario (default: the built-in Earth-Mars case of Fan et al. 2020), prints a table
(or one JSON object with ``--json``) and writes ``result.json`` and two PNG plots into ``--out``
(default ``out/<scenario>/``). ``shaping list`` shows the built-in scenarios.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
from pathlib import Path

from .config import METHODS, ConfigError, builtin_scenarios, load_scenario
from .epochs import jd_to_iso

DEFAULT_SCENARIO = "earth-mars"


def _write_json(path: Path, payload: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(suffix=".json", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            json.dump(payload, fh, indent=2, allow_nan=False)
            fh.write("\n")
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


def _clean(value):
    """JSON-safe copy: non-finite floats become None."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_clean(v) for v in value]
    return value


def solve_payload(scenario_name: str, method: str | None) -> tuple[dict, object]:
    """Solve a scenario and verify it; return the JSON payload and the result."""
    from .verify import verify

    scenario = load_scenario(scenario_name)
    problem = scenario.problem(method)
    result = problem.solve()
    payload = result.summary()
    payload["scenario"] = scenario.name
    payload["departure_date"] = jd_to_iso(scenario.transfer.departure_jd)
    if math.isfinite(result.delta_v):
        payload["verify"] = verify(result).as_dict()
    else:
        payload["verify"] = {"position_error_km": None, "velocity_error_m_s": None}
    ref = scenario.reference.get(problem.shape.method)
    if ref:
        payload["reference"] = ref
    return _clean(payload), result


def _table(p: dict) -> str:
    def fmt(v, spec):
        return "n/a" if v is None else format(v, spec)

    rows = [
        ("scenario", p["scenario"]),
        ("method", f"{p['method']} (orders {'/'.join(map(str, p['orders']))}, {p['nodes']} nodes)"),
        ("success", f"{p['success']}  ({p['message']})"),
        ("delta-V", f"{fmt(p['delta_v_km_s'], '.4f')} km/s"),
        ("time of flight", f"{fmt(p['tof_days'], '.2f')} days"),
        ("N_rev", str(p["n_rev"])),
        ("departure", f"{p['departure_date']} (JD {p['departure_jd']:.2f})"),
        ("a_max", "unconstrained" if p["accel_limit_m_s2"] is None else f"{p['accel_limit_m_s2']:.3e} m/s^2"),
        ("max |a|/a_max", f"{fmt(p['max_accel_ratio'], '.6f')} at nodes, "
                          f"{fmt(p['max_accel_ratio_dense'], '.6f')} dense"),
        ("iterations", str(p["iterations"])),
        ("solve time", f"{p['solve_time_s']:.3f} s (setup {p['setup_time_s']:.3f} s)"),
        ("verification", f"{fmt(p['verify']['position_error_km'], '.3e')} km, "
                         f"{fmt(p['verify']['velocity_error_m_s'], '.3e')} m/s at arrival"),
    ]
    if "reference" in p:
        ref = p["reference"]
        rows.append(("paper", f"{ref.get('delta_v_km_s')} km/s, {ref.get('tof_days')} days ({ref.get('source', '')})"))
    width = max(len(k) for k, _ in rows)
    return "\n".join(f"{k:<{width}}  {v}" for k, v in rows)


def cmd_solve(args: argparse.Namespace) -> int:
    payload, result = solve_payload(args.scenario, args.method)
    out = Path(args.out) if args.out else Path("out") / payload["scenario"]
    files = []
    _write_json(out / "result.json", payload)
    files.append(out / "result.json")
    if not args.no_plots and math.isfinite(result.delta_v):
        from .plots import plot_thrust, plot_trajectory

        files.append(plot_trajectory(result, out / "trajectory.png"))
        files.append(plot_thrust(result, out / "thrust.png"))
    if args.json:
        print(json.dumps(payload, allow_nan=False))
    else:
        print(_table(payload))
        print("wrote " + ", ".join(str(f) for f in files))
    return 0 if payload["success"] else 1


def cmd_list(args: argparse.Namespace) -> int:
    for name in builtin_scenarios():
        sc = load_scenario(name)
        print(f"{name:20s} {sc.description}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="shaping", description="Shape-based low-thrust trajectory design.")
    sub = parser.add_subparsers(dest="command", required=True)
    ps = sub.add_parser("solve", help="solve a scenario (default: earth-mars of Fan et al. 2020)")
    ps.add_argument("scenario", nargs="?", default=DEFAULT_SCENARIO,
                    help="a built-in scenario name or a path to a .toml file")
    ps.add_argument("--method", choices=METHODS, help="shape method (default: the scenario's)")
    ps.add_argument("--out", help="output folder (default: out/<scenario>/)")
    ps.add_argument("--json", action="store_true", help="print one JSON object instead of the table")
    ps.add_argument("--no-plots", action="store_true", help="write result.json only")
    ps.set_defaults(func=cmd_solve)
    pl = sub.add_parser("list", help="list the built-in scenarios")
    pl.set_defaults(func=cmd_list)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ConfigError as exc:
        print(f"shaping: error: {exc}", file=sys.stderr)
        return 2
    except ValueError as exc:
        print(f"shaping: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
