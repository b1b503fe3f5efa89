"""``shaping/AsteroidTour-v0`` and :mod:`shaping.missions.tour`: the checkers, determinism, bad
actions and settings, the cache, the searches' accounting and a leg's scenario file."""

from __future__ import annotations

import json
import math
import warnings

import gymnasium
import numpy as np
import pytest

import envs
from envs.tour import AsteroidTourEnv, play, random_valid, settings_of
from shaping import load_scenario
from shaping.missions import tour as tours

#: A small tour for the tests: three candidates, two times of flight, one stay.
SMALL = {"candidates": 3, "tof_days": (500.0, 700.0), "stay_days": (30.0,), "mission_days": 1600.0}


@pytest.fixture(scope="module")
def settings():
    return settings_of(SMALL)


@pytest.fixture(scope="module")
def solver(settings):
    return tours.LegSolver(settings)


def make(settings, solver, **kw):
    return AsteroidTourEnv(settings, solver=solver, **kw)


def test_registered_and_checkers_pass(settings, solver):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check

    assert envs.TOUR_ID in gymnasium.registry
    env = gymnasium.make(envs.TOUR_ID, settings=SMALL)
    assert isinstance(env.unwrapped, AsteroidTourEnv)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(make(settings, solver))
        sb3_check(make(settings, solver, cost_observation=True))


def _play(env, seed: int, actions_rng: int):
    steps = play(env, random_valid(np.random.default_rng(actions_rng)), seed)
    trace = [steps[0][0]] + [v for obs, r in steps[1:] for v in (obs, np.array([r]))]
    return trace, env.summary()


def test_seeded_determinism(settings, solver):
    # the same seed and actions give the same tour, whether the legs come from the solver or the cache
    a, sa = _play(make(settings, solver), 7, 1)
    b, sb = _play(make(settings, tours.LegSolver(settings)), 7, 1)
    c, sc = _play(make(settings, solver), 7, 1)
    assert sa == sb == sc
    for x, y, z in zip(a, b, c, strict=True):
        np.testing.assert_array_equal(x, y)
        np.testing.assert_array_equal(x, z)


def test_bad_actions(settings, solver):
    env = make(settings, solver)
    env.reset(seed=0)
    for bad in (float("nan"), -1, env.action_space.n, 1.5, "a", [0, 1]):
        with pytest.raises(ValueError, match="action"):
            env.step(bad)
    with pytest.raises(ValueError, match="not a leg"):
        env.decode(env.stop_action)
    with pytest.raises(RuntimeError, match="reset"):
        make(settings, solver).step(0)
    # a masked action: the documented penalty and the end of the episode, never a crash
    env = make(settings, solver, cost_observation=True)
    env.reset(seed=0)
    masked = np.flatnonzero(~env.action_masks())
    assert masked.size, "some leg of the first state is out of reach"
    _, r, term, _, info = env.step(int(masked[0]))
    assert r == -env.infeasible_penalty and term and "masked" in info["failed"]


def test_stop_ends_the_tour_with_nothing(settings, solver):
    env = make(settings, solver)
    env.reset(seed=4)
    _, r, term, trunc, info = env.step(env.stop_action)
    assert (r, term, trunc, info["stopped"], info["failed"]) == (0.0, True, False, True, None)
    assert not env.action_masks().any()
    _, r, term, _, info = env.step(env.stop_action)  # after the end: the documented penalty
    assert r == -env.infeasible_penalty and term and "ended" in info["failed"]


@pytest.mark.parametrize("bad, field", [
    ({"candidates": 0}, "candidates"), ({"tof_days": (500.0, -1.0)}, "tof_days"),
    ({"tof_days": (505.0,)}, "tof_days"), ({"epoch_step_days": float("nan")}, "epoch_step_days"),
    ({"departure_window": ("2035-01-01", "2030-01-01")}, "departure_window"),
    ({"spacecraft": {"dry_mass_kg": 2000.0}}, "spacecraft.dry_mass_kg"),
    ({"spacecraft": {"thrust_n": -1.0}}, "spacecraft.thrust_n"), ({"spacecraft": {"power": 1}}, "spacecraft.power"),
    ({"catalogue": "/nonexistent.csv"}, "tour.catalogue"), ({"budget": 3}, "tour.budget"),
])
def test_bad_settings_name_the_field(bad, field):
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        tours.LegSolver(settings_of(bad))


def test_bad_env_arguments(settings, solver):
    with pytest.raises(ValueError, match="cost_observation"):
        make(settings, solver, cost_observation=1)
    with pytest.raises(ValueError, match="infeasible_penalty"):
        make(settings, solver, infeasible_penalty=-1.0)
    with pytest.raises(ValueError, match="departure_index"):
        make(settings, solver).reset(options={"departure_index": 10**6})
    with pytest.raises(ValueError, match="options.start"):
        make(settings, solver).reset(options={"start": 1})


def test_cost_observation_masks_infeasible_legs(settings, solver):
    env = make(settings, solver, cost_observation=True)
    obs, _ = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    mask = env.action_masks()
    assert mask[env.stop_action]
    st = env.state
    for a in range(env.stop_action):
        k, j, _ = env.decode(a)
        res = solver.cached(tours.Leg(st.body, env.candidates[k], st.jd, settings.tof_days[j]))
        assert res is not None  # the observation solved every candidate's legs
        assert mask[a] == (res.feasible and res.delta_v <= settings.spacecraft.delta_v_left(st.mass_kg))


def test_cache_round_trip(settings, solver, tmp_path):
    env = make(settings, solver, cost_observation=True)
    env.reset(seed=5)
    path = solver.save(tmp_path / "legs.json")
    again = tours.LegSolver(settings, path)
    assert again.cache.keys() == solver.cache.keys() and len(again.cache) > 0
    leg = next(iter(solver.cache))
    assert again.cache[leg] == solver.cache[leg]
    # a cache written for other settings is not read
    other = tours.LegSolver(settings_of({**SMALL, "spacecraft": {"thrust_n": 0.5}}), path)
    assert not other.cache
    assert not list(tmp_path.glob("*.part"))


def test_greedy_and_beam_replay_with_the_environments_accounting(settings, solver):
    from agents.tour import replay

    start = tours.start_state(settings, 12)
    g = tours.greedy(settings, solver, start)
    b = tours.beam(settings, solver, start, width=3)
    env = make(settings, solver)
    for tour in (g, b):
        assert tour.failed is None
        assert replay(env, tour) == pytest.approx(tours.score(settings, tour), abs=1e-12)
        mass = settings.spacecraft.mass_kg
        for v in tour.visits:  # the rocket equation leg by leg
            mass *= math.exp(-v.delta_v / settings.spacecraft.exhaust_velocity)
        assert tour.mass_kg == pytest.approx(mass, rel=1e-12)
    with pytest.raises(ValueError, match="width"):
        tours.beam(settings, solver, start, width=0)


def test_a_leg_is_a_scenario(settings, solver, tmp_path):
    leg = tours.Leg("earth", solver.nearest("earth", tours.start_state(settings, 0).jd, ())[0],
                tours.start_state(settings, 0).jd, 700.0)
    res = solver.solve([leg])[0]
    path = tmp_path / "leg.toml"
    path.write_text(tours.leg_scenario(solver, leg, res))
    sc = load_scenario(str(path))
    tr = sc.transfer
    assert tr.arrival.name == leg.target and tr.tof_days == (700.0, 700.0)
    assert tr.max_accel == pytest.approx(settings.spacecraft.max_accel)
    p1, p2 = tr.arrival.state_si(leg.departure_jd + 700.0), solver.bodies[leg.target].state_si(leg.departure_jd + 700.0)
    np.testing.assert_allclose(p1, p2, rtol=1e-12)


def test_render_and_summary_json(settings, solver, tmp_path):
    env = make(settings, solver, render_mode="rgb_array")
    env.reset(seed=2)
    img = env.render()
    assert img.ndim == 3 and img.shape[2] == 3 and img.dtype == np.uint8
    json.dumps(env.summary(), allow_nan=False)
    out = tours.plot_tour(solver, env.state, tmp_path / "tour.png")
    assert out.stat().st_size > 0


def test_maskable_ppo_learns_a_step(settings, solver):
    from sb3_contrib import MaskablePPO

    model = MaskablePPO("MlpPolicy", make(settings, solver), n_steps=32, batch_size=16, seed=0, device="cpu")
    model.learn(total_timesteps=32)
    env = make(settings, solver)
    obs, _ = env.reset(seed=1)
    a = int(model.predict(obs, action_masks=env.action_masks(), deterministic=True)[0])
    assert env.action_masks()[a]


def test_any_sbdb_csv_drops_in(tmp_path):
    # a catalogue of one's own: the shipped export's header and ten of its rows, one renamed
    src = tours.TourSettings().catalogue_path().read_text().splitlines()
    rows = [src[0], *src[1:10], src[10].replace("Eros", "Erosion", 1) if "Eros" in src[10] else src[10]]
    path = tmp_path / "mine.csv"
    path.write_text("\n".join(rows) + "\n")
    s = settings_of({**SMALL, "catalogue": str(path)})
    solver = tours.LegSolver(s)
    assert len(solver.names) == 10
    env = AsteroidTourEnv(s, solver=solver, cost_observation=True)
    env.reset(seed=0)
    assert set(env.candidates) <= set(solver.names) and len(env.candidates) == 3
    # a different catalogue is a different leg cache
    assert s.solver_key() != settings_of(SMALL).solver_key()
    bad = tmp_path / "bad.csv"
    bad.write_text(src[0] + "\n" + src[1].replace("0.2229512647434280", "x", 1) + "\n")
    with pytest.raises(ValueError, match="bad.csv row 2"):
        tours.LegSolver(settings_of({**SMALL, "catalogue": str(bad)}))
