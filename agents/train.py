"""Training from an rl-zoo3-style YAML file.

.. code-block:: yaml

    algo: sac                      # sac | td3 | ppo
    env_id: shaping/BezierRendezvous-v0
    env_kwargs: {task: {kind: sampled}}
    seed: 0
    n_envs: 1
    n_timesteps: 2000              # RL fine-tuning steps after pretraining (0: none)
    policy: MlpPolicy
    policy_kwargs: {net_arch: [128, 128]}
    learning_rate: 3.0e-4
    normalize: false               # VecNormalize on observations (statistics saved beside the model)
    eval_freq: 500
    n_eval_episodes: 20
    checkpoint_freq: 1000
    pretrain: {samples: 800, epochs: 200, batch_size: 128, learning_rate: 1.0e-3}
    hyperparams: {}                # other keyword arguments of the SB3 algorithm

Training seeds are ``seed * 1_000_000 + k``; held-out evaluation seeds start at
:data:`HELD_OUT_SEED0`, so the two never overlap.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import yaml

import envs  # noqa: F401  (registers the ids)

ALGOS = ("sac", "td3", "ppo")
HELD_OUT_SEED0 = 1_000_000_000
_KEYS = {"algo", "env_id", "env_kwargs", "seed", "n_envs", "n_timesteps", "policy", "policy_kwargs",
         "learning_rate", "normalize", "eval_freq", "n_eval_episodes", "checkpoint_freq", "pretrain",
         "hyperparams"}


@dataclass(frozen=True)
class TrainConfig:
    """A validated training configuration (see the module docstring)."""

    algo: str = "sac"
    env_id: str = "shaping/BezierRendezvous-v0"
    env_kwargs: dict = field(default_factory=dict)
    seed: int = 0
    n_envs: int = 1
    n_timesteps: int = 2000
    policy: str = "MlpPolicy"
    policy_kwargs: dict = field(default_factory=lambda: {"net_arch": [128, 128]})
    learning_rate: float = 3e-4
    normalize: bool = False
    eval_freq: int = 500
    n_eval_episodes: int = 20
    checkpoint_freq: int = 1000
    pretrain: dict = field(default_factory=dict)
    hyperparams: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.algo not in ALGOS:
            raise ValueError(f"algo: unknown algorithm {self.algo!r}; choose from {', '.join(ALGOS)}")
        if self.env_id not in gym.registry:
            raise ValueError(f"env_id: not a registered environment: {self.env_id!r}")
        for key in ("n_envs", "n_timesteps", "eval_freq", "n_eval_episodes", "checkpoint_freq", "seed"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int) or v < (1 if key == "n_envs" else 0):
                raise ValueError(f"{key}: expected a non-negative integer, got {v!r}")
        if not (isinstance(self.learning_rate, int | float) and math.isfinite(self.learning_rate)
                and self.learning_rate > 0):
            raise ValueError(f"learning_rate: expected a number > 0, got {self.learning_rate!r}")
        bad = set(self.pretrain) - {"samples", "epochs", "batch_size", "learning_rate"}
        if bad:
            raise ValueError(f"pretrain.{sorted(bad)[0]}: unknown key")

    @classmethod
    def load(cls, path: str | Path) -> TrainConfig:
        try:
            data = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
        except FileNotFoundError as exc:
            raise ValueError(f"config: no such file {str(path)!r}") from exc
        except yaml.YAMLError as exc:
            raise ValueError(f"config: not valid YAML: {exc}") from exc
        if not isinstance(data, dict):
            raise ValueError("config: expected a mapping of hyperparameters")
        unknown = set(data) - _KEYS
        if unknown:
            raise ValueError(f"{sorted(unknown)[0]}: unknown key (allowed: {', '.join(sorted(_KEYS))})")
        return cls(**data)

    def make_env(self, seed_offset: int = 0):
        return gym.make(self.env_id, **self.env_kwargs)


def _algo_class(name: str):
    from stable_baselines3 import PPO, SAC, TD3

    return {"sac": SAC, "td3": TD3, "ppo": PPO}[name]


def train(cfg: TrainConfig, out: Path, resume: Path | None = None, progress: bool = True) -> Path:
    """Pretrain (optional) and train; returns the saved model path (``out/model.zip``, with
    ``out/prior.json`` describing the environment and ``out/vecnormalize.pkl`` if used)."""
    from stable_baselines3.common.callbacks import CheckpointCallback, EvalCallback
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from .bc import behaviour_clone, collect_optima, load_dataset, save_dataset

    out.mkdir(parents=True, exist_ok=True)
    Algo = _algo_class(cfg.algo)

    def factory(rank: int):
        def _f():
            env = Monitor(cfg.make_env(), filename=str(out / f"monitor_{rank}"))
            env.reset(seed=cfg.seed * 1_000_000 + rank)
            return env
        return _f

    venv = DummyVecEnv([factory(k) for k in range(cfg.n_envs)])
    if cfg.normalize:
        venv = VecNormalize(venv, norm_obs=True, norm_reward=False)
    kwargs = dict(cfg.hyperparams)
    if resume is not None:
        model = Algo.load(resume, env=venv)
    else:
        model = Algo(cfg.policy, venv, learning_rate=cfg.learning_rate, policy_kwargs=cfg.policy_kwargs,
                     seed=cfg.seed, verbose=0, **kwargs)
        if cfg.pretrain and cfg.pretrain.get("samples", 0) > 0:
            data_path = out / "optima.npz"
            env = cfg.make_env().unwrapped
            if data_path.exists():
                data = load_dataset(data_path)
            else:
                seeds = range(cfg.seed * 1_000_000, cfg.seed * 1_000_000 + int(cfg.pretrain["samples"]))
                data = collect_optima(env, seeds, progress=progress)
                save_dataset(data, data_path)
            losses = behaviour_clone(model, data, epochs=int(cfg.pretrain.get("epochs", 200)),
                                     batch_size=int(cfg.pretrain.get("batch_size", 128)),
                                     lr=float(cfg.pretrain.get("learning_rate", 1e-3)), seed=cfg.seed)
            (out / "pretrain.json").write_text(json.dumps({"samples": len(data["obs"]), "loss": losses}))
    callbacks = []
    if cfg.n_timesteps > 0:
        eval_env = DummyVecEnv([lambda: Monitor(cfg.make_env())])
        if cfg.normalize:
            eval_env = VecNormalize(eval_env, norm_obs=True, norm_reward=False, training=False)
        callbacks = [CheckpointCallback(save_freq=max(1, cfg.checkpoint_freq // cfg.n_envs),
                                        save_path=str(out / "checkpoints"), save_vecnormalize=cfg.normalize),
                     EvalCallback(eval_env, eval_freq=max(1, cfg.eval_freq // cfg.n_envs),
                                  n_eval_episodes=cfg.n_eval_episodes, log_path=str(out / "eval"),
                                  deterministic=True, verbose=0)]
        model.learn(total_timesteps=cfg.n_timesteps, callback=callbacks, progress_bar=progress,
                    reset_num_timesteps=resume is None)
    path = out / "model.zip"
    model.save(path)
    if cfg.normalize:
        venv.save(str(out / "vecnormalize.pkl"))
    env = cfg.make_env().unwrapped
    meta: dict[str, Any] = {"algo": cfg.algo, "env_id": cfg.env_id, "env_kwargs": cfg.env_kwargs,
                            "method": env.method, "orders": list(env.orders), "nodes": env.nodes,
                            "n_app": env.n_app, "normalize": cfg.normalize}
    (out / "prior.json").write_text(json.dumps(meta, indent=2))
    return path
