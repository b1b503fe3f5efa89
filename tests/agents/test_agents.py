"""SB3 agents over the environments: smoke training, save/load, behaviour cloning, the prior."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import PPO, SAC, TD3

import envs  # noqa: F401
from agents.bc import behaviour_clone, collect_optima, deterministic_action
from agents.train import TrainConfig, train

SMALL = {"orders": [6, 6, 5], "nodes": 30, "n_app": 100}


def small_env():
    return gym.make("shaping/BezierRendezvous-v0", **SMALL)


@pytest.mark.parametrize(
    ("algo", "kwargs"),
    [(SAC, {"learning_starts": 32, "batch_size": 16}), (TD3, {"learning_starts": 32, "batch_size": 16}),
     (PPO, {"n_steps": 32, "batch_size": 16})],
)
def test_learn_64_and_save_load_round_trip(tmp_path, algo, kwargs):
    model = algo("MlpPolicy", small_env(), policy_kwargs={"net_arch": [16, 16]}, seed=0, **kwargs)
    model.learn(64)
    obs = np.zeros(29, dtype=np.float32)
    before = model.predict(obs, deterministic=True)[0]
    model.save(tmp_path / "m.zip")
    again = algo.load(tmp_path / "m.zip")
    np.testing.assert_allclose(again.predict(obs, deterministic=True)[0], before, rtol=1e-6)


@pytest.mark.parametrize("algo", [SAC, TD3, PPO])
def test_behaviour_cloning_fits_targets(algo):
    model = algo("MlpPolicy", small_env(), policy_kwargs={"net_arch": [32, 32]}, seed=0)
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(64, 29)).astype(np.float32)
    n_act = model.action_space.shape[0]
    act = np.tanh(obs[:, :1] * np.ones((1, n_act))).astype(np.float32) * 0.5
    data = {"obs": obs, "act": act}
    losses = behaviour_clone(model, data, epochs=60, batch_size=32, lr=3e-3)
    assert losses[-1] < 0.25 * losses[0]
    import torch as th

    out = deterministic_action(model, th.as_tensor(obs))
    assert out.shape == (64, n_act)


def test_collect_optima_on_a_fixed_scenario():
    env = gym.make("shaping/BezierRendezvous-v0", task={"kind": "scenario", "scenario": "earth-mars"},
                   **SMALL).unwrapped
    data = collect_optima(env, [0], progress=False)
    assert data["obs"].shape == (1, 29) and data["act"].shape == (1, env.action_space.shape[0])
    assert np.all(np.abs(data["act"]) <= 1.0)


def test_train_from_config_writes_model_and_metadata(tmp_path):
    cfg = TrainConfig(algo="sac", env_kwargs={**SMALL, "task": {"kind": "scenario", "scenario": "earth-mars"}},
                      n_timesteps=64, eval_freq=32, n_eval_episodes=2, checkpoint_freq=32,
                      policy_kwargs={"net_arch": [16, 16]}, pretrain={"samples": 2, "epochs": 5},
                      hyperparams={"learning_starts": 16, "batch_size": 8})
    path = train(cfg, tmp_path, progress=False)
    assert path.exists()
    meta = json.loads((tmp_path / "prior.json").read_text())
    assert meta["method"] == "bezier" and meta["orders"] == [6, 6, 5]
    assert any((tmp_path / "checkpoints").iterdir())
    assert (tmp_path / "eval" / "evaluations.npz").exists()
    from agents.warmstart import LearnedPrior
    from shaping import load_scenario

    prior = LearnedPrior(path)
    task, problem, x0, _ = prior.x0(load_scenario("earth-mars").transfer)
    assert x0.shape == (problem.n_x,)


def test_config_errors_name_the_key(tmp_path):
    bad = tmp_path / "c.yaml"
    bad.write_text("algo: sac\nlerning_rate: 0.1\n")
    with pytest.raises(ValueError, match="lerning_rate: unknown key"):
        TrainConfig.load(bad)
    with pytest.raises(ValueError, match="algo"):
        TrainConfig(algo="dqn")
    with pytest.raises(ValueError, match="env_id"):
        TrainConfig(env_id="nope-v0")


def test_shipped_prior_solves_a_scenario(capsys):
    from agents.cli import main
    from agents.warmstart import shipped_prior_path

    assert shipped_prior_path().exists()
    assert shipped_prior_path().stat().st_size < 5_000_000
    code = main(["solve", "earth-mars", "--json"])
    payload = json.loads(capsys.readouterr().out)
    assert code == 0
    assert set(payload["warm_start"]) >= {"prior_delta_v_km_s", "prior_feasible", "baseline_iterations", "iterations"}
    assert payload["success"] and payload["delta_v_km_s"] < 5.705 * 1.01
    assert {"method", "delta_v_km_s", "tof_days", "verify"} <= set(payload)


def test_bad_model_path_is_a_clear_error(capsys, tmp_path):
    from agents.cli import main

    assert main(["solve", "earth-mars", "--model", str(tmp_path / "missing.zip")]) == 2
    assert "model: no such file" in capsys.readouterr().err
