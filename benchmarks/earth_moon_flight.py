"""Earth-Moon: the phases made one continuous flight, beside Taheri 2014's Table 5.6.

For each case asked: ``shaping.missions.earthmoon.solve`` (the outer level and its best point's phases,
then the continuous flight of each problem asked), whole solves timed (median of
``--repeats``). Writes the ``earth-moon-flight`` section of docs/benchmarks.md.

    python benchmarks/earth_moon_flight.py --cases 1 --problems free-steering
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from _report import machine, markdown_table, median, update_section  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--cases", default="1")
    ap.add_argument("--problems", default="free-steering", help="comma-separated: free-steering, dissertation")
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    from shaping.missions.earthmoon import PROBLEMS, load_case, solve

    problems = tuple(p.strip() for p in args.problems.split(",") if p.strip())
    rows = []
    for k in [int(c) for c in args.cases.split(",")]:
        case = load_case(f"earth-moon-{k}")
        times, res = [], None
        for _ in range(max(1, args.repeats)):
            t0 = time.perf_counter()
            res = solve(case, flights=problems)
            times.append(time.perf_counter() - t0)
        for name in problems:
            f = res.flights.get(name)
            steering, bounds = PROBLEMS[name][0], PROBLEMS[name][1] or (0.6, 1.0)
            if f is None:
                rows.append([case.name, name, steering, "-", f"{res.tof_days:.3f}", "-",
                             f"{case.reference['tof_days']}", "phases do not fly", "-", "-", "-", "-", "-",
                             f"{median(times):.1f} ({len(times)})"])
                continue
            a = f.arrival
            rows.append([case.name, name, steering, f"{bounds[0]:g}-{bounds[1]:g} TE", f"{f.shaped_tof_days:.3f}",
                         f"{f.tof_days:.3f}" if f.success else f"**{f.tof_days:.3f}, does not fly**",
                         f"{case.reference['tof_days']}",
                         f"{a['radius_error_km']:.3g} / {a['eccentricity']:.2g} / {a['periapsis_alt_km']:.1f}",
                         f"{f.peak_ratio:.6f}", f"{len(f.controls)} x {f.substeps}", f"{f.iterations}",
                         f"{a['defect_max_km']:.3g}", f"{f.solve_time:.1f}", f"{median(times):.1f} ({len(times)})"])
        print(" | ".join(rows[-1]), flush=True)
    body = "\n".join([
        "## Earth-Moon CR3BP, one continuous flight (Taheri 2014, Table 5.6)",
        "",
        f"`python benchmarks/earth_moon_flight.py --cases {args.cases} --problems {args.problems} --repeats "
        f"{args.repeats}` on {machine()}. The phases of an outer point, each flown, start one "
        "optimal-control problem (`shaping.solvers.cr3bp_flight`: multiple shooting in the Earth-centred "
        "rotating frame, "
        "minimum time; docs/conventions.md, \"One continuous flight\"): for free steering the outer level's best "
        "point; for the dissertation's problem (tangential thrust in every phase, eq. (5.5); the spirals within "
        "eq. (5.26)'s 0.8-1.0 TE) the best outer point whose spirals are within those bounds, and the tangential "
        "law reached by continuation (the free flight within the bounds with its thrust across the velocity "
        "held at zero, then the law). Where the dissertation's row is shorter than Table 5.6, every phase sits "
        "on its lower bound (0.8 TE, and T_m's 3 d, which the table's 4.24 d does not reach). "
        "Shaped: the three phases' total of that point; flight: "
        "the continuous one's TOF, counted only when one DOP853 flight from the initial orbit through every "
        "interval arrives within 1 km of the lunar orbit's radius, e < 0.005, periapsis above 50 km. Arrival: "
        "radius error [km] / eccentricity / periapsis altitude [km] of that flight. Defect: the largest "
        "interval's own flight against the next edge. Flight time: the continuous stage (compile, IPOPT, "
        "flights); whole: `solve` with the outer level.",
        "",
        markdown_table(["case", "problem", "steering", "spirals", "shaped TOF [d]", "flight TOF [d]",
                        "Table 5.6 [d]", "arrival", "peak / limit", "intervals x RK4", "iterations",
                        "defect [km]", "flight time [s]", "whole [s]"], rows),
    ])
    if not args.no_write:
        update_section("earth-moon-flight", body)
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
