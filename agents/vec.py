"""Stable-Baselines3 on the natively batched environment.

SB3 drives its own ``VecEnv`` API (``step_async`` / ``step_wait``, auto-reset with the last
observation in ``infos[i]["terminal_observation"]``); :class:`BatchedVecEnv` puts that API over
:class:`envs.vector.BatchedRendezvousEnv`, whose same-step auto-reset is exactly SB3's, so SAC
or PPO train on ``num_envs`` one-step episodes per call of the numpy kernel instead of
``num_envs`` Python environments.
"""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv

from envs.vector import BatchedRendezvousEnv


class BatchedVecEnv(VecEnv):
    """An SB3 ``VecEnv`` of ``num_envs`` episodes of a batched rendezvous environment (the
    keyword arguments of :class:`envs.vector.BatchedRendezvousEnv`)."""

    def __init__(self, num_envs: int, seed: int | None = None, **env_kwargs) -> None:
        self.venv = BatchedRendezvousEnv(num_envs=num_envs, **env_kwargs)
        super().__init__(num_envs, self.venv.single_observation_space, self.venv.single_action_space)
        self._seed = seed
        self._actions = None

    def reset(self) -> np.ndarray:
        obs, _ = self.venv.reset(seed=self._seed)
        self._seed = None  # a seed is used once, as SB3's own VecEnvs do
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions, dtype=float).reshape(self.num_envs, -1)

    def step_wait(self):
        obs, rew, term, trunc, info = self.venv.step(self._actions)
        final = info["final_obs"]
        infos = [{"terminal_observation": final[i], "feasible": bool(info["feasible"][i]),
                  "delta_v_km_s": float(info["delta_v_km_s"][i]), "TimeLimit.truncated": False,
                  "episode": {"r": float(rew[i]), "l": 1, "t": 0.0}} for i in range(self.num_envs)]
        return obs, rew.astype(np.float32), term | trunc, infos

    def seed(self, seed: int | None = None):
        self._seed = seed
        return [seed] * self.num_envs

    def close(self) -> None:
        self.venv.close()

    def get_attr(self, attr_name, indices=None):
        return [getattr(self.venv, attr_name)] * len(self._indices(indices))

    def set_attr(self, attr_name, value, indices=None) -> None:
        setattr(self.venv, attr_name, value)

    def env_method(self, method_name, *args, indices=None, **kwargs):
        return [getattr(self.venv, method_name)(*args, **kwargs)] * len(self._indices(indices))

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False] * len(self._indices(indices))

    def _indices(self, indices):
        if indices is None:
            return range(self.num_envs)
        return [indices] if isinstance(indices, int) else indices
