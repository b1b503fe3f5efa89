"""Environment throughput: steps per second of one environment and of a vector of environments
(Bezier 12/12/8 on 90 nodes, the Earth-Mars-sized shape), median of repeated runs.

    python benchmarks/env_throughput.py      # rewrites its docs section
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import gymnasium as gym

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _report import markdown_table, median, update_section  # noqa: E402

import envs  # noqa: E402,F401


def rate(env, steps: int, vector: int = 1) -> float:
    env.reset(seed=0)
    act = env.action_space.sample()
    t0 = time.perf_counter()
    for _ in range(steps):
        env.step(act)  # single-step episodes: the vector env autoresets, the plain one keeps its task
    return steps * vector / (time.perf_counter() - t0)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    rows = []
    for env_id in envs.ENV_IDS:
        single = gym.make(env_id)
        r1 = median([rate(single, args.steps) for _ in range(args.repeats)])
        t0 = time.perf_counter()
        for k in range(50):
            single.reset(seed=k)
        reset_ms = (time.perf_counter() - t0) / 50 * 1e3
        vec = gym.make_vec(env_id, num_envs=8, vectorization_mode="sync")
        r8 = median([rate(vec, args.steps // 8, 8) for _ in range(args.repeats)])
        rows.append([env_id, f"{r1:,.0f}", f"{1e6 / r1:.0f}", f"{r8:,.0f}", f"{reset_ms:.2f}"])
        print(rows[-1], flush=True)
    body = ("## Environment throughput\n\n"
            f"`python benchmarks/env_throughput.py` (median of {args.repeats} runs of {args.steps} steps, one core; "
            "a step decodes the action and evaluates the shape with the NLP's own CasADi graph; a vector step "
            "includes the autoreset, i.e. drawing and setting up a new problem).\n\n"
            + markdown_table(["env", "steps/s (1 env)", "us per step", "steps/s (8 sync envs, with autoreset)",
                              "reset [ms]"], rows))
    if not args.no_write:
        print(f"wrote {update_section('env-throughput', body)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
