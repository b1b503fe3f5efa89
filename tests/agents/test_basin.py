"""The basin-choosing prior and the honest arms (issue 11, parts 5-6): the multistart runner's
rows, the prior's fit / save / load, the arms' accounting, SB3 on the batched env."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from agents import basin
from agents.cli import main as rl_main
from shaping import ShapeSpec, load_scenario
from shaping.solvers.nlp import SolverOptions
from shaping.strategies.multistart import ORACLE_STARTS, Start, eq5_n_rev
from shaping.sweep import solve_transfers


def test_oracle_starts_are_the_papers_then_offsets_by_tof_bins():
    labels = [s.label for s in ORACLE_STARTS]
    assert labels[0] == "paper" and len(labels) == 16 == len(set(labels))
    assert labels[1:6] == ["-1@0.1", "-1@0.3", "-1@0.5", "-1@0.7", "-1@0.9"]
    with pytest.raises(ValueError, match="start.tof"):
        Start(0, 1.5)


def test_the_starts_of_a_revolution_class_share_one_problem():
    """``start_problem`` with a transfer's dict of posed problems poses one problem per
    revolution class (three for the oracle's 16 starts) and gives each start the same first
    point as a start posed alone."""
    from shaping import build_shape
    from shaping.strategies.multistart import start_problem

    tr = load_scenario("earth-mars").transfer
    shape, opts = build_shape("bezier", (12, 12, 8), 40), SolverOptions()
    posed: dict = {}
    got = [start_problem(tr, shape, opts, s, posed) for s in ORACLE_STARTS]
    assert sorted(posed) == sorted({n for _, _, n in got}) and len(posed) == 3
    for s, (p, x0, n) in zip(ORACLE_STARTS, got, strict=True):
        assert p is posed[n]
        alone, x_alone, n_alone = start_problem(tr, shape, opts, s)
        assert n_alone == n and alone is not p and np.array_equal(x_alone, x0)


def test_multistart_rows_through_the_sweep_runner():
    """One row per start in start order; a class clipped at 0 repeats its solve's row (the
    earth-mars scenario flown in 150-250 days has eq. (5) class 0, so offset -1 is offset 0)."""
    tr = replace(load_scenario("earth-mars").transfer, tof_days=(150.0, 250.0))
    assert eq5_n_rev(tr) == 0
    starts = (Start(0, None), Start(-1, 0.5), Start(0, 0.5))
    df = solve_transfers([tr], ShapeSpec("bezier", (8, 8, 6), 24), SolverOptions(n_app=80, max_iter=200, graph="mx"),
                         workers=0, progress=False, starts=starts)
    assert list(df["point_id"]) == [0, 1, 2] and list(df["start"]) == ["paper", "-1@0.5", "+0@0.5"]
    a, b = df.iloc[1], df.iloc[2]
    assert a["n_rev"] == b["n_rev"] == 0 and a["iterations"] == b["iterations"]
    assert a["delta_v_km_s"] == b["delta_v_km_s"] or (math.isnan(a["delta_v_km_s"]) and math.isnan(b["delta_v_km_s"]))
    assert (df["solves"] == 1).all()


def test_multistart_rows_by_the_batch_are_ipopts_rows():
    """The oracle's starts solved at once by the batched solver (``solver="batch"``, the time of
    flight free): the same rows (ids, labels, classes) as IPOPT's, the same problems solvable,
    no feasible start IPOPT does not find and at most one of IPOPT's missed (here the papers'
    start of the first problem, which the batch leaves at 1.15 x a_max), the same delta-V to 1e-5
    where both solve; a batch without starts is refused."""
    base = load_scenario("earth-mars").transfer
    trs = [replace(base, tof_days=(700.0, 1100.0)),
           replace(base, departure_jd=base.departure_jd + 60.0, tof_days=(150.0, 250.0)),
           replace(base, departure_jd=base.departure_jd + 200.0)]
    starts = (Start(0, None), Start(-1, 0.5), Start(0, 0.5), Start(1, 0.3))
    kw = {"workers": 0, "progress": False, "starts": starts}
    spec, opts = ShapeSpec("bezier", (8, 8, 6), 24), SolverOptions(n_app=80, max_iter=300, graph="mx")
    b = solve_transfers(trs, spec, opts, solver="batch", **kw)
    i = solve_transfers(trs, spec, opts, **kw)
    assert list(b["point_id"]) == list(i["point_id"]) == list(range(12))
    assert list(b["start"]) == list(i["start"]) and list(b["n_rev_set"]) == list(i["n_rev_set"])
    solvable = [df["success"].to_numpy(bool).reshape(3, 4).any(axis=1).tolist() for df in (b, i)]
    assert solvable[0] == solvable[1] == [True, False, True]
    ok_b, ok_i = b["success"].to_numpy(bool), i["success"].to_numpy(bool)
    assert ok_b.sum() >= 2 and (ok_b & ~ok_i).sum() == 0 and (ok_i & ~ok_b).sum() <= 1
    both = ok_b & ok_i
    np.testing.assert_allclose(b["delta_v_km_s"][both], i["delta_v_km_s"][both], rtol=1e-5)
    assert (b["max_accel_ratio"][ok_b] <= 1 + 1e-6).all()
    with pytest.raises(ValueError, match="starts"):
        solve_transfers(trs, spec, opts, solver="batch", workers=0, progress=False)


def test_a_start_the_batch_leaves_near_the_limit_is_finished_by_ipopt(monkeypatch):
    """A start the batch ends unconverged within 1.02 x a_max goes to IPOPT (the sweeps' finish,
    from the batch's end): every start the batch had solved, marked unconverged at 1.01 x a_max,
    comes back solved by IPOPT to the batch's delta-V, its iterations counting both."""
    from shaping.solvers import batch_nlp

    tr = replace(load_scenario("earth-mars").transfer, tof_days=(700.0, 1100.0))
    starts = (Start(0, None), Start(0, 0.5))
    spec, opts = ShapeSpec("bezier", (8, 8, 6), 24), SolverOptions(n_app=80, max_iter=300, graph="mx")
    real = batch_nlp.solve_batch
    solved = {}

    def unconverged(problems, x0s=None, **kw):
        out = real(problems, x0s, **kw)
        for j, r in enumerate(out):
            if r.success:
                solved[j] = (r.delta_v / 1e3, int(r.nit))
                r["success"], r["max_accel_ratio"] = False, 1.01
        return out

    monkeypatch.setattr(batch_nlp, "solve_batch", unconverged)
    df = solve_transfers([tr], spec, opts, solver="batch", workers=0, progress=False, starts=starts)
    assert solved
    for j, (dv, nit) in solved.items():
        row = df.iloc[j]
        assert row["success"] and row["iterations"] > nit
        assert row["delta_v_km_s"] == pytest.approx(dv, rel=1e-6)


def _labels(n, seed=0):
    k = len(ORACLE_STARTS)
    rng = np.random.default_rng(seed)
    ok = rng.uniform(size=(n, k)) < 0.5
    dv = np.where(ok, rng.uniform(5, 10, (n, k)), np.inf)
    best = dv.min(axis=1)
    return {"success": ok, "delta_v": dv, "iterations": np.full((n, k), 10.0), "wall": np.full((n, k), 0.1),
            "good": ok & (dv <= best[:, None] * 1.01), "solvable": ok.any(axis=1), "best_dv": best}


def test_prior_fits_saves_and_loads(tmp_path):
    rng = np.random.default_rng(1)
    obs = rng.normal(size=(40, 30)).astype(np.float32)
    lab = _labels(40)
    prior = basin.fit(obs, lab, hidden=16, steps=200)
    p = prior.predict(obs)
    assert p["success"].shape == (40, 16) and p["solvable"].shape == (40,)
    assert np.all((p["score"] >= 0) & (p["score"] <= 1.0))
    path = prior.save(tmp_path / "b.pt")
    again = basin.BasinPrior.load(path)
    np.testing.assert_array_equal(again.ranking(obs), prior.ranking(obs))
    assert again.meta["hidden"] == 16 and again.meta["starts"][0] == "paper"


def test_bad_prior_file_is_a_clear_error(tmp_path, capsys):
    bad = tmp_path / "x.pt"
    bad.write_text("not a model")
    assert rl_main(["evaluate", str(bad), "--n", "1"]) == 2
    assert "model:" in capsys.readouterr().err
    assert rl_main(["evaluate", str(tmp_path / "missing.pt")]) == 2
    assert rl_main(["evaluate", "--n", "0"]) == 2
    assert rl_main(["train-basin", "--n", "5"]) == 2
    assert "--n: need at least 10" in capsys.readouterr().err


def test_arms_account_every_start_they_run():
    import pandas as pd

    n, k = 3, len(ORACLE_STARTS)
    lab = _labels(n, seed=3)
    lab["success"][2] = False  # problem 2: nothing solves it
    lab["delta_v"][2] = np.inf
    lab["solvable"] = lab["success"].any(axis=1)
    lab["best_dv"] = lab["delta_v"].min(axis=1)
    df = pd.DataFrame({"transfer": np.repeat(np.arange(n), k), "n_rev": np.tile(np.arange(k), n),
                       "iterations": 10, "wall_time_s": 0.1, "delta_v_km_s": 1.0})
    rows = {key: [{"success": False, "delta_v_km_s": None, "iterations": 50, "wall_time_s": 1.0, "solves": 3}] * n
            for key in ("fallback", "search")}
    order = np.tile(np.arange(k), (n, 1))
    arms = basin.arms_summary(n, lab, rows, df, order, prior_time=0.0)
    assert set(arms) == set(basin.ARMS)
    assert arms["oracle"]["mean_solves"] == k and arms["oracle"]["success_rate"] == pytest.approx(2 / 3)
    assert arms["oracle"]["success_rate_oracle_solvable"] == 1.0
    assert arms["papers_fallback"]["mean_solves"] == 3 and arms["papers_fallback"]["success_rate"] == 0.0
    # top-3 stops at the first feasible start of the order: never more than 3 solves
    assert 1 <= arms["prior_top3"]["mean_solves"] <= 3
    assert arms["prior_top1"]["mean_solves"] == 1 and arms["prior_top1"]["total_iterations"] == 10 * n
    json.dumps(arms, allow_nan=False)


def test_sb3_learns_on_the_batched_env():
    from stable_baselines3 import PPO

    from agents.vec import BatchedVecEnv

    env = BatchedVecEnv(16, seed=0, version=2, orders=(6, 6, 5), nodes=30, n_app=100)
    model = PPO("MlpPolicy", env, n_steps=4, batch_size=32, n_epochs=1, seed=0, policy_kwargs={"net_arch": [8]})
    model.learn(128)
    assert model.num_timesteps >= 128
    obs = env.reset()
    assert obs.shape == (16, 30)
    act = model.predict(obs, deterministic=True)[0]
    obs2, rew, done, infos = env.step(act)
    assert done.all() and rew.shape == (16,) and "terminal_observation" in infos[0]


def test_training_labels_are_kept_in_chunks_that_growing_n_reuses(tmp_path, monkeypatch):
    """Labels of problems 0..n-1 live in folders of LABEL_CHUNK problems; a larger n solves only
    the problems it adds, and the transfer index runs across chunks."""
    import pandas as pd

    calls = []

    def fake_rows(transfers, out, workers=0, progress=True, resume=False):
        calls.append((len(transfers), out.name))
        n = len(transfers)
        return pd.DataFrame({"transfer": np.repeat(np.arange(n), 2), "start_index": np.tile([0, 1], n)})

    monkeypatch.setattr(basin, "LABEL_CHUNK", 3)
    monkeypatch.setattr(basin, "oracle_rows", fake_rows)
    transfers, df = basin.training_labels(7, tmp_path)
    assert len(transfers) == 7 and calls == [(3, "seeds-0000000-0000003"), (3, "seeds-0000003-0000006"),
                                             (1, "seeds-0000006-0000007")]
    assert sorted(df["transfer"].unique()) == list(range(7))
    assert transfers[3].departure_jd == basin.sample_transfers(1, basin.TRAIN_SEED0 + 3)[0].departure_jd
