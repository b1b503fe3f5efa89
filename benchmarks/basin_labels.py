"""The basin prior's training labels (the multistart oracle's rows) by the batched solver beside
IPOPT, in one run.

Runs :func:`agents.basin.oracle_rows` on the first ``--n`` training problems (seeds 0..n-1 of
the v2 task distribution, x the 16 starts of ``ORACLE_STARTS``) with ``solver="solve"``
(each start by IPOPT with the 60-iteration screen: the labels as they were made before the
batch) and, before and after it, with ``solver="batch"`` (every start of a task at once by
``shaping.solvers.batch_nlp`` with the time of flight free, IPOPT for the starts it leaves
unconverged within 1.02 x a_max), each a whole process on one core (``OMP_NUM_THREADS=1``,
``workers=0``; the batch's time the mean of its two runs, so that a drift of the host's
speed over the IPOPT arm's half hour cancels), and compares the labels: the oracle-solvable
share (a problem with at least one feasible start), the feasible starts, the starts IPOPT
solves that the batch run does not, and the best delta-V of each problem.

    python benchmarks/basin_labels.py [--n 500] [--no-write]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _report import markdown_table, update_section  # noqa: E402

CODE = ("import sys; from agents.basin import oracle_rows, sample_transfers; "
        "oracle_rows(sample_transfers(int(sys.argv[1]), 0), out=sys.argv[2], workers=0, progress=False, "
        "solver=sys.argv[3])")


def run(n: int, out: Path, solver: str):
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", CODE, str(n), str(out), solver], check=True, env=env)
    wall = time.perf_counter() - t0
    from shaping.sweep import load

    df = load(out)
    k = 16
    return wall, df.assign(transfer=df["point_id"] // k, start_index=df["point_id"] % k).set_index("point_id")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=500)
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args()
    from agents.basin import ORACLE_TASK, label_arrays

    with tempfile.TemporaryDirectory() as tmp:  # batch, IPOPT, batch: a drift of the host's speed cancels
        wb1, b = run(args.n, Path(tmp) / "batch-1", "batch")
        wi, i = run(args.n, Path(tmp) / "ipopt", "solve")
        wb2, b2 = run(args.n, Path(tmp) / "batch-2", "batch")
    cols = ["success", "delta_v_km_s", "iterations"]
    same = b[cols].fillna(-1.0).equals(b2[cols].fillna(-1.0))
    wb = 0.5 * (wb1 + wb2)
    li, lb = label_arrays(i.reset_index(), args.n), label_arrays(b.reset_index(), args.n)
    si, sb = float(np.mean(li["solvable"])), float(np.mean(lb["solvable"]))
    lost = i.index[i.success & ~b.success]
    gained = i.index[~i.success & b.success]
    both = i.success & b.success
    rel = ((b.delta_v_km_s[both] - i.delta_v_km_s[both]) / i.delta_v_km_s[both])
    best_i = i[i.success].groupby("transfer").delta_v_km_s.min()
    best_b = b[b.success].groupby("transfer").delta_v_km_s.min()
    common = best_i.index.intersection(best_b.index)
    best_rel = (best_b[common] - best_i[common]) / best_i[common]
    n_rows = len(i)
    rows = [["IPOPT (`solver=\"solve\"`)", f"{n_rows}", f"{int(i.success.sum())}", f"{100 * si:.1f}", f"{wi:.1f}",
             f"{int(i.iterations.sum())}", "", ""],
            ["batch (`solver=\"batch\"`)", f"{n_rows}", f"{int(b.success.sum())}", f"{100 * sb:.1f}", f"{wb:.1f}",
             f"{int(b.iterations.sum())}", f"{len(lost)} / {len(gained)}", f"{wi / wb:.1f}"]]
    table = markdown_table(["labels by", "starts", "feasible starts", "oracle-solvable [%]", "whole process [s]",
                            "iterations", "IPOPT-feasible lost / gained", "speed-up"], rows)
    body = "\n".join([
        "## The basin labels by the batched solver (time free) beside IPOPT", "",
        f"`python benchmarks/basin_labels.py --n {args.n}`: `agents.basin.oracle_rows` on training problems "
        f"0..{args.n - 1} x the 16 oracle starts, each arm a whole process on one core, both in one run. "
        f"The batch solves every start of a task ({ORACLE_TASK} problems x 16 starts) at once with the time of "
        "flight free (`shaping.solvers.batch_nlp`), IPOPT the starts it leaves unconverged within 1.02 x a_max. "
        f"The batch arm runs before and after IPOPT's ({wb1:.1f} s and {wb2:.1f} s, "
        f"{'the same rows' if same else 'rows that differ'}); its time is their mean.", "",
        table, "",
        f"Where both solve a start: median delta-V difference {100 * float(np.median(rel)):.2e} %, "
        f"{int((rel.abs() > 1e-4).sum())} of {int(both.sum())} starts differ by more than 0.01 % "
        f"(another local optimum: {int((rel < -1e-4).sum())} lower, {int((rel > 1e-4).sum())} higher). "
        f"The best start of a problem (the label the prior learns), on the {len(common)} problems both solve: "
        f"equal to 0.01 % on {int((best_rel.abs() <= 1e-4).sum())}, lower by the batch on "
        f"{int((best_rel < -1e-4).sum())}, higher on {int((best_rel > 1e-4).sum())} "
        f"(median {100 * float(np.median(best_rel)):.2e} %).",
    ])
    print(body)
    if not args.no_write:
        update_section("basin-labels", body)


if __name__ == "__main__":
    main()
