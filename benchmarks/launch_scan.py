"""Launch-window scan: solve a scenario over a grid of departure dates (and optionally times of
flight and revolution counts) and report the best points; with --plot, a delta-V contour like
Taheri (2014) Figures 4.1 and 4.6.

This is how the departure dates of the dissertation scenarios were chosen (the dissertation
gives only launch windows):

    python benchmarks/launch_scan.py earth-mars-ffs --dates 2015-01-01 2030-01-01 15
    python benchmarks/launch_scan.py earth-1989ml --dates 2015-01-01 2030-01-01 15
    python benchmarks/launch_scan.py earth-tempel1 --dates 2015-01-01 2030-01-01 15 --n-rev 0 1 2
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import replace

import numpy as np

from shaping import ShapingProblem, SolverOptions, build_shape, load_scenario
from shaping.ephem.epochs import iso_to_jd, jd_to_iso


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="delta-V over a grid of departure dates")
    ap.add_argument("scenario")
    ap.add_argument("--method")
    ap.add_argument("--dates", nargs=3, metavar=("START", "STOP", "STEP_DAYS"), required=True)
    ap.add_argument("--tof", nargs=3, type=float, metavar=("MIN", "MAX", "STEP"),
                    help="grid of fixed times of flight (days); default the scenario's")
    ap.add_argument("--n-rev", nargs="+", type=int, help="revolution counts to try; default the scenario's")
    ap.add_argument("--max-iter", type=int, default=300)
    ap.add_argument("--top", type=int, default=8)
    ap.add_argument("--plot", help="write a delta-V contour PNG here (needs --tof)")
    args = ap.parse_args(argv)

    sc = load_scenario(args.scenario)
    cfg = sc.shape_config(args.method)
    shape = build_shape(cfg.method, cfg.orders, cfg.nodes)
    opts = SolverOptions(n_app=cfg.n_app, limit_nodes=cfg.limit_nodes, max_iter=args.max_iter)
    jds = np.arange(iso_to_jd(args.dates[0]), iso_to_jd(args.dates[1]), float(args.dates[2]))
    tofs = np.arange(args.tof[0], args.tof[1] + 1e-9, args.tof[2]) if args.tof else [sc.transfer.tof_days[0]]
    nrevs = args.n_rev or [sc.transfer.n_rev]
    grid = np.full((len(nrevs), len(tofs), len(jds)), math.inf)
    found = []
    total = grid.size
    for k, nrev in enumerate(nrevs):
        for i, tof in enumerate(tofs):
            for j, jd in enumerate(jds):
                tr = replace(sc.transfer, departure_jd=float(jd), tof_days=(float(tof), float(tof)), n_rev=nrev)
                r = ShapingProblem(tr, shape, opts).solve()
                if r.success:
                    grid[k, i, j] = r.delta_v / 1e3
                    found.append((r.delta_v / 1e3, float(jd), float(tof), nrev))
                done = (k * len(tofs) + i) * len(jds) + j + 1
                if done % max(1, total // 10) == 0:
                    print(f"  {done}/{total} solved", file=sys.stderr, flush=True)
    found.sort()
    print(f"{sc.name}: {len(found)} of {total} grid points feasible ({cfg.method}, {cfg.nodes} nodes)")
    print(f"{'dV [km/s]':>10s}  {'departure':20s} {'JD':>10s} {'TOF [d]':>8s} {'N_rev':>5s}")
    for dv, jd, tof, nrev in found[: args.top]:
        print(f"{dv:10.4f}  {jd_to_iso(jd):20s} {jd:10.1f} {tof:8.1f} {nrev:5d}")
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        best = np.min(grid, axis=0)
        fig, ax = plt.subplots(figsize=(9, 5))
        cs = ax.contourf(jds - jds[0], tofs, np.where(np.isfinite(best), best, np.nan), levels=20)
        fig.colorbar(cs, label="delta-V [km/s]")
        ax.set_xlabel(f"departure [days after {jd_to_iso(jds[0])[:10]}]")
        ax.set_ylabel("time of flight [days]")
        ax.set_title(f"{sc.name}: delta-V contour")
        fig.savefig(args.plot, dpi=120)
    return 0


if __name__ == "__main__":
    sys.exit(main())
