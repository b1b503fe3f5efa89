"""Planar finite Fourier series with tangential thrust (Taheri 2014, chapter 2) beside the
dissertation: Earth-Mars (Table 2.1) unconstrained (UFF) and constrained (CFF) over a sweep of
limits, and the LEO-GEO rendezvous (Table 2.2) in geocentric units. Writes the `tangential-ffs`
section of docs/benchmarks.md.

    python benchmarks/tangential_ffs.py
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from dataclasses import replace
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _report import markdown_table, update_section  # noqa: E402

from shaping import KeplerianBody, ShapingProblem, SolverOptions, Transfer, build_shape  # noqa: E402
from shaping.models import GEOCENTRIC, HELIOCENTRIC, TANGENTIAL_PLANAR  # noqa: E402

JD0 = 2460000.5
OPTS = SolverOptions(n_app=300, max_iter=1000, limit_check=False)


def circular_case(units, r_i, r_f, theta_f, T, n_rev, limit_du, name):
    """Circular coplanar orbits in ``units``: r_i at theta 0, r_f reaching theta_f at T (TU)."""
    m0 = (theta_f - r_f**-1.5 * T) % (2 * math.pi)
    dep = KeplerianBody(f"{name}-departure", r_i, 0.0, 0.0, 0.0, 0.0, 0.0, JD0, units=units)
    arr = KeplerianBody(f"{name}-arrival", r_f, 0.0, 0.0, 0.0, 0.0, m0, JD0, units=units)
    days = T * units.TIME / 86400.0
    return Transfer(dep, arr, JD0, (days, days), n_rev, None if limit_du is None else limit_du * units.A,
                    dynamics=replace(TANGENTIAL_PLANAR, units=units))


def row(label, tr, orders, nodes, paper):
    shape = build_shape("fourier", orders, nodes)
    r = ShapingProblem(tr, shape, OPTS).solve()
    u = tr.units
    st = shape.states(r.problem.boundary.tau_conditions(r.x[-1]), r.x[:-1], np.linspace(0.0, 1.0, 2001))
    res = np.abs(TANGENTIAL_PLANAR.residuals(shape.states(r.problem.boundary.tau_conditions(r.x[-1]), r.x[:-1]),
                                             r.x[-1])[0]).max()
    out = [label, "yes" if r.success else f"no (status {r.status})", f"{r.nit}", f"{r.delta_v / 1e3:.3f}",
           f"{r.peak_accel_dense / u.A:.4f}", f"{res:.1e}", f"{st.r.min():.4f}", paper]
    print(" | ".join(out), flush=True)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    rows = []
    # Table 2.1: r 1 -> 1.5234 DU, theta_f 9.831 rad, N_rev 1, T 13.447 TU, n_r 2, n_theta 5, 22 DPs
    for limit, paper in ((None, "solves (UFF)"), (0.03, "-"), (0.02, "solves (CFF)"), (0.018, "-"),
                         (0.017, "solves: the lowest feasible limit"), (0.015, "no solution below 0.017")):
        tr = circular_case(HELIOCENTRIC, 1.0, 1.5234, 9.831, 13.447, 1, limit, "earth-mars")
        rows.append(row(f"Earth-Mars (Table 2.1), limit {limit if limit else 'none'}", tr, (2, 5), 22, paper))
    # Table 2.2: LEO 6,570 km -> GEO 42,160 km, theta_f 15 pi, N_rev 7, 148.73 TU = 120,000 s, n_r 2, n_theta 3
    ri, rf = 6570e3 / GEOCENTRIC.L, 42160e3 / GEOCENTRIC.L
    for limit, paper in ((None, "solves, above the Earth (UFF)"), (0.0153, "solves, limit active at the end (CFF)")):
        tr = circular_case(GEOCENTRIC, ri, rf, 47.123, 148.73, 7, limit, "leo-geo")
        rows.append(row(f"LEO-GEO (Table 2.2), limit {limit if limit else 'none'}", tr, (2, 3), 40, paper))
    body = "\n".join([
        "## Planar FFS with tangential thrust (Taheri 2014, chapter 2)",
        "",
        "`python benchmarks/tangential_ffs.py` (`shaping.models.TANGENTIAL_PLANAR`: eq. (2.10) at the Lobatto "
        "points in least squares, the limit as rows; the dissertation uses uniform points and fsolve / fmincon; "
        "circular coplanar orbits; Earth-Mars in heliocentric units, LEO-GEO in geocentric units, 1 DU = 6,378.14 "
        "km, 1 TU = 806.8 s, r_i = 6,570 km = 1.0301 DU (the table prints 1.0313, which its own theta_dot_i "
        "contradicts)). Limits in DU/TU^2; `residual`: largest |eq. (2.10)| at the points; `r min`: smallest "
        "radius on a 2001-point grid (DU).",
        "",
        markdown_table(["case", "solved", "iterations", "dV [km/s]", "peak |a| (dense) [DU/TU^2]", "residual",
                        "r min [DU]", "dissertation"], rows),
    ])
    if not args.no_write:
        update_section("tangential-ffs", body)
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
