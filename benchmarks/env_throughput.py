"""Environment throughput in complete episodes (reset + step) per second: one environment, 8
Gymnasium sync environments, and the natively batched environment at 1, 64 and 1024 problems
per call (Bezier 12/12/8 and Fourier 6/6/4 on 90 nodes, the Earth-Mars-sized shapes), median of
repeated runs on one core.

    python benchmarks/env_throughput.py      # rewrites its docs section
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import gymnasium as gym  # noqa: E402
import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _report import markdown_table, median, update_section  # noqa: E402

import envs  # noqa: E402


def single_rate(env, episodes: int) -> float:
    """Episodes per second of one environment: reset, one step (the episode ends)."""
    env.reset(seed=0)
    acts = [env.action_space.sample() for _ in range(16)]
    t0 = time.perf_counter()
    for k in range(episodes):
        env.reset()
        env.step(acts[k % 16])
    return episodes / (time.perf_counter() - t0)


def vector_rate(venv, steps: int) -> float:
    """Completed episodes per second of a vector env (terminated sub-environments counted; a
    NextStep autoreset step completes none)."""
    venv.reset(seed=0)
    acts = [venv.action_space.sample() for _ in range(8)]
    done = 0
    t0 = time.perf_counter()
    for k in range(steps):
        _, _, term, trunc, _ = venv.step(acts[k % 8])
        done += int(np.sum(term | trunc))
    return done / (time.perf_counter() - t0)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=3000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    rows = []
    for env_id in envs.ENV_IDS:
        single = gym.make(env_id)
        r1 = median([single_rate(single, args.episodes) for _ in range(args.repeats)])
        sync = gym.make_vec(env_id, num_envs=8, vectorization_mode="sync")
        r8 = median([vector_rate(sync, args.episodes // 8) for _ in range(args.repeats)])
        batched = []
        for n in (1, 64, 1024):
            venv = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point")
            steps = max(20, args.episodes // n)
            batched.append(median([vector_rate(venv, steps) for _ in range(args.repeats)]))
        rows.append([env_id, f"{r1:,.0f}", f"{1e6 / r1:.0f}", f"{r8:,.0f}", *(f"{b:,.0f}" for b in batched)])
        print(rows[-1], flush=True)
    body = ("## Environment throughput\n\n"
            f"`python benchmarks/env_throughput.py` (complete episodes per second, median of {args.repeats} runs, "
            "one core, `OMP_NUM_THREADS=1`; an episode is a reset and its one step: drawing a problem, its "
            "observation, decoding the action and evaluating the shape; the sync vector env's NextStep autoreset "
            "steps complete no episode and are counted as such). Both environments evaluate shapes with the "
            "batched numpy kernel (`shaping/shapes/batch.py`: the shape model's basis blocks and the NLP's inverse "
            "dynamics), which matches the NLP's CasADi evaluation to 1e-10 (tests/envs/test_vector.py).\n\n"
            + markdown_table(["env", "episodes/s (1 env)", "us per episode", "8 sync envs",
                              "batched, 1 per call", "batched, 64", "batched, 1024"], rows))
    if not args.no_write:
        print(f"wrote {update_section('env-throughput', body)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
