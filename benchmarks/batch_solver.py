"""The batched interior-point solver beside IPOPT on the Bezier Earth-Mars window.

Runs ``shaping sweep`` as a user would, whole process, one core each (``--workers 0``,
``OMP_NUM_THREADS=1``): the window of ``configs/sweeps/earth-mars-window.toml`` with the
scenario's Bezier shape (12/12/8 on 40 nodes), once with ``solver = "batch"`` (the default),
once with ``solver = "ipopt"``, then the batch once more on 2 workers; compares the stored rows
point by point: IPOPT's feasible points the batch loses (each listed), the median and largest
delta-V difference where both are feasible, the best point of the window, and the points per
second of each.

    python benchmarks/batch_solver.py [--departures N] [--no-write]
    python benchmarks/batch_solver.py --method fourier     # the sweep file's own Fourier 6/6/4

``--departures N`` keeps the window's first N departure dates (a quicker check). With
``--method fourier`` the shape is the window's own (Fourier 6/6/4 on 40 nodes, whose IPOPT
problem carries radius rows), the 2-worker run is left out and the section is
``batch-solver-fourier``.
"""

from __future__ import annotations

import argparse
import glob
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _report import markdown_table, update_section  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
WINDOW = ROOT / "configs" / "sweeps" / "earth-mars-window.toml"


def sweep_file(folder: Path, solver: str, departures: int | None, method: str = "bezier") -> Path:
    text = WINDOW.read_text().replace('methods = ["fourier"]', f'methods = ["{method}"]')
    text = text.replace("max_iter = 300", f'max_iter = 300\nsolver = "{solver}"')
    if departures is not None:
        stop = 2015 + departures * 50 / 365.25
        year, frac = int(stop), stop - int(stop)
        day = 1 + int(frac * 365)
        date = pd.Timestamp(f"{year}-01-01") + pd.Timedelta(days=day - 1)
        text = text.replace('stop = "2030-01-01 TDB"', f'stop = "{date:%Y-%m-%d} TDB"')
    path = folder / f"window-{solver}.toml"
    path.write_text(text)
    return path


def run(path: Path, out: Path, workers: int = 0) -> tuple[float, pd.DataFrame]:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    t0 = time.perf_counter()
    subprocess.run(["shaping", "sweep", str(path), "--out", str(out), "--workers", str(workers), "--no-plots",
                    "--no-progress"], check=True, env=env, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    rows = pd.concat([pd.read_parquet(f) for f in sorted(glob.glob(str(out / "*.parquet")))]).set_index("point_id")
    return wall, rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--departures", type=int, default=None)
    ap.add_argument("--method", choices=("bezier", "fourier"), default="bezier")
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        res = {s: run(sweep_file(tmp, s, args.departures, args.method), tmp / s) for s in ("batch", "ipopt")}
        w2, b2 = (run(sweep_file(tmp, "batch", args.departures), tmp / "batch-2", workers=2)
                  if args.method == "bezier" else (None, None))
    (wb, b), (wi, i) = res["batch"], res["ipopt"]
    n = len(i)
    lost = i.index[i.success & ~b.success]
    both = i.success & b.success
    rel = ((b.delta_v_km_s[both] - i.delta_v_km_s[both]) / i.delta_v_km_s[both]).abs()
    best_i, best_b = i.delta_v_km_s.min(), b.delta_v_km_s.min()
    starts = b.start.value_counts().to_dict()
    rows = [["IPOPT (`solver = \"ipopt\"`)", f"{n}", f"{int(i.success.sum())}", f"{wi:.1f}", f"{n / wi:.1f}", "", "",
             f"{best_i:.6f}"],
            ["batch (`solver = \"batch\"`)", f"{n}", f"{int(b.success.sum())}", f"{wb:.1f}", f"{n / wb:.1f}",
             f"{len(lost)} ({100 * len(lost) / max(1, int(i.success.sum())):.2f} %)",
             f"{100 * float(np.median(rel)):.2e} / {100 * float(rel.max()):.3f}", f"{best_b:.6f}"]]
    table = markdown_table(["solver", "points", "feasible", "whole process [s]", "points/s", "IPOPT-feasible lost",
                            "median / max dV difference [%]", "best dV [km/s]"], rows)
    lost_text = ", ".join(f"{i.departure_date[k]} {i.tof_min_days[k]:.0f} d N_rev {i.n_rev_set[k]}" for k in lost) \
        or "none"
    scope = "the whole window" if args.departures is None else f"the window's first {args.departures} departures"
    shape_text = ("the scenario's Bezier shape (12/12/8 on 40 nodes)" if args.method == "bezier" else
                  "its own Fourier shape (6/6/4 on 40 nodes; IPOPT's problem carries the radius rows, the batch "
                  "solves without them and keeps a point only where every node meets the floor)")
    flags = ('' if args.departures is None else f' --departures {args.departures}') + \
        ('' if args.method == "bezier" else " --method fourier")
    body = "\n".join([
        f"## The batched solver beside IPOPT ({args.method.capitalize()} Earth-Mars window)", "",
        f"`python benchmarks/batch_solver.py{flags}`:"
        f" `shaping sweep` on {scope} of `configs/sweeps/earth-mars-window.toml` with {shape_text}, "
        "one process each (`--workers 0`, `OMP_NUM_THREADS=1`), both runs in one script. "
        "The batch solves every fixed-TOF point of a task at once (`shaping.solvers.batch_nlp`: a primal-dual "
        "interior-point method with IPOPT's filter line search, the Newton system condensed onto the free "
        "coefficients, exact derivatives of the model's own `control` through a compiled node function); IPOPT "
        "finishes the unconverged points within 1.05 x a_max. Differences: where both are feasible.", "",
        table, "",
        f"Rows by start in the batch run: {starts}. IPOPT-feasible points the batch run lost: {lost_text}.", "",
    ])
    if w2 is not None:
        body += ("\n\n" f"The batch on 2 workers (`--workers 2`, a local Dask cluster): {w2:.1f} s whole process, "
                 f"{n / w2:.1f} points/s, {wb / w2:.2f} x one worker; {int(b2.success.sum())} feasible "
                 f"({'the same points' if (b2.success == b.success).all() else 'other points than one worker'}).")
    print(body)
    if not args.no_write:
        update_section("batch-solver" if args.method == "bezier" else "batch-solver-fourier", body)


if __name__ == "__main__":
    main()
