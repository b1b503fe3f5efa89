"""Property-based tests (hypothesis) of the environments' inputs: any action (non-finite,
out of the box, of the wrong shape) and any ``reset(options=...)`` either raise one clear
exception naming the argument or give a step with finite observation and reward; never a NaN
observation. The fast suite runs a bounded number of examples; ``-m slow`` runs thousands."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from hypothesis.extra import numpy as hnp  # noqa: E402

import envs  # noqa: E402, F401 (registers the ids)

IDS = ("shaping/BezierRendezvous-v0", "shaping/FourierRendezvous-v1", "shaping/BezierRendezvous-v2")
ENVS = {i: gym.make(i).unwrapped for i in IDS}
VECS = {i: gym.make_vec(i, num_envs=3, vectorization_mode="vector_entry_point") for i in IDS}

FLOATS = st.floats(allow_nan=True, allow_infinity=True, width=32)
BIG = st.one_of(FLOATS, st.sampled_from([1e30, -1e30, 1.0 + 1e-6, -1.0 - 1e-6, 0.0]))

FAST = settings(max_examples=120, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
SLOW = settings(max_examples=3000, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@st.composite
def actions(draw, shape):
    if draw(st.integers(0, 9)) == 0:  # a wrong shape
        return draw(hnp.arrays(np.float64, draw(st.sampled_from([(), (1,), (shape[0] + 1,), (2, shape[0])])),
                               elements=st.floats(-1, 1)))
    base = draw(hnp.arrays(np.float32, shape, elements=st.floats(-1, 1, width=32)))
    for _ in range(draw(st.integers(0, 3))):
        base[draw(st.integers(0, shape[0] - 1))] = draw(BIG)
    return base


def _step(env_id, seed, action):
    env = ENVS[env_id]
    obs0, _ = env.reset(seed=seed)
    assert np.all(np.isfinite(obs0))
    try:
        obs, reward, terminated, truncated, info = env.step(action)
    except ValueError as exc:
        assert str(exc).startswith("action: "), exc
        bad_shape = np.shape(action) != env.action_space.shape
        assert bad_shape or not np.all(np.isfinite(np.asarray(action, dtype=float)))
        return
    assert np.all(np.isfinite(obs)) and math.isfinite(reward) and terminated and not truncated


def _vec_step(env_id, seed, action):
    vec = VECS[env_id]
    obs0, _ = vec.reset(seed=seed)
    batch = np.tile(np.asarray(action, dtype=np.float32), (vec.num_envs, 1)) if np.ndim(action) == 1 else action
    try:
        obs, reward, *_ = vec.step(batch)
    except ValueError as exc:
        assert str(exc).startswith("action: "), exc
        return
    assert np.all(np.isfinite(obs)) and np.all(np.isfinite(reward))


def _any_action(env_id, seed, data):
    action = data.draw(actions(ENVS[env_id].action_space.shape))
    _step(env_id, seed, action)
    _vec_step(env_id, seed, action)


@FAST
@given(st.sampled_from(IDS), st.integers(0, 2**31 - 1), st.data())
def test_any_action_is_a_clear_error_or_a_finite_step(env_id, seed, data):
    _any_action(env_id, seed, data)


@pytest.mark.slow
@SLOW
@given(st.sampled_from(IDS), st.integers(0, 2**31 - 1), st.data())
def test_any_action_is_a_clear_error_or_a_finite_step_many(env_id, seed, data):
    _any_action(env_id, seed, data)


OPTIONS = st.one_of(
    st.none(), st.just({}), st.integers(), st.text(max_size=5), st.lists(st.integers(), max_size=2),
    st.dictionaries(st.sampled_from(["transfer", "seed", "foo", ""]),
                    st.one_of(st.none(), st.integers(), st.text(max_size=5), st.floats(allow_nan=True)), max_size=2),
)


@FAST
@given(st.sampled_from(IDS), OPTIONS)
def test_reset_options_are_used_or_named_in_the_error(env_id, options):
    env = ENVS[env_id]
    try:
        obs, info = env.reset(seed=0, options=options)
    except (TypeError, ValueError) as exc:
        assert str(exc).startswith("options"), exc
        assert options not in (None, {})
        return
    assert np.all(np.isfinite(obs)) and isinstance(info, dict)
    vec = VECS[env_id]
    try:
        vobs, _ = vec.reset(seed=0, options=options)
    except (TypeError, ValueError) as exc:
        assert str(exc).startswith("options"), exc
        return
    assert np.all(np.isfinite(vobs))
