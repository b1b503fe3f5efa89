"""`shaping sweep`: grid validation, the catalogue reader, Parquet storage that resumes and
survives a kill, the Dask path, plots and the command."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from shaping import ShapeSpec, sweep
from shaping.config import ConfigError
from shaping.ephem.epochs import iso_to_jd, jd_to_iso
from shaping.solvers import graph_cache, nlp_graph
from shaping.solvers import nlp as nlp_module

ROOT = Path(__file__).resolve().parents[2]
CATALOGUE = ROOT / "shaping" / "catalogues" / "neas-sbdb.csv"

# A small Earth-Mars grid around the earth-mars-ffs scenario's date, Bezier (fast, converges);
# one column (3 TOFs) per task so a kill lands between tasks.
SMALL = """
name = "small"
scenario = "earth-mars-ffs"
[sweep]
departure = {start = "2028-01-03", stop = "2028-04-02", step_days = 30}
tof_days = [850, 900, 950]
n_rev = [1]
methods = ["bezier"]
points_per_task = 3
max_iter = 200
"""

TIMING = ["solve_time_s", "wall_time_s"]


def write(tmp_path: Path, text: str, name: str = "sw.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def comparable(df):
    return df.drop(columns=TIMING).reset_index(drop=True)


# ---------------------------------------------------------------------------- validation
@pytest.mark.parametrize("edit, field", [
    (("tof_days = [850, 900, 950]", "tof_days = []"), "sweep.tof_days"),
    (('step_days = 30}', 'step_days = -30}'), "sweep.departure.step_days"),
    (('stop = "2028-04-02"', 'stop = "2027-04-02"'), "sweep.departure"),
    (('n_rev = [1]', 'n_rev = [1, -2]'), "sweep.n_rev[1]"),
    (('methods = ["bezier"]', 'methods = ["spline"]'), "sweep.methods[0]"),
    (('n_rev = [1]', 'n_rev = [1]\ntargets = ["vulcan"]'), "sweep.targets[0]"),
    (('n_rev = [1]', 'n_rev = [1]\nmax_accel_m_s2 = [-1e-4]'), "sweep.max_accel_m_s2[0]"),
    (('max_iter = 200', 'max_iter = 200\nstride = 2'), "sweep.stride"),
    (('scenario = "earth-mars-ffs"', 'scenario = "nowhere"'), "scenario"),
    (('tof_days = [850, 900, 950]', 'tof_days = [850, 850]'), "sweep.tof_days"),
    (('max_iter = 200', 'max_iter = 200\nipopt = 3'), "sweep.ipopt"),
    (('max_iter = 200', 'max_iter = 200\nipopt = {mumps_scaling = true}'), "sweep.ipopt.mumps_scaling"),
    (('max_iter = 200', 'max_iter = 200\nipopt = {no_such_option = 1}'), "sweep.ipopt"),
    (('max_iter = 200', 'max_iter = 200\nipopt = {mu_strategy = "sideways"}'), "sweep.ipopt"),
])
def test_bad_sweep_files_name_the_field(tmp_path, edit, field):
    text = SMALL.replace(*edit)
    assert text != SMALL
    with pytest.raises(ConfigError) as exc:
        sweep.load_sweep(write(tmp_path, text))
    assert str(exc.value).startswith(field), str(exc.value)


def test_grid_counts_and_tasks():
    cfg = sweep.parse_sweep(__import__("tomllib").loads(SMALL))
    assert cfg.n_points == 4 * 3
    assert [len(t) for t in sweep.tasks(cfg)] == [1, 1, 1, 1]
    ids = [c.first_id for t in sweep.tasks(cfg) for c in t]
    assert ids == [0, 3, 6, 9]


def test_sweep_solves_use_the_sweep_ipopt_options_and_the_file_can_change_them():
    tomllib = __import__("tomllib")
    cfg = sweep.parse_sweep(tomllib.loads(SMALL))
    assert sweep.point_options(cfg, "bezier", cfg.max_iter).ipopt == sweep.SWEEP_IPOPT
    own = sweep.parse_sweep(tomllib.loads(SMALL + "ipopt = {mumps_scaling = 77, mumps_permuting_scaling = 7}\n"))
    assert sweep.point_options(own, "bezier", own.max_iter).ipopt == {"mumps_scaling": 77, "mumps_permuting_scaling": 7}
    # other solver settings give other rows: a resume must not mix them
    assert own.fingerprint() != cfg.fingerprint()


def test_catalogue_reads_the_sbdb_layout():
    bodies = sweep.read_catalogue(CATALOGUE)
    assert len(bodies) == 60
    eros = bodies[0]
    # JPL SBDB, 433 Eros, orbit JPL 658 at JD 2459000.5 (the row of the shipped file)
    assert eros.name == "433 Eros (A898 PA)"
    assert eros.a == pytest.approx(1.458045729081040, rel=1e-14)
    assert eros.e == pytest.approx(0.2229512647434280, rel=1e-14)
    assert np.degrees(eros.inc) == pytest.approx(10.83054121829920, rel=1e-12)
    assert eros.epoch_jd == 2459000.5


@pytest.mark.parametrize("row_edit, message", [
    (lambda cols: cols.__setitem__(33, "abc"), "row 3 (719 Albert (A911 TB)): column a"),
    (lambda cols: cols.__setitem__(32, "1.5"), "row 3 (719 Albert (A911 TB)): elements.e"),
    (lambda cols: cols.__setitem__(slice(2, 5), ["", "", ""]), "row 3: no name"),
])
def test_malformed_catalogue_rows_are_named(tmp_path, row_edit, message):
    import csv

    rows = list(csv.reader(CATALOGUE.open()))[:4]
    row_edit(rows[2])
    bad = tmp_path / "bad.csv"
    with bad.open("w", newline="") as fh:
        csv.writer(fh).writerows(rows)
    with pytest.raises(ConfigError) as exc:
        sweep.read_catalogue(bad)
    assert message in str(exc.value), str(exc.value)


def test_catalogue_without_an_element_column(tmp_path):
    bad = tmp_path / "bad.csv"
    bad.write_text("full_name,a,e,i,om,w,epoch\nx,1.2,0.1,1,2,3,2459000.5\n")
    with pytest.raises(ConfigError, match="'ma'"):
        sweep.read_catalogue(bad)


# ---------------------------------------------------------------------------- storage
@pytest.fixture(scope="module")
def reference_run(tmp_path_factory):
    """The small grid solved uninterrupted in this process."""
    d = tmp_path_factory.mktemp("sweep")
    cfg = sweep.load_sweep(write(d, SMALL))
    out = sweep.run(cfg, d / "ref", workers=0, progress=False, plots=True)
    return cfg, out, sweep.load(out)


def test_every_point_stored_once_with_a_reason(reference_run):
    cfg, out, df = reference_run
    assert list(df["point_id"]) == list(range(cfg.n_points))
    assert df["success"].sum() >= 8  # near the scenario's date: most points are feasible
    ok = df[df["success"]]
    assert (ok["max_accel_ratio"] <= 1 + 1e-6).all()
    assert ok["delta_v_km_s"].between(5.5, 6.5).all()
    assert set(df["start"]) <= {"batch", "neighbour", "paper"}
    assert (df.loc[~df["success"], "message"].str.len() > 0).all()
    assert {"contour.png", "porkchop.png"} <= {p.name for p in out.iterdir()}


def test_continuation_starts_from_the_neighbour(reference_run, tmp_path):
    """With IPOPT as the sweep's solver a column's points start from their solved neighbour
    (the batch solves them together from the papers' guess), to the same feasible points."""
    from dataclasses import replace

    cfg, _, df = reference_run
    ipopt = sweep.load(sweep.run(replace(cfg, solver="ipopt"), tmp_path / "ipopt", workers=0, progress=False,
                                 plots=False))
    second = ipopt[ipopt["tof_min_days"] > 850]
    assert (second["start"] == "neighbour").any()
    assert list(ipopt["success"]) == list(df["success"])


def test_refuses_to_overwrite_and_resumes(reference_run, tmp_path):
    cfg, out, df = reference_run
    with pytest.raises(sweep.SweepStoreError, match="--resume"):
        sweep.run(cfg, out, workers=0, progress=False)
    # resume of a finished sweep solves nothing and changes nothing
    t0 = time.perf_counter()
    sweep.run(cfg, out, workers=0, progress=False, resume=True, plots=False)
    assert time.perf_counter() - t0 < 5.0
    assert comparable(sweep.load(out)).equals(comparable(df))


def test_foreign_and_corrupt_files_are_reported(reference_run, tmp_path):
    cfg, _, _ = reference_run
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "notes.txt").write_text("mine")
    with pytest.raises(sweep.SweepStoreError, match="notes.txt"):
        sweep.run(cfg, foreign, workers=0, progress=False)
    assert (foreign / "notes.txt").read_text() == "mine"

    other = sweep.load_sweep(write(tmp_path, SMALL.replace("max_iter = 200", "max_iter = 100"), "other.toml"))
    d2 = tmp_path / "other"
    sweep.run(cfg, d2, workers=0, progress=False, plots=False)
    with pytest.raises(sweep.SweepStoreError, match="another sweep"):
        sweep.run(other, d2, workers=0, progress=False, resume=True)


def test_a_damaged_part_is_kept_aside_and_its_points_solved_again(reference_run, tmp_path, capsys):
    """A part damaged on disk (truncated, overwritten) is detected on --resume, moved aside as
    ``.damaged`` and its task solved again: the dataset comes out whole, each point once."""
    cfg, _, df = reference_run
    d = tmp_path / "corrupt"
    sweep.run(cfg, d, workers=0, progress=False, plots=False)
    part = d / "part-000001.parquet"
    data = part.read_bytes()
    part.write_bytes(data[: len(data) // 2])
    sweep.run(cfg, d, workers=0, progress=False, resume=True, plots=False)
    assert "part-000001.parquet is damaged" in capsys.readouterr().err
    assert (d / "part-000001.parquet.damaged").exists()
    again = sweep.load(d)
    assert list(again["point_id"]) == list(range(cfg.n_points))
    assert comparable(again).equals(comparable(df))


def test_a_folder_another_live_sweep_writes_is_refused(reference_run, tmp_path):
    """The running sweep holds ``.lock`` (pid, host); a second sweep, --resume included, is
    refused while that process lives, and takes the folder over once it is gone."""
    import json
    import socket

    cfg, _, _ = reference_run
    d = tmp_path / "busy"
    d.mkdir()
    sleeper = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        (d / sweep.LOCK).write_text(json.dumps({"pid": sleeper.pid, "host": socket.gethostname(),
                                                "started": "2026-01-01T00:00:00Z"}))
        for resume in (False, True):
            want = f"another sweep is writing this folder \\(pid {sleeper.pid}"
            with pytest.raises(sweep.SweepStoreError, match=want):
                sweep.run(cfg, d, workers=0, progress=False, resume=resume, plots=False)
    finally:
        sleeper.kill()
        sleeper.wait()
    out = sweep.run(cfg, d, workers=0, progress=False, resume=True, plots=False)  # its owner is gone
    assert len(sweep.load(out)) == cfg.n_points
    assert not (d / sweep.LOCK).exists()  # given back at the end


def test_an_unwritable_folder_is_reported_before_the_grid(reference_run, tmp_path):
    cfg, _, _ = reference_run
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    t0 = time.perf_counter()
    with pytest.raises(sweep.SweepStoreError, match="cannot create the output folder"):
        sweep.run(cfg, blocker / "out", workers=0, progress=False, plots=False)
    assert time.perf_counter() - t0 < 5.0


def test_kill_and_resume_equals_an_uninterrupted_run(reference_run, tmp_path):
    cfg, _, df = reference_run
    out = tmp_path / "killed"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "shaping.cli", "sweep", cfg.source, "--out", str(out),
                             "--workers", "0", "--no-plots", "--no-progress"], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and not list(out.glob("part-*.parquet")):
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    stored = len(list(out.glob("part-*.parquet")))
    assert 1 <= stored < len(sweep.tasks(cfg)), "the kill must land mid-way"
    sweep.run(cfg, out, workers=0, progress=False, resume=True, plots=False)
    resumed = sweep.load(out)
    assert list(resumed["point_id"]) == list(range(cfg.n_points))
    assert comparable(resumed).equals(comparable(df))


def test_forked_local_workers_give_the_same_points(reference_run, tmp_path):
    from shaping.sweep import runner

    assert runner.FORK == "fork"  # Linux, where the tests run
    cfg, _, df = reference_run
    out = sweep.run(cfg, tmp_path / "forked", workers=2, progress=False, plots=False)
    assert comparable(sweep.load(out)).equals(comparable(df))


def test_dask_local_cluster_gives_the_same_points(reference_run, tmp_path, monkeypatch):
    from shaping.sweep import runner

    monkeypatch.setattr(runner, "FORK", None)  # the local workers of a platform that does not fork
    cfg, _, df = reference_run
    out = sweep.run(cfg, tmp_path / "dask", workers=2, progress=False, plots=False)
    assert comparable(sweep.load(out)).equals(comparable(df))


def test_summary_command_prints_the_best_point(reference_run, capsys):
    from shaping.cli import main

    _, out, df = reference_run
    assert main(["sweep", "--summary", str(out), "--top", "1"]) == 0
    text = capsys.readouterr().out
    best = df[df["success"]].sort_values("delta_v_km_s").iloc[0]
    assert f"{best['delta_v_km_s']:.4f}" in text
    assert "12 of 12 points stored" in text


def test_builtin_sweeps_load():
    names = sweep.builtin_sweeps()
    assert {"earth-mars-window", "earth-1989ml-window", "nea-catalogue"} <= set(names)
    em = sweep.load_sweep("earth-mars-window")
    jd = iso_to_jd("2028-02-22 TDB")  # the papers' dates are TDB (docs/conventions.md)
    assert jd in em.departures_jd and (950.0, 950.0) in em.tofs_days  # the scenario's point is on the grid
    cat = sweep.load_sweep(ROOT / "configs" / "sweeps" / "nea-catalogue.toml")
    assert len(cat.targets) == 60 and cat.n_revs == ("auto",)


def test_catalogue_sweep_screens_targets(tmp_path):
    text = f"""
name = "few"
scenario = "earth-mars"
[sweep]
catalogue = "{CATALOGUE}"
departure = ["2028-01-01"]
tof_days = [600]
n_rev = [1]
max_accel_m_s2 = [3e-4]
"""
    cfg = sweep.load_sweep(write(tmp_path, text))
    small = sweep.SweepConfig(**{**cfg.__dict__, "targets": cfg.targets[:3]})
    out = sweep.run(small, tmp_path / "cat", workers=0, progress=False, plots=True)
    df = sweep.load(out)
    assert list(df["target"]) == [b.name for b in cfg.targets[:3]]
    assert (out / "targets.png").is_file() == bool(df["success"].any())
    assert json.loads((out / "sweep.json").read_text())["points"] == 3


def test_solve_transfers_runs_a_list_on_the_runner(tmp_path):
    from dataclasses import replace

    from shaping import ShapingProblem, SolverOptions, build_shape, load_scenario

    base = load_scenario("earth-mars").transfer
    transfers = [replace(base, departure_jd=base.departure_jd + d) for d in (0.0, 10.0, 20.0)]
    opts = SolverOptions(n_app=100, max_iter=300, fallback_starts=())
    df = sweep.solve_transfers(transfers, ShapeSpec("bezier", (6, 6, 5), 30), opts, out=tmp_path / "t", progress=False,
                               points_per_task=2)
    direct = [ShapingProblem(t, build_shape("bezier", (6, 6, 5), 30), opts).solve() for t in transfers]
    assert list(df["point_id"]) == [0, 1, 2]
    for row, r in zip(df.itertuples(), direct, strict=True):
        assert row.success == r.success and row.iterations == r.nit
        np.testing.assert_allclose(row.x, r.x, rtol=1e-12)
    # stored: a second call resumes and solves nothing; another list in that folder is refused
    small = ShapeSpec("bezier", (6, 6, 5), 30)
    again = sweep.solve_transfers(transfers, small, opts, out=tmp_path / "t", progress=False, points_per_task=2,
                                  resume=True)
    assert comparable(again).equals(comparable(df))
    with pytest.raises(sweep.SweepStoreError, match="another sweep"):
        sweep.solve_transfers(transfers[:2], small, opts, out=tmp_path / "t", progress=False, resume=True)
    with pytest.raises(ValueError, match="transfers"):
        sweep.solve_transfers([], ShapeSpec("bezier", (6, 6, 5), 30))


def test_missing_extra_is_a_clear_error(monkeypatch, capsys):
    import importlib.util

    from shaping.cli import main

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "pyarrow" else real(name, *a))
    assert main(["sweep", "earth-mars-window", "--workers", "0"]) == 2
    err = capsys.readouterr().err
    assert "pyarrow" in err and "lowthrust-shaping[sweep]" in err


def test_plots_with_one_feasible_point(tmp_path):
    """A grid with a single feasible point still draws (a mark instead of a contour)."""
    store = sweep.Store(tmp_path / "one", "one", "f" * 16, 4, 1, resume=False)
    rows = []
    for pid, (jd, tof) in enumerate([(2461000.5, 500.0), (2461000.5, 700.0), (2461050.5, 500.0), (2461050.5, 700.0)]):
        ok = pid == 3
        rows.append({"point_id": pid, "target": "eros", "method": "bezier", "max_accel_m_s2": 2e-4, "n_rev_set": 1,
                     "departure_jd": jd, "departure_date": jd_to_iso(jd)[:10], "tof_min_days": tof,
                     "tof_max_days": tof, "success": ok, "status": 0 if ok else 2, "message": "m",
                     "delta_v_km_s": 10.3 if ok else None, "tof_days": tof, "n_rev": 1, "max_accel_ratio": 1.0,
                     "max_accel_ratio_dense": 1.0, "iterations": 50, "solve_time_s": 0.1, "wall_time_s": 0.1,
                     "start": "paper", "x": [0.0, 1.0]})
    store.write(0, rows)
    files = sweep.plot(tmp_path / "one")
    assert {f.name for f in files} == {"contour.png", "porkchop.png"}


# ---------------------------------------------------------------------------- compiled graphs
needs_cc = pytest.mark.skipif(graph_cache.compiler() is None, reason="no C compiler")


@needs_cc
def test_tasks_switch_to_a_compiled_graph_with_the_same_rows(reference_run, tmp_path, monkeypatch):
    cfg, _, df = reference_run
    monkeypatch.setenv(graph_cache.ENV_DIR, str(tmp_path / "cache"))
    monkeypatch.setenv(graph_cache.ENV_MODE, "read")
    monkeypatch.setattr(nlp_graph, "GRAPHS", {})
    sc = cfg.scenario.shape_config("bezier")
    col = sweep.columns(cfg)[0]
    p = nlp_module.ShapingProblem(sweep.point_transfer(cfg, col, cfg.tofs_days[0]),
                                  nlp_module.build_shape("bezier", sc.orders, sc.nodes),
                                  sweep.point_options(cfg, "bezier", cfg.max_iter))
    assert not p.graph.compiled
    # what the background compile does, here and at -O0 (seconds); the next task picks it up
    graph_cache.compile_mx(p.graph.solver, p.graph.library, flags=("-O0",))
    out = sweep.run(cfg, tmp_path / "compiled", workers=0, progress=False, plots=False)
    assert p.graph.compiled and all(g.compiled for g in nlp_graph.GRAPHS.values())
    assert comparable(sweep.load(out)).equals(comparable(df))


@needs_cc
def test_the_sweep_schedules_one_compile_per_graph(tmp_path, monkeypatch):
    cfg = sweep.load_sweep(write(tmp_path, SMALL))
    monkeypatch.setenv(graph_cache.ENV_DIR, str(tmp_path / "cache"))
    monkeypatch.setattr(nlp_graph, "GRAPHS", {})
    started, started_env, real = [], [], subprocess.Popen  # the detached compiles are recorded, not run

    def popen(cmd, **k):
        if cmd[0] != sys.executable:
            return real(cmd, **k)  # cc itself runs
        started.append(cmd)
        started_env.append(k["env"])

    monkeypatch.setattr(graph_cache.subprocess, "Popen", popen)
    monkeypatch.setenv(graph_cache.ENV_MODE, "off")  # the tests' mode, and --no-graph-cache: nothing compiled
    assert sweep.schedule_compiles(cfg) == 0 and not started
    monkeypatch.delenv(graph_cache.ENV_MODE)
    assert sweep.schedule_compiles(cfg) == 1 and len(started) == 1
    assert started[0][-3] == "compile-c"
    assert started_env[0][graph_cache._ENV_PRIORITY] == "low"  # a small sweep: only idle cores
    lib = Path(started[0][-1])
    graph = next(g for g in nlp_graph.GRAPHS.values() if g.library == lib)
    graph_cache.compile_mx(graph.solver, lib, flags=("-O0",))  # what the child does
    lib.with_suffix(".lock").unlink()
    assert sweep.schedule_compiles(cfg) == 0  # compiled: nothing more to start
    assert nlp_graph.refresh_compiled() >= 1 and graph.compiled
    # another cache folder (a new machine's): the loaded solver writes no C, so the compile builds its own
    monkeypatch.setenv(graph_cache.ENV_DIR, str(tmp_path / "other"))
    assert sweep.schedule_compiles(cfg) == 1 and Path(started[1][-2]).stat().st_size > 100_000
    monkeypatch.setattr(sweep.runner, "LONG_SWEEP", cfg.n_points)  # a long sweep compiles at normal priority
    monkeypatch.setenv(graph_cache.ENV_DIR, str(tmp_path / "third"))
    assert sweep.schedule_compiles(cfg) == 1 and started_env[2][graph_cache._ENV_PRIORITY] == "normal"
