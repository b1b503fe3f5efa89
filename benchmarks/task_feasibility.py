"""How solvable the environments' default task distribution is: held-out problems (seeds from
10^9) solved by the revolution search (`shaping.strategies.revolutions.search`, Bezier 12/12/8 on 90 nodes,
500 iterations per start), with the distribution's time-of-flight window (0.8-1.6 x T_APP of
eq. (17) of Fan et al., which ignores the plane change) and, as an experiment, the same window
with T_APP from the Edelbaum delta-V including the inclination. Writes the `task-feasibility`
section of docs/benchmarks.md.

    python benchmarks/task_feasibility.py [--n 100] [--workers 2]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import replace
from multiprocessing import Pool
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _report import markdown_table, update_section  # noqa: E402

HELD_OUT = 10**9
WINDOWS = ("T_APP (Hohmann, eq. (17))", "T_APP from Edelbaum with the plane change")


def job(args):
    from envs import TaskDistribution
    from envs.tasks import tof_reference_days
    from shaping import SolverOptions, build_shape
    from shaping.core.constants import DAY
    from shaping.models import HELIOCENTRIC as _U
    from shaping.shapes.boundary import edelbaum_delta_v
    from shaping.strategies.revolutions import search

    k, window = args
    tr = TaskDistribution.from_dict(None, 0).sample(np.random.default_rng(HELD_OUT + k))
    if window == 1:
        t = float(tof_reference_days("edelbaum", tr.arrival.a, tr.arrival.inc, tr.max_accel))
        tr = replace(tr, tof_days=(0.8 * t, 1.6 * t))
    budget = tr.max_accel * tr.tof_days[1] * DAY / 1e3  # km/s that a_max x T_max can give
    need = edelbaum_delta_v(1.0, tr.arrival.a, tr.arrival.inc) * _U.V / 1e3  # km/s
    t0 = time.perf_counter()
    r = search(tr, build_shape("bezier", (12, 12, 8), 90), SolverOptions(n_app=300, max_iter=500))
    return window, bool(r.success), time.perf_counter() - t0, need > budget


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    with Pool(args.workers) as pool:
        res = pool.map(job, [(k, w) for w in range(len(WINDOWS)) for k in range(args.n)])
    rows = []
    for w, label in enumerate(WINDOWS):
        rr = [r for r in res if r[0] == w]
        ok = sum(r[1] for r in rr)
        rows.append([label, f"{ok}/{len(rr)} ({100 * ok / len(rr):.0f} %)", f"{sum(r[3] for r in rr)}",
                     f"{np.median([r[2] for r in rr]):.1f}"])
        print(rows[-1], flush=True)
    body = ("## Task distribution: how many problems are solvable\n\n"
            f"`python benchmarks/task_feasibility.py --n {args.n}` (the default task distribution of the environments, "
            f"held-out seeds {HELD_OUT}+, each problem solved by the revolution search: Bezier 12/12/8 on 90 nodes, "
            "500 iterations per start, fallback starts; `over budget`: problems whose Edelbaum delta-V with the "
            "plane change exceeds a_max x TOF_max, unsolvable by any method). This is the v0/v1 distribution "
            "(a_max 5e-5-3.2e-4); the v2 distribution and the 16-start oracle's solvable share are in the "
            "\"Basin prior\" section and docs/rl.md.\n\n"
            + markdown_table(["TOF window", "solved by the revolution search", "over budget", "median time [s]"],
                             rows))
    if not args.no_write:
        print(f"wrote {update_section('task-feasibility', body)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
