"""The shaping rendezvous environment: one step chooses the whole shape.

The problem, its observation and the action-to-decision-vector map live in
:class:`ShapedTask`, which :mod:`agents.warmstart` reuses so that a trained policy produces
an ``x0`` for exactly the decision vector of :class:`shaping.ShapingProblem`.
"""

from __future__ import annotations

import math
from dataclasses import replace

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from shaping import ShapeSpec, ShapingProblem, SolverOptions, Transfer
from shaping.models import HELIOCENTRIC as _U
from shaping.shapes.families import family_spec

from .engine import (
    ACTION_MAPS,
    MAX_REV_OFFSET,
    OBS_DIMS,
    Engine,
    checked_action,
    checked_options,
    deviation_maps,
    reward,
)
from .tasks import TaskDistribution, budget_ratio


class ShapedTask:
    """A transfer with its shaping problems for the N_rev candidates of the action.

    Parameters
    ----------
    transfer
        The problem (``n_rev = "auto"`` is resolved by eq. (5) of Fan et al.).
    shape, n_app
        The shape (:class:`shaping.shapes.families.ShapeSpec`, fixed per environment, so the
        action dimension is fixed) and the points of its time-of-flight guess.
    max_iter, fallback
        IPOPT iteration limit of the task's NLP solves, and whether they try the fallback starts.
    """

    def __init__(self, transfer: Transfer, shape: ShapeSpec, n_app: int,
                 max_iter: int = 3000, fallback: bool = True, version: int = 0) -> None:
        self.action_map = ACTION_MAPS[version]
        self.version = version
        self.transfer = transfer
        self.shape = shape.build()
        self.options = SolverOptions(n_app=n_app, max_iter=max_iter,
                                     **({} if fallback else {"fallback_starts": ()}))
        base = ShapingProblem(transfer, self.shape, self.options)
        self.base = base
        self.n_rev0 = base.boundary.n_rev
        self._problems = {self.n_rev0: base}

    @property
    def action_dim(self) -> int:
        return self.shape.n_free + 2

    def _maps(self):
        """Per coordinate: H at the deviation points (shape values per free coefficient) and
        its inverse; constant per shape model."""
        if not hasattr(self, "_hinv"):
            maps = deviation_maps(self.shape)
            self._h, self._hinv = [h for h, _ in maps], [hinv for _, hinv in maps]
        return self._h, self._hinv

    def problem(self, n_rev: int) -> ShapingProblem:
        if n_rev not in self._problems:
            self._problems[n_rev] = ShapingProblem(replace(self.transfer, n_rev=n_rev), self.shape, self.options)
        return self._problems[n_rev]

    def observation(self) -> np.ndarray:
        """Normalised problem features (see the environment's table)."""
        bm = self.base.boundary
        d = bm.departure
        a = [float(v) for v in bm.arrival_state(bm.tof_ref)]
        lin = self.transfer.arrival.linear_elements(self.transfer.departure_jd)
        el = np.zeros(9) if lin is None else np.array([
            lin[0] / 2.5, lin[2], lin[4] / 0.25, math.cos(lin[6]), math.sin(lin[6]), math.cos(lin[8]),
            math.sin(lin[8]), math.cos(lin[10]), math.sin(lin[10])])
        lo, hi = self.transfer.tof_days
        amax = self.transfer.max_accel or 1e-3
        feats = [d[0], math.cos(d[1]), math.sin(d[1]), 10 * d[2], 10 * d[3], d[4], 10 * d[5],
                 a[0], math.cos(a[1]), math.sin(a[1]), 10 * a[2], 10 * a[3], a[4], 10 * a[5],
                 (a[1] - d[1]) / (2 * math.pi) / 10, self.n_rev0 / 10, *el, math.log10(amax / 1e-4),
                 lo / 1000, hi / 1000, bm.tof_ref * _U.TIME / 86400 / 1000]
        if self.version >= 2:
            a_au, inc = (1.5, 0.0) if lin is None else (lin[0], lin[4])
            feats.append(math.log10(float(budget_ratio(a_au, inc, amax, hi))))
        return np.clip(np.nan_to_num(np.asarray(feats, dtype=np.float32)), -10, 10)

    def decode(self, action) -> tuple[ShapingProblem, np.ndarray]:
        """The problem (chosen N_rev) and decision vector ``x = [X, T]`` of an action in [-1, 1]."""
        a = np.clip(np.asarray(action, dtype=float), -1.0, 1.0)
        n_rev = max(0, self.n_rev0 + int(np.rint(a[-1] * (MAX_REV_OFFSET + 0.49))))
        p = self.problem(n_rev)
        lo, hi = self.transfer.tof_bounds
        T = lo + (a[-2] + 1.0) / 2.0 * (hi - lo)
        x = p.x_paper.copy()
        _, hinv = self._maps()
        acts = np.split(a[:-2], np.cumsum(self.shape.sizes)[:-1])
        x[:-1] += np.concatenate([hi @ self.action_map.deviation(d, q) for q, (hi, d) in
                                  enumerate(zip(hinv, acts, strict=True))])
        x[-1] = T
        return p, x

    def in_box(self, problem: ShapingProblem, x: np.ndarray) -> bool:
        """Whether ``(problem, x)`` lies inside the action box: its action decodes back to it (no
        component clipped; T to 1e-6 of its range, as an optimum on a TOF bound sits up to
        IPOPT's tolerance outside it)."""
        p, x_back = self.decode(self.encode(problem, x))
        lo, hi = self.transfer.tof_bounds
        return bool(p.boundary.n_rev == problem.boundary.n_rev
                    and np.allclose(x_back[:-1], x[:-1], rtol=1e-8, atol=1e-10)
                    and abs(x_back[-1] - x[-1]) <= 1e-6 * (hi - lo))

    def encode(self, problem: ShapingProblem, x: np.ndarray) -> np.ndarray:
        """The action that decodes to ``(problem, x)`` (clipped to [-1, 1]): the inverse of
        :meth:`decode`, used to turn NLP optima into behaviour-cloning targets."""
        lo, hi = self.transfer.tof_bounds
        a = np.empty(self.action_dim)
        h, _ = self._maps()
        dx = problem.shape.split(x[:-1] - problem.x_paper[:-1])
        a[:-2] = np.concatenate([self.action_map.action(hk @ d, q)
                                 for q, (hk, d) in enumerate(zip(h, dx, strict=True))])
        a[-2] = 0.0 if hi == lo else 2.0 * (x[-1] - lo) / (hi - lo) - 1.0
        a[-1] = (problem.boundary.n_rev - self.n_rev0) / (MAX_REV_OFFSET + 0.49)
        return np.clip(a, -1.0, 1.0)


class ShapingRendezvousEnv(gym.Env):
    """Choose a shaped low-thrust rendezvous in one step.

    ## Description
    Each episode is one transfer problem drawn from a task distribution
    (:class:`envs.tasks.TaskDistribution`). The single action sets the free shape coefficients
    (as offsets from the papers' cubic initial guess), the time of flight and the revolution
    count; the shape is evaluated by the batched kernel of the shape model
    (:mod:`shaping.shapes.batch`, the NLP's own inverse dynamics on numpy arrays; equal to
    :meth:`shaping.ShapingProblem.evaluate` to 1e-10) and the episode ends.

    ## Observation Space
    ``Box(-10, 10, (29,), float32)`` (v2: 30):

    | index | feature | unit / scaling |
    |---|---|---|
    | 0-6 | departure r, cos, sin theta, z, r_dot, theta_dot, z_dot | AU; -; -; 10 AU; 10 AU/TU; rad/TU; 10 AU/TU |
    | 7-13 | arrival state at the reference TOF, same layout | same |
    | 14 | (theta_f - theta_i) / (2 pi) / 10 at the reference TOF | revolutions / 10 |
    | 15 | N_rev by eq. (5) / 10 | - |
    | 16-24 | target a / 2.5 AU, e, i / 0.25 rad, cos/sin of raan, argp, M at departure | zeros for a fixed point |
    | 25 | log10(a_max / 1e-4 m/s^2) | - |
    | 26-28 | TOF min, max, reference (T_APP) | 1000 days |
    | 29 (v2) | log10(Edelbaum's dV with the plane change / (a_max T_max)) | - (above 0: out of reach) |

    (TU = 58.13 days, the canonical time unit.)

    ## Action Space
    ``Box(-1, 1, (n_free + 2,), float32)``: for each coordinate q with n_q free coefficients, the
    deviations of the shape from the papers' cubic guess at n_q interior Chebyshev-spaced scaled
    times, ``s g(a)`` (:class:`ActionMap`): v0 ``g(a) = a`` with ``s`` = 0.75 AU (r), 3 rad
    (theta), 0.5 AU (z); v1 ``g(a) = sinh(8 a) / sinh(8)`` with ``s`` = 1.6 AU, 9.5 rad, 1.2 AU
    (the box holds the NLP optima of the default distribution); the free coefficients
    follow linearly (``x = x_paper + H^-1 (a s)``, H the shape's values at those points); the
    time of flight
    ``T = T_min + (a + 1) / 2 (T_max - T_min)``; the revolution offset ``round(1.49 a)`` in
    {-1, 0, 1} added to eq. (5)'s count (never below 0).

    ## Reward
    v0: ``-min(dV / dv_scale, 10) - penalty * min(max(0, max|a| / a_max - 1), 10)`` with the peak
    taken at the nodes (``dv_scale`` = 10 km/s, ``penalty`` = 1 by default); a non-physical shape
    (r <= 0 or non-finite at a node) gets ``-invalid_reward`` (20). Reward in [-20, 0].
    v1: ``-L``, ``L = ln(1 + dV / 1 km/s) + penalty ln(1 + max(0, ratio - 1))``, squashed smoothly
    above L = 15 to stay above -20; a shape with r < R_MIN (0.1 AU) or a non-finite value at a node
    gets ``-invalid_reward - 10 m / (1 + m)`` with m how far below R_MIN for how much of the flight
    (node-quadrature mean of ``(R_MIN - r) / R_MIN``) plus the non-finite fraction: a gradient on
    both sides (:func:`rewards`). Reward in (-30, 0].

    ## Starting State
    A problem drawn from the task distribution with the environment's generator.

    ## Episode End
    After one step (``terminated = True``).

    ## Arguments
    ``method`` (``"bezier"`` or ``"fourier"``), ``orders`` (r, theta, z), ``nodes``, ``n_app``,
    ``task`` (a :class:`TaskDistribution` or a dict of its fields), ``dv_scale_km_s`` (v0),
    ``penalty``, ``invalid_reward``, ``version`` (0 or 1; the ids fix it).

    ## Version History
    * v2: the time-of-flight window from Edelbaum's delta-V with the plane change instead of
      eq. (17)'s Hohmann estimate (``TaskDistribution.tof_model``; the share of problems the
      multistart oracle solves is in docs/rl.md) and the feasibility feature (index 29). Reward
      and action map of v1.
    * v1: the reward with a gradient and the sinh action map (issue 11); v0 kept for the shipped
      prior. Same observation, problems and action dimension.
    * v0: first version. Since the batched kernel, sampled and window problems are drawn in
      pools with the environment's generator: a seed gives a different problem than before
      (same distribution, observation, action and reward).

    >>> import gymnasium as gym, envs
    >>> env = gym.make("shaping/BezierRendezvous-v0")
    >>> obs, info = env.reset(seed=0)
    >>> obs.shape
    (29,)
    """

    metadata = {"render_modes": []}

    def __init__(self, method: str = "bezier", orders=None, nodes: int = 90, n_app: int = 300,
                 task: TaskDistribution | dict | None = None, dv_scale_km_s: float = 10.0,
                 penalty: float = 1.0, invalid_reward: float = 20.0, version: int = 0) -> None:
        super().__init__()
        self.version = version
        if orders is None:
            orders = family_spec(method).default_orders
        self.shape_spec, self.n_app = ShapeSpec(method, tuple(orders), nodes), int(n_app)
        self.task_distribution = TaskDistribution.from_dict(task, version)
        self.engine = Engine(self.shape_spec, self.n_app, self.task_distribution, dv_scale_km_s, penalty,
                             invalid_reward, version)
        n_free = self.engine.shape.n_free
        self.observation_space = spaces.Box(-10.0, 10.0, (OBS_DIMS[version],), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (n_free + 2,), np.float32)
        self.transfer: Transfer | None = None
        self._task: ShapedTask | None = None
        self._batch = None

    @property
    def method(self) -> str:
        return self.shape_spec.method

    @property
    def orders(self) -> tuple[int, ...]:
        return self.shape_spec.orders

    @property
    def nodes(self) -> int:
        return self.shape_spec.nodes

    @property
    def dv_scale(self) -> float:
        """The v0 reward's delta-V scale (m/s), kept by the engine."""
        return self.engine.dv_scale

    @property
    def penalty(self) -> float:
        return self.engine.penalty

    @property
    def invalid_reward(self) -> float:
        return self.engine.invalid_reward

    def new_task(self, transfer: Transfer) -> ShapedTask:
        return ShapedTask(transfer, self.shape_spec, self.n_app, version=self.version)

    #: Problems drawn per batch from the task distribution (the pool doubles from 1 after each
    #: seeded reset up to this, so a reset with a seed costs one draw).
    POOL = 256

    def _next_problem(self, seeded: bool) -> dict:
        """The next problem of the pool, drawn from the task distribution in batches with the
        environment's generator (deterministic in the seed and the episode count)."""
        if seeded or not hasattr(self, "_pool"):
            self._pool_size, self._pool, self._pool_next = 1, None, 0
        if self._pool is None or self._pool_next >= len(self._pool["jd0"]):
            self._pool = self.engine.sample(self.np_random, self._pool_size)
            self._pool_obs = self.engine.observe(self._pool)
            self._pool_next = 0
            self._pool_size = min(2 * self._pool_size, self.POOL)
        i = self._pool_next
        self._pool_next += 1
        self._pool_index = i
        return self.engine.take(self._pool, slice(i, i + 1))

    @property
    def task(self) -> ShapedTask | None:
        """The episode's problem with its shaping NLPs (:class:`ShapedTask`), built on first use:
        the environment itself evaluates shapes with the batched kernel (:class:`envs.vector.Engine`)."""
        if self.transfer is None and self._batch is not None:
            self.transfer = self.engine.transfer(self._pool, self._pool_index)
        if self._task is None and self.transfer is not None:
            self._task = self.new_task(self.transfer)
        return self._task

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._task = None
        given = checked_options(options, ("transfer",)).get("transfer")
        if given is not None and not isinstance(given, Transfer):
            raise TypeError(f"options['transfer']: expected a shaping Transfer, got {type(given).__name__}")
        if given is None and self.task_distribution.kind in ("sampled", "window"):
            self._batch, self.transfer = self._next_problem(seeded=seed is not None), None
            self._obs = self._pool_obs[self._pool_next - 1].copy()
            return self._obs.copy(), {"n_rev_eq5": int(self._batch["boundary"].n_rev[0])}
        self.transfer = given or self.task_distribution.sample(self.np_random)
        self._batch = self.engine.from_transfers([self.transfer])
        if self._batch is None:  # a target off any orbit (a fixed point): the NLP's own path
            self._obs = self.task.observation()
            return self._obs.copy(), {"n_rev_eq5": self.task.n_rev0}
        self._obs = self.engine.observe(self._batch)[0]
        return self._obs.copy(), {"n_rev_eq5": int(self._batch["boundary"].n_rev[0])}

    def step(self, action):
        if self.transfer is None and self._batch is None:
            raise RuntimeError("step: call reset() first")
        action = checked_action(action, self.action_space)
        if self._batch is None:
            problem, x = self.task.decode(action)
            ev = problem.evaluate(x)
            ratio = ev["max_accel_ratio"]
            r, feasible = reward(ev, self.dv_scale, self.penalty, self.invalid_reward, self.version,
                                 problem.weights)
            info = {"delta_v_km_s": ev["delta_v"] / 1e3 if ev["physical"] else math.inf,
                    "max_accel_ratio": ratio, "feasible": feasible, "tof_days": float(ev["tof_days"]),
                    "n_rev": problem.boundary.n_rev, "x": x}
            return self._obs.copy(), float(r), True, False, info
        ev = self.engine.evaluate(action[None, :], self._batch)
        rew, feasible = self.engine.rewards(ev)
        phys = bool(ev["physical"][0])
        x = np.concatenate([ev["X"][0], [ev["tof_days"][0] * 86400.0 / _U.TIME]])
        info = {"delta_v_km_s": float(ev["delta_v"][0]) / 1e3 if phys else math.inf,
                "max_accel_ratio": float(ev["max_accel_ratio"][0]) if phys else math.inf,
                "feasible": bool(feasible[0]), "tof_days": float(ev["tof_days"][0]), "n_rev": int(ev["n_rev"][0]),
                "x": x}
        return self._obs.copy(), float(rew[0]), True, False, info
