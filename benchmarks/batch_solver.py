"""The batched interior-point solver beside IPOPT on the Bezier Earth-Mars window.

Runs ``shaping sweep`` as a user would, whole process, one core each (``--workers 0``,
``OMP_NUM_THREADS=1``): the window of ``configs/sweeps/earth-mars-window.toml`` with the
scenario's Bezier shape (12/12/8 on 40 nodes), once with ``solver = "batch"`` (the default),
once with ``solver = "ipopt"``, then the batch once more on 2 workers; compares the stored rows
point by point: IPOPT's feasible points the batch loses (each listed), the median and largest
delta-V difference where both are feasible, the best point of the window, and the points per
second of each.

    python benchmarks/batch_solver.py [--departures N] [--repeats R] [--no-write]
    python benchmarks/batch_solver.py --method fourier     # the sweep file's own Fourier 6/6/4

``--departures N`` keeps the window's first N departure dates (a quicker check). The batch
runs ``--repeats`` times (default 3) on one worker and on two, alternating, and the tables give
the medians; IPOPT runs once. Every batch-feasible point is then flown forward from the
departure with its shaped thrust (:func:`shaping.solvers.nlp_outcome.flight`) and checked on the
dense grid as IPOPT's points are. With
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
DENSE = 2001  # shaping.solvers.nlp_outcome.DENSE_POINTS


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


def flights(path: Path, rows: pd.DataFrame) -> tuple[float, float, int]:
    """The largest position (km) and velocity (m/s) miss of the feasible ``rows`` flown forward
    from the departure with their shaped thrust, and how many were flown."""
    from shaping.solvers.nlp import ShapingProblem
    from shaping.solvers.nlp_outcome import flight
    from shaping.sweep.files import load_sweep
    from shaping.sweep.grid import _model, columns, point_transfer

    cfg = load_sweep(path)
    cols, n_t = columns(cfg), len(cfg.tofs_days)
    models: dict = {}
    dr, dv, n = 0.0, 0.0, 0
    for pid, row in rows[rows.success].iterrows():
        col = cols[pid // n_t]
        shape, opts = _model(cfg, col.method, models)
        p = ShapingProblem(point_transfer(cfg, col, cfg.tofs_days[pid - col.first_id]), shape, opts)
        v = flight(p, np.asarray(row.x, dtype=float))
        dr, dv, n = max(dr, v.position_error_km), max(dv, v.velocity_error_m_s), n + 1
    return dr, dv, n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--departures", type=int, default=None)
    ap.add_argument("--method", choices=("bezier", "fourier"), default="bezier")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        batch_file = sweep_file(tmp, "batch", args.departures, args.method)
        wi, i = run(sweep_file(tmp, "ipopt", args.departures, args.method), tmp / "ipopt")
        one, two, b, b2 = [], [], None, None
        for k in range(args.repeats):
            w, rows = run(batch_file, tmp / f"batch-{k}")
            one.append(w)
            b = rows if b is None else b
            if args.method == "bezier":
                w, rows = run(batch_file, tmp / f"batch-2w-{k}", workers=2)
                two.append(w)
                b2 = rows if b2 is None else b2
        fr, fv, n_flown = flights(batch_file, b)
    wb = float(np.median(one))
    w2 = float(np.median(two)) if two else None
    tol = 1.0 + 1e-6  # shaping.solvers.status.LIMIT_TOL
    over_b = int((b.success & (b.max_accel_ratio_dense > tol)).sum())
    over_i = int((i.success & (i.max_accel_ratio_dense > tol)).sum())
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
        "finishes the unconverged points within 1.02 x a_max, and the batch leaves unsolved the points whose "
        "guess needs more than 100 x a_max (`guess_ratio`). Differences: where both are feasible. "
        f"The batch's time is the median of {len(one)} runs ({', '.join(f'{w:.1f}' for w in one)} s).", "",
        table, "",
        f"Rows by start in the batch run: {starts}. IPOPT-feasible points the batch run lost: {lost_text}.", "",
        f"Checks of the feasible points: over the limit on the dense grid ({DENSE} points, ratio > 1 + 1e-6): "
        f"batch {over_b}, IPOPT {over_i} (the sweeps bound the thrust at the nodes and run no limit check; the "
        f"largest dense-grid ratio: batch {b.max_accel_ratio_dense[b.success].max():.4f}, IPOPT "
        f"{i.max_accel_ratio_dense[i.success].max():.4f}). Every batch-feasible point flown forward from the "
        f"departure with its shaped thrust (DOP853, `shaping.solvers.nlp_outcome.flight`): {n_flown} flown, "
        f"largest miss {fr:.3g} km and {fv:.3g} m/s.",
    ])
    if w2 is not None:
        body += ("\n\n" "The batch on 2 workers (`--workers 2`, local workers forked from the command): "
                 f"{w2:.1f} s whole process "
                 f"(median of {', '.join(f'{w:.1f}' for w in two)} s), "
                 f"{n / w2:.1f} points/s, {wb / w2:.2f} x one worker; {int(b2.success.sum())} feasible "
                 f"({'the same points' if (b2.success == b.success).all() else 'other points than one worker'}).")
    print(body)
    if not args.no_write:
        update_section("batch-solver" if args.method == "bezier" else "batch-solver-fourier", body)


if __name__ == "__main__":
    main()
