"""Sweep throughput and the launch-window check: `shaping.sweep.run` on one Earth-Mars grid,
one solve per point (no batching, no continuation, no screen) against the default runner
(batched tasks, continuation along the TOF axis, the iteration screen) on 1 and 2 Dask workers;
then a Fourier sub-window around the earth-mars-ffs scenario (Taheri 2014, Table 4.2) whose best
point is compared with the scenario solved at the same date and TOF. Writes the `sweep` section
of docs/benchmarks.md. The default runner also runs on 1 and 2 workers over a longer stretch of
the same window (592 points), where the cluster's start-up weighs less; `--full-window` adds the
whole configs/sweeps/earth-mars-window.toml grid with the Bezier shape (9,240 points, once per
worker count, about 20 minutes) and writes the `sweep-window` section.

Times are whole `run()` calls (cluster start-up, graph builds and every point, failed ones
included), medians of --repeats runs. The default runner runs three ways: on CasADi's MX virtual
machine (graph cache off), on the compiled graph cached in a fresh folder before the timed runs,
and from an empty cache (the compile runs in the background beside the sweep); their rows must be
the same.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
import tomllib
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _report import markdown_table, median, update_section  # noqa: E402

from shaping import load_scenario, sweep  # noqa: E402
from shaping.solvers import graph_cache, nlp_graph

TIMING = ["solve_time_s", "wall_time_s"]


def comparable(df):
    return df.drop(columns=TIMING).reset_index(drop=True)

GRID = """
name = "bench-earth-mars"
scenario = "earth-mars-ffs"
[sweep]
departure = {start = "2027-06-01", stop = "2028-10-01", step_days = 50}
tof_days = {start = 600, stop = 1300, step = 100}
n_rev = [1, 2]
methods = ["bezier"]
"""

# The earth-mars-window grid (2015-01-01 + k x 50 days, TOF by 50 days) around the scenario's
# 2028-02-22 / 950 days, the dissertation's N_rev 1-4, the scenario's own Fourier shape.
WINDOW = """
name = "bench-earth-mars-window"
scenario = "earth-mars-ffs"
[sweep]
departure = {start = "2027-09-25 TDB", stop = "2028-07-21 TDB", step_days = 50}
tof_days = {start = 800, stop = 1100, step = 50}
n_rev = [1, 2, 3, 4]
methods = ["fourier"]
"""

# A longer stretch of the same window (2026-2030, the same axes and shape): the cluster's start-up
# (about 1.4 s of a run here, the workers' imports and graph loads) is a smaller share of it, as in
# a real window of thousands of points
LARGE = GRID.replace('"2027-06-01", stop = "2028-10-01"', '"2026-01-01", stop = "2030-12-31"').replace(
    "bench-earth-mars", "bench-earth-mars-large")
LARGE_WORKERS = (1, 2)

# The whole configs/sweeps/earth-mars-window.toml grid with the scenario's Bezier shape (--full-window)
WINDOW_FILE = Path(__file__).resolve().parents[1] / "configs" / "sweeps" / "earth-mars-window.toml"

# IPOPT's own MUMPS settings (its defaults; the sweep turns both scalings off: sweep.SWEEP_IPOPT)
MUMPS_OWN = {"mumps_scaling": 77, "mumps_permuting_scaling": 7}

# (label, sweep changes, workers, graphs): "vm" runs CasADi's MX virtual machine (graph cache off),
# "cached" loads the compiled graph from a cache folder where it was compiled before the timed
# runs, "first" starts each run on an empty cache folder (the default on a new machine: the
# compile runs in the background while the sweep does, and the tasks switch when it is ready)
ARMS = [
    ("one solve per point (papers' guess, no screen, 1 point per task)",
     {"points_per_task": 1, "continuation": False, "screen_iter": 0}, 1, "vm"),
    ("batched, continuation, no screen", {"screen_iter": 0}, 1, "vm"),
    ("batched, continuation, screen", {}, 1, "vm"),
    ("batched, continuation, screen", {}, 2, "vm"),
    ("default: batched, continuation, screen, compiled graph cached", {}, 1, "cached"),
    ("default: batched, continuation, screen, compiled graph cached", {}, 2, "cached"),
    ("the same in this process (`workers=0`: no Dask)", {}, 0, "cached"),
    ("default on an empty cache (compiled in the background meanwhile)", {}, 2, "first"),
    ("the default with MUMPS' own scalings (`[sweep.ipopt]`: IPOPT's defaults)", {"ipopt": MUMPS_OWN}, 1, "cached"),
]
GRAPHS = {"vm": "MX virtual machine", "cached": "compiled, cached", "first": "compiled during the run"}


def config(text: str, **changes) -> sweep.SweepConfig:
    data = tomllib.loads(text)
    data["sweep"].update(changes)
    return sweep.parse_sweep(data, source="benchmark")


def bezier_window() -> sweep.SweepConfig:
    """configs/sweeps/earth-mars-window.toml with the scenario's Bezier shape instead of Fourier."""
    data = tomllib.loads(WINDOW_FILE.read_text(encoding="utf-8"))
    data["name"] = "bench-earth-mars-window-bezier"
    data["sweep"]["methods"] = ["bezier"]
    return sweep.parse_sweep(data, source="benchmark")


def full_window(work: Path) -> str:
    """The whole Bezier window once on 2 and once on 1 worker (compiled graph cached): the
    `sweep-window` section's body."""
    graphs("cached", work)
    cfg = bezier_window()
    rows, rates = [], {}
    for workers in (2, 1):
        wall, df = timed_run(cfg, workers)
        rates[workers] = cfg.n_points / wall
        b = sweep.best(df).iloc[0]
        rows.append([str(workers), str(cfg.n_points), f"{wall:.1f}", f"{rates[workers]:.1f}",
                     f"{rates[workers] / workers:.1f}", f"{int(df['success'].sum())}",
                     f"{int(df['iterations'].sum())}",
                     f"{df.loc[df['success'], 'wall_time_s'].sum() / df['wall_time_s'].sum():.0%}",
                     f"{b['delta_v_km_s']:.4f} ({b['departure_date']}, {b['tof_days']:.0f} d, "
                     f"N_rev {int(b['n_rev'])})"])
        print(" | ".join(rows[-1]), flush=True)
    return "\n".join([
        "## Sweeps: the whole Earth-Mars window with the Bezier shape",
        "",
        "`python benchmarks/sweep_throughput.py --full-window` (one run each, 2 workers first): "
        "`configs/sweeps/earth-mars-window.toml` (2015-2030 every 50 days x TOF 500-1500 days every 50 x "
        f"N_rev 1-4, {cfg.n_points} points) with the earth-mars-ffs scenario's Bezier shape (12/12/8, 40 nodes) "
        "instead of its Fourier one; `shaping.sweep.run` with the compiled graph cached, no plots. "
        f"Two workers against one: {rates[2] / rates[1]:.2f}x. `feasible share of time`: the points' summed wall "
        "time spent on the feasible ones (the rest is the infeasible points' screen).",
        "",
        markdown_table(["workers", "points", "wall [s]", "points/s", "points/s per worker", "feasible",
                        "IPOPT iterations", "feasible share of time", "best dV [km/s]"], rows),
    ])


def timed_run(cfg: sweep.SweepConfig, workers: int) -> tuple[float, object]:
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        out = sweep.run(cfg, Path(d) / "s", workers=workers, progress=False, plots=False)
        wall = time.perf_counter() - t0
        return wall, sweep.load(out)


def graphs(kind: str, work: Path) -> None:
    """Set this process's graph cache for an arm (the workers inherit it): the cached arms share
    ``work/cached``, each run of the "first" arm starts on an empty ``work/first``."""
    os.environ.pop(graph_cache.ENV_MODE, None)
    if kind == "vm":
        os.environ[graph_cache.ENV_MODE] = "off"
        return
    if kind == "first":
        shutil.rmtree(work / "first", ignore_errors=True)
        nlp_graph.GRAPHS.clear()  # and this process's graphs, as in a new process
    os.environ[graph_cache.ENV_DIR] = str(work / kind)


def wait_for_compiles(cache: Path, timeout: float = 600.0) -> float:
    """Wait until no compile lock is left in ``cache``; returns the seconds waited."""
    t0 = time.perf_counter()
    while any(cache.rglob("*.lock")) and time.perf_counter() - t0 < timeout:
        time.sleep(0.5)
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-write", action="store_true")
    ap.add_argument("--full-window", action="store_true",
                    help="also sweep the whole Bezier Earth-Mars window once on 2 and 1 workers (about 20 min)")
    args = ap.parse_args(argv)

    work = Path(tempfile.mkdtemp(prefix="sweep-bench-"))
    graphs("cached", work)  # the cached arms' library, compiled once before the timed runs
    sweep.schedule_compiles(config(GRID))
    compile_note = f"{wait_for_compiles(work / 'cached'):.0f} s"
    # the arms alternate within each repeat, so a drift of the machine's speed shows in every arm
    walls: dict[int, list[float]] = {i: [] for i in range(len(ARMS))}
    last: dict[int, object] = {}
    large_walls: dict[int, list[float]] = {w: [] for w in LARGE_WORKERS}
    large_last: dict[int, object] = {}
    for _ in range(args.repeats):
        for i, (_label, changes, workers, kind) in enumerate(ARMS):
            graphs(kind, work)
            wall, last[i] = timed_run(config(GRID, **changes), workers)
            walls[i].append(wall)
            if kind == "first":
                wait_for_compiles(work / "first")
        graphs("cached", work)
        for workers in LARGE_WORKERS:
            wall, large_last[workers] = timed_run(config(LARGE), workers)
            large_walls[workers].append(wall)
    rows, base_rate, one_worker, reference = [], None, {}, None
    for i, (label, changes, workers, kind) in enumerate(ARMS):
        df, n_points = last[i], config(GRID).n_points
        rate = n_points / median(walls[i])
        base_rate = base_rate or rate
        if workers == 1 and not changes:
            one_worker[kind] = rate
        scale = f"{rate / one_worker[kind]:.2f}x" if workers > 1 and kind in one_worker else ""
        same = ""
        if not changes:  # the default runner's rows against its first (virtual machine) row
            reference = df if reference is None else reference
            same = "yes" if comparable(df).equals(comparable(reference)) else "NO"
        rows.append([label, GRAPHS[kind], str(workers), str(n_points), f"{median(walls[i]):.1f}",
                     " / ".join(f"{w:.1f}" for w in walls[i]), f"{rate:.1f}", f"{rate / max(workers, 1):.1f}",
                     f"{rate / base_rate:.2f}x", scale, f"{int(df['success'].sum())}",
                     f"{df.loc[df['success'], 'delta_v_km_s'].min():.4f}", same])
        print(" | ".join(rows[-1]), flush=True)
    n_large, large_rows = config(LARGE).n_points, []
    one = n_large / median(large_walls[LARGE_WORKERS[0]])
    for workers in LARGE_WORKERS:
        df, rate = large_last[workers], n_large / median(large_walls[workers])
        large_rows.append([str(workers), str(n_large), f"{median(large_walls[workers]):.1f}",
                           " / ".join(f"{w:.1f}" for w in large_walls[workers]), f"{rate:.1f}", f"{rate / workers:.1f}",
                           f"{rate / one:.2f}x", f"{int(df['success'].sum())}",
                           "yes" if comparable(df).equals(comparable(large_last[LARGE_WORKERS[0]])) else "NO"])
        print(" | ".join(large_rows[-1]), flush=True)
    own = next(i for i, arm in enumerate(ARMS) if arm[1].get("ipopt") == MUMPS_OWN)
    scalings = median(walls[own]) / median(walls[next(i for i, arm in enumerate(ARMS) if arm[1:] == ({}, 1, "cached"))])

    # the window check (Fig. 4.1 structure: best point vs the scenario at the same date and TOF)
    graphs("vm", work)  # a results check: no compile of its Fourier graph beside it
    window_rows = []
    scen = load_scenario("earth-mars-ffs")
    for solves, changes in [("the sweep's", {}), ("MUMPS' own scalings", {"ipopt": MUMPS_OWN})]:
        cfg = config(WINDOW, **changes)
        wall, df = timed_run(cfg, 2)
        b = sweep.best(df).iloc[0]
        sc = scen.with_transfer(departure_jd=float(b["departure_jd"]), tof_days=(b["tof_days"], b["tof_days"]),
                              n_rev=int(b["n_rev_set"]))
        ref = sc.problem("fourier").solve()
        diff = b["delta_v_km_s"] / (ref.delta_v / 1e3) - 1.0
        at_scenario = df[(abs(df["departure_jd"] - scen.transfer.departure_jd) < 1e-6)
                         & (df["tof_min_days"] == scen.transfer.tof_days[0]) & df["success"]]
        window_rows.append([f"{cfg.n_points} points ({len(cfg.departures_jd)} dates x {len(cfg.tofs_days)} TOFs x "
                            "N_rev 1-4)", solves, f"{wall:.1f}", f"{int(df['success'].sum())}",
                            f"{b['delta_v_km_s']:.4f} ({b['departure_date']}, {b['tof_days']:.0f} d, "
                            f"N_rev {int(b['n_rev'])})", f"{ref.delta_v / 1e3:.4f}", f"{100 * diff:+.2f}%",
                            f"{at_scenario['delta_v_km_s'].min():.4f}" if len(at_scenario) else "n/a"])
        print(window_rows[-1], flush=True)

    body = "\n".join([
        "## Sweeps: throughput and the Earth-Mars launch window",
        "",
        "`python benchmarks/sweep_throughput.py` (median of "
        f"{args.repeats} runs of `shaping.sweep.run` on the same grid: an Earth-Mars window of the earth-mars-ffs "
        "scenario with its Bezier shape (12/12/8, 40 nodes, a_max 1.5e-4 m/s^2), departures 2027-06-01 to "
        "2028-10-01 every 50 days x TOF 600-1300 days every 100 x N_rev 1-2; wall time of the whole call: "
        "Dask cluster start-up, graph builds, every point including the infeasible ones; the arms alternate within "
        "each repeat). `screen`: each start "
        "runs 60 IPOPT iterations and goes on only within 2 x a_max (`screen_iter`, `screen_ratio`; "
        "docs/conventions.md, \"Sweeps\"). `graphs`: the NLP evaluated by CasADi's MX virtual "
        "machine (graph cache off), or its compiled library (`shaping.solvers.graph_cache`: the sweep compiles "
        "it in the "
        f"background when none is cached; compiled once before the cached rows, in {compile_note}), or an empty cache "
        "at the start of each run (the compile runs beside the sweep and the tasks switch when it is ready). "
        "`same rows`: every stored column but the timings equals the first default-runner row's. "
        "The sweep's solves run MUMPS without its scalings (`sweep.SWEEP_IPOPT`); the last row turns them back on "
        f"(IPOPT's defaults, as the single solves): {scalings:.2f}x the default's wall time "
        "on one worker. Its rows differ from the default's where IPOPT's path moves by rounding.",
        "",
        markdown_table(["runner", "graphs", "workers", "points", "median wall [s]", "runs [s]", "points/s",
                        "points/s per worker", "vs one solve per point", "vs 1 worker", "feasible", "best dV [km/s]",
                        "same rows"], rows),
        "",
        f"The default runner (compiled graph cached) on a longer stretch of the same window, {n_large} points: "
        "departures 2026-01-01 to 2030-12-31 every 50 days, the same TOFs, N_rev and shape; the cluster's start-up "
        "is a smaller share of the run. The 1- and 2-worker runs alternate in each repeat, after the rows above. "
        "`same rows`: the 2-worker rows equal the 1-worker rows.",
        "",
        markdown_table(["workers", "points", "median wall [s]", "runs [s]", "points/s", "points/s per worker",
                        "vs 1 worker", "feasible", "same rows"], large_rows),
        "",
        "The launch-window check (Taheri 2014 Fig. 4.1 structure): a sub-window of `configs/sweeps/earth-mars-window."
        "toml` (its 50-day grid, N_rev 1-4, the scenario's Fourier shape) on 2 workers, on the virtual machine; "
        "its best point against the "
        "earth-mars-ffs scenario solved at the same date, TOF and N_rev by `shaping solve` settings, and the sweep's "
        "value at the scenario's own point (2028-02-22, 950 days; Table 4.2: 5.7294 km/s).",
        "",
        markdown_table(["grid", "solves", "wall [s]", "feasible", "best point of the window [km/s]",
                        "scenario at that point [km/s]", "diff", "sweep at 2028-02-22 / 950 d [km/s]"], window_rows),
    ])
    window_body = full_window(work) if args.full_window else None
    shutil.rmtree(work, ignore_errors=True)
    if not args.no_write:
        update_section("sweep", body)
        if window_body:
            update_section("sweep-window", window_body)
    print(body)
    if window_body:
        print(window_body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
