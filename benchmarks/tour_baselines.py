"""Baselines on ``shaping/AsteroidTour-v0``: random valid actions, greedy, beam search and
MaskablePPO on the same held-out tours, then every leg of the best tour refined by the GPM and
flown. Writes the ``tour-baselines`` section of docs/rl.md, docs/img/tour-learning-curve.png and
docs/img/tour-best.png.

    python benchmarks/tour_baselines.py                            # the shipped model (agents/data/tour_ppo.zip)
    python benchmarks/tour_baselines.py --model tour-ppo.zip       # a model of `shaping-rl tour train`
    python benchmarks/tour_baselines.py --train-steps 30000        # train one first (tour-ppo.zip)

Each policy runs on a leg solver of its own (an empty cache), so its wall time is that of its
own legs; one core, ``OMP_NUM_THREADS=1``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _report import markdown_table, update_section  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
RL_DOC = ROOT / "docs" / "rl.md"


def curve_plot(curve: list, path: Path, random_mean: float, greedy_mean: float, beam_mean: float) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = np.array([c[0] for c in curve], float)
    bodies = np.array([c[2] for c in curve], float)
    window = max(1, len(curve) // 40)
    kernel = np.ones(window) / window
    smooth = np.convolve(bodies, kernel, mode="valid")
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(steps[window - 1:], smooth, color="k", label=f"MaskablePPO (training tours, mean of {window})")
    lines = ((random_mean, "random valid (held out)", "tab:gray"), (greedy_mean, "greedy (held out)", "tab:blue"),
             (beam_mean, "beam (held out)", "tab:red"))
    for value, label, color in lines:
        ax.axhline(value, ls="--", color=color, lw=1, label=label)
    ax.set_xlabel("environment steps (legs)")
    ax.set_ylabel("bodies visited per tour")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.stem + ".part.png")
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    tmp.replace(path)
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100, help="held-out tours (seeds 0..n-1)")
    ap.add_argument("--width", type=int, default=5)
    ap.add_argument("--model", help="a MaskablePPO .zip of `shaping-rl tour train` (its .json beside it; "
                                    "default: the shipped one)")
    ap.add_argument("--train-steps", type=int, help="train a model of this many steps first (tour-ppo.zip)")
    ap.add_argument("--out", default="tour-baselines.json", help="every tour of every policy (JSON)")
    ap.add_argument("--no-refine", action="store_true")
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)

    from agents.tour import evaluate, refine_tour, settings_from_json, shipped_model, state_of, train
    from envs.tour import shared_solver
    from shaping.missions.tour import plot_tour

    model = Path(args.model) if args.model else shipped_model()
    if args.train_steps:
        model = Path("tour-ppo.zip")
        train(args.train_steps, model, progress=False)
    meta = json.loads(model.with_suffix(".json").read_text())
    got = {}
    for policy in ("random", "greedy", "beam", str(model)):
        got[policy] = evaluate(policy, args.n, width=args.width, progress=False, fresh=True)
        print(json.dumps(got[policy]["summary"]), flush=True)
    Path(args.out).write_text(json.dumps(got))
    s = {k: v["summary"] for k, v in got.items()}
    rows = []
    for policy, label in (("random", "random valid"), ("greedy", "greedy (cheapest next leg)"),
                          ("beam", f"beam search (width {args.width})"),
                          (str(model), f"MaskablePPO ({meta['steps']:,} steps, {meta['wall_s']:.0f} s)")):
        x = s[policy]
        dist = np.bincount([t["bodies"] for t in got[policy]["tours"]], minlength=5)
        rows.append([label, f"{x['bodies_mean']:.2f}", str(x["bodies_max"]), " / ".join(str(int(d)) for d in dist),
                     f"{x['propellant_kg_mean']:.0f}", f"{x['return_mean']:.3f}", str(x["failed_tours"]),
                     f"{x['wall_s_median']:.2f}", f"{x['legs_asked_mean']:.1f} / {x['legs_solved_mean']:.1f}"])
    best_policy = max(got, key=lambda p: got[p]["best"]["score"])
    best = got[best_policy]["best"]
    settings = settings_from_json(got[best_policy]["settings"])
    solver = shared_solver(settings)  # the plot's and the refinement's (the best tour's legs solved again)
    plot = plot_tour(solver, state_of(settings, best), ROOT / "docs" / "img" / "tour-best.png")
    curve_plot(meta["curve"], ROOT / "docs" / "img" / "tour-learning-curve.png", s["random"]["bodies_mean"],
               s["greedy"]["bodies_mean"], s["beam"]["bodies_mean"])
    legs_text = "; ".join(f"{lg['to'].split(' (')[0]} {lg['arrival'][:10]} ({lg['tof_days']:g} d, "
                          f"{lg['delta_v_km_s']:.2f} km/s)" for lg in best["legs"])
    refine_text = ""
    if not args.no_refine:
        rep = refine_tour(best, got[best_policy]["settings"], Path(args.out).with_suffix("") / "legs")
        print(json.dumps(rep), flush=True)
        def num(v, fmt):
            return "-" if v is None else format(v, fmt)

        refine_rows = [[str(r["leg"]), f"{r['from'].split(' (')[0]} -> {r['to'].split(' (')[0]}",
                        num(r["shape_delta_v_km_s"], ".4f"), num(r["gpm_delta_v_km_s"], ".4f"),
                        num(r["flight_miss_km"], ".3g")] for r in rep["legs"]]
        refine_text = ("\n\nEvery leg of that tour written as a scenario (`shaping.missions.tour.leg_scenario`) and "
                       "put through `shaping refine` (`agents.tour.refine_tour`: the shape from the cache, the GPM "
                       "min-dV at the tour's limit, the forward flight):\n\n"
                       + markdown_table(["leg", "bodies", "shape dV [km/s]", "GPM dV [km/s]", "GPM flight miss [km]"],
                                        refine_rows)
                       + f"\n\nPropellant from the legs' delta-V by the rocket equation: "
                       f"{rep['propellant_from_legs_kg']:.4f} kg; in the environment's accounting "
                       f"{rep['propellant_tour_kg']:.4f} kg (agree: {rep['propellant_agrees']}); with the GPM's "
                       f"delta-V {rep['propellant_gpm_kg']:.1f} kg.")
    sc = settings.spacecraft
    body = ("## Asteroid tours: baselines on 100 held-out tours\n\n"
            f"`python benchmarks/tour_baselines.py` (one core): `shaping/AsteroidTour-v0` with its defaults "
            f"({settings.candidates} candidates, TOF {', '.join(f'{t:g}' for t in settings.tof_days)} d, stays "
            f"{', '.join(f'{t:g}' for t in settings.stay_days)} d, {settings.mission_days:g} days, "
            f"{sc.mass_kg:g} kg wet / {sc.dry_mass_kg:g} kg dry, {sc.thrust_n:g} N, Isp {sc.isp_s:g} s; departures "
            f"{settings.departure_window[0]} to {settings.departure_window[1]} every {settings.epoch_step_days:g} "
            f"days), the same seeds 0-{args.n - 1} for every policy, each on an empty leg cache. Return: the "
            "environment's (bodies less 0.1 x the propellant fraction; -0.5 for the failed leg that ends a tour). "
            "Legs: asked of the solver / solved (the rest from the tour's own cache). MaskablePPO: trained on seeds "
            f"from {meta['seed']} (not held out), without the candidates' costs (one leg solved per step), "
            "deterministic under the mask.\n\n"
            + markdown_table(["policy", "bodies (mean)", "bodies (best)", "tours with 0 / 1 / 2 / 3 / 4 bodies",
                              "propellant [kg]", "return", "tours ended by an infeasible leg", "wall per tour [s]",
                              "legs per tour"], rows)
            + f"\n\nLearning curve: `docs/img/tour-learning-curve.png`. The best tour ({best_policy.split('/')[-1]}, "
            f"seed {best['seed']}, departure {best['start'][:10]}): {legs_text}; {best['propellant_kg']:.1f} kg of "
            f"propellant, score {best['score']:.4f} (`docs/img/tour-best.png`)." + refine_text)
    if not args.no_write:
        print(f"wrote {update_section('tour-baselines', body, RL_DOC)} and {plot}")
    else:
        print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
