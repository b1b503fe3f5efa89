"""GPM refinement benchmark: per case, the Gauss pseudospectral solution warm-started from the
Bezier shape, the Fourier shape and the naive guess, beside the papers' GPM / GPOPS rows.

    python benchmarks/refine.py        # prints the table, rewrites its section of docs/benchmarks.md

For the min-fuel cases F_max is the scenario's ``max_thrust_n`` (the T_max of Taheri 2014's
Tables 4.2-4.4; 1.0 N for Dionysus, see docs/conventions.md); the rows marked "F_max of our
shape" take max a(t) m(t) of the scenario's own shaping solution instead (section 4.4's recipe).
All starts of a row solve one problem.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _report import markdown_table, median, update_section  # noqa: E402

from shaping import load_scenario  # noqa: E402

#: The fixed single-solve mesh of the Dionysus rows (the scenario itself leaves the mesh to the
#: adaptive refinement of `shaping refine`).
DIONYSUS_MESH = {"nodes": 10, "segments": 24}

CASES = [
    # (label, scenario, transfer changes, refine changes, reference key)
    ("Fan T1 GPM (min-dv)", "earth-mars", {}, {}, "gpm"),
    ("Fan T1 GPM (min-dv), component bounds", "earth-mars", {}, {"bound": "components"}, "gpm"),
    ("Fan T2 GPM (min-dv), N_rev 3", "earth-dionysus", {"n_rev": 3}, DIONYSUS_MESH, "gpm"),
    ("Fan T2 GPM (min-dv), N_rev 4", "earth-dionysus", {"n_rev": 4}, DIONYSUS_MESH, "gpm"),
    ("Fan T2 GPM (min-dv), N_rev 5", "earth-dionysus", {"n_rev": 5}, DIONYSUS_MESH, "gpm"),
    ("Fan T2 GPM (min-dv), N_rev 4, component bounds", "earth-dionysus", {"n_rev": 4},
     {**DIONYSUS_MESH, "bound": "components"}, "gpm"),
    ("Fan T2 GPM (min-dv), N_rev 5, component bounds", "earth-dionysus", {"n_rev": 5},
     {**DIONYSUS_MESH, "bound": "components"}, "gpm"),
    ("Taheri T4.2 GPOPS (min-fuel)", "earth-mars-ffs", {}, {}, "gpops"),
    ("Taheri T4.3 GPOPS (min-fuel)", "earth-1989ml", {}, {}, "gpops"),
    ("Taheri T4.4 GPOPS (min-fuel)", "earth-tempel1", {}, {}, "gpops"),
    ("Taheri T4.5 GPOPS (min-fuel)", "earth-dionysus-ffs", {}, {}, "gpops"),
    # F_max = max a(t) m(t) of our own shape instead of the tables' T_max (the Dionysus table has none)
    ("Taheri T4.4 GPOPS (min-fuel), F_max of our shape", "earth-tempel1", {}, {}, "gpops"),
    ("Taheri T4.5 GPOPS (min-fuel), F_max of our shape", "earth-dionysus-ffs", {}, {}, "gpops"),
]


def run(label, name, changes, refine_changes, refkey, repeats):
    sc = load_scenario(name)
    if changes:
        sc = sc.with_transfer(**changes)
    if refine_changes:
        sc = replace(sc, refine=replace(sc.refine, **refine_changes))
    rows = []
    shaped = {m: sc.problem(m).solve() for m in ("bezier", "fourier") if m in sc.shapes}
    base = sc.gpm_problem()
    fmax = None
    if base.options.problem == "min-fuel" and "F_max of our shape" in label:
        fmax = base.peak_control(base.guess_from_shaping(shaped[sc.method])) * base.thrust_unit
    sc = replace(sc, spacecraft=replace(sc.spacecraft, max_thrust_n=fmax)) if fmax else sc
    for source in (*shaped, "naive"):
        gpm = sc.gpm_problem()
        if source != "naive" and not shaped[source].success:
            rows.append((source, None, [], None))
            continue
        guess = gpm.naive_guess() if source == "naive" else gpm.guess_from_shaping(shaped[source])
        results = [gpm.solve(guess) for _ in range(repeats)]  # a Guess is immutable: one object serves every run
        r = results[0]
        v = r.get("verification")  # computed by the solve for every converged transcription
        rows.append((source, r, [o.solve_time for o in results], v))
    return sc, rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--only")
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    table = []
    for label, name, changes, refine_changes, refkey in CASES:
        if args.only and args.only not in label:
            continue
        sc, rows = run(label, name, changes, refine_changes, refkey, args.repeats)
        ref = sc.reference.get(refkey, {})
        by = {src: r for src, r, _, _ in rows}
        for src, r, times, v in rows:
            if r is None:
                table.append([label, src, "shaping failed"] + [""] * 9)
                continue
            pdv = ref.get("delta_v_km_s")
            dv = r.delta_v / 1e3 if r.success else math.nan  # a failed run's last iterate means nothing
            diff = "" if pdv is None or not math.isfinite(dv) else f"{100 * (dv / pdv - 1):+.2f}%"
            fewer = ""
            if src != "naive" and by.get("naive") is not None:
                nv = by["naive"]
                fewer = "yes" if (r.success and (not nv.success or r.nit < nv.nit)) else "no"
            table.append([
                label, src, f"{dv:.4f}" if r.success else "n/a", f"{pdv}" if pdv else "n/a", diff,
                f"{r.tof_days:.2f}" if r.success else "n/a",
                "n/a" if r.final_mass is None or not r.success else f"{r.final_mass:.1f}", str(r.nit),
                f"{median(times):.2f}",
                "yes" if r.success else f"no ({r.message[:30]})",
                "n/a" if v is None else f"{v.position_error_km:.1e} km, {v.velocity_error_m_s:.1e} m/s", fewer])
            print(" | ".join(table[-1]), flush=True)
    headers = ["case", "warm start", "dV [km/s]", "paper dV", "diff", "TOF [d]", "m_f [kg]", "iter",
               "median time [s]", "success", "verification", "beats naive"]
    body = ("## GPM refinement: Fan et al. 2020 GPM rows, Taheri 2014 GPOPS rows\n\n"
            f"`python benchmarks/refine.py` (median of {args.repeats} solves per start, one core; Fan et al. "
            "report 1116 s (Earth-Mars) and 1674 s (Earth-Dionysus) for their GPM). Nodes and segments are "
            "each scenario's `[refine]` table: 8 x 10 = 80 LG points (Earth-Mars, as the paper, and Taheri's "
            "shorter cases), 20 x 10 for Taheri's Dionysus and 24 x 10 for Fan's Earth-Dionysus (fixed here; the "
            "scenario itself leaves the mesh to the adaptive refinement of `shaping refine`, see the literature "
            "section; the paper's 120 points do not verify over 5-7 revolutions). One GPM solve per row, no "
            "pipeline: the rows isolate the transcription and the warm start. Min-fuel F_max: the tables' T_max "
            "(Dionysus: 2.5e-4 m/s^2 x 4000 kg "
            "= 1.0 N), or max a(t) m(t) of our shape where marked. Cylindrical state, so each row keeps its "
            "start's revolution class; "
            "`N_rev` is the shape's (whole revolutions flown at the shape's TOF). `component bounds`: each "
            "inertial component of the acceleration within +-a_max instead of |a| <= a_max (the reading that "
            "reproduces Fan et al.'s Table 2 GPM row, docs/conventions.md). `verification`: arrival error of "
            "`solve_ivp` (DOP853) with the interpolated control; success needs < 1.5e5 km. `beats naive`: the "
            "shaping start converges in fewer iterations than the naive one, or the naive one fails.\n\n"
            + markdown_table(headers, table))
    if not args.no_write:
        print(f"wrote {update_section('refine', body)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
