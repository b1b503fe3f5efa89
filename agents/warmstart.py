"""The learned warm start: a trained policy's action decoded into an ``x0`` for the shaping NLP."""

from __future__ import annotations

import json
import time
from importlib import resources
from pathlib import Path

import numpy as np

from envs import ShapedTask, reward
from shaping import ShapeSpec, Transfer

#: The prior shipped with the package (Bezier 12/12/8 on 90 nodes, the default distribution).
SHIPPED = "bezier"


def shipped_prior_path() -> Path:
    return Path(str(resources.files("agents") / "data" / f"prior_{SHIPPED}.zip"))


class LearnedPrior:
    """Load an SB3 model (``model.zip`` with its ``prior.json`` beside it, or the shipped prior)
    and produce warm starts.

    :param model_path: the ``.zip`` saved by ``shaping-rl train``; None for the shipped prior.
    :param max_iter: IPOPT iteration limit of the solves.
    :param fallback: whether the solves try the fallback starts.
    """

    def __init__(self, model_path: str | Path | None = None, max_iter: int = 3000, fallback: bool = True) -> None:
        from stable_baselines3 import PPO, SAC, TD3

        path = Path(model_path) if model_path is not None else shipped_prior_path()
        if not path.exists():
            raise ValueError(f"model: no such file {str(path)!r}")
        shipped = path.stem.startswith("prior_")
        meta_path = path.with_name(path.stem + ".json") if shipped else path.with_name("prior.json")
        if not meta_path.exists():
            raise ValueError(f"model: {meta_path.name} (the environment description) missing beside {path.name}")
        self.meta = json.loads(meta_path.read_text())
        algo = {"sac": SAC, "td3": TD3, "ppo": PPO}[self.meta["algo"]]
        self.model = algo.load(path, device="cpu")
        self.vecnormalize = None
        if self.meta.get("normalize"):
            import pickle

            with open(path.with_name("vecnormalize.pkl"), "rb") as fh:
                self.vecnormalize = pickle.load(fh)
        self.path = path
        self.max_iter, self.fallback = max_iter, fallback

    def task(self, transfer: Transfer) -> ShapedTask:
        m = self.meta
        return ShapedTask(transfer, ShapeSpec(m["method"], tuple(m["orders"]), m["nodes"]), m["n_app"], self.max_iter,
                          self.fallback)

    def action(self, task: ShapedTask) -> np.ndarray:
        obs = task.observation()
        if self.vecnormalize is not None:
            obs = self.vecnormalize.normalize_obs(obs)
        act, _ = self.model.predict(obs, deterministic=True)
        return np.asarray(act, dtype=float)

    def x0(self, transfer: Transfer, guard: bool = True):
        """``(task, problem, x0, used_prior)``: the problem (with the revolution count the prior
        chose) and its warm-start decision vector. With ``guard`` the papers' guess is returned
        instead when it scores better under the environment's reward (one shape evaluation,
        about 0.2 ms): the prior then never starts the NLP from a worse point than the papers."""
        task = self.task(transfer)
        return self._choose(task, *task.decode(self.action(task)), guard)

    @staticmethod
    def _choose(task: ShapedTask, problem, x0, guard: bool):
        if guard:
            mine = reward(problem.evaluate(x0))[0]
            paper = reward(task.base.evaluate(task.base.x_paper))[0]
            if paper >= mine:
                return task, task.base, task.base.x_paper.copy(), False
        return task, problem, x0, True

    def solve(self, transfer: Transfer, baseline: bool = True, guard: bool = True) -> dict:
        """Solve from the prior and (optionally) from the papers' guess; return both results and
        the prior's own evaluation (of its raw action, guarded or not)."""
        t0 = time.perf_counter()
        task = self.task(transfer)
        raw_problem, raw_x0 = task.decode(self.action(task))
        task, problem, x0, used = self._choose(task, raw_problem, raw_x0, guard)
        prior_time = time.perf_counter() - t0
        ev = raw_problem.evaluate(raw_x0)
        warm = problem.solve(x0=x0)
        out = {"task": task, "problem": problem, "x0": x0, "prior": ev, "prior_time": prior_time, "warm": warm,
               "used_prior": used}
        if baseline:
            out["baseline"] = task.base.solve()
        return out
