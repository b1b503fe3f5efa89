"""The batched environment and the batched kernel behind both environments: the same numbers
as the NLP's CasADi evaluation, seeded determinism, the vector API."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import envs
from envs.vector import BatchedRendezvousEnv
from shaping import ShapeSpec

#: Relative agreement of the numpy kernel with ShapingProblem.evaluate (CasADi graph).
MATCH_RTOL = 1e-10


@pytest.mark.parametrize("env_id", envs.ENV_IDS)
def test_make_vec_returns_the_batched_env(env_id):
    venv = gym.make_vec(env_id, num_envs=5, vectorization_mode="vector_entry_point")
    assert isinstance(venv.unwrapped, BatchedRendezvousEnv)
    obs, info = venv.reset(seed=3)
    assert obs.shape == (5, envs.engine.OBS_DIMS[int(env_id[-1])]) and obs.dtype == np.float32
    assert venv.observation_space.contains(obs)
    obs2, rew, term, trunc, info = venv.step(venv.action_space.sample())
    assert rew.shape == (5,) and term.all() and not trunc.any()
    assert np.array_equal(info["final_obs"], obs)
    assert venv.observation_space.contains(obs2)


@pytest.mark.parametrize("method", ["bezier", "fourier"])
def test_batched_kernel_matches_the_casadi_evaluation(method):
    venv = BatchedRendezvousEnv(num_envs=12, method=method, nodes=40)
    venv.reset(seed=11)
    rng = np.random.default_rng(5)
    actions = np.vstack([np.zeros((2, venv.single_action_space.shape[0])),
                         rng.uniform(-0.3, 0.3, (10, venv.single_action_space.shape[0]))])
    ev = venv.engine.evaluate(actions, venv._batch)
    obs = venv._obs
    compared = 0
    for i in range(venv.num_envs):
        tr = venv.engine.transfer(venv._batch, i)
        task = envs.ShapedTask(tr, venv.shape_spec, venv.n_app)
        np.testing.assert_allclose(obs[i], task.observation(), rtol=1e-5, atol=1e-5)
        problem, x = task.decode(actions[i])
        ref = problem.evaluate(x)
        assert bool(ev["physical"][i]) == ref["physical"]
        assert ev["n_rev"][i] == problem.boundary.n_rev
        np.testing.assert_allclose(ev["X"][i], x[:-1], rtol=MATCH_RTOL, atol=1e-12)
        if ref["physical"]:
            compared += 1
            assert ev["delta_v"][i] == pytest.approx(ref["delta_v"], rel=MATCH_RTOL)
            assert ev["max_accel_ratio"][i] == pytest.approx(ref["max_accel_ratio"], rel=MATCH_RTOL)
    assert compared >= 3


def test_single_env_rewards_match_the_nlp_path():
    env = gym.make("shaping/BezierRendezvous-v0").unwrapped
    rng = np.random.default_rng(0)
    for k in range(6):
        obs, _ = env.reset(seed=100 + k)
        a = rng.uniform(-0.2, 0.2, env.action_space.shape)
        _, r, _, _, info = env.step(a)
        task = env.task  # the NLP's problem of the same episode
        np.testing.assert_allclose(obs, task.observation(), rtol=1e-5, atol=1e-5)
        problem, x = task.decode(a)
        ev = problem.evaluate(x)
        ref, _ = envs.reward(ev, env.dv_scale, env.penalty, env.invalid_reward)
        assert r == pytest.approx(ref, rel=1e-9, abs=1e-12)
        np.testing.assert_allclose(info["x"], x, rtol=1e-10, atol=1e-12)


def test_batched_env_is_seeded_and_deterministic():
    a = BatchedRendezvousEnv(num_envs=8)
    b = BatchedRendezvousEnv(num_envs=8)
    oa, _ = a.reset(seed=42)
    ob, _ = b.reset(seed=42)
    assert np.array_equal(oa, ob)
    act = np.random.default_rng(1).uniform(-1, 1, a.action_space.shape)
    ra = a.step(act)
    rb = b.step(act)
    assert np.array_equal(ra[0], rb[0]) and np.array_equal(ra[1], rb[1])
    oc, _ = a.reset(seed=43)
    assert not np.array_equal(oc, oa)


def test_batched_env_rejects_bad_input():
    with pytest.raises(ValueError, match="num_envs"):
        BatchedRendezvousEnv(num_envs=0)
    with pytest.raises(ValueError, match="task.kind"):
        BatchedRendezvousEnv(num_envs=2, task={"kind": "scenario"})
    venv = BatchedRendezvousEnv(num_envs=2)
    with pytest.raises(RuntimeError, match="reset"):
        venv.step(np.zeros(venv.action_space.shape))
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="action"):
        venv.step(np.full(venv.action_space.shape, np.nan))
    with pytest.raises(ValueError, match="action"):
        venv.step(np.zeros((3, 2)))


def test_window_tasks_sample_the_named_body():
    venv = BatchedRendezvousEnv(num_envs=4, task={"kind": "window", "target": "mars"})
    obs, _ = venv.reset(seed=0)
    # Mars's semi-major axis (1.5237 AU, JPL approximate elements) in the observation (a / 2.5)
    assert obs[:, 16] == pytest.approx(1.52371034 / 2.5, rel=1e-4)


# ---------------------------------------------------------------------------- version 1
def test_v1_random_actions_are_mostly_physical_and_the_penalty_has_a_gradient():
    venv = BatchedRendezvousEnv(num_envs=2048, version=1)
    venv.reset(seed=7)
    acts = np.random.default_rng(7).uniform(-1, 1, venv.action_space.shape)
    ev = venv.engine.evaluate(acts, venv._batch)
    rew, _ = venv.engine.rewards(ev)
    floor = rew <= -venv.engine.invalid_reward
    assert floor.mean() < 0.5  # issue 11: fewer than 50 % of random actions non-physical
    assert len(np.unique(np.round(rew[floor], 9))) > 0.9 * floor.sum()  # the penalty varies with the action
    # and moving an action further into the non-physical region lowers the reward
    i = int(np.flatnonzero(floor)[0])
    worse = acts[i:i + 1].copy()
    worse[0, :-2] = np.clip(worse[0, :-2] * 1.5, -1, 1)
    b1 = venv.engine.take(venv._batch, slice(i, i + 1))
    r_worse = venv.engine.rewards(venv.engine.evaluate(worse, b1))[0][0]
    assert r_worse != rew[i]


def test_v1_physical_reward_is_the_log_of_delta_v():
    env = gym.make("shaping/BezierRendezvous-v1", task={"kind": "scenario", "scenario": "earth-mars"}).unwrapped
    env.reset(seed=0)
    task = env.task
    r = task.base.solve()  # the Earth-Mars optimum (Fan et al. 2020 Table 1 case), within the limit
    a = task.encode(task.base, r.x)
    _, x = task.decode(a)
    np.testing.assert_allclose(x, r.x, rtol=1e-9)  # the sinh map inverts
    _, reward, _, _, info = env.step(a)
    assert info["feasible"]
    assert reward == pytest.approx(-np.log1p(r.delta_v / 1e3), rel=1e-9)


@pytest.mark.parametrize("version", [0, 1])
def test_decode_encode_round_trip_per_version(version):
    from shaping import load_scenario

    task = envs.ShapedTask(load_scenario("earth-mars").transfer, ShapeSpec("bezier", (6, 6, 5), 20), 100,
                           version=version)
    a = np.random.default_rng(1).uniform(-0.9, 0.9, task.action_dim)
    a[-1] = 0.0
    p, x = task.decode(a)
    np.testing.assert_allclose(task.encode(p, x), a, atol=1e-10)


def test_v2_window_and_feasibility_feature():
    """v2: the TOF window from Edelbaum's delta-V with the plane change (v0/v1 keep eq. (17)'s
    Hohmann window), the log budget ratio as feature 29, equal in the single and batched envs."""
    from envs.tasks import TaskDistribution, budget_ratio, tof_reference_days
    from shaping.shapes.boundary import edelbaum_delta_v

    # Edelbaum: coplanar, the difference of circular speeds; at one radius, 2 v sin(pi/4 di) (pi/2
    # x the impulsive cost for small di)
    assert edelbaum_delta_v(1.0, 1.0, np.pi / 2) == pytest.approx(2.0 * np.sin(np.pi**2 / 8.0))
    assert edelbaum_delta_v(1.0, 1.52, 0.0) == pytest.approx(1.0 - 1.52 ** -0.5)
    assert TaskDistribution.from_dict(None, 0).tof_model == "hohmann"
    assert TaskDistribution.from_dict({"e": [0.0, 0.1]}, 1).tof_model == "hohmann"
    assert TaskDistribution.from_dict(None, 2).tof_model == "edelbaum"
    with pytest.raises(ValueError, match="task.tof_model"):
        TaskDistribution(tof_model="lambert")
    # the plane change lengthens the window
    assert tof_reference_days("edelbaum", 1.5, 0.2, 1e-4) > tof_reference_days("hohmann", 1.5, 0.2, 1e-4)
    env = gym.make("shaping/BezierRendezvous-v2").unwrapped
    for k in range(4):
        obs, _ = env.reset(seed=200 + k)
        tr = env.task.transfer
        np.testing.assert_allclose(obs, env.task.observation(), rtol=1e-5, atol=1e-5)
        lin = tr.arrival.linear_elements(tr.departure_jd)
        ratio = budget_ratio(lin[0], lin[4], tr.max_accel, tr.tof_days[1])
        assert obs[29] == pytest.approx(np.log10(ratio), rel=1e-5)
        lo, hi = tr.tof_days
        t_ref = tof_reference_days("edelbaum", lin[0], lin[4], tr.max_accel)
        assert lo == pytest.approx(0.8 * t_ref) and hi == pytest.approx(1.6 * t_ref)
