"""Behaviour cloning on NLP optima: the expert is the deterministic shaping NLP itself.

For each sampled problem the NLP is solved from the papers' guess; the optimum is turned into
the action that decodes to it (:meth:`envs.ShapedTask.encode`) and the SB3 policy's
deterministic action is regressed onto it. The policy stays a plain SB3 policy (the model
loads with SB3's ``load``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch as th

from envs import ShapingRendezvousEnv


def collect_optima(env: ShapingRendezvousEnv, seeds, progress: bool = True, max_iter: int = 500,
                   workers: int = 0, out: str | Path | None = None) -> dict:
    """Observations and expert actions of the NLP optima of the problems of ``seeds`` (only
    successful solves count; ``max_iter`` bounds the time spent on hard problems). The solves run
    on the sweep runner (:func:`shaping.sweep.solve_transfers`): ``workers`` Dask processes (0:
    in this process), and with ``out`` a Parquet folder that a second call resumes."""
    from envs import ShapedTask
    from shaping import SolverOptions
    from shaping.sweep import solve_transfers

    obs, transfers = [], []
    for seed in seeds:
        o, _ = env.reset(seed=int(seed))
        obs.append(o)
        transfers.append(env.task.transfer)
    options = SolverOptions(n_app=env.n_app, max_iter=max_iter, fallback_starts=())
    df = solve_transfers(transfers, env.shape_spec, options, out=out, workers=workers,
                         progress=progress)
    keep, act, dv = [], [], []
    for row in df.itertuples():
        if not row.success:
            continue
        task = ShapedTask(transfers[row.point_id], env.shape_spec, env.n_app, max_iter=max_iter,
                          fallback=False, version=env.version)
        keep.append(obs[row.point_id])
        act.append(task.encode(task.base, np.asarray(row.x, dtype=float)))
        dv.append(row.delta_v_km_s * 1e3)
    return {"obs": np.asarray(keep, np.float32), "act": np.asarray(act, np.float32), "delta_v": np.asarray(dv)}


def save_dataset(data: dict, path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(path, **data)


def load_dataset(path: Path) -> dict:
    with np.load(path) as f:
        return {k: f[k] for k in f.files}


def deterministic_action(model, obs: th.Tensor) -> th.Tensor:
    """The policy's deterministic action, differentiable, for SAC, TD3 and PPO."""
    name = type(model).__name__
    if name == "SAC":
        return model.actor(obs, deterministic=True)
    if name == "TD3":
        return model.actor(obs)
    dist = model.policy.get_distribution(obs)
    return th.clamp(dist.distribution.mean, -1.0, 1.0)


def behaviour_clone(model, data: dict, epochs: int = 200, batch_size: int = 128, lr: float = 1e-3,
                    seed: int = 0) -> list[float]:
    """Regress the policy's deterministic action onto the expert actions; returns the loss per
    epoch. TD3's target actor is synchronised afterwards."""
    obs = th.as_tensor(data["obs"], device=model.device)
    act = th.as_tensor(data["act"], device=model.device)
    if len(obs) == 0:
        raise ValueError("pretrain: no successful NLP solve to clone")
    params = (model.actor.parameters() if hasattr(model, "actor") and model.actor is not None
              else model.policy.parameters())
    opt = th.optim.Adam(params, lr=lr)
    gen = th.Generator().manual_seed(seed)
    losses = []
    for _ in range(epochs):
        perm = th.randperm(len(obs), generator=gen)
        total = 0.0
        for i in range(0, len(obs), batch_size):
            idx = perm[i:i + batch_size]
            loss = th.mean((deterministic_action(model, obs[idx]) - act[idx]) ** 2)
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += loss.item() * len(idx)
        losses.append(total / len(obs))
    if type(model).__name__ == "TD3":
        model.actor_target.load_state_dict(model.actor.state_dict())
    return losses
