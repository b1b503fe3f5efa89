"""The forward flight with its steps compiled (shaping.solvers.dop853) beside scipy's DOP853 on
the same right-hand side, on the flights the solvers spend their time in.

Per flight, ``verify.fly(result, dense=False)`` (what a trim's Newton step and a verification
fly; the thrust's fit included, as a caller waits for it) with each integrator, alternating,
the median of ``--repeats``; and a whole trim (``trim.trim``: its Jacobian's and Newton steps'
flights) of the Earth-Moon phases, once each way. The results: the Earth-Mars and LEO-GEO
shapes (Fan et al. 2020 Table 1; Taheri 2014 section 2.4), and case 1's first outer point
(Table 5.6: T_e = T_c = 0.8 TE, theta_f,e 180 deg, T_m 3 d) whose intermediate arc and capture
spiral are CR3BP tangential-thrust shapes with their trims.

    python benchmarks/flight_steps.py [--repeats 7] [--no-write]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _report import machine, markdown_table, update_section  # noqa: E402


def _scipy(dynamics, accel, mu, span, y0, **options):
    from scipy.integrate import solve_ivp

    from shaping.solvers import verify

    return solve_ivp(verify._rhs(dynamics, accel, mu), span, y0, method="DOP853", **options)


def _results() -> list[tuple[str, object]]:
    from shaping import load_scenario
    from shaping.missions.earthmoon import load_case, solve_inner
    from shaping.missions.earthmoon.case import Outer
    from shaping.strategies.pipeline import shape

    out = [("earth-mars shape (two-body 3D, free thrust)", shape(load_scenario("earth-mars"))),
           ("leo-geo shape (tangential planar, trimmed)", shape(load_scenario("leo-geo")))]
    case = load_case("earth-moon-1")
    te, tc = case.escape_times()
    point = solve_inner(case, Outer(0.8 * te, 0.8 * tc, math.pi, 3 * 86400.0), dense=False)
    for name in ("intermediate", "capture"):
        out.append((f"earth-moon-1 {name} (CR3BP tangential, trimmed)", point.phases[name]))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args()
    from shaping.solvers import trim, verify

    compiled = verify._integrate
    ways = {"scipy": _scipy, "compiled": compiled}
    rows = []
    for label, res in _results():
        verify._integrate = compiled
        verify.fly(res, dense=False)  # the kernel built
        times = {k: [] for k in ways}
        flights = {}
        for _ in range(args.repeats):
            for k, f in ways.items():
                verify._integrate = f
                t0 = time.perf_counter()
                flights[k] = verify.fly(res, dense=False).verification
                times[k].append(time.perf_counter() - t0)
        trims = {}
        if "trimmed" in label and "earth-moon" in label:
            for k, f in ways.items():
                verify._integrate = f
                t0 = time.perf_counter()
                out = trim.trim(res._result if hasattr(res, "_result") else res)
                trims[k] = (time.perf_counter() - t0, out["flights"], out["verification"].position_error_km)
        verify._integrate = compiled
        med = {k: 1e3 * float(np.median(v)) for k, v in times.items()}
        miss = {k: v.position_error_km for k, v in flights.items()}
        trim_cell = (f"{trims['scipy'][0]:.2f} / {trims['compiled'][0]:.2f} s ({trims['compiled'][1]} flights)"
                     if trims else "")
        rows.append([label, f"{med['scipy']:.1f}", f"{med['compiled']:.1f}", f"{med['scipy'] / med['compiled']:.1f}",
                     f"{flights['scipy'].nfev} / {flights['compiled'].nfev}",
                     f"{miss['scipy']:.6g} / {miss['compiled']:.6g}", trim_cell])
        print(" | ".join(rows[-1]), flush=True)
    body = "\n".join([
        "## The forward flight: compiled steps beside scipy's DOP853", "",
        f"`python benchmarks/flight_steps.py` ({machine()}): `verify.fly(result, dense=False)` with each "
        f"integrator on the same right-hand side, medians of {args.repeats} alternating runs, the thrust's fit "
        "included; the Earth-Moon phases are case 1's first outer point (0.8 TE, 180 deg, 3 d), and their whole "
        "trim (`trim.trim`, the Jacobian's and Newton steps' flights) once each way.", "",
        markdown_table(["flight", "scipy DOP853 [ms]", "compiled [ms]", "ratio", "nfev (scipy / compiled)",
                        "arrival miss [km] (scipy / compiled)", "trim (scipy / compiled)"], rows),
    ])
    print(body)
    if not args.no_write:
        update_section("flight-steps", body)


if __name__ == "__main__":
    main()
