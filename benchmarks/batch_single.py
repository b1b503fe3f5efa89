"""One time-free Earth-Mars solve in process: the batched solver (a batch of one, numpy's arrays and
the JAX-compiled iterations) beside IPOPT.

The earth-mars scenario (Fan et al. 2020, Table 1: Bezier 12/12/8 on 90 nodes, 1.5e-4 m/s^2,
T free in 500-1500 d) from the papers' guess, the problem, graphs and compiled kernels built
before timing (the JAX program's compile time is reported beside): ``solve_batch([problem])``
with each backend and IPOPT's single start (``ShapingProblem.run``, the first start of
``ShapingProblem.solve``), each the median of ``--repeats`` runs, alternating.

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
    solve_batch([p]), p.run(p.x_paper, None)  # builds and compiles the numpy path and IPOPT's graphs
    t0 = time.perf_counter()
    solve_batch([p], backend="jax")
    compile_s = time.perf_counter() - t0
    times = {"numpy": [], "jax": [], "ipopt": []}
    out = {}
    for _ in range(args.repeats):
        for backend in ("numpy", "jax"):
            t0 = time.perf_counter()
            out[backend] = solve_batch([p], backend=backend)[0]
            times[backend].append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        x, stats, _ = p.run(p.x_paper, None)
        times["ipopt"].append(time.perf_counter() - t0)
    ev = p.evaluate(x)
    med = {k: 1e3 * float(np.median(v)) for k, v in times.items()}
    rows = [[f"batch, {name} (`solve_batch([problem], backend=\"{b}\")`)", f"{med[b]:.1f}", f"{out[b].nit}",
             f"{out[b].delta_v:.3f}", f"{out[b].tof / 86400.0:.2f}", out[b].ipopt_status]
            for b, name in (("numpy", "numpy's arrays"), ("jax", "compiled by JAX"))]
    rows.append(["IPOPT (`ShapingProblem.run`, one start)", f"{med['ipopt']:.1f}", f"{stats['iter_count']}",
                 f"{ev['delta_v']:.3f}", f"{ev['tof_days']:.2f}", stats["return_status"]])
    body = "\n".join([
        "## One time-free Earth-Mars solve: the batch of one beside IPOPT", "",
        f"`python benchmarks/batch_single.py`: the earth-mars scenario (Fan et al. 2020 Table 1, Bezier 12/12/8 on "
        f"90 nodes, T free) from the papers' guess in one process, graphs and kernels built, medians of "
        f"{args.repeats} runs, the three alternating. The JAX program compiles once per process, shape model, "
        f"model of motion and kind of time: {compile_s:.1f} s here, before the timed runs.", "",
        markdown_table(["solver", "time [ms]", "iterations", "delta-V [m/s]", "TOF [d]", "status"], rows),
    ])
    print(body)
    if not args.no_write:
        update_section("batch-single", body)


if __name__ == "__main__":
    main()
