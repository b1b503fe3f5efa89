"""How the basin prior's settings were chosen: five 400/100 validation splits of the 500
oracle-labelled training problems (never the held-out ones): network size / training length /
weight decay, the ranking score, and spreading the top-3 over revolution classes. Reads the
labels `shaping-rl train-basin --n 500 --labels out/basin-labels` wrote. Writes the
`basin-validation` section of docs/benchmarks.md.

    python benchmarks/basin_validation.py [--labels out/basin-labels]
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

N, SPLITS = 500, 5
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
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    import torch

    from agents import basin
    from shaping.multistart import ORACLE_STARTS
    from shaping.sweep import load

    torch.set_num_threads(1)
    k = len(ORACLE_STARTS)
    df = load(args.labels)
    df = df.assign(transfer=df["point_id"] // k, start_index=df["point_id"] % k)
    lab = basin.label_arrays(df, N)
    obs = basin.observations(basin.sample_transfers(N, basin.TRAIN_SEED0))

    def sub(d, i):
        return {key: v[i] for key, v in d.items()}

    def success(order, L, topk):
        ok = np.array([L["success"][i, order[i, :topk]].any() for i in range(order.shape[0])])
        return ok[L["solvable"]].mean()

    results: dict[tuple, list] = {}
    for split in range(SPLITS):
        idx = np.random.default_rng(split).permutation(N)
        tr_i, va_i = idx[:400], idx[400:]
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
        f"`python benchmarks/basin_validation.py` ({SPLITS} random 400/100 splits of the {N} oracle-labelled "
        "training problems, seeds 0-499; never the held-out problems): share of the validation problems the "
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
