"""A natively batched rendezvous environment: ``num_envs`` one-step episodes per ``step`` in numpy.

Same problems, observation, action and reward as :class:`envs.rendezvous.ShapingRendezvousEnv`
(the task distribution is sampled in arrays, the shape evaluated by :mod:`shaping.batch`, the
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

import math

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from shaping import KeplerianBody, Transfer, build_shape, get_body
from shaping.batch import BatchBoundary, BatchShape, departure_states, orbit_parameters, tof_reference
from shaping.boundary import arrival_parameters, cartesian_to_cylindrical
from shaping.constants import DAY, JD_J2000
from shaping.epochs import iso_to_jd
from shaping.families import family_spec
from shaping.models import HELIOCENTRIC as _U

from .rendezvous import ACTION_MAPS, MAX_REV_OFFSET, OBS_DIMS, deviation_maps, rewards
from .tasks import TaskDistribution, budget_ratio, tof_reference_days

_DEG = math.pi / 180.0


def checked_action(action, space) -> np.ndarray:
    """``action`` as a float array of ``space``'s shape, finite (a ``ValueError`` otherwise)."""
    action = np.asarray(action, dtype=float)
    if action.shape != space.shape:
        raise ValueError(f"action: expected shape {space.shape}, got {action.shape}")
    if not np.all(np.isfinite(action)):
        raise ValueError("action: contains NaN or infinite entries")
    return action


class Engine:
    """The numerics both environments share: one shape model prepared for batches
    (:class:`shaping.batch.BatchShape`), the action maps and the reward, over problems held as
    arrays (from the task distribution, :meth:`sample`, or from transfers, :meth:`from_transfers`)."""

    def __init__(self, method: str, orders, nodes: int, n_app: int, task: TaskDistribution,
                 dv_scale_km_s: float, penalty: float, invalid_reward: float, version: int = 0) -> None:
        if dv_scale_km_s <= 0 or penalty < 0 or invalid_reward <= 0:
            raise ValueError("dv_scale_km_s and invalid_reward must be > 0 and penalty >= 0")
        if version not in ACTION_MAPS:
            raise ValueError(f"version: expected one of {sorted(ACTION_MAPS)}, got {version!r}")
        self.shape = build_shape(method, tuple(orders), int(nodes))
        self.kernel = BatchShape(self.shape, int(n_app))
        self._hinv = [hinv for _, hinv in deviation_maps(self.shape)]
        self.version = version
        self.action_map = ACTION_MAPS[version]
        self.dv_scale, self.penalty, self.invalid_reward = dv_scale_km_s * 1e3, penalty, invalid_reward
        self.task_distribution = task
        earth = get_body("earth")
        self._earth = np.asarray(earth.linear_elements(JD_J2000), dtype=float)
        self._earth_a = earth.semi_major_axis
        self._window = tuple(iso_to_jd(d) for d in task.departure_window)
        self._target = get_body(task.target) if task.kind == "window" else None

    def sample(self, rng: np.random.Generator, n: int) -> dict:
        """``n`` problems drawn from the task distribution (kinds "sampled" and "window"), as arrays."""
        td = self.task_distribution
        if td.kind not in ("sampled", "window"):
            raise ValueError(f"task.kind: batched sampling draws 'sampled' or 'window' tasks, got {td.kind!r}")
        jd0 = rng.uniform(*self._window, n)
        amax = np.exp(rng.uniform(*np.log(td.max_accel), n))
        if self._target is None:
            a = rng.uniform(*td.a_au, n)
            els = (a, rng.uniform(*td.e, n), rng.uniform(*td.i_deg, n) * _DEG, rng.uniform(0, 360, n) * _DEG,
                   rng.uniform(0, 360, n) * _DEG, rng.uniform(0, 360, n) * _DEG)
            target = orbit_parameters(*els)
        else:
            a = np.full(n, self._target.semi_major_axis)
            target = np.array([self._target.linear_elements(float(j)) for j in jd0])
        dep = departure_states(self._earth, (jd0 - JD_J2000) * (DAY / _U.TIME))
        if td.tof_days is not None:
            bounds = np.tile(np.asarray(td.tof_days, float) * DAY / _U.TIME, (n, 1))
        else:
            t_ref = tof_reference_days(td.tof_model, a, target[:, 4], amax)
            bounds = np.column_stack([td.tof_factor[0] * t_ref, td.tof_factor[1] * t_ref]) * DAY / _U.TIME
        tref = tof_reference(self._earth_a, a, amax / _U.A, bounds)
        return {"jd0": jd0, "amax": amax, "target": target, "boundary": BatchBoundary(dep, target, bounds, tref)}

    @staticmethod
    def take(b: dict, idx) -> dict:
        """The problems ``idx`` of a batch (an index array or slice)."""
        return {k: (v.take(idx) if k == "boundary" else v[idx]) for k, v in b.items() if not k.startswith("_")}

    def transfer(self, b: dict, i: int):
        """Problem ``i`` of a sampled batch as a :class:`shaping.Transfer` (for the NLP)."""
        q = b["target"][i]
        td = self.task_distribution
        if self._target is not None:
            target = self._target
        else:
            target = KeplerianBody("sampled", float(q[0]), float(q[2]), float(q[4]), float(q[6]), float(q[8]),
                                   float(q[10]), float(b["jd0"][i]))
        lo, hi = (float(v) * _U.TIME / DAY for v in b["boundary"].tof_bounds[i])
        if td.tof_days is not None:
            lo, hi = td.tof_days
        return Transfer(get_body("earth"), target, float(b["jd0"][i]), (lo, hi), "auto", float(b["amax"][i]),
                        name=f"earth-{target.name}")

    @staticmethod
    def from_transfers(transfers) -> dict | None:
        """The problems of :class:`shaping.Transfer` objects as arrays (None when a target is not
        on an orbit, e.g. a fixed point, or a limit is missing: the caller keeps the NLP's path)."""
        deps, targets, bounds, tref, amax, n_rev = [], [], [], [], [], []
        for tr in transfers:
            kind, q = arrival_parameters(tr.arrival, tr.departure_jd)
            if kind != "orbit" or tr.max_accel is None:
                return None
            deps.append([float(v) for v in cartesian_to_cylindrical(*tr.departure.state(tr.departure_jd))])
            targets.append(q)
            bounds.append(tr.tof_bounds)
            tref.append(tr.tof_estimate())
            amax.append(tr.max_accel)
            n_rev.append(tr.n_rev)
        fixed = None if any(k == "auto" for k in n_rev) else n_rev
        return {"jd0": np.array([tr.departure_jd for tr in transfers]), "amax": np.array(amax),
                "target": np.array(targets),
                "boundary": BatchBoundary(np.array(deps), np.array(targets), np.array(bounds), np.array(tref), fixed)}

    def observe(self, b: dict) -> np.ndarray:
        """The observation of :meth:`envs.rendezvous.ShapedTask.observation`, batched."""
        bm = b["boundary"]
        d = bm.departure
        a = bm.arrival(bm.tof_ref)
        q = b["target"]
        lo, hi = bm.tof_bounds[:, 0], bm.tof_bounds[:, 1]
        cols = [d[:, 0], np.cos(d[:, 1]), np.sin(d[:, 1]), 10 * d[:, 2], 10 * d[:, 3], d[:, 4], 10 * d[:, 5],
                a[:, 0], np.cos(a[:, 1]), np.sin(a[:, 1]), 10 * a[:, 2], 10 * a[:, 3], a[:, 4], 10 * a[:, 5],
                (a[:, 1] - d[:, 1]) / (2 * math.pi) / 10, bm.n_rev / 10,
                q[:, 0] / 2.5, q[:, 2], q[:, 4] / 0.25, np.cos(q[:, 6]), np.sin(q[:, 6]), np.cos(q[:, 8]),
                np.sin(q[:, 8]), np.cos(q[:, 10]), np.sin(q[:, 10]), np.log10(b["amax"] / 1e-4),
                lo * _U.TIME / DAY / 1000, hi * _U.TIME / DAY / 1000, bm.tof_ref * _U.TIME / 86400 / 1000]
        if self.version >= 2:
            cols.append(np.log10(budget_ratio(q[:, 0], q[:, 4], b["amax"], hi * _U.TIME / DAY)))
        obs = np.column_stack(cols).astype(np.float32)
        return np.clip(np.nan_to_num(obs), -10, 10)

    def decode(self, actions: np.ndarray, b: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(n_rev, X, T)`` of a batch of actions (as :meth:`envs.rendezvous.ShapedTask.decode`)."""
        bm = b["boundary"]
        a = np.clip(np.asarray(actions, dtype=float), -1.0, 1.0)
        n_rev = np.maximum(0, bm.n_rev + np.rint(a[:, -1] * (MAX_REV_OFFSET + 0.49)).astype(int))
        lo, hi = bm.tof_bounds[:, 0], bm.tof_bounds[:, 1]
        T = lo + (a[:, -2] + 1.0) / 2.0 * (hi - lo)
        X = self.paper_guess(b, n_rev)
        devs = self.kernel.split(a[:, :-2])
        X = X + np.concatenate([self.action_map.deviation(d, q) @ hinv.T
                                for q, (hinv, d) in enumerate(zip(self._hinv, devs, strict=True))], axis=1)
        return n_rev, X, T

    def paper_guess(self, b: dict, n_rev: np.ndarray) -> np.ndarray:
        """The papers' cubic guess at T_APP for ``n_rev`` revolutions (memoised per batch and
        revolution choice: a one-problem batch is stepped many times)."""
        memo = b.setdefault("_guess", {})
        key = n_rev.tobytes()
        if key not in memo:
            if len(memo) > 8:
                memo.clear()
            bm = b["boundary"]
            memo[key] = self.kernel.paper_guess(bm.conditions(bm.tof_ref, n_rev))
        return memo[key]

    def evaluate(self, actions: np.ndarray, b: dict) -> dict:
        """Delta-V (m/s), peak |a| / a_max, physical and feasible flags of a batch of actions."""
        n_rev, X, T = self.decode(actions, b)
        ev = self.kernel.evaluate(b["boundary"].conditions(T, n_rev), X, T)
        with np.errstate(all="ignore"):
            peak = np.max(ev["accel"], axis=1) * _U.A
        phys = ev["physical"]
        ratio = np.where(phys, peak / b["amax"], np.inf)
        return {"delta_v": np.where(phys, ev["delta_v"] * _U.V, np.inf), "max_accel_ratio": ratio, "physical": phys,
                "tof_days": T * _U.TIME / DAY, "n_rev": n_rev, "X": X, "r": ev["r"],
                "nonfinite": 1.0 - np.mean(np.isfinite(ev["accel"]), axis=1)}

    def rewards(self, ev: dict) -> tuple[np.ndarray, np.ndarray]:
        """Rewards and feasibility (:func:`envs.rendezvous.rewards`)."""
        return rewards(ev, self.dv_scale, self.penalty, self.invalid_reward, self.version, self.kernel.weights)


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
        self.method, self.orders, self.nodes, self.n_app = method, tuple(orders), int(nodes), int(n_app)
        self.engine = Engine(method, self.orders, self.nodes, self.n_app, self.task_distribution, dv_scale_km_s,
                             penalty, invalid_reward, version)
        self.shape = self.engine.shape
        self.single_observation_space = spaces.Box(-10.0, 10.0, (OBS_DIMS[version],), np.float32)
        self.single_action_space = spaces.Box(-1.0, 1.0, (self.shape.n_free + 2,), np.float32)
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._obs = None
        self._batch = None

    def reset(self, *, seed: int | list | None = None, options: dict | None = None):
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
