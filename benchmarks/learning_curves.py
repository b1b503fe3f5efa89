"""Learning curves of SB3 baselines on the batched environment (issue 11, part 4).

PPO and SAC (Stable-Baselines3, MlpPolicy) train on ``shaping/BezierRendezvous-v2`` through
:class:`agents.vec.BatchedVecEnv` (the natively batched env under SB3's VecEnv API), three seeds
each. Every ``--eval-every`` environment steps the deterministic policy is scored on the same
held-out batch (``--eval-n`` problems drawn with seed 10^9, never a training seed), beside two
fixed arms on that batch: uniform random actions and the papers' guess (zero deviations, T at
T_APP, eq. (5)'s class). Writes docs/img/learning-curves.png and the `learning-curves` section of
docs/benchmarks.md.

    python benchmarks/learning_curves.py [--steps 100000] [--eval-every 10000]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _report import markdown_table, update_section  # noqa: E402

ENV_ID = "shaping/BezierRendezvous-v2"
HELD_OUT = 10**9
SEEDS = (0, 1, 2)
ROOT = Path(__file__).resolve().parents[1]

ALGOS = {
    # one-step episodes: the return is the reward, so gamma does not enter; PPO's batch is
    # n_envs x n_steps = 1024 episodes per update
    "ppo": {"n_envs": 128, "kwargs": {"n_steps": 8, "batch_size": 256, "n_epochs": 10, "learning_rate": 3e-4,
                                      "gamma": 0.0, "gae_lambda": 1.0, "ent_coef": 0.0}},
    "sac": {"n_envs": 32, "kwargs": {"learning_starts": 2048, "batch_size": 256, "train_freq": 1,
                                     "gradient_steps": 4, "learning_rate": 3e-4, "gamma": 0.0}},
}


def held_out(n: int):
    """The held-out batch: an env whose reset with the fixed seed always gives the same problems."""
    from envs.vector import BatchedRendezvousEnv

    venv = BatchedRendezvousEnv(num_envs=n, version=2)
    obs, _ = venv.reset(seed=HELD_OUT)
    return venv, obs


def score(venv, actions: np.ndarray) -> tuple[float, float]:
    """Mean reward and feasible share of ``actions`` on the held-out batch (reset to it first)."""
    venv.reset(seed=HELD_OUT)
    _, rew, _, _, info = venv.step(actions)
    return float(np.mean(rew)), float(np.mean(info["feasible"]))


def papers_actions(venv) -> np.ndarray:
    """The action that decodes to the papers' guess: zero deviations, T at T_APP, offset 0."""
    venv.reset(seed=HELD_OUT)
    bm = venv._batch["boundary"]
    lo, hi = bm.tof_bounds[:, 0], bm.tof_bounds[:, 1]
    a = np.zeros(venv.action_space.shape)
    a[:, -2] = np.where(hi > lo, 2.0 * (bm.tof_ref - lo) / np.maximum(hi - lo, 1e-300) - 1.0, 0.0)
    return a


def train_curve(algo: str, seed: int, steps: int, every: int, venv, obs) -> tuple[list[int], list[float], float]:
    from stable_baselines3 import PPO, SAC

    from agents.vec import BatchedVecEnv

    spec = ALGOS[algo]
    env = BatchedVecEnv(spec["n_envs"], seed=seed, version=2)
    Algo = {"ppo": PPO, "sac": SAC}[algo]
    model = Algo("MlpPolicy", env, seed=seed, verbose=0, device="cpu", **spec["kwargs"])
    xs, ys = [0], [score(venv, model.predict(obs, deterministic=True)[0])[0]]
    t0 = time.perf_counter()
    while model.num_timesteps < steps:
        model.learn(total_timesteps=every, reset_num_timesteps=False)
        xs.append(int(model.num_timesteps))
        ys.append(score(venv, model.predict(obs, deterministic=True)[0])[0])
        print(f"  {algo} seed {seed}: {xs[-1]} steps, held-out reward {ys[-1]:.3f}", flush=True)
    return xs, ys, time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=100_000)
    ap.add_argument("--eval-every", type=int, default=10_000)
    ap.add_argument("--eval-n", type=int, default=1024)
    ap.add_argument("--algos", default="ppo,sac")
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    venv, obs = held_out(args.eval_n)
    rng = np.random.default_rng(HELD_OUT)
    random_r, random_f = score(venv, rng.uniform(-1, 1, venv.action_space.shape))
    paper_r, paper_f = score(venv, papers_actions(venv))
    print(f"random {random_r:.3f} (feasible {random_f:.1%}), papers' guess {paper_r:.3f} (feasible {paper_f:.1%})")
    curves, rows = {}, []
    for algo in args.algos.split(","):
        runs = [train_curve(algo, s, args.steps, args.eval_every, venv, obs) for s in SEEDS]
        xs = runs[0][0]
        ys = np.array([r[1] for r in runs])
        curves[algo] = (xs, ys)
        final = ys[:, -1]
        rows.append([algo.upper(), f"{ALGOS[algo]['n_envs']}", f"{xs[-1]}",
                     " / ".join(f"{v:.3f}" for v in final), f"{final.mean():.3f}", f"{ys.mean(axis=0).max():.3f}",
                     f"{final.mean() - paper_r:+.3f}", f"{np.median([r[2] for r in runs]):.0f}"])
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2))
    for algo, (xs, ys) in curves.items():
        m, lo, hi = ys.mean(axis=0), ys.min(axis=0), ys.max(axis=0)
        ax.plot(xs, m, label=f"{algo.upper()} (mean of {len(SEEDS)} seeds)")
        ax.fill_between(xs, lo, hi, alpha=0.2)
    ax.axhline(paper_r, color="k", ls="--", lw=1, label="papers' guess")
    ax.axhline(random_r, color="grey", ls=":", lw=1, label="random actions")
    ax.set_xlabel("environment steps (one-step episodes)")
    ax.set_ylabel(f"mean held-out reward ({args.eval_n} problems)")
    ax.set_title(ENV_ID)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    img = ROOT / "docs" / "img" / "learning-curves.png"
    if not args.no_write:
        fig.savefig(img, dpi=110)
    plt.close(fig)
    body = "\n".join([
        "## RL baselines: learning curves on the batched environment",
        "",
        f"`python benchmarks/learning_curves.py --steps {args.steps} --eval-every {args.eval_every}` "
        f"(Stable-Baselines3 PPO and SAC, MlpPolicy, on `{ENV_ID}` through `agents.vec.BatchedVecEnv`; seeds "
        f"{', '.join(map(str, SEEDS))}; the deterministic policy scored every {args.eval_every} steps on the same "
        f"{args.eval_n} held-out problems, seed 10^9; hyperparameters in the script). Fixed arms on that batch: "
        f"uniform random actions {random_r:.3f} (feasible {random_f:.1%}), the papers' guess {paper_r:.3f} "
        f"(feasible {paper_f:.1%}). Curves: `docs/img/learning-curves.png`.",
        "",
        markdown_table(["algorithm", "envs", "steps", "final held-out reward per seed", "mean", "best mean",
                        "mean - papers' guess", "median train time [s]"], rows),
    ])
    if not args.no_write:
        update_section("learning-curves", body)
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
