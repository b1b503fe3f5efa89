"""Environment throughput in complete episodes (reset + step) per second: one environment, 8
Gymnasium sync environments, and the natively batched environment at 1, 64 and 1024 problems
per call (Bezier 12/12/8 and Fourier 6/6/4 on 90 nodes, the Earth-Mars-sized shapes), median of
repeated runs on one core; and ``shaping/AsteroidTour-v0`` in steps and complete tours per
second, with and without the candidates' solved costs in the observation, the leg cache cold
(a new solver per run) and warm (the same tours again).

    python benchmarks/env_throughput.py      # rewrites its docs sections
    python benchmarks/env_throughput.py --tour-only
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


def tour_rate(cost_observation: bool, tours: int, seed0: int) -> dict:
    """One run of ``tours`` random-valid-policy tours on a new solver (cold cache), then the same
    tours again (warm): steps/s, tours/s and legs solved for each."""
    from envs.tour import AsteroidTourEnv, play, random_valid
    from shaping.missions.tour import LegSolver, TourSettings

    settings = TourSettings()
    env = AsteroidTourEnv(settings, cost_observation=cost_observation, solver=LegSolver(settings))
    out = {}
    for label in ("cold", "warm"):
        steps, solved0 = 0, env.solver.solved
        t0 = time.perf_counter()
        for k in range(tours):
            steps += len(play(env, random_valid(np.random.default_rng(seed0 + k)), seed0 + k)) - 1
        wall = time.perf_counter() - t0
        out[label] = {"steps_s": steps / wall, "tours_s": tours / wall, "steps": steps,
                      "legs_solved": env.solver.solved - solved0}
    return out


def tour_section(tours: int, repeats: int) -> str:
    rows = []
    for cost in (False, True):
        runs = [tour_rate(cost, tours, 1000 * (r + 1)) for r in range(repeats)]
        for label in ("cold", "warm"):
            got = [r[label] for r in runs]
            rows.append(["with" if cost else "without", label, f"{median([g['steps_s'] for g in got]):,.1f}",
                         f"{median([g['tours_s'] for g in got]):,.2f}",
                         f"{median([g['steps'] for g in got]) / tours:.2f}",
                         f"{median([g['legs_solved'] for g in got]) / tours:.1f}"])
            print(rows[-1], flush=True)
    return ("## Environment throughput: `shaping/AsteroidTour-v0`\n\n"
            f"`python benchmarks/env_throughput.py --tour-only` (median of {repeats} runs, one core, "
            f"`OMP_NUM_THREADS=1`; each run: {tours} tours of a random valid policy on a new leg solver (cold: every "
            "leg solved by the batched shape NLP), then the same tours again (warm: every leg from the cache); a step "
            "is one leg, a tour a reset and its steps). With the candidates' costs, each step solves all "
            "`candidates x n_tof` legs of its state (8 x 4) for the observation and the mask.\n\n"
            + markdown_table(["candidates' costs", "cache", "steps/s", "tours/s", "steps per tour",
                              "legs solved per tour"], rows))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=3000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--tours", type=int, default=20, help="tours per AsteroidTour run")
    ap.add_argument("--tour-repeats", type=int, default=3)
    ap.add_argument("--tour-only", action="store_true", help="only the AsteroidTour section")
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    body = tour_section(args.tours, args.tour_repeats)
    if not args.no_write:
        print(f"wrote {update_section('env-throughput-tour', body)}")
    if args.tour_only:
        return 0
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
