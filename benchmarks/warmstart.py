"""Learned warm start on held-out problems: the prior alone, the NLP from the prior, the NLP
from the papers' guess (success rate, median IPOPT iterations and time, final delta-V).

    python benchmarks/warmstart.py [--model MODEL.zip] [--n 200]   # rewrites its docs section
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _report import markdown_table, update_section  # noqa: E402

from agents.cli import evaluate_prior  # noqa: E402
from agents.train import HELD_OUT_SEED0  # noqa: E402
from agents.warmstart import LearnedPrior  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model")
    ap.add_argument("--n", type=int, default=200)
    ap.add_argument("--json", help="also write the per-problem rows here")
    ap.add_argument("--max-iter", type=int, default=500)
    ap.add_argument("--fallback", action="store_true", help="let both starts use the fallback starts")
    ap.add_argument("--no-guard", action="store_true", help="always start from the prior's own x0")
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    prior = LearnedPrior(args.model, max_iter=args.max_iter, fallback=args.fallback)
    s = evaluate_prior(prior, args.n, HELD_OUT_SEED0, guard=not args.no_guard)

    def f(v, spec=".3f"):
        return "n/a" if v is None else format(v, spec)

    label = ("NLP from the prior (unguarded)" if args.no_guard
             else f"NLP from the prior (guarded; prior used on {f(s['prior_used_rate'], '.0%')})")
    rows = [
        ["prior alone", f(s["prior_feasible_rate"], ".1%") + " feasible", "", "", f(s["prior_median_delta_v_km_s"])],
        [label,
         f(s["warm_success_rate"], ".1%"), f(s["warm_median_iterations"], ".0f"),
         f(s["warm_median_time_s"]), ""],
        ["NLP from the papers' guess", f(s["base_success_rate"], ".1%"), f(s["base_median_iterations"], ".0f"),
         f(s["base_median_time_s"]), ""],
    ]
    name = "warmstart" if not args.no_guard else "warmstart-unguarded"
    body = (f"## Learned warm start ({s['n']} held-out problems, {'guarded' if not args.no_guard else 'unguarded'})\n\n"
            f"`python benchmarks/warmstart.py --n {args.n}` with `{prior.path.name}` on held-out seeds "
            f"{HELD_OUT_SEED0}+ of its task distribution (training seeds are below 10^9). Iterations and times are "
            "medians over the problems both starts solve; both starts use the same solver settings "
            f"(IPOPT max_iter {args.max_iter}, fallback starts {'on' if args.fallback else 'off'}).\n\n"
            + markdown_table(["start", "success", "median iterations", "median time [s]", "median dV [km/s]"], rows)
            + f"\n\nIteration ratio (papers' guess / prior): **{f(s['iteration_ratio'], '.2f')}x**; median final "
            "delta-V difference (prior - papers' guess, problems both solve): "
            f"{f(s['median_delta_v_gap_km_s'], '+.4f')} km/s.")
    print(body)
    if args.json:
        Path(args.json).write_text(json.dumps(s, indent=1))
    if not args.no_write:
        print(f"wrote {update_section(name, body)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
