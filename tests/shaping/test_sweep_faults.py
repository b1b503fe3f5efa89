"""A sweep that loses a worker mid-run, on a Dask cluster (the scheduler re-runs the dead
worker's tasks elsewhere) and on the forked local workers (the pool starts again): every point
is stored exactly once."""

from __future__ import annotations

import os
import signal
import threading
import time

import pytest

from shaping import sweep

from .test_sweep import write

# 200 points: 20 departures x 10 flight times, one column (10 points) per task, so that a kill
# lands while tasks are running and others wait.
GRID = """
name = "kill"
scenario = "earth-mars-ffs"
[sweep]
departure = {start = "2028-01-03", stop = "2028-03-01", step_days = 3}
tof_days = {start = 800, stop = 980, step = 20}
n_rev = [1]
methods = ["bezier"]
points_per_task = 10
max_iter = 150
"""


def _kill_mid_run(cfg, out, victim, **run_kw) -> None:
    """Run the sweep ``cfg`` into ``out`` in a thread, kill the worker ``victim()`` names once
    two tasks are stored, and check that every point is stored exactly once."""
    errors: list[BaseException] = []

    def run():
        try:
            sweep.run(cfg, out, progress=False, plots=False, compile_graphs=False, **run_kw)
        except BaseException as exc:  # noqa: BLE001 (reported by the assertion below)
            errors.append(exc)

    runner = threading.Thread(target=run)
    runner.start()
    deadline = time.time() + 120
    while time.time() < deadline and len(list(out.glob("part-*.parquet"))) < 2:
        time.sleep(0.05)
    before = len(list(out.glob("part-*.parquet")))
    os.kill(victim(), signal.SIGKILL)
    runner.join(300)
    assert not runner.is_alive() and not errors, errors
    assert 2 <= before < len(sweep.tasks(cfg)), "the kill must land mid-run"
    df = sweep.load(out)
    assert sorted(df["point_id"]) == list(range(cfg.n_points))  # every point, each once
    assert df["point_id"].is_unique
    assert (df.loc[~df["success"], "message"].str.len() > 0).all()
    assert df["success"].sum() > 0


def test_a_killed_worker_loses_no_point_and_doubles_none(tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    cfg = sweep.load_sweep(write(tmp_path, GRID))
    assert cfg.n_points == 200 and len(sweep.tasks(cfg)) == 20
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0",
                                  env={"OMP_NUM_THREADS": "1", "SHAPING_GRAPH_CACHE": "off"}) as cluster, \
            distributed.Client(cluster) as client:
        pids = client.run(os.getpid)
        _kill_mid_run(cfg, tmp_path / "killed", lambda: sorted(pids.values())[0], client=client)


def test_a_killed_forked_worker_loses_no_point_and_doubles_none(tmp_path, monkeypatch):
    import multiprocessing

    monkeypatch.setenv("SHAPING_GRAPH_CACHE", "off")
    cfg = sweep.load_sweep(write(tmp_path, GRID))
    _kill_mid_run(cfg, tmp_path / "killed", lambda: sorted(p.pid for p in multiprocessing.active_children())[0],
                  workers=2)


def test_workers_over_the_memory_limit_are_refused_before_the_grid(tmp_path, monkeypatch):
    from shaping.core.resources import ENV_LIMIT, ResourceError

    cfg = sweep.load_sweep(write(tmp_path, GRID))
    monkeypatch.setenv(ENV_LIMIT, "0.01")
    with pytest.raises(ResourceError, match=r"^--workers: 2 workers"):
        sweep.run(cfg, tmp_path / "big", workers=2, progress=False, plots=False)
    assert not list((tmp_path / "big").glob("part-*.parquet"))


def test_the_expected_time_comes_from_points_solved_here(tmp_path):
    cfg = sweep.load_sweep(write(tmp_path, GRID))
    e = sweep.estimate(cfg, cfg.n_points, 2)
    # the batch solves the sampled columns' every time of flight as one task
    assert e["samples"] == sweep.ESTIMATE_SAMPLES * len(cfg.tofs_days) and e["per_point_s"] > 0
    assert e["expected_s"] == pytest.approx(e["per_point_s"] * 100)
    assert 0 < e["memory_bytes"] < 2e9
    assert "expected about" in sweep.estimate_text(cfg, cfg.n_points, 2)
