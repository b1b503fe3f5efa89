"""``shaping/AsteroidTour-v0``: a multi-asteroid low-thrust tour, one shaped leg per step.

A spacecraft (:class:`shaping.missions.tour.TourSpacecraft`) leaves Earth at a departure epoch
drawn from the window (a lattice of ``epoch_step_days``) and visits bodies of a catalogue. Each
step picks, as one discrete action, the next body among the ``candidates`` nearest not-yet-
visited ones, a time of flight bin and a stay bin:
``action = (candidate * n_tof + tof_bin) * n_stay + stay_bin``; the last action
(``env.stop_action``) ends the tour where it is. The leg is solved by
:class:`shaping.missions.tour.LegSolver` (the batched shape NLP, IPOPT for the legs it leaves
near the limit; every leg cached). Rewards (docs/rl.md, "Asteroid tours"):

* a flown leg: ``1 - 0.1 x propellant / propellant carried`` (bodies first, the mass left as the
  tie-break, GTOC 5's objective);
* an infeasible leg, a leg that needs more propellant than is left, or a masked action:
  ``-infeasible_penalty`` (0.5), and the episode ends (``info["failed"]`` says why);
* the stop action: 0, and the episode ends (``info["stopped"]``): a tour ends when its designer
  says so, as a search's does when it finds no leg worth flying.

The episode also ends when no leg is left to try (the mission time is spent, or every candidate
is out of reach). ``action_masks()`` (as sb3-contrib's MaskablePPO reads it) marks the stop
action always valid, and a leg's action valid when its candidate exists (visited bodies are
never candidates) and its leg arrives before the mission's end. Whether a leg can be flown at
all is known only once it is solved: with ``cost_observation=True`` each step solves all the
candidates' legs (``candidates x n_tof`` solves, cached), the observation carries their
delta-V and the mask also drops the legs that are infeasible or need more propellant than is
left. The cheap features (the orbit distance
among them) are estimates, never used to mask: they are not bounds.

Observation (float32): 8 global values (mission time used, propellant left, bodies visited / 10,
the current orbit's a [AU], e, i [rad], delta-V left / 30 km/s, the time left / the mission), then
per candidate ``8 + 2 n_tof`` values (valid, orbit distance / 10 km/s, delta a [AU], |delta e|,
relative inclination [rad], cos and sin of the in-plane angle from the spacecraft to the body
now, the distance now [AU], then per time of flight the chord to the body's position at arrival
[AU] and whether it fits the mission), plus ``n_tof`` solved delta-V / 10 km/s (-1: infeasible)
with the cost observation. Padding candidates are zeros.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import gymnasium
import numpy as np
from gymnasium import spaces

from shaping.core.constants import AU
from shaping.missions.tour import (
    Leg,
    LegSolver,
    TourSettings,
    TourSpacecraft,
    TourState,
    fly,
    leg_reward,
    score,
    start_state,
    time_fits,
    tour_summary,
)
from shaping.models import HELIOCENTRIC as _U

#: Reward of an infeasible leg or a masked action (the episode then ends).
INFEASIBLE_PENALTY = 0.5

GLOBAL_FEATURES = 8

#: The observation's box: every feature is clipped to +-OBS_BOUND (they are of order one).
OBS_BOUND = 10.0

#: Solvers shared by the environments of one process (one leg cache per settings and file).
_SOLVERS: dict[tuple, LegSolver] = {}


def shared_solver(settings: TourSettings, cache_path: str | Path | None = None) -> LegSolver:
    """The process's :class:`LegSolver` for ``settings`` (and cache file), built once."""
    key = (settings, None if cache_path is None else str(Path(cache_path).resolve()))
    if key not in _SOLVERS:
        _SOLVERS[key] = LegSolver(settings, cache_path)
    return _SOLVERS[key]


def settings_of(settings) -> TourSettings:
    """A :class:`TourSettings` from itself, a dict of its fields or None (the defaults); an
    unknown key raises naming it."""
    if isinstance(settings, TourSettings):
        return settings
    d = dict(settings or {})
    unknown = set(d) - set(TourSettings.__dataclass_fields__)
    if unknown:
        raise ValueError(f"tour.{sorted(unknown)[0]}: unknown key")
    if isinstance(d.get("spacecraft"), dict):
        sc = d["spacecraft"]
        bad = set(sc) - set(TourSpacecraft.__dataclass_fields__)
        if bad:
            raise ValueError(f"tour.spacecraft.{sorted(bad)[0]}: unknown key")
        d["spacecraft"] = TourSpacecraft(**sc)
    return TourSettings(**d)


def play(env: AsteroidTourEnv, choose, seed: int | None = None, options: dict | None = None) -> list:
    """One episode of ``env`` from ``reset(seed, options)``, each action ``choose(obs, mask)``
    (``mask``: :meth:`AsteroidTourEnv.action_masks`): the list of ``(observation, reward)``
    after each step, the reset's observation first with reward None."""
    obs, _ = env.reset(seed=seed, options=options)
    out, done = [(obs, None)], False
    while not done:
        mask = env.action_masks()
        if not mask.any():
            break
        obs, r, term, trunc, _ = env.step(choose(obs, mask))
        out.append((obs, r))
        done = term or trunc
    return out


def random_valid(rng: np.random.Generator):
    """A chooser for :func:`play`: a uniformly random valid action."""
    return lambda obs, mask: int(rng.choice(np.flatnonzero(mask)))


class AsteroidTourEnv(gymnasium.Env):
    """See the module docstring. ``settings``: a :class:`TourSettings` or a dict of its fields;
    ``cache_path``: a JSON file the leg cache is read from (and written to by :meth:`save_cache`)."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 1}

    def __init__(self, settings=None, cost_observation: bool = False, cache_path: str | Path | None = None,
                 infeasible_penalty: float = INFEASIBLE_PENALTY, render_mode: str | None = None,
                 solver: LegSolver | None = None) -> None:
        self.settings = settings_of(settings)
        if not isinstance(cost_observation, bool):
            raise ValueError(f"cost_observation: expected True or False, got {cost_observation!r}")
        if not (isinstance(infeasible_penalty, int | float) and math.isfinite(infeasible_penalty)
                and infeasible_penalty >= 0):
            raise ValueError(f"infeasible_penalty: expected a finite number >= 0, got {infeasible_penalty!r}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode: expected None or 'rgb_array', got {render_mode!r}")
        self.cost_observation = cost_observation
        self.infeasible_penalty = float(infeasible_penalty)
        self.render_mode = render_mode
        self.solver = solver if solver is not None else shared_solver(self.settings, cache_path)
        s = self.settings
        self.n_tof, self.n_stay, self.k = len(s.tof_days), len(s.stay_days), s.candidates
        self.per_candidate = 8 + 2 * self.n_tof + (self.n_tof if cost_observation else 0)
        n_obs = GLOBAL_FEATURES + self.k * self.per_candidate
        self.observation_space = spaces.Box(-OBS_BOUND, OBS_BOUND, shape=(n_obs,), dtype=np.float32)
        #: The last action: end the tour where it is.
        self.stop_action = self.k * self.n_tof * self.n_stay
        self.action_space = spaces.Discrete(self.stop_action + 1)
        self.state: TourState | None = None
        self._candidates: list[str] = []
        self._costs: np.ndarray | None = None
        self._mask = np.zeros(self.action_space.n, bool)

    # -- gymnasium --------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = dict(options or {})
        index = options.pop("departure_index", None)
        if options:
            raise ValueError(f"options.{sorted(options)[0]}: unknown key (departure_index)")
        if index is None:
            index = int(self.np_random.integers(self.settings.departures))
        self.state = start_state(self.settings, int(index))
        self._refresh()
        return self._observation(), self._info()

    def step(self, action):
        if self.state is None:
            raise RuntimeError("step: call reset() first")
        a = self._action(action)
        if a == self.stop_action and self._mask[a]:
            self._mask[:] = False
            info = self._info()
            info["stopped"] = True
            return self._observation(), 0.0, True, False, info
        if not self._mask[a]:
            if a == self.stop_action:
                return self._fail(f"action {a}: the tour has ended")
            k, j, st = self.decode(a)
            why = ("no candidate at this slot" if k >= len(self._candidates) else
                   "the action is masked (visited, out of reach or past the mission's end)")
            return self._fail(f"action {a}: {why}")
        k, j, st = self.decode(a)
        leg = Leg(self.state.body, self._candidates[k], self.state.jd, self.settings.tof_days[j])
        res = self.solver.solve([leg])[0]
        nxt = fly(self.settings, self.state, leg, res, self.settings.stay_days[st])
        if nxt.failed is not None:
            return self._fail(nxt.failed)
        self.state = nxt
        reward = leg_reward(self.settings, nxt.visits[-1])
        self._refresh()
        terminated = not self._mask[:-1].any()  # no leg left to try
        info = self._info()
        info["leg"] = {"target": leg.target, "tof_days": leg.tof_days, "delta_v_km_s": res.delta_v / 1e3,
                       "propellant_kg": nxt.visits[-1].propellant_kg}
        return self._observation(), float(reward), terminated, False, info

    def action_masks(self) -> np.ndarray:
        """Which actions are valid now (see the module docstring)."""
        return self._mask.copy()

    def render(self):
        if self.render_mode != "rgb_array" or self.state is None:
            return None
        from shaping.missions.tour import tour_figure

        return tour_figure(self.solver, self.state)

    # -- helpers ----------------------------------------------------------------------------
    def decode(self, action: int) -> tuple[int, int, int]:
        """``(candidate, tof bin, stay bin)`` of a leg's flat action (not the stop action)."""
        if not 0 <= int(action) < self.stop_action:
            raise ValueError(f"action: {action} is not a leg's action (0..{self.stop_action - 1})")
        k, rest = divmod(int(action), self.n_tof * self.n_stay)
        j, s = divmod(rest, self.n_stay)
        return k, j, s

    def encode(self, candidate: int, tof_bin: int, stay_bin: int) -> int:
        return (candidate * self.n_tof + tof_bin) * self.n_stay + stay_bin

    @property
    def candidates(self) -> list[str]:
        """The bodies the candidate slots hold now, nearest first."""
        return list(self._candidates)

    def summary(self) -> dict:
        """The tour so far (:func:`shaping.missions.tour.tour_summary`)."""
        return tour_summary(self.settings, self.state)

    def save_cache(self, path: str | Path | None = None) -> Path:
        return self.solver.save(path)

    def _action(self, action) -> int:
        arr = np.asarray(action)
        if arr.size != 1 or not np.issubdtype(arr.dtype, np.number) or not np.all(np.isfinite(arr)):
            raise ValueError(f"action: expected one integer in [0, {self.action_space.n}), got {action!r}")
        value = float(arr.reshape(()))
        if value != int(value) or not 0 <= int(value) < self.action_space.n:
            raise ValueError(f"action: expected one integer in [0, {self.action_space.n}), got {action!r}")
        return int(value)

    def _fail(self, why: str):
        self.state = replace(self.state, failed=why)
        self._mask[:] = False
        info = self._info()
        return self._observation(), -self.infeasible_penalty, True, False, info

    def _refresh(self) -> None:
        s, st = self.settings, self.state
        self._candidates = self.solver.nearest(st.body, st.jd, st.visited)
        dv_left = s.spacecraft.delta_v_left(st.mass_kg)
        mask = np.zeros((self.k, self.n_tof, self.n_stay), bool)
        self._costs = None
        if self.cost_observation:
            legs = [Leg(st.body, name, st.jd, tof) for name in self._candidates for tof in s.tof_days]
            res = self.solver.solve(legs)
            self._costs = np.full((self.k, self.n_tof), np.inf)
            for i, r in enumerate(res):
                if r.feasible:
                    self._costs[i // self.n_tof, i % self.n_tof] = r.delta_v
        for k in range(len(self._candidates)):
            for j, tof in enumerate(s.tof_days):
                ok = time_fits(s, st, tof)
                if self._costs is not None:
                    ok = ok and self._costs[k, j] <= dv_left
                mask[k, j, :] = ok
        self._mask = np.append(mask.reshape(-1), True)  # the stop action is always valid

    def _observation(self) -> np.ndarray:
        s, st = self.settings, self.state
        sc = s.spacecraft
        states = self.solver.states(st.jd)
        a, e, h = self.solver.orbits(st.jd)
        i0 = self.solver.index(st.body)
        r0 = states[i0, :3]
        a0, e0, h0 = a[i0], e[i0], h[i0]
        inc0 = math.acos(np.clip(h0[2] / np.linalg.norm(h0), -1.0, 1.0))
        used = (st.jd - st.start_jd) / s.mission_days
        out = [used, (st.mass_kg - sc.dry_mass_kg) / sc.propellant_kg, st.bodies / 10.0, a0,
               float(np.linalg.norm(e0)), inc0, sc.delta_v_left(st.mass_kg) / 30e3, max(0.0, 1.0 - used)]
        per = np.zeros((self.k, self.per_candidate))
        mask = self._mask[:-1].reshape(self.k, self.n_tof, self.n_stay)
        for k, name in enumerate(self._candidates):
            i1 = self.solver.index(name)
            r1, a1, e1, h1 = states[i1, :3], a[i1], e[i1], h[i1]
            di = math.acos(np.clip(h1 @ h0 / (np.linalg.norm(h1) * np.linalg.norm(h0)), -1.0, 1.0))
            phase = math.atan2(np.cross(r0, r1) @ (h0 / np.linalg.norm(h0)), r0 @ r1)
            row = [float(mask[k].any()), self.solver.distance(st.body, name, st.jd) * _U.V / 10e3, a1 - a0,
                   float(np.linalg.norm(e1 - e0)), di, math.cos(phase), math.sin(phase), float(np.linalg.norm(r1 - r0))]
            for tof in s.tof_days:
                pos = self.solver.bodies[name].state_si(st.jd + tof)[:3] / AU
                row += [float(np.linalg.norm(pos - r0)), float(time_fits(s, st, tof))]
            if self._costs is not None:
                row += [c / 10e3 if math.isfinite(c) else -1.0 for c in self._costs[k]]
            per[k] = row
        obs = np.concatenate([np.asarray(out, float), per.reshape(-1)])
        return np.clip(obs, -OBS_BOUND, OBS_BOUND).astype(np.float32)

    def _info(self) -> dict:
        st = self.state
        return {"body": st.body, "jd": st.jd, "mass_kg": st.mass_kg, "bodies": st.bodies,
                "score": score(self.settings, st), "failed": st.failed, "candidates": list(self._candidates),
                "action_mask": self._mask.copy()}
