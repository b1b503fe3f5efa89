"""Earth-Moon: what a user waits for, the whole ``shaping solve earth-moon-N --json`` process
(interpreter, imports, the outer level, the phases, both continuous flights, JSON), with the
JIT objects of the continuous flight first compiled and then kept (``shaping.solvers.jit_objects``).

For each case: one run with an empty cache folder (``$SHAPING_CACHE_DIR`` a fresh temporary
folder: the flight's interval functions compiled), then ``--repeats`` runs with that folder
(their objects copied), one core (``OMP_NUM_THREADS=1``), the runs one after another. The
cold and warm rows must print the same flights (TOF, arrival): the objects are the same
compiler output. Writes the ``earth-moon-process`` section of docs/benchmarks.md.

    python benchmarks/earth_moon_process.py [--cases 1] [--repeats 3] [--long-repeats N] [--no-write]

``--long-repeats``: the warm runs of cases 3-4 (default ``--repeats``; 0: their cold run only,
an upper bound of the warm time).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _report import machine, markdown_table, median, update_section  # noqa: E402


def _run(case: str, cache: str) -> tuple[float, dict]:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "SHAPING_CACHE_DIR": cache}
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-m", "shaping.cli", "solve", case, "--json"], env=env, check=True,
                         capture_output=True, text=True)
    return time.perf_counter() - t0, json.loads(out.stdout)


def _flights(doc: dict) -> str:
    parts = []
    for name, f in (doc.get("continuous") or {}).items():
        a = f.get("arrival", {})
        parts.append(f"{name}: {f['tof_days']:.6f} d{'' if f['success'] else ' (does not fly)'}, "
                     f"{a.get('radius_error_km', float('nan')):+.4f} km")
    return "; ".join(parts) or "none"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="1")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--long-repeats", type=int, default=None, help="warm runs of cases 3-4 (0: the cold run only)")
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    if args.repeats < 1 or (args.long_repeats is not None and args.long_repeats < 0):
        ap.error("--repeats must be >= 1 and --long-repeats >= 0")
    rows = []
    for k in [int(c) for c in args.cases.split(",")]:
        case = f"earth-moon-{k}"
        with tempfile.TemporaryDirectory(prefix="shaping-cache-") as cache:
            cold, doc = _run(case, cache)
            rows.append([case, "empty: the flight's JIT compiled", f"{cold:.1f} (1)", _flights(doc)])
            print(" | ".join(rows[-1]), flush=True)
            n = args.repeats if k <= 2 or args.long_repeats is None else args.long_repeats
            if n == 0:
                continue
            warm, last = [], None
            for _ in range(n):
                t, last = _run(case, cache)
                warm.append(t)
            rows.append([case, "kept: the JIT objects copied", f"{median(warm):.1f} ({len(warm)}: "
                         + ", ".join(f"{t:.1f}" for t in warm) + ")", _flights(last)])
            print(" | ".join(rows[-1]), flush=True)
    body = "\n".join([
        "## Earth-Moon, the whole command (cold and warm JIT cache)", "",
        f"`python benchmarks/earth_moon_process.py --cases {args.cases} --repeats {args.repeats}"
        + (f" --long-repeats {args.long_repeats}" if args.long_repeats is not None else "") + f"` on {machine()}: "
        "`shaping solve earth-moon-N --json` as a user runs it, whole process on one core (interpreter, imports, "
        "outer level, phases, the free-steering and the dissertation's continuous flights, JSON). First with an "
        "empty cache folder (the continuous flight's interval functions compiled by gcc: the two rows' "
        "difference), then with the folder that run filled (their objects copied: "
        "`shaping.solvers.jit_objects`; docs/conventions.md, "
        "\"Compiled graphs\"; a case with the empty row alone was not repeated: its warm time is lower). "
        "Time: median (runs). Flights: each problem's continuous flight, TOF and arrival radius error; equal in "
        "both rows.", "",
        markdown_table(["case", "cache", "whole process [s]", "flights"], rows),
    ])
    print(body)
    if not args.no_write:
        update_section("earth-moon-process", body)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
