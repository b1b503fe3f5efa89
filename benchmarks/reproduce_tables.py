"""Reproduce the shaping rows of Fan et al. (2020) Tables 1-2 and Taheri (2014) Tables 4.2-4.5.

Each case is solved ``--repeats`` times (default 5) on one problem object, from the papers'
initial guess; we report the delta-V, time of flight and revolutions of the solve, the median
IPOPT wall time (problem setup excluded, reported apart), the peak-acceleration ratios and the
verification errors, beside the published numbers. Where a paper can be read two ways both
readings are rows (docs/conventions.md explains them).

    python benchmarks/reproduce_tables.py            # prints the table, rewrites docs/benchmarks.md
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _report import markdown_table, median, update_section  # noqa: E402

from shaping import load_scenario, verify  # noqa: E402


@dataclass(frozen=True)
class Case:
    label: str
    scenario: str
    method: str
    changes: dict = field(default_factory=dict)
    note: str = ""
    reference: dict | None = None  # overrides the scenario's [reference] row


CASES = [
    Case("Fan T1 Bezier", "earth-mars", "bezier"),
    Case("Fan T1 FFS", "earth-mars", "fourier"),
    Case("Fan T2 Bezier, N_rev 3", "earth-dionysus", "bezier", {"n_rev": 3}, "reading that reproduces Table 2"),
    Case("Fan T2 Bezier, N_rev 4", "earth-dionysus", "bezier", {"n_rev": 4}, "the paper's literal 5 (eq. (5) count)"),
    Case("Fan T2 FFS, N_rev 3", "earth-dionysus", "fourier", {"n_rev": 3}),
    Case("Fan T2 FFS, N_rev 4", "earth-dionysus", "fourier", {"n_rev": 4}, "the paper's literal 5"),
    Case("Taheri T4.2 3D-FFS", "earth-mars-ffs", "fourier"),
    Case("Taheri T4.3 3D-FFS", "earth-1989ml", "fourier"),
    Case("Taheri T4.4 3D-FFS", "earth-tempel1", "fourier"),
    Case("Taheri T4.5 3D-FFS, a_max 8e-5", "earth-dionysus-ffs", "fourier", note="text's limit"),
    Case("Taheri T4.5 3D-FFS, a_max 2.5e-4", "earth-dionysus-ffs", "fourier", {"max_accel": 2.5e-4},
         "Table 4.5's T_a,max column"),
]


def run_case(case: Case, repeats: int) -> dict:
    sc = load_scenario(case.scenario)
    if case.changes:
        sc = sc.with_transfer(**case.changes)
    t0 = time.perf_counter()
    problem = sc.problem(case.method)
    setup = time.perf_counter() - t0
    results = [problem.solve() for _ in range(repeats)]
    r = results[0]
    same = all(abs(o.delta_v - r.delta_v) <= 1e-9 * max(1.0, abs(r.delta_v)) for o in results)
    v = verify(r) if math.isfinite(r.delta_v) else None
    ref = case.reference or sc.reference.get(case.method, {})
    return {"case": case, "result": r, "setup": setup, "time": median([o.solve_time for o in results]),
            "deterministic": same, "verify": v, "ref": ref}


def fmt(v, spec: str) -> str:
    return "n/a" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, spec)


def rows_of(runs: list[dict]) -> list[list[str]]:
    rows = []
    for run in runs:
        r, ref, v = run["result"], run["ref"], run["verify"]
        dv = r.delta_v / 1e3
        pdv = ref.get("delta_v_km_s")
        diff = "n/a" if pdv is None or not math.isfinite(dv) else f"{100 * (dv / pdv - 1):+.2f}%"
        rows.append([
            run["case"].label, fmt(dv, ".4f"), fmt(pdv, ".4f"), diff, fmt(r.tof_days, ".2f"),
            fmt(ref.get("tof_days"), ".2f"), str(r.n_rev),
            f"{fmt(r.max_accel_ratio, '.6f')} / {fmt(r.max_accel_ratio_dense, '.4f')}", str(r.nit),
            fmt(run["time"], ".3f"), fmt(ref.get("time_s"), ".3f"),
            "n/a" if v is None else f"{v.position_error_km:.1e} km, {v.velocity_error_m_s:.1e} m/s",
            ("yes" if r.success else f"no ({r.message[:40]})") + ("" if run["deterministic"] else ", varies!"),
            run["case"].note,
        ])
    return rows


HEADERS = ["case", "dV ours [km/s]", "dV paper", "diff", "TOF ours [d]", "TOF paper", "N_rev",
           "max a/a_max nodes / dense", "iter", "median solve [s]", "paper time [s]", "verification",
           "success", "note"]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--only", help="run the cases whose label contains this text")
    ap.add_argument("--no-write", action="store_true", help="print only; leave docs/benchmarks.md alone")
    args = ap.parse_args(argv)
    cases = [c for c in CASES if not args.only or args.only in c.label]
    runs = []
    for c in cases:
        run = run_case(c, args.repeats)
        runs.append(run)
        r = run["result"]
        print(f"{c.label:34s} dV {r.delta_v / 1e3:9.4f} km/s (paper {run['ref'].get('delta_v_km_s')})  "
              f"TOF {r.tof_days:8.2f} d  it {r.nit:4d}  median {run['time']:.3f} s  success {r.success}", flush=True)
    table = markdown_table(HEADERS, rows_of(runs))
    body = ("## Shaping: Fan et al. 2020 Tables 1-2, Taheri 2014 Tables 4.2-4.5\n\n"
            "`python benchmarks/reproduce_tables.py` (median of "
            f"{args.repeats} solves per case, one core; the papers' times are MATLAB on 2010-2015 PCs, "
            "shown for scale only). Delta-V is the node quadrature; the ratio columns are the peak "
            "|a|/a_max on the nodes and on 2001 evenly spaced points. Setup (building the CasADi graph, "
            "once per shape and process) is not in the solve time.\n\n" + table)
    if not args.no_write:
        print(f"wrote {update_section('shaping-tables', body)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
