"""Policies on ``shaping/AsteroidTour-v0``: baselines, MaskablePPO training, held-out evaluation
and the GPM refinement of a tour's legs.

Policies (``POLICIES``), each run on the same held-out seeds (``reset(seed=s)`` draws the
departure epoch):

* ``random``: a uniformly random valid action (the environment's mask) at each step;
* ``greedy``: :func:`shaping.missions.tour.greedy`, the cheapest next leg among every candidate
  and time of flight (it solves all of them);
* ``beam``: :func:`shaping.missions.tour.beam` of width ``width`` (5 by default);
* a MaskablePPO model file (``.zip``, from :func:`train`; ``ppo``: the shipped one,
  ``agents/data/tour_ppo.zip``, 60,000 steps): its deterministic action under the mask, on the
  environment without the candidates' solved costs (one leg solved per step).

Every tour is replayed through the environment, so its reward is the environment's own
accounting: a search's tour is flown action by action and its return checked against the
search's score (:func:`evaluate`).
"""

from __future__ import annotations

import json
import math
import statistics
import time
from pathlib import Path

import numpy as np

from shaping.missions.tour import TourSettings, beam, greedy, score, tour_summary

BASELINES = ("random", "greedy", "beam")


def shipped_model() -> Path:
    """The shipped MaskablePPO model (``shaping-rl tour evaluate ppo``)."""
    from importlib import resources

    return Path(str(resources.files("agents") / "data" / "tour_ppo.zip"))

#: Seeds of the held-out tours start here; training draws its departures from other seeds.
HELD_OUT_SEED = 0
TRAIN_SEED = 100_000


def make_env(settings=None, cache_path=None, cost_observation: bool = False, fresh: bool = False):
    """The environment; ``fresh``: on a leg solver of its own (an empty cache unless
    ``cache_path`` holds one), not the process's shared one."""
    from envs.tour import AsteroidTourEnv, settings_of
    from shaping.missions.tour import LegSolver

    if fresh:
        settings = settings_of(settings)
        return AsteroidTourEnv(settings, cost_observation=cost_observation,
                               solver=LegSolver(settings, cache_path))
    return AsteroidTourEnv(settings, cost_observation=cost_observation, cache_path=cache_path)


def replay(env, state) -> float:
    """Fly ``state``'s visits through ``env`` (reset to its departure) action by action; returns
    the return. Raises if a visit is not an action the environment offers."""
    s = env.settings
    index = round((state.start_jd - s.window_jd[0]) / s.epoch_step_days)
    env.reset(options={"departure_index": index})
    total = 0.0
    for v in state.visits:
        cands = env.candidates
        if v.leg.target not in cands:
            raise RuntimeError(f"replay: {v.leg.target} is not a candidate at {v.leg.departure_jd}")
        a = env.encode(cands.index(v.leg.target), s.tof_days.index(v.leg.tof_days), s.stay_days.index(v.stay_days))
        if not env.action_masks()[a]:
            raise RuntimeError(f"replay: the leg to {v.leg.target} is masked")
        _, r, term, _, info = env.step(a)
        total += r
        if info["failed"]:
            raise RuntimeError(f"replay: {info['failed']}")
    return total


def run_policy(policy: str, env, seed: int, width: int = 5, model=None) -> dict:
    """One tour of ``policy`` from ``reset(seed=seed)``: its summary, return, wall time and legs."""
    solver = env.solver
    t0, solved0, hits0 = time.perf_counter(), solver.solved, solver.hits
    if policy in ("greedy", "beam"):
        env.reset(seed=seed)
        start = env.state
        state = greedy(env.settings, solver, start) if policy == "greedy" else beam(env.settings, solver, start, width)
        wall = time.perf_counter() - t0
        ret = replay(env, state)
        if abs(ret - score(env.settings, state)) > 1e-9:
            raise RuntimeError(f"{policy}: the environment's return {ret} differs from the search's score")
    else:
        from envs.tour import play, random_valid

        choose = (random_valid(np.random.default_rng(seed)) if policy == "random" else
                  lambda o, mask: int(model.predict(o, action_masks=mask, deterministic=True)[0]))
        ret = sum(r for _, r in play(env, choose, seed)[1:])
        state = env.state
        wall = time.perf_counter() - t0
    out = tour_summary(env.settings, state)
    out.update({"seed": seed, "policy": policy, "return": ret, "wall_s": wall,
                "legs_solved": solver.solved - solved0, "legs_asked": solver.solved - solved0 + solver.hits - hits0})
    return out


def evaluate(policy: str, n: int = 100, seed0: int = HELD_OUT_SEED, width: int = 5, settings=None,
             cache_path=None, progress: bool = True, fresh: bool = False) -> dict:
    """``policy`` on the held-out seeds ``seed0 .. seed0 + n - 1``: per-tour rows and a summary
    (``fresh``: on a leg solver of its own, so that its wall time is its own legs')."""
    from tqdm import tqdm

    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"n: expected a whole number >= 1, got {n!r}")
    model = None
    if policy == "ppo":
        policy = str(shipped_model())
    if policy not in BASELINES:
        path = Path(policy)
        if not path.is_file():
            raise ValueError(f"policy: expected one of {', '.join(BASELINES)}, ppo or a MaskablePPO .zip, "
                             f"got {policy!r}")
        from sb3_contrib import MaskablePPO

        model = MaskablePPO.load(str(path), device="cpu")
        meta = _meta(path)
        settings = settings or meta.get("settings")
    env = make_env(settings, cache_path, fresh=fresh)
    rows = [run_policy(policy if model is None else "ppo", env, seed0 + k, width, model)
            for k in tqdm(range(n), desc=f"{Path(policy).name} tours", disable=not progress)]
    bodies = [r["bodies"] for r in rows]
    summary = {"policy": policy if model is None else f"MaskablePPO ({Path(policy).name})", "n": n, "seed0": seed0,
               "width": width if policy == "beam" else None,
               "bodies_mean": statistics.fmean(bodies), "bodies_max": max(bodies),
               "propellant_kg_mean": statistics.fmean(r["propellant_kg"] for r in rows),
               "return_mean": statistics.fmean(r["return"] for r in rows),
               "wall_s_median": statistics.median(r["wall_s"] for r in rows),
               "wall_s_total": sum(r["wall_s"] for r in rows),
               "legs_solved_mean": statistics.fmean(r["legs_solved"] for r in rows),
               "legs_asked_mean": statistics.fmean(r["legs_asked"] for r in rows),
               "failed_tours": sum(r["failed"] is not None for r in rows)}
    best = max(rows, key=lambda r: (r["score"], -r["seed"]))
    return {"summary": summary, "best": best, "tours": rows, "settings": _settings_json(env.settings),
            "cache": {"legs": len(env.solver.cache), "solve_time_s": env.solver.solve_time}}


def load_settings(name_or_path: str | None) -> TourSettings | None:
    """Tour settings from a YAML or TOML file of :class:`TourSettings` fields (``configs/rl/tour.yaml``
    holds the defaults); None: the defaults. Errors name the file and the field."""
    if name_or_path is None:
        return None
    import tomllib

    import yaml

    from envs.tour import settings_of

    path = Path(name_or_path)
    if not path.is_file():
        raise ValueError(f"--settings: no such file {str(name_or_path)!r}")
    try:
        text = path.read_text(encoding="utf-8")
        data = tomllib.loads(text) if path.suffix == ".toml" else yaml.safe_load(text)
    except (OSError, tomllib.TOMLDecodeError, yaml.YAMLError) as exc:
        raise ValueError(f"{path.name}: cannot read it ({exc})") from exc
    if not isinstance(data, dict):
        raise ValueError(f"{path.name}: expected a table of tour settings, got {type(data).__name__}")
    try:
        return settings_of(data)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{path.name}: {exc}") from exc


def _settings_json(settings: TourSettings) -> dict:
    from dataclasses import asdict

    d = asdict(settings)
    d["shape"] = {"method": settings.shape.method, "orders": list(settings.shape.orders), "nodes": settings.shape.nodes}
    return d


def settings_from_json(d: dict | None) -> TourSettings | None:
    """The :class:`TourSettings` of :func:`_settings_json`'s dict (None: the defaults)."""
    if not d:
        return None
    from envs.tour import settings_of
    from shaping.shapes.families import ShapeSpec

    d = dict(d)
    sh = d.pop("shape", None)
    out = settings_of(d)
    if sh:
        from dataclasses import replace

        out = replace(out, shape=ShapeSpec(sh["method"], tuple(sh["orders"]), sh["nodes"]))
    return out


def _meta(model_path: Path) -> dict:
    side = model_path.with_suffix(".json")
    if not side.is_file():
        return {}
    d = json.loads(side.read_text())
    return {"settings": settings_from_json(d.get("settings")), **{k: v for k, v in d.items() if k != "settings"}}


def train(steps: int = 20_000, out: str | Path = "tour-ppo.zip", seed: int = TRAIN_SEED, settings=None,
          cache_path=None, progress: bool = True) -> dict:
    """Train MaskablePPO on the environment without the candidates' costs; writes the model,
    a JSON beside it (settings, the learning curve: episodes' returns against steps) and saves
    the leg cache. Returns that JSON's dict."""
    import torch
    from sb3_contrib import MaskablePPO
    from stable_baselines3.common.callbacks import BaseCallback

    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 64:
        raise ValueError(f"steps: expected a whole number >= 64, got {steps!r}")
    torch.set_num_threads(1)
    env = make_env(settings, cache_path)
    env.reset(seed=seed)
    curve: list[tuple[int, float, int]] = []

    class Curve(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.ret = 0.0

        def _on_step(self) -> bool:
            self.ret += float(self.locals["rewards"][0])
            if self.locals["dones"][0]:
                info = self.locals["infos"][0]
                curve.append((int(self.num_timesteps), self.ret, int(info["bodies"])))
                self.ret = 0.0
            return True

    model = MaskablePPO("MlpPolicy", env, n_steps=512, batch_size=128, gamma=0.99, learning_rate=3e-4,
                        ent_coef=0.01, seed=seed, device="cpu", verbose=0)
    t0 = time.perf_counter()
    model.learn(total_timesteps=steps, callback=Curve(), progress_bar=False)
    wall = time.perf_counter() - t0
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    model.save(str(out))
    meta = {"steps": steps, "seed": seed, "wall_s": wall, "episodes": len(curve),
            "settings": _settings_json(env.settings), "curve": curve,
            "legs_solved": env.solver.solved, "cache_legs": len(env.solver.cache)}
    side = out.with_suffix(".json")
    tmp = side.with_name(side.name + ".part")
    tmp.write_text(json.dumps(meta))
    tmp.replace(side)
    if cache_path is not None:
        env.solver.save(cache_path)
    return meta


def refine_tour(tour: dict, settings=None, out: str | Path = "tour-refine", cache_path=None) -> dict:
    """Re-solve every leg of ``tour`` (a row of :func:`evaluate`) by ``shaping refine``: each leg
    written as a scenario TOML (:func:`shaping.missions.tour.leg_scenario`), shaped (from the
    cache where it holds the leg) and refined by the GPM, then flown. Returns per leg the
    shape's and the GPM's delta-V and the forward flight's miss, and the tour's propellant from
    the legs' delta-V beside the tour's own accounting."""
    from envs.tour import shared_solver
    from shaping.cli import refine_payload
    from shaping.missions.tour import Leg, leg_scenario

    settings = settings if isinstance(settings, TourSettings) else settings_from_json(settings) or TourSettings()
    solver = shared_solver(settings, cache_path)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    sc = settings.spacecraft
    rows, mass, mass_gpm = [], sc.mass_kg, sc.mass_kg
    for i, leg_row in enumerate(tour["legs"]):
        leg = Leg(leg_row["from"], leg_row["to"], float(leg_row["departure_jd"]), float(leg_row["tof_days"]))
        res = solver.solve([leg])[0]
        path = out / f"leg-{i + 1}.toml"
        tmp = path.with_name(path.name + ".part")
        tmp.write_text(leg_scenario(solver, leg, res))
        tmp.replace(path)
        payload, refined, _ = refine_payload(str(path), settings.shape.method, "min-dv", None, None)
        miss = payload.get("verify", {}).get("position_error_km")
        dv_gpm = refined.delta_v if math.isfinite(refined.delta_v) else None
        mass = sc.final_mass(mass, res.delta_v)
        if dv_gpm is not None:
            mass_gpm = sc.final_mass(mass_gpm, dv_gpm)
        rows.append({"leg": i + 1, "from": leg.origin, "to": leg.target, "scenario": str(path),
                     "shape_delta_v_km_s": res.delta_v / 1e3, "tour_delta_v_km_s": leg_row["delta_v_km_s"],
                     "refine_shape_delta_v_km_s": payload.get("guess", {}).get("delta_v_km_s"),
                     "gpm_success": bool(refined.success), "gpm_delta_v_km_s": None if dv_gpm is None else dv_gpm / 1e3,
                     "flight_miss_km": miss})
    prop_legs = sc.mass_kg - mass
    return {"legs": rows, "propellant_from_legs_kg": prop_legs, "propellant_tour_kg": tour["propellant_kg"],
            "propellant_gpm_kg": sc.mass_kg - mass_gpm,
            "propellant_agrees": abs(prop_legs - tour["propellant_kg"]) <= 1e-6 * sc.mass_kg,
            "all_fly": all(r["flight_miss_km"] is not None and r["flight_miss_km"] < 10.0 for r in rows)}


def state_of(settings: TourSettings, tour: dict):
    """The :class:`shaping.missions.tour.TourState` of a tour's summary (for plotting it)."""
    from shaping.missions.tour import Leg, TourState, Visit

    visits = tuple(Visit(Leg(r["from"], r["to"], float(r["departure_jd"]), float(r["tof_days"])),
                         float(r["delta_v_km_s"]) * 1e3, float(r["mass_before_kg"]), float(r["mass_after_kg"]),
                         float(r["stay_days"])) for r in tour["legs"])
    start = float(tour["start_jd"])
    if not visits:
        return TourState("earth", start, settings.spacecraft.mass_kg, start, (), tour.get("failed"))
    last = visits[-1]
    return TourState(last.leg.target, last.arrival_jd + last.stay_days, last.mass_after, start, visits,
                     tour.get("failed"))
