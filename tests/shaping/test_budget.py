"""``--time-limit`` and progress (:mod:`shaping.core.budget`): IPOPT stops at the deadline, the
strategies return the best result so far with status ``TIME_LIMIT`` and the stage reached,
sweeps keep what they stored, and a long solve says what it is doing on stderr."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from shaping import load_scenario, sweep
from shaping.core import budget
from shaping.solvers.status import Status
from shaping.strategies.pipeline import shape

from .test_sweep import SMALL, write


def expired_budget(**kw) -> budget.Budget:
    return budget.Budget(1e-9, **kw)


@pytest.mark.parametrize("bad", [-1.0, 0.0, math.nan, math.inf])
def test_a_bad_limit_names_the_option(bad):
    with pytest.raises(ValueError, match="time-limit"):
        budget.Budget(bad)


def test_without_a_budget_nothing_is_cut(earth_mars_result):
    assert not budget.expired() and not budget.was_cut()
    assert earth_mars_result.success and earth_mars_result.status == Status.CONVERGED


def test_ipopt_stops_at_the_deadline_and_says_so(earth_mars):
    with budget.active(expired_budget()):
        res = earth_mars.problem("bezier").solve()
        assert budget.was_cut()
    assert not res.success and res.status == Status.TIME_LIMIT
    assert res.message.startswith("time limit reached") and res.nit == 0
    assert res.ipopt_status == "User_Requested_Stop"
    again = earth_mars.problem("bezier").solve()  # the shared callback lets later solves run
    assert again.success and again.nit > 0


def test_the_revolution_search_returns_what_it_has_with_the_stage():
    sc = load_scenario("earth-mars").with_transfer(n_rev="auto")
    with budget.active(expired_budget()):
        res = shape(sc)
    assert res.status == Status.TIME_LIMIT and not res.success
    assert "stage 'shape'" in res.message
    assert res.n_rev_candidates  # the class it screened before the stop


def test_progress_names_the_stages_and_the_best_so_far():
    lines: list[str] = []
    sc = load_scenario("earth-mars").with_transfer(n_rev="auto")
    with budget.active(budget.Budget(None, progress=lines.append, quiet_s=0.0)):
        res = shape(sc)
    assert res.success and not budget.was_cut()
    assert any("screen of revolution class" in s for s in lines)
    assert any("best so far class" in s for s in lines)
    assert all(s.startswith("[") and " s] " in s for s in lines)


def test_a_quick_solve_prints_nothing(earth_mars):
    lines: list[str] = []
    with budget.active(budget.Budget(None, progress=lines.append, quiet_s=60.0)):
        shape(earth_mars)
    assert lines == []


def test_the_command_writes_the_result_and_exits_3(tmp_path):
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "shaping.cli", "solve", "earth-mars", "--n-rev", "auto",
                           "--time-limit", "1e-6", "--json", "--out", str(out)], capture_output=True, text=True)
    assert proc.returncode == 3, proc.stderr
    payload = json.loads(proc.stdout)
    assert payload["status"] == Status.TIME_LIMIT and payload["success"] is False
    assert "time limit" in payload["message"]
    assert json.loads((out / "result.json").read_text())["status"] == Status.TIME_LIMIT
    assert "Traceback" not in proc.stderr


@pytest.mark.parametrize("value", ["-5", "0", "nan"])
def test_a_bad_time_limit_is_one_error_line(value, tmp_path):
    proc = subprocess.run([sys.executable, "-m", "shaping.cli", "refine", "earth-mars", "--time-limit", value,
                           "--out", str(tmp_path)], capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [proc.stderr.strip()]
    assert proc.stderr.startswith("shaping: error: --time-limit")
    assert not list(tmp_path.iterdir())


def test_a_sweep_keeps_what_it_stored_and_resumes(tmp_path, capsys):
    cfg = sweep.load_sweep(write(tmp_path, SMALL))
    out = tmp_path / "tl"
    with budget.active(expired_budget()):
        sweep.run(cfg, out, workers=0, progress=False, plots=False)
        assert budget.was_cut()
    assert "time limit" in capsys.readouterr().err
    assert not list(out.glob("part-*.parquet"))
    sweep.run(cfg, out, workers=0, progress=False, resume=True, plots=False)
    assert list(sweep.load(out)["point_id"]) == list(range(cfg.n_points))


class _AfterParts(budget.Budget):
    """A limit that runs out once ``parts`` tasks are stored in ``folder`` (a deterministic
    stand-in for a deadline that falls mid-run)."""

    def __init__(self, folder, parts: int) -> None:
        super().__init__(None)
        self.folder, self.parts = folder, parts

    def expired(self) -> bool:
        if len(list(self.folder.glob("part-*.parquet"))) < self.parts:
            return False
        self.cut = True
        return True


def test_forked_workers_stop_at_the_limit_and_store_only_whole_points(tmp_path):
    from .test_sweep_faults import GRID

    cfg = sweep.load_sweep(write(tmp_path, GRID))
    out = tmp_path / "forked"
    with budget.active(_AfterParts(out, 2)):
        sweep.run(cfg, out, workers=2, progress=False, plots=False, compile_graphs=False)
        assert budget.was_cut()
    stored = sweep.load(out)
    assert 2 <= len(list(out.glob("part-*.parquet"))) < len(sweep.tasks(cfg))
    # the workers ran unbounded: no stored row is a point cut by the limit
    assert not stored["message"].str.contains("time limit", case=False).any()
    sweep.run(cfg, out, workers=2, progress=False, resume=True, plots=False, compile_graphs=False)
    assert list(sweep.load(out)["point_id"]) == list(range(cfg.n_points))


def _circle_nlp(heartbeat):
    """min x0 + x1 on the disc x0^2 + x1^2 <= 2 from outside it (optimum (-1, -1)): IPOPT's
    iterates start infeasible and end feasible."""
    import casadi as ca

    from shaping.solvers.status import ipopt_options

    x = ca.MX.sym("x", 2)
    solver = ca.nlpsol("disc", "ipopt", {"x": x, "f": x[0] + x[1], "g": ca.dot(x, x)},
                       ipopt_options(1e-10, 100, callback=heartbeat))
    return solver(x0=[3.0, 2.0], lbg=-math.inf, ubg=2.0), solver.stats()


def test_a_heartbeat_reports_the_iterations_objective_and_violation():
    """:class:`budget.Heartbeat` at every iteration: one line per iteration after the first,
    counted as IPOPT counts, the objective as IPOPT's and the violation of g <= 2 falling to 0
    at the optimum."""
    lines = []
    hb = budget.Heartbeat([-math.inf], [2.0], lambda k, f, v: lines.append((k, f, v)), every_s=0.0)
    sol, stats = _circle_nlp(hb)
    assert stats["success"]
    assert [k for k, _, _ in lines] == list(range(1, stats["iter_count"] + 1))
    k, f, v = lines[-1]
    assert f == pytest.approx(float(sol["f"]), abs=1e-12) and f == pytest.approx(-2.0, abs=1e-6)
    assert v == pytest.approx(max(float(sol["g"]) - 2.0, 0.0), abs=1e-12) and v < 1e-7
    assert max(v for _, _, v in lines) > 0.0  # the path crosses the disc's edge from outside


def test_a_heartbeat_still_stops_at_the_deadline_and_refuses_bad_input():
    lines = []
    hb = budget.Heartbeat([-math.inf], [2.0], lambda *a: lines.append(a), every_s=0.0)
    with budget.active(expired_budget()):
        _, stats = _circle_nlp(hb)
    assert stats["return_status"] == "User_Requested_Stop" and lines == []
    with pytest.raises(ValueError, match="every_s"):
        budget.Heartbeat([0.0], [1.0], print, every_s=-1.0)
    with pytest.raises(ValueError, match="lbg, ubg"):
        budget.Heartbeat([0.0, 0.0], [1.0], print)


def test_ipopt_runs_on_one_thread_whatever_the_environment():
    """Making IPOPT's options puts CasADi's bundled OpenBLAS (under MUMPS) on one thread, so a
    solve's path does not depend on ``OMP_NUM_THREADS`` (status.one_ipopt_thread)."""
    import ctypes
    import glob
    import os

    import casadi as ca

    from shaping.solvers.status import ipopt_options, one_ipopt_thread

    paths = sorted(glob.glob(os.path.join(os.path.dirname(ca.__file__), "libcasadi-tp-openblas*")))
    if not paths:
        pytest.skip("this CasADi wheel ships no OpenBLAS of its own")
    ipopt_options(1e-8, 10)
    get = ctypes.CDLL(paths[0]).openblas_get_num_threads
    get.restype = ctypes.c_int
    assert get() == 1
    assert one_ipopt_thread() is not None  # once per process: the count it had before


def _disc_run(screen=None):
    """:func:`_circle_nlp`'s problem with :func:`budget.watcher`'s callback, under ``screen``."""
    import contextlib

    import casadi as ca

    from shaping.solvers.status import ipopt_options

    x = ca.MX.sym("x", 2)
    solver = ca.nlpsol("disc_watch", "ipopt", {"x": x, "f": x[0] + x[1], "g": ca.dot(x, x)},
                       ipopt_options(1e-10, 100, callback=budget.watcher(2)))
    with budget.screening(screen) if screen is not None else contextlib.nullcontext():
        sol = solver(x0=[3.0, 2.0], lbg=-math.inf, ubg=2.0)
    return np.asarray(sol["x"]).ravel(), solver.stats()


def test_a_screen_sees_the_iterate_once_and_stops_the_run_there_or_leaves_it_alone():
    """:class:`budget.Screen` through :func:`budget.watcher`: shown the iterate at its
    iteration; a stop ends the run there (``User_Requested_Stop``, at that iterate), a pass
    leaves IPOPT's run exactly as without the screen; the deadline still stops a watched run."""
    free, stats = _disc_run()
    assert stats["success"] and np.allclose(free, [-1.0, -1.0], atol=1e-6)
    seen = []
    passed, st_pass = _disc_run(budget.Screen(3, lambda x: seen.append(x.copy()) or False))
    assert np.array_equal(passed, free) and st_pass["iter_count"] == stats["iter_count"]
    assert len(seen) == 1 and seen[0].shape == (2,)
    sc = budget.Screen(3, lambda x: True)
    stopped, st_stop = _disc_run(sc)
    assert sc.stopped and st_stop["return_status"] == "User_Requested_Stop" and st_stop["iter_count"] == 3
    assert np.array_equal(stopped, seen[0])  # the run ends at the iterate the screen was shown
    with budget.active(expired_budget()):
        _, st_late = _disc_run()
    assert st_late["return_status"] == "User_Requested_Stop"
    with pytest.raises(ValueError, match="iteration"):
        budget.Screen(-1, lambda x: True)
    with pytest.raises(ValueError, match="stop"):
        budget.Screen(2, None)
