"""A natively batched rendezvous environment: ``num_envs`` one-step episodes per ``step`` in numpy.

Same problems, observation, action and reward as :class:`envs.rendezvous.ShapingRendezvousEnv`
(the task distribution is sampled in arrays, the shape evaluated by :mod:`shaping.shapes.batch`, the
same kernels as the NLP), so a policy trained on one runs on the other. Every episode ends
after its step; the environment resets the finished episodes in the same call
(``AutoresetMode.SAME_STEP``) and returns the new problems' observations, the last
observations in ``info["final_obs"]``.

>>> import gymnasium as gym, envs
>>> venv = gym.make_vec("shaping/BezierRendezvous-v0", num_envs=4, vectorization_mode="vector_entry_point")
>>> obs, info = venv.reset(seed=0)
>>> obs.shape
(4, 29)
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from shaping.shapes.families import ShapeSpec, family_spec

from .engine import OBS_DIMS, Engine, checked_action, checked_options
from .tasks import TaskDistribution


class BatchedRendezvousEnv(VectorEnv):
    """``num_envs`` shaping rendezvous problems per step (see the module docstring).

    Arguments as :class:`envs.rendezvous.ShapingRendezvousEnv`, plus ``num_envs``. The task
    distribution must have ``kind = "sampled"`` (targets on sampled two-body orbits) or
    ``"window"`` (a built-in orbiting body).
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(self, num_envs: int = 1, method: str = "bezier", orders=None, nodes: int = 90, n_app: int = 300,
                 task: TaskDistribution | dict | None = None, dv_scale_km_s: float = 10.0, penalty: float = 1.0,
                 invalid_reward: float = 20.0, version: int = 0) -> None:
        if not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs: expected a whole number >= 1, got {num_envs!r}")
        if orders is None:
            orders = family_spec(method).default_orders
        self.task_distribution = TaskDistribution.from_dict(task, version)
        if self.task_distribution.kind not in ("sampled", "window"):
            raise ValueError(f"task.kind: the batched environment samples 'sampled' or 'window' tasks, "
                             f"got {self.task_distribution.kind!r}")
        self.num_envs = num_envs
        self.shape_spec, self.n_app = ShapeSpec(method, tuple(orders), nodes), int(n_app)
        self.method, self.orders, self.nodes = self.shape_spec.method, self.shape_spec.orders, self.shape_spec.nodes
        self.engine = Engine(self.shape_spec, self.n_app, self.task_distribution, dv_scale_km_s, penalty,
                             invalid_reward, version)
        self.shape = self.engine.shape
        self.single_observation_space = spaces.Box(-10.0, 10.0, (OBS_DIMS[version],), np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, (self.shape.n_free + 2,), np.float32)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._obs = None
        self._batch = None

    def reset(self, *, seed: int | list | None = None, options: dict | None = None):
        checked_options(options, ())  # the problems come from the task distribution
        if isinstance(seed, list):
            seed = seed[0]
        super().reset(seed=seed)
        self._batch = self.engine.sample(self.np_random, self.num_envs)
        self._obs = self.engine.observe(self._batch)
        return self._obs, {"n_rev_eq5": self._batch["boundary"].n_rev.copy()}

    def step(self, actions):
        if self._batch is None:
            raise RuntimeError("step: call reset() first")
        actions = checked_action(actions, self.action_space)
        ev = self.engine.evaluate(actions, self._batch)
        rew, feasible = self.engine.rewards(ev)
        final_obs = self._obs
        info = {"delta_v_km_s": ev["delta_v"] / 1e3, "max_accel_ratio": ev["max_accel_ratio"],
                "feasible": feasible, "tof_days": ev["tof_days"], "n_rev": ev["n_rev"]}
        # every episode ended: the next problems, in the same call (SAME_STEP autoreset)
        self._batch = self.engine.sample(self.np_random, self.num_envs)
        self._obs = self.engine.observe(self._batch)
        terminated = np.ones(self.num_envs, dtype=bool)
        info["final_obs"] = final_obs.copy()
        info["final_info"] = {k: v for k, v in info.items() if k != "final_obs"}
        return (self._obs, rew.astype(np.float64), terminated, np.zeros(self.num_envs, dtype=bool), info)
