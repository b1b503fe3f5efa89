"""Taheri (2014) Table 5.6: the four Earth-Moon CR3BP transfers by the three-phase FFS
(`shaping.missions.earthmoon`), beside the dissertation, and the outer-level alternatives on case 1.

    python benchmarks/earth_moon.py [--repeats 3] [--long-repeats N] [--cases 1,2,3,4] [--de-generations 2]
                                    [--no-write] [--keep-others] [--progress]

Each case runs `shaping.missions.earthmoon.solve` (the default grid outer level) `--repeats` times
(cases 3-4, whose spirals of hundreds of turns take 10-30 minutes a solve: `--long-repeats`,
default `--repeats`; the table says how many per row) in
fresh processes' worth of work (the graphs are rebuilt for every case: a new shape per phase);
the run time is the median, the table's numbers are the last run's (the solve is deterministic).
Then case 1's outer level by scipy's differential evolution (population 20 as the dissertation's
GA, `--de-generations` generations, seed 0) beside the grid. Writes the section "earth-moon" of
docs/benchmarks.md and prints it.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from datetime import UTC, datetime
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from _report import markdown_table, median, update_section  # noqa: E402


def _fmt(v, spec=".4f") -> str:
    return "-" if v is None else format(v, spec)


def _shape(res, table) -> str:
    """A phase's Fourier terms and nodes, starred where they are richer than the table's."""
    n_r, n_t = res.problem.shape.orders[:2]
    if "windows" in res:
        pieces = res["windows"]
        if res.get("head_turns"):  # the escape's quiet turns flown as the law, then the windows
            nodes = res.problem.shape.nodes.size
            tail = f" + {len(pieces) - 1} x {n_r}/{n_t}@{nodes} windows*" if len(pieces) > 1 else ""
            return f"law head ({res['head_turns']:.0f} turns){tail}"
        return f"{n_r}/{n_t}@{res.problem.shape.nodes.size} x {len(pieces)} windows*"
    star = "*" if (n_r, n_t) != (table.n_r, table.n_theta) or res.get("shapes_tried", 1) > 1 else ""
    return f"{n_r}/{n_t}@{res.problem.shape.nodes.size}{star}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--long-repeats", type=int, default=None, help="repeats of cases 3-4 (default: --repeats)")
    ap.add_argument("--cases", default="1,2,3,4")
    ap.add_argument("--de-generations", type=int, default=2)
    ap.add_argument("--no-write", action="store_true")
    ap.add_argument("--keep-others", action="store_true",
                    help="keep the rows of the cases not run (and case 1's outer-level table) from this script's "
                         "last runs (out/earth-moon/rows.json), so long cases can run in their own processes")
    ap.add_argument("--progress", action="store_true",
                    help="print the outer level's lines (a stage, an outer point) on stderr, as `shaping solve` does")
    args = ap.parse_args(argv)
    from shaping.core.constants import DAY
    from shaping.missions.earthmoon import SETTINGS, load_case, solve

    de_rows = []
    if "1" in args.cases.split(","):
        case = load_case("earth-moon-1")
        for method, kw in (("grid", {}), ("de", {"maxiter": args.de_generations, "popsize": 4, "seed": 0})):
            t0 = time.perf_counter()
            r = solve(case, method, **kw)
            dt = time.perf_counter() - t0
            label = f"differential evolution (20 x {args.de_generations + 1}) + descent"
            de_rows.append(["grid + descent" if method == "grid" else label,
                            f"{r.evaluations}", r.message.split(";")[0].split(": ", 1)[1],
                            f"{r.tof_days:.3f}" if r.success else "-", f"{dt:.1f}"])
            print(" | ".join(de_rows[-1]), flush=True)
    rows = []
    for k in [int(c) for c in args.cases.split(",")]:
        case = load_case(f"earth-moon-{k}")
        ref = case.reference
        times, res = [], None
        n = args.repeats if k <= 2 or args.long_repeats is None else args.long_repeats
        for _ in range(max(1, n)):
            t0 = time.perf_counter()
            res = solve(case, progress=(lambda line: print(line, file=sys.stderr, flush=True))
                        if args.progress else None)
            times.append(time.perf_counter() - t0)
        ph = res.phases
        err = [ph[n].get("verification") for n in ("escape", "intermediate", "capture")]
        rows.append([
            case.name, f"{case.max_accel:.4g}", "yes" if res.success else "**no**",
            f"{ph['escape'].n_rev} / {ph['capture'].n_rev} ({ref['n_rev_e']} / {ref['n_rev_c']})",
            f"{math.degrees(res.outer.theta_fe) % 360:.0f} / {math.degrees(res.outer.fc(case)) % 360:.0f}",
            f"{ph['escape'].tof / DAY:.4f} ({ref['T_e_days']})",
            f"{ph['intermediate'].tof / DAY:.4f} ({ref['T_m_days']})",
            f"{ph['capture'].tof / DAY:.4f} ({ref['T_c_days']})", f"{res.tof_days:.3f} ({ref['tof_days']})",
            " / ".join(_fmt(ph[n].max_accel_ratio_dense, ".3f") for n in ("escape", "intermediate", "capture")),
            " / ".join("-" if v is None else f"{v.position_error_km:.3g}" for v in err),
            f"{sum(p.delta_v for p in ph.values()) / 1e3:.3f}",
            " / ".join(_shape(ph[n], getattr(case, n)) for n in ("escape", "intermediate", "capture")),
            f"{res.evaluations}", f"{median(times):.1f} ({len(times)})",
            datetime.now(UTC).strftime("%Y-%m-%d"),
        ])
        print(" | ".join(rows[-1]), flush=True)
        if not res.success:
            print("   ", res.message, flush=True)
    record = Path("out") / "earth-moon" / "rows.json"
    if args.keep_others:
        done = {r[0] for r in rows}
        kept = json.loads(record.read_text()) if record.exists() else {"rows": [], "de_rows": []}
        rows = sorted(rows + [r if len(r) > 15 else [*r, "-"] for r in kept["rows"] if r[0] not in done],
                      key=lambda r: r[0])
        de_rows = de_rows or kept["de_rows"]
    if not args.no_write:
        record.parent.mkdir(parents=True, exist_ok=True)
        tmp = record.with_suffix(".tmp")
        tmp.write_text(json.dumps({"rows": rows, "de_rows": de_rows}, indent=1))
        tmp.replace(record)
    body = "\n".join([
        "## Earth-Moon CR3BP, three-phase FFS (Taheri 2014, Table 5.6)",
        "",
        "`python benchmarks/earth_moon.py` (one core, `OMP_NUM_THREADS=1`). `shaping.missions.earthmoon.solve` "
        "with the "
        "default grid outer level: the spirals at " + ", then ".join(f"{f:g}" for f in SETTINGS.grid_fractions)
        + " of their escape times (the next only when nothing flies), theta_f,e every 30 deg "
        "from 180 to 360 (up to the first point that flies at the shortest T_m), T_m from 3 days up to the first "
        "that flies, theta_f,c 270 deg; then the local descent from the best point (`polish_point`: each time "
        "shortened in turn, theta_f,c +-90 deg and theta_f,e +-30 deg tried where the shorter point does not fly, "
        "as many outer points as the grid used, 4-30; where the arc cannot make up the spirals' energy at the "
        "grid's first fraction, `jacobi_time`, the phasing screen's candidates instead of the grid: case 4); "
        "escape and capture tangential (least "
        "squares, the dissertation's Fourier terms and points per revolution), the intermediate arc free in "
        "direction (docs/conventions.md, \"Earth-Moon CR3BP\"). Dissertation values in parentheses. Peak: the "
        "thrust over the limit on a 2001-point grid per phase (escape / intermediate / capture). End error: "
        "each phase flown in the CR3BP (DOP853, tangential thrust along the integrated rotating-frame velocity, "
        "or the shaped thrust) against the next phase's start or the lunar orbit. Time: median of "
        "the runs in parentheses (whole solves, outer level included). Terms @ nodes: n_r / n_theta and the nodes of "
        "each phase; * where the table's shape failed and a richer one of `shape_ladder` was used; `x N windows`: "
        "the spiral flown as N windows of about one turn, each its own shape between states of the spiral's "
        "CR3BP flight (where the other primary's tide reaches a quarter of the limit: "
        "`SETTINGS.window_tide`); `law head (N turns) + N x ... windows`: an escape's turns where the Moon's tide "
        "stays below `SETTINGS.head_tide` of the limit flown as the tangential law itself, no shape (`FlownHead`: "
        "the spiral's own CR3BP flight at the legs' margin of the limit), the windows after it (`escape_head`).",
        "",
        markdown_table(["case", "T_a,max [m/s^2]", "feasible", "N_rev e / c", "theta_f,e / theta_f,c [deg]",
                        "T_e [d]", "T_m [d]", "T_c [d]",
                        "TOF [d]", "peak / limit", "end error [km]", "dV [km/s]", "terms @ nodes", "outer points",
                        "time [s]", "measured"],
                       rows),
        "",
        "Outer level on case 1 (the dissertation: a genetic algorithm, population 20, 10 generations, with "
        "derivative-free fmincon inside; here exact derivatives inside both):",
        "",
        markdown_table(["outer level", "points", "feasible", "best TOF [d]", "time [s]"], de_rows) if de_rows else "",
    ])
    if not args.no_write:
        update_section("earth-moon", body)
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
