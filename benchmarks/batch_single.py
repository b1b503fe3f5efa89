"""One time-free Earth-Mars solve in process: the batched solver (a batch of one) beside IPOPT.

The earth-mars scenario (Fan et al. 2020, Table 1: Bezier 12/12/8 on 90 nodes, 1.5e-4 m/s^2,
T free in 500-1500 d) from the papers' guess, the problem, graphs and compiled kernels built
before timing: ``solve_batch([problem])`` and IPOPT's single start (``ShapingProblem.run``, the
first start of ``ShapingProblem.solve``), each the median of ``--repeats`` runs, alternating.

    python benchmarks/batch_single.py [--repeats 21] [--no-write]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _report import markdown_table, update_section  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=21)
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args()
    from shaping import load_scenario
    from shaping.solvers.batch_nlp import solve_batch

    p = load_scenario("earth-mars").problem()
    got, (x, stats, _) = solve_batch([p])[0], p.run(p.x_paper, None)  # builds and compiles
    tb, ti = [], []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        got = solve_batch([p])[0]
        tb.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        x, stats, _ = p.run(p.x_paper, None)
        ti.append(time.perf_counter() - t0)
    ev = p.evaluate(x)
    rows = [["batch (`solve_batch([problem])`)", f"{1e3 * float(np.median(tb)):.1f}", f"{got.nit}",
             f"{got.delta_v:.3f}", f"{got.tof / 86400.0:.2f}", got.ipopt_status],
            ["IPOPT (`ShapingProblem.run`, one start)", f"{1e3 * float(np.median(ti)):.1f}", f"{stats['iter_count']}",
             f"{ev['delta_v']:.3f}", f"{ev['tof_days']:.2f}", stats["return_status"]]]
    body = "\n".join([
        "## One time-free Earth-Mars solve: the batch of one beside IPOPT", "",
        f"`python benchmarks/batch_single.py`: the earth-mars scenario (Fan et al. 2020 Table 1, Bezier 12/12/8 on "
        f"90 nodes, T free) from the papers' guess in one process, graphs and kernels built, medians of "
        f"{args.repeats} alternating runs.", "",
        markdown_table(["solver", "time [ms]", "iterations", "delta-V [m/s]", "TOF [d]", "status"], rows),
    ])
    print(body)
    if not args.no_write:
        update_section("batch-single", body)


if __name__ == "__main__":
    main()
