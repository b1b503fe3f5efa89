"""Every registered environment: checkers, seeded determinism, vectorisation, bad actions."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import envs
from envs import ShapedTask, TaskDistribution
from shaping import ShapeSpec, load_scenario

SMALL = {"orders": (6, 6, 5), "nodes": 30, "n_app": 100}


@pytest.mark.parametrize("env_id", envs.ENV_IDS)
def test_checkers_pass(env_id):
    env = gym.make(env_id)
    check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(env.unwrapped, warn=True)


@pytest.mark.parametrize("env_id", envs.ENV_IDS)
def test_seeded_rollouts_are_identical(env_id):
    a, b = gym.make(env_id), gym.make(env_id)
    oa, _ = a.reset(seed=5)
    ob, _ = b.reset(seed=5)
    np.testing.assert_array_equal(oa, ob)
    act = np.random.default_rng(0).uniform(-0.3, 0.3, a.action_space.shape).astype(np.float32)
    ra, rb = a.step(act), b.step(act)
    assert ra[1] == rb[1]
    assert ra[4]["delta_v_km_s"] == rb[4]["delta_v_km_s"]
    oc, _ = a.reset(seed=6)
    assert not np.array_equal(oa, oc)


@pytest.mark.parametrize("env_id", envs.ENV_IDS)
def test_step_info_and_termination(env_id):
    env = gym.make(env_id)
    obs, _ = env.reset(seed=1)
    assert env.observation_space.contains(obs)
    _, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert terminated and not truncated
    assert -40.0 <= reward <= 0.0
    assert set(info) >= {"delta_v_km_s", "max_accel_ratio", "feasible", "tof_days", "n_rev", "x"}


def test_nan_action_raises():
    env = gym.make("shaping/BezierRendezvous-v0")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        env.step(np.full(env.action_space.shape, np.nan, dtype=np.float32))


def test_make_vec_and_module_prefix():
    vec = gym.make_vec("shaping/FourierRendezvous-v0", num_envs=2, vectorization_mode="sync")
    obs, _ = vec.reset(seed=0)
    assert obs.shape == (2, 29)
    vec.close()
    env = gym.make("envs:shaping/BezierRendezvous-v0")
    assert env.reset(seed=0)[0].shape == (29,)


def test_the_nlp_optimum_scores_better_than_the_papers_guess():
    # The environment evaluates with the NLP's own graph: the optimum decodes back exactly.
    env = gym.make("shaping/BezierRendezvous-v0", task={"kind": "scenario", "scenario": "earth-mars"}).unwrapped
    env.reset(seed=0)
    task = env.task
    r = task.base.solve()
    a = task.encode(task.base, r.x)
    _, x = task.decode(a)
    np.testing.assert_allclose(x, r.x, rtol=1e-10)
    _, reward_opt, *_, info = env.step(a)
    _, reward_guess, *_ = env.step(np.zeros_like(a))
    assert info["delta_v_km_s"] == pytest.approx(r.delta_v / 1e3, rel=1e-9)
    assert info["feasible"]
    assert reward_opt > reward_guess


def test_task_distributions():
    rng = np.random.default_rng(0)
    tr = TaskDistribution(kind="scenario", scenario="earth-mars").sample(rng)
    assert tr == load_scenario("earth-mars").transfer
    tr = TaskDistribution(kind="window", target="mars").sample(rng)
    assert tr.arrival.name == "mars"
    d = TaskDistribution()
    for _ in range(20):
        tr = d.sample(rng)
        assert 0.7 <= tr.arrival.a <= 2.5 and 0 <= tr.arrival.e <= 0.3
        assert 5e-5 <= tr.max_accel <= 3.2e-4
    for name in ("earth-mars", "earth-1989ml"):  # the built-in cases lie inside the default ranges
        t = load_scenario(name).transfer
        assert d.max_accel[0] <= t.max_accel <= d.max_accel[1]
    with pytest.raises(ValueError, match="task.kind"):
        TaskDistribution(kind="galaxy")
    with pytest.raises(ValueError, match="task.e"):
        TaskDistribution(e=(0.0, 1.5))


def test_small_task_decode_encode_round_trip():
    task = ShapedTask(load_scenario("earth-mars").transfer, ShapeSpec("bezier", SMALL["orders"], SMALL["nodes"]),
                      SMALL["n_app"])
    a = np.random.default_rng(1).uniform(-0.5, 0.5, task.action_dim)
    a[-1] = 0.0
    p, x = task.decode(a)
    np.testing.assert_allclose(task.encode(p, x), a, atol=1e-12)
