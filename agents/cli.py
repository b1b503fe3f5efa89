"""The ``shaping-rl`` command.

``shaping-rl train CONFIG.yaml [--out DIR] [--resume CHECKPOINT.zip]``
    pretrain by behaviour cloning on NLP optima (if configured) and train with SB3.
``shaping-rl train-basin [--n 800] [--workers N] [--labels DIR] [--out PRIOR.pt]``
    label training problems with the multistart oracle (sweep runner, resumable) and train the
    basin-choosing prior (:mod:`agents.basin`).
``shaping-rl evaluate [MODEL.pt] [--n 300] [--seed-offset S] [--workers N] [--cache DIR] [--json]``
    the honest arms on held-out problems: papers' start, with fallback starts, the revolution
    search, the prior's top-1 and top-3 starts, the oracle.
``shaping-rl evaluate-warm [MODEL.zip] [--n 200] [--out FILE.json]``
    the SB3 warm start on held-out problems: the prior alone, the NLP from the prior and from
    the papers' guess.
``shaping-rl solve SCENARIO [--model MODEL] [--json]``
    the output of ``shaping solve --json`` plus ``warm_start``.
``shaping-rl tour train [--steps N] [--out MODEL.zip] [--cache LEGS.json] [--settings FILE]``
    MaskablePPO on ``shaping/AsteroidTour-v0`` (:mod:`agents.tour`).
``shaping-rl tour evaluate POLICY [--n 100] [--seed-offset S] [--width W] [--cache LEGS.json]
[--settings FILE] [--out TOURS.json] [--plot BEST.png] [--json]``
    ``random``, ``greedy``, ``beam``, ``ppo`` (the shipped MaskablePPO) or a model on held-out tours.
``shaping-rl tour refine TOURS.json [--out DIR] [--cache LEGS.json] [--json]``
    every leg of the best tour of an evaluation, re-solved and refined by the GPM and flown.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path

import numpy as np

from shaping.solvers.status import within_limit


def evaluate_prior(prior, n: int, seed0: int, progress: bool = True, guard: bool = True) -> dict:
    """Held-out comparison of ``prior`` (warm start, guarded unless ``guard=False``) against the
    papers' guess on ``n`` problems of its task distribution drawn with seeds from ``seed0``: the
    summary of :func:`summarise`."""
    from tqdm import tqdm

    from envs import TaskDistribution

    version = int(str(prior.meta.get("env_id", "v0"))[-1])
    dist = TaskDistribution.from_dict(prior.meta.get("env_kwargs", {}).get("task"), version)
    rows = []
    for k in tqdm(range(n), desc="held-out problems", disable=not progress):
        rng = np.random.default_rng(seed0 + k)
        transfer = dist.sample(rng)
        out = prior.solve(transfer, guard=guard)
        w, b, ev = out["warm"], out["baseline"], out["prior"]
        rows.append({
            "seed": seed0 + k, "prior_delta_v_km_s": ev["delta_v"] / 1e3 if ev["physical"] else None,
            "prior_feasible": bool(ev["physical"] and within_limit(ev["max_accel_ratio"])),
            "prior_max_accel_ratio": ev["max_accel_ratio"] if ev["physical"] else None,
            "warm_success": bool(w.success), "warm_iterations": int(w.nit), "warm_time_s": w.solve_time,
            "warm_delta_v_km_s": w.delta_v / 1e3 if w.success else None,
            "base_success": bool(b.success), "base_iterations": int(b.nit), "base_time_s": b.solve_time,
            "base_delta_v_km_s": b.delta_v / 1e3 if b.success else None,
            "used_prior": bool(out["used_prior"]),
        })
    return summarise(rows)


def summarise(rows: list[dict]) -> dict:
    def med(key, cond=None):
        vals = [r[key] for r in rows if r[key] is not None and (cond is None or cond(r))]
        return float(np.median(vals)) if vals else None

    both = lambda r: r["warm_success"] and r["base_success"]  # noqa: E731
    it_w, it_b = med("warm_iterations", both), med("base_iterations", both)
    dv_gap = [r["warm_delta_v_km_s"] - r["base_delta_v_km_s"] for r in rows if both(r)]
    return {
        "n": len(rows),
        "prior_feasible_rate": float(np.mean([r["prior_feasible"] for r in rows])) if rows else None,
        "prior_used_rate": float(np.mean([r.get("used_prior", True) for r in rows])) if rows else None,
        "prior_median_delta_v_km_s": med("prior_delta_v_km_s"),
        "warm_success_rate": float(np.mean([r["warm_success"] for r in rows])) if rows else None,
        "base_success_rate": float(np.mean([r["base_success"] for r in rows])) if rows else None,
        "warm_median_iterations": it_w, "base_median_iterations": it_b,
        "iteration_ratio": (it_b / it_w) if it_w else None,
        "warm_median_time_s": med("warm_time_s", both), "base_median_time_s": med("base_time_s", both),
        "median_delta_v_gap_km_s": float(np.median(dv_gap)) if dv_gap else None,
        "rows": rows,
    }


def table(s: dict) -> str:
    def f(v, spec=".3f"):
        return "n/a" if v is None else format(v, spec)

    prior = f"feasible {f(s['prior_feasible_rate'], '.1%')}, median dV {f(s['prior_median_delta_v_km_s'])} km/s"

    def nlp(k):
        return (f"success {f(s[k + '_success_rate'], '.1%')}, median iterations "
                f"{f(s[k + '_median_iterations'], '.0f')}, median time {f(s[k + '_median_time_s'])} s")

    lines = [
        f"held-out problems        {s['n']}",
        f"prior alone              {prior}",
        f"NLP from the prior       {nlp('warm')}",
        f"NLP from papers' guess   {nlp('base')}",
        f"iteration ratio          {f(s['iteration_ratio'], '.2f')} x fewer (median over problems both solve)",
        f"final dV, warm - base    median {f(s['median_delta_v_gap_km_s'], '+.4f')} km/s",
    ]
    return "\n".join(lines)


def cmd_train(args) -> int:
    from .train import TrainConfig, train

    cfg = TrainConfig.load(args.config)
    out = Path(args.out) if args.out else Path("out") / "rl" / Path(args.config).stem
    path = train(cfg, out, Path(args.resume) if args.resume else None, progress=not args.no_progress)
    print(f"saved {path}")
    return 0


def cmd_evaluate_warm(args) -> int:
    from .train import HELD_OUT_SEED0
    from .warmstart import LearnedPrior

    prior = LearnedPrior(args.model, max_iter=args.max_iter, fallback=not args.no_fallback)
    s = evaluate_prior(prior, args.n, HELD_OUT_SEED0 + args.offset, progress=not args.no_progress)
    print(table(s))
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text(json.dumps(s, indent=1, allow_nan=False))
        print(f"wrote {args.out}")
    return 0


def arms_table(s: dict) -> str:
    """The arms of :func:`agents.basin.evaluate_arms` as a text table."""
    def f(v, spec):
        return "n/a" if v is None else format(v, spec)

    lines = [f"held-out problems {s['n']} (seeds {s['seed0']}+), oracle-solvable {s['solvable_rate']:.1%}, "
             f"solvable AUC of the prior {f(s['solvable_auc'], '.3f')}",
             f"{'arm':<16}{'success':>9}{'of solvable':>13}{'solves':>8}{'iterations':>12}{'wall/problem':>14}"
             f"{'dV gap':>10}"]
    for name, a in s["arms"].items():
        lines.append(f"{name:<16}{a['success_rate']:>9.1%}{f(a['success_rate_oracle_solvable'], '.1%'):>13}"
                     f"{a['mean_solves']:>8.2f}{a['total_iterations']:>12d}{a['wall_time_s']:>13.2f}s"
                     f"{f(a['median_dv_gap_km_s'], '+.4f'):>10}")
    return "\n".join(lines)


def cmd_evaluate(args) -> int:
    from shaping.core.io import clean_json, write_json

    from .basin import BasinPrior, evaluate_arms
    from .train import HELD_OUT_SEED0

    if args.n < 1:
        raise ValueError(f"--n: need at least one problem, got {args.n}")
    prior = BasinPrior.load(args.model)
    s = clean_json(evaluate_arms(prior, args.n, HELD_OUT_SEED0 + args.seed_offset, workers=args.workers,
                                 progress=not args.no_progress and not args.json, cache=args.cache))
    if args.out:
        write_json(args.out, s)
    print(json.dumps(s, allow_nan=False) if args.json else arms_table(s))
    return 0


def cmd_train_basin(args) -> int:
    from .basin import TRAIN_SEED0, fit, label_arrays, observations, shipped_basin_path, training_labels

    if args.n < 10:
        raise ValueError(f"--n: need at least 10 training problems, got {args.n}")
    transfers, df = training_labels(args.n, args.labels, workers=args.workers, progress=not args.no_progress)
    lab = label_arrays(df, args.n)
    prior = fit(observations(transfers), lab, meta={"train_seed0": TRAIN_SEED0,
                                                    "train_solvable_rate": float(lab["solvable"].mean())})
    path = prior.save(args.out or shipped_basin_path())
    print(f"trained on {args.n} problems ({lab['solvable'].mean():.1%} solvable by the oracle); saved {path}")
    return 0


def cmd_solve(args) -> int:
    from shaping.config import load_scenario
    from shaping.core.io import clean_json
    from shaping.ephem.epochs import jd_to_iso
    from shaping.solvers.verify import verify

    from .warmstart import LearnedPrior

    scenario = load_scenario(args.scenario)
    prior = LearnedPrior(args.model)
    out = prior.solve(scenario.transfer)
    r, b, ev = out["warm"], out["baseline"], out["prior"]
    payload = r.summary()
    payload["scenario"] = scenario.name
    payload["departure_date"] = jd_to_iso(scenario.transfer.departure_jd)
    payload["verify"] = verify(r).as_dict() if math.isfinite(r.delta_v) else {"position_error_km": None,
                                                                             "velocity_error_m_s": None}
    payload["warm_start"] = {
        "prior_delta_v_km_s": ev["delta_v"] / 1e3 if ev["physical"] else None,
        "prior_feasible": bool(ev["physical"] and within_limit(ev["max_accel_ratio"])),
        "baseline_iterations": int(b.nit), "iterations": int(r.nit), "model": str(prior.path),
        "used_prior": bool(out["used_prior"]),
    }
    payload = clean_json(payload)
    if args.json:
        print(json.dumps(payload, allow_nan=False))
    else:
        w = payload["warm_start"]
        print(f"{scenario.name}: dV {payload['delta_v_km_s']:.4f} km/s, TOF {payload['tof_days']:.2f} d, "
              f"success {payload['success']}; iterations {w['iterations']} from the prior, "
              f"{w['baseline_iterations']} from the papers' guess")
    return 0 if payload["success"] else 1


def cmd_tour_train(args: argparse.Namespace) -> int:
    from .tour import load_settings, train

    meta = train(args.steps, args.out, settings=load_settings(args.settings), cache_path=args.cache,
                 progress=not args.no_progress)
    print(f"trained {meta['steps']} steps ({meta['episodes']} tours) in {meta['wall_s']:.0f} s: {args.out}",
          file=sys.stderr)
    return 0


def cmd_tour_evaluate(args: argparse.Namespace) -> int:
    from .tour import evaluate, load_settings

    got = evaluate(args.policy, args.n, args.seed_offset, args.width, settings=load_settings(args.settings),
                   cache_path=args.cache, progress=not args.no_progress)
    if args.cache:
        from envs.tour import shared_solver

        from .tour import settings_from_json

        shared_solver(settings_from_json(got["settings"]), args.cache).save(args.cache)
    if args.plot:
        from envs.tour import shared_solver
        from shaping.missions.tour import plot_tour

        from .tour import settings_from_json, state_of

        settings = settings_from_json(got["settings"])
        solver = shared_solver(settings, args.cache)
        got["plot"] = str(plot_tour(solver, state_of(settings, got["best"]), args.plot))
    if args.out:
        from shaping.core.io import write_json

        write_json(Path(args.out), got)
    s = got["summary"]
    if args.json:
        print(json.dumps(got if args.tours else {k: got[k] for k in ("summary", "best", "settings", "cache")},
                         allow_nan=False))
    else:
        print(f"{s['policy']}: {s['n']} tours, bodies {s['bodies_mean']:.2f} (best {s['bodies_max']}), propellant "
              f"{s['propellant_kg_mean']:.0f} kg, return {s['return_mean']:.3f}, {s['wall_s_median']:.2f} s and "
              f"{s['legs_asked_mean']:.0f} legs per tour ({s['legs_solved_mean']:.0f} solved)")
    return 0


def cmd_tour_refine(args: argparse.Namespace) -> int:
    from .tour import refine_tour

    src = Path(args.tours)
    if not src.is_file():
        raise ValueError(f"TOURS: no such file {str(src)!r}")
    got = json.loads(src.read_text())
    if "best" not in got:
        raise ValueError(f"TOURS: {src.name} holds no best tour (write it with `shaping-rl tour evaluate --out`)")
    report = refine_tour(got["best"], got.get("settings"), args.out, args.cache)
    if args.json:
        print(json.dumps(report, allow_nan=False))
    else:
        for r in report["legs"]:
            gpm = "failed" if r["gpm_delta_v_km_s"] is None else f"{r['gpm_delta_v_km_s']:.4f} km/s"
            miss = "none" if r["flight_miss_km"] is None else f"{r['flight_miss_km']:.3g} km"
            print(f"leg {r['leg']}: {r['from']} -> {r['to']}: shape {r['shape_delta_v_km_s']:.4f} km/s, GPM {gpm}, "
                  f"flight miss {miss}")
        print(f"propellant: {report['propellant_from_legs_kg']:.3f} kg from the legs, "
              f"{report['propellant_tour_kg']:.3f} kg in the tour")
    return 0 if report["all_fly"] and report["propellant_agrees"] else 1


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="shaping-rl", description="RL priors for the shaping NLP")
    sub = ap.add_subparsers(dest="command", required=True)
    pt = sub.add_parser("train", help="train a prior from a YAML configuration")
    pt.add_argument("config")
    pt.add_argument("--out")
    pt.add_argument("--resume", help="a checkpoint .zip to continue from")
    pt.add_argument("--no-progress", action="store_true")
    pt.set_defaults(func=cmd_train)
    pb = sub.add_parser("train-basin", help="label problems with the multistart oracle and train the basin prior")
    pb.add_argument("--n", type=int, default=1500, help="training problems (seeds from 0; the shipped prior: 1500)")
    pb.add_argument("--workers", type=int, default=0, help="Dask worker processes (0: in this process)")
    pb.add_argument("--labels", help="keep the oracle's rows in this folder (resumable)")
    pb.add_argument("--out", help="the prior file (default: the shipped one)")
    pb.add_argument("--no-progress", action="store_true")
    pb.set_defaults(func=cmd_train_basin)
    pa = sub.add_parser("evaluate", help="every arm on held-out problems (basin prior vs baselines and the oracle)")
    pa.add_argument("model", nargs="?", help="basin prior .pt (default: the shipped one)")
    pa.add_argument("--n", type=int, default=300)
    pa.add_argument("--seed-offset", type=int, default=0, help="first held-out seed offset")
    pa.add_argument("--workers", type=int, default=0, help="Dask worker processes (0: in this process)")
    pa.add_argument("--cache", help="keep every arm's rows in this folder (resumable)")
    pa.add_argument("--json", action="store_true", help="print the JSON object only")
    pa.add_argument("--out", help="also write the JSON here")
    pa.add_argument("--no-progress", action="store_true")
    pa.set_defaults(func=cmd_evaluate)
    pe = sub.add_parser("evaluate-warm", help="evaluate an SB3 warm-start prior on held-out problems")
    pe.add_argument("model", nargs="?", help="model .zip (default: the shipped prior)")
    pe.add_argument("--n", type=int, default=200)
    pe.add_argument("--offset", type=int, default=0, help="first held-out seed offset")
    pe.add_argument("--out", help="write the JSON summary here")
    pe.add_argument("--no-progress", action="store_true")
    pe.add_argument("--max-iter", type=int, default=500, help="IPOPT iteration limit of both starts")
    pe.add_argument("--no-fallback", action="store_true", help="no fallback starts for either start")
    pe.set_defaults(func=cmd_evaluate_warm)
    ps = sub.add_parser("solve", help="solve a scenario warm-started from a prior")
    ps.add_argument("scenario")
    ps.add_argument("--model")
    ps.add_argument("--json", action="store_true")
    ps.set_defaults(func=cmd_solve)
    pr = sub.add_parser("tour", help="the asteroid-tour benchmark (shaping/AsteroidTour-v0)")
    tsub = pr.add_subparsers(dest="tour_command", required=True)
    tt = tsub.add_parser("train", help="train MaskablePPO")
    tt.add_argument("--steps", type=int, default=20_000)
    tt.add_argument("--out", default="tour-ppo.zip")
    tt.add_argument("--cache", help="the leg cache file (read and written)")
    tt.add_argument("--settings", help="tour settings (YAML/TOML, e.g. configs/rl/tour.yaml)")
    tt.add_argument("--no-progress", action="store_true")
    tt.set_defaults(func=cmd_tour_train)
    te = tsub.add_parser("evaluate", help="a policy on held-out tours")
    te.add_argument("policy", help="random, greedy, beam, ppo (the shipped MaskablePPO) or a MaskablePPO .zip")
    te.add_argument("--n", type=int, default=100)
    te.add_argument("--seed-offset", type=int, default=0)
    te.add_argument("--width", type=int, default=5, help="the beam's width")
    te.add_argument("--cache", help="the leg cache file (read and written)")
    te.add_argument("--settings", help="tour settings (YAML/TOML, e.g. configs/rl/tour.yaml); a model's own by default")
    te.add_argument("--out", help="write every tour and the summary here (JSON)")
    te.add_argument("--plot", help="draw the best tour to this PNG")
    te.add_argument("--json", action="store_true", help="print the summary and the best tour as JSON")
    te.add_argument("--tours", action="store_true", help="with --json: every tour too")
    te.add_argument("--no-progress", action="store_true")
    te.set_defaults(func=cmd_tour_evaluate)
    tr = tsub.add_parser("refine", help="refine every leg of an evaluation's best tour by the GPM")
    tr.add_argument("tours", help="the JSON of `shaping-rl tour evaluate --out`")
    tr.add_argument("--out", default="tour-refine", help="the folder of the legs' scenarios")
    tr.add_argument("--cache", help="the leg cache file")
    tr.add_argument("--json", action="store_true")
    tr.set_defaults(func=cmd_tour_refine)
    args = ap.parse_args(argv)
    try:
        return args.func(args)
    except ValueError as exc:
        print(f"shaping-rl: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
