"""Literature benchmark: the default refinement pipeline (`shaping refine NAME --json`, nothing
tuned per case) on the literature problems of the shared benchmark set (shipped as built-in
scenarios) and on every other built-in scenario; writes the `literature` section of
docs/benchmarks.md.

Each run is a whole process (what a user waits for: imports, graph builds, the shaping search,
the GPM with its homotopies and adaptive mesh, verification), one core.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _report import markdown_table, median, update_section  # noqa: E402

from shaping import builtin_scenarios, load_scenario  # noqa: E402

LITERATURE = [f"jiang-earth-venus-{n}rev" for n in (2, 3, 4, 5)]

#: pykep comparison (optional, never a dependency): Sims-Flanagan segments per revolution and
#: random starts of pygmo's IPOPT; the best feasible final mass of all starts counts.
PYKEP_SEG_PER_REV = 20
PYKEP_STARTS = 5


def import_pykep():
    """pykep and pygmo, or None. The pykep 3.0.1 wheel lacks ``trajopt/gym/tops/*.json`` and
    fails on import; its gym subpackage (unused here) is replaced by an empty module first."""
    import types

    sys.modules.setdefault("pykep.trajopt.gym", types.ModuleType("pykep.trajopt.gym"))
    try:
        import pygmo as pg
        import pykep as pk
    except Exception:  # noqa: BLE001 - any import failure means "no comparison column"
        return None
    return pk, pg


def pykep_sims_flanagan(name: str, libs) -> tuple[float | None, float, int]:
    """Best feasible final mass (kg), wall time (s) and feasible starts of pykep's
    ``sf_point2point`` (Sims-Flanagan, fixed end points) on a fixed-point, fixed-time min-fuel
    scenario; (None, 0, 0) for scenarios it does not fit."""
    pk, pg = libs
    sc = load_scenario(name)
    tr, sp = sc.transfer, sc.spacecraft
    fixed = tr.departure.linear_elements(tr.departure_jd) is None and tr.arrival.linear_elements(
        tr.departure_jd) is None
    if not fixed or tr.tof_free or sp is None or sp.max_thrust_n is None or tr.n_rev == "auto":
        return None, 0.0, 0
    dep, arr = tr.departure.state_si(tr.departure_jd), tr.arrival.state_si(tr.departure_jd)
    t0 = time.perf_counter()
    udp = pk.trajopt.sf_point2point(rvs=[dep[:3], dep[3:]], rvf=[arr[:3], arr[3:]], ms=sp.mass_kg, mu=pk.MU_SUN,
                                    max_thrust=sp.max_thrust_n, veff=sp.isp_s * 9.80665,
                                    tof_bounds=[tr.tof_days[0], tr.tof_days[1]], mf_bounds=[0.3 * sp.mass_kg,
                                                                                            sp.mass_kg],
                                    nseg=PYKEP_SEG_PER_REV * (int(tr.n_rev) + 1))
    prob = pg.problem(udp)
    prob.c_tol = 1e-8
    algo = pg.algorithm(pg.ipopt())
    best, feasible = None, 0
    for seed in range(PYKEP_STARTS):
        pop = algo.evolve(pg.population(prob, 1, seed=seed))
        if prob.feasibility_x(pop.champion_x):
            feasible += 1
            best = max(best or 0.0, float(pop.champion_x[0]))
    return best, time.perf_counter() - t0, feasible


def run(name: str) -> tuple[dict | None, float, str]:
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "shaping.cli", "refine", name, "--json", "--no-plots",
                           "--out", str(Path("out") / "literature" / name)],
                          capture_output=True, text=True, env=env, check=False)
    wall = time.perf_counter() - t0
    try:
        return json.loads(proc.stdout.strip().splitlines()[-1]), wall, ""
    except (json.JSONDecodeError, IndexError):
        return None, wall, (proc.stderr.strip().splitlines() or ["no output"])[-1]


def reference(name: str, payload: dict) -> tuple[str, float | None, float | None]:
    """(label, reference value, our value) for the objective the scenario's reference names."""
    ref = load_scenario(name).reference
    if "indirect" in ref:
        return "m_f [kg]", ref["indirect"]["final_mass_kg"], payload.get("final_mass_kg")
    row = ref.get("gpops" if payload.get("problem") == "min-fuel" else "gpm")
    if row and "delta_v_km_s" in row:
        return "dV [km/s]", row["delta_v_km_s"], payload.get("delta_v_km_s")
    if payload.get("problem") == "min-fuel":
        return "m_f [kg]", None, payload.get("final_mass_kg")
    return "dV [km/s]", None, payload.get("delta_v_km_s")


def fmt(v, spec: str) -> str:
    return "n/a" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, spec)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=1, help="whole-process runs per case (median time)")
    ap.add_argument("--only", help="run only the cases whose name contains this")
    ap.add_argument("--no-write", action="store_true")
    ap.add_argument("--no-pykep", action="store_true", help="skip the optional pykep comparison column")
    args = ap.parse_args(argv)
    names = LITERATURE + [n for n in builtin_scenarios() if n not in LITERATURE]
    libs = None if args.no_pykep else import_pykep()
    rows = []
    for name in names:
        if args.only and args.only not in name:
            continue
        runs = [run(name) for _ in range(max(1, args.repeats))]
        payload, _, err = runs[0]
        wall = median([w for _, w, _ in runs])
        pk_col = "not installed"
        if libs is not None:
            mf, pk_wall, feasible = pykep_sims_flanagan(name, libs)
            pk_col = ("n/a (not a fixed-point, fixed-time min-fuel problem)" if pk_wall == 0.0 else
                      f"{fmt(mf, '.2f')} kg, {feasible}/{PYKEP_STARTS} feasible, {pk_wall:.1f} s")
        if payload is None:
            rows.append([name, "n/a", "n/a", "n/a", "n/a", "n/a", "n/a", f"{wall:.1f}", "n/a", "n/a",
                         f"error: {err[:60]}", "", "no", pk_col])
            print(" | ".join(rows[-1]), flush=True)
            continue
        label, ref, ours = reference(name, payload)
        diff = "" if ref is None or ours is None else f"{100 * (ours / ref - 1):+.2f}%"
        v = payload.get("verify") or {}
        iters = sum(m["iterations"] for m in payload.get("mesh_history", [])) or payload["iterations"]
        rows.append([
            name, payload["problem"], label, fmt(ours, ".2f" if "kg" in label else ".4f"),
            fmt(ref, ".2f" if "kg" in label else ".3f"), diff or "n/a", str(payload["n_rev"]),
            f"{wall:.1f}", str(iters), fmt(v.get("position_error_km"), ".2e"), payload.get("route", ""),
            f"{payload['segments']} x {payload['nodes']}", "yes" if payload["success"] else
            f"no ({payload['message'][:40]})", pk_col])
        print(" | ".join(rows[-1]), flush=True)
    headers = ["scenario", "problem", "objective", "ours", "reference", "diff", "N_rev", "wall [s]",
               "iterations (all meshes)", "arrival error [km]", "route", "final mesh", "success",
               "pykep Sims-Flanagan (optional)"]
    body = ("## Literature problems and built-in scenarios: the default refinement pipeline\n\n"
            f"`python benchmarks/literature.py` runs `shaping refine NAME --json` (defaults: the scenario's shape "
            "method, revolution search where `n_rev = \"auto\"`, relaxed-shape route and homotopies where the "
            "thrust-limited shape fails, adaptive mesh from the scenario's starting mesh to a 5 km arrival "
            f"error) as a whole process on one core; wall time is the median of {max(1, args.repeats)} run(s). "
            "References: Jiang, Baoyin & Li 2012 (indirect optimum final mass, the values pykep's TOPS set "
            "records), Fan et al. 2020 GPM rows, Taheri 2014 GPOPS rows. `route`: how the GPM start was made "
            "(`shape`: the thrust-limited shape; `relaxed shape`: the shape with the limit removed and a radius "
            "floor; `+ limit homotopy` / `+ min-dV homotopy` where the direct solve failed). `iterations`: IPOPT "
            "iterations of every mesh solved. Last column, when pykep and pygmo are installed (an optional "
            "comparison, not a dependency): pykep 3's `trajopt.sf_point2point` (Sims-Flanagan, "
            f"{PYKEP_SEG_PER_REV} segments per revolution) solved by pygmo's IPOPT from {PYKEP_STARTS} random "
            "starts (seeds 0-4), best feasible final mass and the wall time of all starts; it takes fixed end "
            "points only, so it runs on the fixed-time literature problems.\n\n" + markdown_table(headers, rows))
    if not args.no_write:
        print(f"wrote {update_section('literature', body)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
