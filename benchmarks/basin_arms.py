"""The honest arms of issue 11 on held-out problems: the papers' single start, the papers' start
with the fallback starts, the revolution search, the basin prior's top-1 and top-3 starts and
the exhaustive multistart oracle, all with the same solver settings on the same problems
(`agents.basin.evaluate_arms`, the work of `shaping-rl evaluate --json`). Writes the
`basin-arms` section of docs/benchmarks.md.

    python benchmarks/basin_arms.py [--n 300] [--workers 2] [--cache out/basin-eval]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _report import markdown_table, update_section  # noqa: E402


def box_and_floor(n: int, seed0: int, oracle_dir: Path) -> tuple[tuple[int, int], float]:
    """(inside, total) of the oracle's best solutions in the v2 action box, and the share of
    random v2 actions at the non-physical penalty."""
    import numpy as np

    import envs
    from agents.basin import N_APP, SHAPE, sample_transfers
    from shaping.strategies.multistart import ORACLE_STARTS, best_rows
    from shaping.sweep import load

    best = best_rows(load(oracle_dir), len(ORACLE_STARTS))
    transfers = sample_transfers(n, seed0)
    inside = 0
    for t, row in zip(best.index, best.itertuples(), strict=True):
        task = envs.ShapedTask(transfers[int(t)], SHAPE, N_APP, version=2)
        inside += task.in_box(task.problem(int(row.n_rev_set)), np.asarray(row.x, dtype=float))
    venv = envs.BatchedRendezvousEnv(num_envs=4096, version=2)
    venv.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1.0, 1.0, venv.action_space.shape)
    rew, _ = venv.engine.rewards(venv.engine.evaluate(actions, venv._batch))
    return (inside, len(best)), float(np.mean(rew <= -venv.engine.invalid_reward))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=300)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--cache", default="out/basin-eval", help="resumable folder of every arm's rows")
    ap.add_argument("--model", help="basin prior (default: the shipped one)")
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)

    from agents.basin import BasinPrior, evaluate_arms
    from agents.train import HELD_OUT_SEED0

    prior = BasinPrior.load(args.model)
    t0 = time.perf_counter()
    s = evaluate_arms(prior, args.n, HELD_OUT_SEED0, workers=args.workers, progress=True, cache=args.cache)
    wall = time.perf_counter() - t0

    def pct(v):
        return "n/a" if v is None else f"{100 * v:.1f} %"

    rows = []
    for name, a in s["arms"].items():
        gap = a["median_dv_gap_km_s"]
        rows.append([f"`{name}`", pct(a["success_rate"]), pct(a["success_rate_oracle_solvable"]),
                     f"{a['mean_solves']:.2f}", f"{a['total_iterations']}", f"{a['wall_time_s']:.2f}",
                     "n/a" if gap is None else f"{gap:+.4f}"])
    cover, floor = box_and_floor(args.n, s["seed0"], Path(args.cache) / "oracle")
    o = s["arms"]["oracle"]
    ratios = {k: s["arms"][k]["wall_time_s"] / o["wall_time_s"] for k in s["arms"]}
    st = s["settings"]
    meta = prior.meta
    body = "\n".join([
        "## Basin prior: honest arms against the multistart oracle",
        "",
        f"`python benchmarks/basin_arms.py --n {args.n}` (= `shaping-rl evaluate --n {args.n} --json`): "
        f"{args.n} held-out problems of the v2 task distribution (seeds {s['seed0']}+; TOF window from "
        f"Edelbaum's delta-V with the plane change), every arm with the same solver settings: {st['method']} "
        f"{'/'.join(map(str, st['orders']))} on {st['nodes']} nodes, n_APP {st['n_app']}, {st['max_iter']} "
        f"iterations, MX graphs; the oracle's 16 starts (the papers', then N_rev offsets -1/0/+1 x TOF bins "
        f"0.1-0.9 of the window, T free) each through the iteration screen (60 iterations, 2 x a_max). "
        f"`prior_top1` / `prior_top3` / `prior_top5` run the prior's best-scored start(s) in order and stop at "
        f"the first feasible one; their solves are the oracle's rows of those starts (the same solve), their time "
        f"includes the prior's inference. `wall/problem`: mean wall time per problem, failed starts included. "
        f"`dV gap`: median over problems the arm solves of its delta-V minus the oracle's best. Prior: "
        f"trained on {meta.get('n_train', '?')} problems (seeds from {meta.get('train_seed0', 0)}; "
        f"{pct(meta.get('train_solvable_rate'))} oracle-solvable), MLP {meta.get('hidden')}x{meta.get('hidden')}. "
        f"Oracle-solvable held-out problems: {pct(s['solvable_rate'])}; the prior's solvable probability "
        f"has ROC AUC {s['solvable_auc']:.3f} against that label. The ranking takes at most two starts of one "
        "revolution class before every other class has had its best (chosen on validation splits of the training "
        "problems). Wall times are those measured when each row was first solved (`--cache` keeps the rows; this "
        f"run: {wall:.0f} s), with other work on the machine at the time: compare iterations for the cost.",
        "",
        markdown_table(["arm", "success", "of oracle-solvable", "solves/problem", "total iterations",
                        "wall/problem [s]", "dV gap [km/s]"], rows),
        "",
        "Wall time relative to the oracle: " + ", ".join(f"{k} {v:.2f}" for k, v in ratios.items()) + ".",
        "",
        f"The v2 action box (v1's map) holds {cover[0]}/{cover[1]} ({100 * cover[0] / max(cover[1], 1):.1f} %) of "
        "the oracle's best solutions of these problems (an optimum is inside when its action decodes back to "
        "it); uniformly random actions on 4,096 v2 problems end at the non-physical penalty in "
        f"{100 * floor:.1f} % of episodes.",
    ])
    if not args.no_write:
        update_section("basin-arms", body)
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
