"""Planar FFS with tangential thrust beside the inverse polynomial and the GPM optimum: the
cases of Taheri (2014), chapter 2, as the built-in scenarios ``earth-mars-planar``
(Table 2.1), ``leo-geo`` (Table 2.2), ``leo-geo-raising`` (section 2.4.3, appendix B.2),
``leo-phasing-90`` and ``benchmarks/scenarios/leo-phasing-180.toml`` (Table 2.3, both readings of
the 180-degree column).
Writes the `planar` section of docs/benchmarks.md (and drops the `tangential-ffs` section of
the script it replaces).

    python benchmarks/planar.py [--repeats 5] [--no-gpm] [--no-write]

Per case: FFS without the limit (UFF) and with it (CFF) at the dissertation's Fourier terms
and points, CFF with more terms ("rich": the series the forward integration says converges),
the inverse polynomial of Wall and Conway with seven coefficients (fixed time) and six (time
free), and the GPM optimum (`shaping.solvers.refine`, thrust free in direction, the 3D two-body model
with z = 0, min-dV with the limit, seeded from the rich CFF shape). Run time: median of
``--repeats`` in-process solves, each a new problem (the graph cached after the first, as a
user's second solve); the GPM: one run. Arrival error: the forward integration
(`shaping.solvers.verify`) with T_a along the integrated velocity (shapes) or the collocated control
(GPM), against the target.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from dataclasses import replace
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _report import markdown_table, median, remove_section, update_section  # noqa: E402

#: (scenario, label, the dissertation's printed orders and points, rich orders and points, its
#: statement, scenario overrides); the built-in scenarios ship terms that fly (the rich ones, or
#: the printed ones where those fly), so the printed terms are given here, as reproduction rows.
#: ``leo-phasing-180`` is no built-in (no Fourier shape meets its limit in flight, in either
#: reading): its file is benchmarks/scenarios/leo-phasing-180.toml.
PHASING_180 = str(Path(__file__).resolve().parent / "scenarios" / "leo-phasing-180.toml")
CASES = [
    ("earth-mars-planar", "Earth-Mars (Table 2.1)", ((2, 5), 22), ((8, 10), 80),
     "UFF and CFF (0.02) solve; IP violates 0.02; lowest feasible limit 0.017", {}),
    ("leo-geo", "LEO-GEO rendezvous (Table 2.2)", ((2, 3), 40), ((8, 10), 100),
     "UFF and CFF (0.0153) solve above the Earth; 7-coef IP inside the Earth; 6-coef IP 7 revs, 206,331.4 s", {}),
    ("leo-geo-raising", "LEO-GEO raising, theta_f free (2.4.3)", ((5, 7), 70), ((6, 8), 80),
     "UFF and CFF (0.0102) solve; theta_f = 41.76 deg", {}),
    ("leo-phasing-90", "Phasing 90 deg (Table 2.3)", ((3, 6), 60), ((8, 10), 80), "CFF (0.0204) meets the limit", {}),
    (PHASING_180, "Phasing 180 deg, theta_f = 3 pi (our reading)", ((3, 6), 60), ((8, 10), 80),
     "CFF (0.0051) meets the limit", {}),
    (PHASING_180, "Phasing 180 deg, theta_f = 7.8539 (as printed)", ((3, 6), 60), ((8, 10), 80),
     "CFF (0.0051) meets the limit", {"theta_f_rad": 7.8539}),
]
#: The Earth-Mars limit sweep of section 2.4.1 (DU/TU^2).
SWEEP = (0.03, 0.02, 0.018, 0.017, 0.015)


def _scenario(name: str, overrides: dict):
    from shaping.config import load_scenario, place_theta_f

    sc = load_scenario(name)
    if "theta_f_rad" in overrides:
        tr = sc.transfer
        T = tr.tof_bounds[0]
        sc = sc.with_transfer(arrival=place_theta_f(tr.arrival, overrides["theta_f_rad"], T))
    return sc


def _timed(fn, repeats: int):
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return out, median(times)


def _fmt_alt(radius_m: float, units) -> str:
    if not math.isfinite(radius_m):
        return "-"
    if units.surface > 0:
        return f"{(radius_m - units.surface) / 1e3:,.0f} km"
    return f"{radius_m / units.L:.4f} DU"


def _ffs_row(case, method, sc, orders, nodes, limit: bool, repeats: int):
    from shaping import ShapingProblem, build_shape, verify

    tr = sc.transfer if limit else replace(sc.transfer, max_accel=None)
    shape = build_shape("fourier", orders, nodes, free_ends=("theta",) if tr.free_theta_f else ())
    opts = sc.shape_config().options()
    res, t = _timed(lambda: ShapingProblem(tr, shape, opts).solve(), repeats)
    lim = sc.transfer.max_accel
    ratio = res.peak_accel_dense / lim if math.isfinite(res.peak_accel_dense) else math.inf
    err = (res.get("verification") or verify(res)).position_error_km if math.isfinite(res.delta_v) else math.nan
    extra = ""
    if tr.free_theta_f:
        extra = f"; theta_f {math.degrees(res.problem.theta_f(res.x)) % 360:.2f} deg"
    solved = "yes" if res.success else f"no (status {res.status})"
    return res, [case, f"{method} {orders[0]}/{orders[1]}, {nodes} pts", solved + extra, f"{res.delta_v / 1e3:.4f}",
                 f"{ratio:.3f}", _fmt_alt(res.radius_min, tr.units), f"{err:.3g}", f"{t * 1e3:.1f}"]


def _ip_row(case, sc, degree: int, repeats: int):
    from shaping import verify
    from shaping.solvers import inverse_polynomial as ip

    tr = sc.transfer
    res, t = _timed(lambda: ip.solve(tr, degree), repeats)
    err = verify(res).position_error_km if res.flyable else math.nan
    ratio = res.max_accel_ratio if res.max_accel_ratio is not None else math.nan
    note = "yes" if res.success else f"no: {res.message}"
    if degree == 6:
        note += f"; TOF {res.tof:,.1f} s" if tr.units.surface > 0 else f"; TOF {res.tof / 86400:.1f} d"
        if res.delta_v < 1e-6:
            note += " (a coast: without the time constraint no phasing is needed)"
    return [case, f"IP, {degree} coefficients ({'time free' if degree == 6 else 'time fixed'})", note,
            f"{res.delta_v / 1e3:.4f}", f"{ratio:.3f}", _fmt_alt(res.radius_min, tr.units), f"{err:.3g}",
            f"{t * 1e3:.1f}"]


def _gpm_row(case, sc, seeds):
    from shaping.config import place_theta_f
    from shaping.models import TWO_BODY
    from shaping.solvers.refine import GPMProblem, RefineOptions

    tr = sc.transfer
    note = ""
    seeds = list(zip(("rich", "dissertation's terms"), seeds, strict=True))
    if tr.free_theta_f:  # the GPM refines rendezvous: theta_f fixed at the shape's
        seeds = [s for s in seeds if s[1].success][:1] or seeds[:1]
        thf = seeds[0][1].problem.theta_f(seeds[0][1].x)
        tr = replace(tr, free_theta_f=False, arrival=place_theta_f(tr.arrival, thf, tr.tof_bounds[0]))
        note = f", theta_f fixed at the shape's {math.degrees(thf) % 360:.2f} deg"
    tr3 = replace(tr, dynamics=replace(TWO_BODY, units=tr.units))
    t0 = time.perf_counter()
    for label, seed in seeds:  # noqa: B007  (the rich CFF shape, then the dissertation's terms')
        n = seed.problem.boundary.n_rev
        gpm = GPMProblem(tr3, RefineOptions(nodes=10, segments=8 * n + 4))  # 4 per turn under-resolves LEO-GEO
        out = gpm.solve(gpm.guess_from_shaping(seed))
        if out.success:
            break
    t = time.perf_counter() - t0
    from shaping import verify

    v = out.get("verification") or verify(out)
    r_min = float(min(x[:, 0].min() for x in out.X)) * tr.units.L
    ratio = out.max_accel_ratio if out.max_accel_ratio is not None else math.nan
    return [case, f"GPM (free direction), {gpm.K} x 10 LG, from the {label} CFF shape{note}",
            "yes" if out.success else f"no: {out.message}",
            f"{out.delta_v / 1e3:.4f}", f"{ratio:.3f}", _fmt_alt(r_min, tr.units), f"{v.position_error_km:.3g}",
            f"{t * 1e3:.0f} (1 run)"]


#: The chapter-3 cases (Tables 3.1-3.3 have the boundary conditions and limits of these scenarios)
ONOFF_CASES = ("earth-mars-planar", "leo-geo", "leo-phasing-90")


def _onoff_row(case, seed, cff_ms: float, structure: str):
    from shaping.solvers.onoff import OnOffOptions, solve_onoff

    t0 = time.perf_counter()
    try:
        res = solve_onoff(seed, OnOffOptions(structure=structure))
    except ValueError as exc:
        return [case, f"on/off ({structure})", f"no: {exc}", "", "", "", "", ""]
    t = time.perf_counter() - t0
    units = seed.problem.units
    code = "".join({1: "+", 0: "0", -1: "-"}[v] for v in res.signs)
    if len(code) > 24:
        code = f"{code[:12]}...{code[-6:]}"
    how = "relaxation rounded" if structure == "relaxed" else "CFF rounded"
    solved = "yes" if res.success else f"no: {res.message}"
    if res.success and res.message.startswith("pulse-width"):
        solved += " (the switch times failed: the pulse-width modulated relaxation, least change)"
    return [case, f"on/off ({how}, then switch times), from the rich CFF",
            f"{solved}; {len(res.signs)} intervals {code}",
            f"{res.delta_v / 1e3:.4f}", "1.000 (on/off)", _fmt_alt(res.radius_min, units),
            f"{res.verification.position_error_km:.3g}", f"{t * 1e3:.0f} (1 run; {t * 1e3 / cff_ms:.1f}x the CFF)"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--no-gpm", action="store_true")
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    if args.repeats < 1:
        ap.error("--repeats: need at least 1")

    rows = []
    for name, case, (orders, nodes), (rich, rich_nodes), said, over in CASES:
        sc = _scenario(name, over)
        rows.append([f"**{case}**", "", f"_dissertation: {said}_", "", "", "", "", ""])
        rows.append(_ffs_row(case, "UFF", sc, orders, nodes, False, args.repeats)[1])
        paper_cff, row = _ffs_row(case, "CFF", sc, orders, nodes, True, args.repeats)
        rows.append(row)
        seed, row = _ffs_row(case, "CFF", sc, rich, rich_nodes, True, args.repeats)
        rows.append(row)
        if not sc.transfer.free_theta_f:
            rows.append(_ip_row(case, sc, 7, args.repeats))
            rows.append(_ip_row(case, sc, 6, args.repeats))
        if not args.no_gpm:
            rows.append(_gpm_row(case, sc, [seed, paper_cff]))
        if name in ONOFF_CASES and not over:
            for structure in ("relaxed", "cff"):
                rows.append(_onoff_row(case, seed, float(row[7]), structure))
        for r in rows[-8:]:
            print(" | ".join(r), flush=True)

    sweep = []
    sc = _scenario("earth-mars-planar", {})
    from shaping.models import HELIOCENTRIC

    for (orders, nodes) in (((2, 5), 22), ((8, 10), 80)):
        for lim in SWEEP:
            s2 = sc.with_transfer(max_accel=lim * HELIOCENTRIC.A)
            res, row = _ffs_row("", "CFF", s2, orders, nodes, True, 1)
            sweep.append([f"{orders[0]}/{orders[1]}, {nodes} pts", f"{lim}", row[2], row[3], row[4], row[6]])
            print(" | ".join(sweep[-1]), flush=True)

    headers = ["case", "method", "solved", "dV [km/s]", "peak |a| / limit (dense)", "lowest altitude (r min)",
               "arrival error [km]", "run time [ms]"]
    body = "\n".join([
        "## Planar FFS with tangential thrust beside the inverse polynomial and the GPM (Taheri 2014, chapter 2)",
        "",
        "`python benchmarks/planar.py` (the built-in scenarios `earth-mars-planar`, `leo-geo`, `leo-geo-raising`, "
        "`leo-phasing-90`, and `benchmarks/scenarios/leo-phasing-180.toml`; `shaping.models.TANGENTIAL_PLANAR`: "
        "eq. (2.10) at the Lobatto points "
        "in least squares, the limit as rows, the dissertation's uniform points and fsolve / fmincon replaced by "
        "IPOPT with exact derivatives). FFS rows: the dissertation's Fourier terms and points, then more terms "
        "(`rich`). IP: Wall and Conway's inverse polynomial (`shaping.solvers.inverse_polynomial`; "
        "\"6th / 7th degree\" read "
        "as six / seven coefficients, docs/conventions.md). GPM: the optimal-control optimum with the thrust free in "
        "direction (3D two-body, z = 0, min-dV, the case's limit), seeded from the rich CFF shape. `peak |a| / "
        "limit`: the shape's |a| on a 2001-point grid (IP: |T_a|) over the case's limit, also for UFF rows. Arrival "
        "error: forward integration (DOP853) with T_a along the integrated velocity (FFS, IP) or the GPM's control, "
        "against the target (theta_f free: against the arrival circle where the shape ends; IP time free: the "
        "state it was built to meet). Run time: median of "
        f"{args.repeats} in-process solves (a new problem each, the graph cached after the first); GPM: one run.",
        "",
        markdown_table(headers, rows),
        "",
        "Earth-Mars limit sweep (section 2.4.1: \"the minimum thrust acceleration level for which there exists a "
        "solution is 0.017 DU/TU^2\"): CFF at the dissertation's terms and with more terms.",
        "",
        markdown_table(["Fourier terms", "limit [DU/TU^2]", "solved", "dV [km/s]", "peak |a| / limit",
                        "arrival error [km]"], sweep),
        "",
        "On/off rows (chapter 3, Tables 3.1-3.3: the same boundary conditions and limits; `shaping.solvers.onoff`, "
        "docs/conventions.md \"Planar FFS with tangential thrust\"): the interval values (+T_a,max, coast, "
        "-T_a,max) from a relaxation "
        "(thrust u T_a,max along the velocity on 16 intervals per revolution, equal steps of the CFF's polar "
        "angle, |u| <= 1, L1 delta-V, "
        "fractional intervals split into thrust and coast) or from the CFF's T_a rounded directly, then the "
        "switch times with the values fixed (single shooting, Runge-Kutta, the arrival as equalities, the delta-V "
        "minimised); when those fail (LEO-GEO), the relaxation pulse-width modulated (its fractional intervals cut "
        "into burn-coast cells of a thirty-second of the lowest orbit's period) and its durations put on the "
        "arrival by the least change on a flow with three times the steps. "
        "Every interval's thrust is exactly one of the three values. Arrival error: DOP853 restarted "
        "at every switch. Run time: structure and switch times together, against the rich CFF's median "
        "(the dissertation: 1,000-10,000x its continuous FFS).",
    ])
    if not args.no_write:
        update_section("planar", body)
        remove_section("tangential-ffs")
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
