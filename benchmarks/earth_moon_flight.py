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
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from _report import machine, markdown_table, median, section_rows, update_section  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--cases", default="1")
    ap.add_argument("--problems", default="free-steering", help="comma-separated: free-steering, dissertation")
    ap.add_argument("--no-write", action="store_true")
    ap.add_argument("--keep-others", action="store_true",
                    help="keep the section's rows of the cases not run, each with the date it was measured")
    args = ap.parse_args(argv)
    from shaping.missions.earthmoon import PROBLEMS, load_case, solve
    from shaping.missions.earthmoon.settings import SETTINGS

    today = datetime.now(UTC).strftime("%Y-%m-%d")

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
                             f"{median(times):.1f} ({len(times)})", today])
                continue
            a = f.arrival
            laws = int(np.sum(f.laws)) if f.laws is not None else 0
            mesh = f"{len(f.controls) - laws} x {f.substeps}" + (f" + {laws} laws" if laws else "")
            rows.append([case.name, name, steering, f"{bounds[0]:g}-{bounds[1]:g} TE", f"{f.shaped_tof_days:.3f}",
                         f"{f.tof_days:.3f}" if f.success else f"**{f.tof_days:.3f}, does not fly**",
                         f"{case.reference['tof_days']}",
                         f"{a['radius_error_km']:.3g} / {a['eccentricity']:.2g} / {a['periapsis_alt_km']:.1f}",
                         f"{f.peak_ratio:.6f}", mesh, f"{f.iterations}",
                         f"{a['defect_max_km']:.3g}", f"{f.solve_time:.1f}", f"{median(times):.1f} ({len(times)})",
                         today])
        print(" | ".join(rows[-1]), flush=True)
    if args.keep_others:  # the rows of the other cases as the section has them, with their dates
        headers, kept, generated = section_rows("earth-moon-flight")
        done = {r[0] for r in rows}
        dated = headers[-1:] == ["measured"]
        rows = sorted(rows + [r if dated else [*r, generated or "-"] for r in kept if r[0] not in done],
                      key=lambda r: (r[0], r[1]))
    body = "\n".join([
        "## Earth-Moon CR3BP, one continuous flight (Taheri 2014, Table 5.6)",
        "",
        f"`python benchmarks/earth_moon_flight.py --cases {args.cases} --problems {args.problems} --repeats "
        f"{args.repeats}{' --keep-others' if args.keep_others else ''}` on {machine()} (rows of other cases: "
        "as measured on their date). The phases of an outer point, each flown, start one "
        "optimal-control problem (`shaping.solvers.cr3bp_flight`: multiple shooting in the Earth-centred "
        "rotating frame, "
        "minimum time; docs/conventions.md, \"One continuous flight\"; where a mesh would have more than "
        f"{SETTINGS.flight_max_intervals} intervals, cases 3-4, the spirals' inner turns fly as one law interval "
        f"each, tangential at the limit, and the {SETTINGS.flight_collocated} intervals between them are solved "
        "at the phases' times, not to a minimum): for free steering the outer level's best "
        "point; for the dissertation's problem (tangential thrust in every phase, eq. (5.5); the spirals within "
        "eq. (5.26)'s 0.8-1.0 TE) the best outer point whose spirals are within those bounds, and the tangential "
        "law reached by continuation (the free flight within the bounds with its thrust across the velocity "
        "held at zero, then the law). Where the dissertation's row is shorter than Table 5.6: with minimum time "
        "every phase sits on its lower bound (0.8 TE, and T_m's 3 d, which the table's 4.24 d does not reach); "
        "with the laws, the escape's law thrusts at the limit where the spiral's shape flew 0.95 of it, and "
        "the arc keeps its outer point's T_m. "
        "Shaped: the three phases' total of that point; flight: "
        "the continuous one's TOF, counted only when one DOP853 flight from the initial orbit through every "
        "interval arrives within 1 km of the lunar orbit's radius, e < 0.005, periapsis above 50 km. Arrival: "
        "radius error [km] / eccentricity / periapsis altitude [km] of that flight. Defect: the largest "
        "interval's own flight against the next edge. Flight time: the continuous stage (compile, IPOPT, "
        "flights); whole: `solve` with the outer level.",
        "",
        markdown_table(["case", "problem", "steering", "spirals", "shaped TOF [d]", "flight TOF [d]",
                        "Table 5.6 [d]", "arrival", "peak / limit", "intervals x RK4", "iterations",
                        "defect [km]", "flight time [s]", "whole [s]", "measured"], rows),
    ])
    if not args.no_write:
        update_section("earth-moon-flight", body)
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
