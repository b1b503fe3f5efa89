"""How the basin prior's settings were chosen: five 80/20 validation splits of the
oracle-labelled training problems (never the held-out ones): network size / training length /
weight decay, the ranking score, and spreading the top-3 over revolution classes. Reads the
labels `shaping-rl train-basin --n N --labels out/basin-labels` wrote (chunks of 500 problems).
Writes the `basin-validation` section of docs/benchmarks.md.

    python benchmarks/basin_validation.py [--n 1500] [--labels out/basin-labels]
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _report import markdown_table, update_section  # noqa: E402

SPLITS = 5
FITS = [(64, 3000, 1e-4), (32, 2000, 1e-3)]
SCORES = {
    "P(good) + 0.1 P(success)": lambda p: p["good"] + 0.1 * p["success"],
    "P(success)": lambda p: p["success"],
    "P(good)": lambda p: p["good"],
    "P(success) (1 + P(good)) / 2 (shipped)": lambda p: p["score"],
}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--labels", default="out/basin-labels")
    ap.add_argument("--n", type=int, default=1500, help="training problems labelled (seeds from 0)")
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    import torch

    from agents import basin
    torch.set_num_threads(1)
    N = args.n
    transfers, df = basin.training_labels(N, args.labels, progress=False)
    lab = basin.label_arrays(df, N)
    obs = basin.observations(transfers)
    n_val = N // 5

    def sub(d, i):
        return {key: v[i] for key, v in d.items()}

    def success(order, L, topk):
        ok = np.array([L["success"][i, order[i, :topk]].any() for i in range(order.shape[0])])
        return ok[L["solvable"]].mean()

    results: dict[tuple, list] = {}
    for split in range(SPLITS):
        idx = np.random.default_rng(split).permutation(N)
        tr_i, va_i = idx[:N - n_val], idx[N - n_val:]
        L = sub(lab, va_i)
        for hidden, steps, wd in FITS:
            prior = basin.fit(obs[tr_i], sub(lab, tr_i), hidden=hidden, steps=steps, weight_decay=wd)
            pred = prior.predict(obs[va_i])
            for name, score in SCORES.items():
                order = np.argsort(-score(pred), axis=1, kind="stable")
                for topk in (1, 3):
                    results.setdefault((hidden, steps, wd, name, "by score", topk), []).append(success(order, L, topk))
            if (hidden, steps, wd) == (32, 2000, 1e-3):
                order = prior.ranking(obs[va_i], pred)
                for topk in (1, 3):
                    results.setdefault((hidden, steps, wd, "shipped", "spread over classes", topk), []).append(
                        success(order, L, topk))
    rows = []
    for (hidden, steps, wd, name, order, topk), v in results.items():
        if topk == 1:
            v3 = results[(hidden, steps, wd, name, order, 3)]
            rows.append([f"{hidden}x{hidden}, {steps} steps, decay {wd:g}", name, order,
                         f"{100 * np.mean(v):.1f} %", f"{100 * np.mean(v3):.1f} %"])
            print(" | ".join(rows[-1]), flush=True)
    body = "\n".join([
        "## Basin prior: validation of its settings",
        "",
        f"`python benchmarks/basin_validation.py --n {N}` ({SPLITS} random {N - n_val}/{n_val} splits of the {N} "
        f"oracle-labelled training problems, seeds 0-{N - 1}; never the held-out problems): share of the validation "
        "problems the "
        "oracle solves that the prior's first start, or its first three, solve.",
        "",
        markdown_table(["network", "score", "order", "top-1", "top-3"], rows),
    ])
    if not args.no_write:
        update_section("basin-validation", body)
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
