"""The action box against the NLP optima, and what random actions do: for each environment
version, the share of NLP optima of the default task distribution whose action lies inside
[-1, 1] (all components), and for uniformly random actions the share of episodes that end
non-physical (r below R_MIN at a node, version 1; r <= 0, version 0) and how the reward varies.
Writes the `action-coverage` section of docs/benchmarks.md.

    python benchmarks/action_coverage.py [--problems 150] [--seed0 1000]
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _report import markdown_table, update_section  # noqa: E402

import envs  # noqa: E402
from envs.rendezvous import ShapedTask  # noqa: E402
from shaping import ShapeSpec  # noqa: E402


def optima_actions(n: int, seed0: int) -> list[np.ndarray]:
    """Version-free record of the NLP optima: (task, x) pairs of the problems the NLP solves."""
    env = gym.make("shaping/BezierRendezvous-v0").unwrapped
    out = []
    for k in range(n):
        env.reset(seed=seed0 + k)
        task = ShapedTask(env.task.transfer, env.shape_spec, env.n_app, max_iter=500,
                          fallback=False)
        r = task.base.solve()
        if r.success:
            out.append((env.task.transfer, r.x))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--problems", type=int, default=150)
    ap.add_argument("--seed0", type=int, default=1000)
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    optima = optima_actions(args.problems, args.seed0)
    rows = []
    for version in (0, 1):
        inside = 0
        for transfer, x in optima:
            task = ShapedTask(transfer, ShapeSpec("bezier", (12, 12, 8), 90), 300, version=version)
            inside += task.in_box(task.base, x)
        venv = envs.BatchedRendezvousEnv(num_envs=4096, version=version)
        venv.reset(seed=0)
        ev = venv.engine.evaluate(venv.action_space.sample(), venv._batch)
        rew, _ = venv.engine.rewards(ev)
        bad = rew <= -venv.engine.invalid_reward
        zero = venv.engine.rewards(venv.engine.evaluate(np.zeros(venv.action_space.shape), venv._batch))[0]
        rows.append([f"v{version}", f"{inside}/{len(optima)} ({100 * inside / len(optima):.1f} %)",
                     f"{100 * bad.mean():.1f} %", f"{rew.mean():.2f} +- {rew.std():.2f}",
                     f"{len(np.unique(np.round(rew[bad], 9)))} of {int(bad.sum())}",
                     f"{100 * (zero <= -venv.engine.invalid_reward).mean():.1f} %"])
        print(rows[-1], flush=True)
    body = ("## Action box and reward (environment versions)\n\n"
            f"`python benchmarks/action_coverage.py` (NLP optima of {args.problems} problems of the default task "
            f"distribution, seeds {args.seed0}+, Bezier 12/12/8 on 90 nodes, papers' guess, 500 iterations: "
            f"{len(optima)} solved; random actions: 4096 uniform actions on 4096 problems of the batched env). "
            "An optimum is inside the box when its action decodes back to it (no component clipped; T to 1e-6 of its "
            "range, as an optimum on a TOF bound sits up to IPOPT's tolerance outside it). `at the floor`: "
            "episodes whose reward is the non-physical value or below (version 0: exactly -20 for a non-physical "
            "shape, and physical shapes saturate there too; version 1: -20 minus the continuous depth measure).\n\n"
            + markdown_table(["version", "NLP optima inside the box", "random actions at the floor",
                              "random reward", "distinct rewards among those", "zero action at the floor"], rows))
    if not args.no_write:
        print(f"wrote {update_section('action-coverage', body)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
