"""Hyperbolic excess and a power-limited thruster: Earth-Mars on the built-in dates with a launch
C3 of up to 4 km^2/s^2, the shape and the GPM beside pykep's Sims-Flanagan leg on the same
problem (an optional column), and the solar-electric scenario's thrust law and propellant.

    python benchmarks/vinf.py [--no-write] [--pykep-python PATH] [--starts N]

Rows (each run in this process, ``OMP_NUM_THREADS=1``):

- ``earth-mars`` (C3 = 0) and ``earth-mars-c3`` (C3 <= 4 km^2/s^2, rendezvous at Mars), TOF free in
  700-1100 d: ``shaping solve``'s and ``shaping refine``'s delta-V, the departure v-infinity
  and whether it sits on its bound.
- pykep 3's ``trajopt.sf_pl2pl`` (20 segments, |v_inf| <= 2 km/s at departure, 0 at arrival, the
  same dates, TOF bounds, 1000 kg, 0.15 N = a_max m0, Isp 3000 s) by NLopt's SLSQP from our GPM
  solution sampled onto its segments and by IPOPT then SLSQP from ``--starts`` random starts; its delta-V is
  ``veff ln(m0 / mf)``. pykep is never a dependency: the column is filled when an interpreter
  with pykep and pygmo is at hand (``--pykep-python``, default this one).
- ``earth-mars-sep``: the same launch with a NEXT thruster on a 10 kW (1 AU) array, min-fuel:
  the thrust the result flies at three distances from the Sun against the law, the propellant
  against the rocket equation integrated along the flight (``shaping.solvers.verify.power_check``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np  # noqa: E402
from _report import markdown_table, update_section  # noqa: E402

from shaping import load_scenario  # noqa: E402
from shaping.core.constants import AU, DAY, G0  # noqa: E402
from shaping.solvers.verify import power_check  # noqa: E402
from shaping.strategies.pipeline import refine  # noqa: E402

SF_SEGMENTS = 20
PYKEP = Path(__file__).resolve().parent / "pykep_leg.py"


def run(name: str, problem: str | None = None):
    sc = load_scenario(name)
    if problem:
        sc = sc.with_refine(problem=problem)
    t0 = time.perf_counter()
    res = refine(sc, sc.method, None)
    return sc, res, time.perf_counter() - t0


def sf_guess(sc, res) -> list[float]:
    """Our GPM solution as a Sims-Flanagan decision vector: each segment's mean thrust vector
    (the acceleration times the rocket equation's mass) over the maximum thrust."""
    sp = sc.spacecraft
    veff = sp.isp_s * G0
    fmax = sc.transfer.max_accel * sp.mass_kg
    tof = float(res.tof)
    t = np.linspace(0.0, tof, 20 * SF_SEGMENTS + 1)
    a = res.thrust(t)
    dm = np.concatenate([[0.0], np.cumsum(0.5 * (np.linalg.norm(a[1:], axis=1) + np.linalg.norm(a[:-1], axis=1))
                                          * np.diff(t))]) / veff
    F = a * (sp.mass_kg * np.exp(-dm))[:, None]
    thr = []
    for k in range(SF_SEGMENTS):
        sel = slice(20 * k, 20 * (k + 1) + 1)
        mean = np.trapezoid(F[sel], t[sel], axis=0) / (tof / SF_SEGMENTS)
        thr.extend(mean / fmax)
    mf = sp.mass_kg * math.exp(-res.delta_v / veff)
    v = res.vinf
    return [sc.transfer.departure_jd - 2451544.5, mf, *v["departure"], *v["arrival"], *thr, tof / DAY]


def pykep_row(sc, res, python: str, starts: int) -> dict | None:
    tr, sp = sc.transfer, sc.spacecraft
    with tempfile.NamedTemporaryFile("w", suffix=".json", delete=False) as fh:
        json.dump(sf_guess(sc, res), fh)
    vdep = tr.departure_vinf.speed_bound / 1e3 if tr.departure_vinf else 0.0
    cmd = [python, str(PYKEP), "--mjd2000", str(tr.departure_jd - 2451544.5), "--tof-days", *map(str, tr.tof_days),
           "--mass-kg", str(sp.mass_kg), "--thrust-n", str(tr.max_accel * sp.mass_kg), "--isp-s", str(sp.isp_s),
           "--vinf-departure-km-s", str(vdep), "--nseg", str(SF_SEGMENTS), "--starts", str(starts),
           "--guess", fh.name]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    os.unlink(fh.name)
    try:
        return json.loads(proc.stdout.strip().splitlines()[-1])
    except (json.JSONDecodeError, IndexError):
        print(f"pykep column skipped: {(proc.stderr.strip().splitlines() or ['no output'])[-1]}", file=sys.stderr)
        return None


def fmt(v, spec: str) -> str:
    return "n/a" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, spec)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-write", action="store_true", help="print only; leave docs/benchmarks.md alone")
    ap.add_argument("--pykep-python", default=sys.executable, help="an interpreter with pykep and pygmo")
    ap.add_argument("--no-pykep", action="store_true", help="skip the optional pykep column")
    ap.add_argument("--starts", type=int, default=5, help="pykep's random starts besides our solution")
    args = ap.parse_args(argv)

    rows = []
    for name in ("earth-mars", "earth-mars-c3"):
        sc = load_scenario(name)
        if name == "earth-mars":  # the same TOF bounds as the C3 row
            sc = sc.with_transfer(tof_days=(700.0, 1100.0))
        t0 = time.perf_counter()
        res = refine(sc, sc.method, None)
        wall = time.perf_counter() - t0
        shaped = res.get("shaped")
        rep = res.summary().get("vinf_departure") or {}
        pk = None if args.no_pykep else pykep_row(sc, res, args.pykep_python, args.starts)
        rows.append([name, fmt(shaped.delta_v / 1e3 if shaped else None, ".4f"), fmt(res.delta_v / 1e3, ".4f"),
                     fmt(res.tof_days, ".2f"), fmt(rep.get("speed_km_s", 0.0), ".4f"),
                     "yes" if rep.get("at_bound") else "no",
                     fmt(res.verification.position_error_km if "verification" in res else None, ".2f"),
                     fmt(wall, ".1f"),
                     fmt(pk.get("delta_v_km_s") if pk else None, ".4f"),
                     fmt(pk.get("tof_days") if pk else None, ".2f"),
                     "n/a" if not pk else f"{pk['feasible']}/{pk['starts'] + 1}"])
        print(" | ".join(rows[-1]), flush=True)

    sc = load_scenario("earth-mars-sep")
    t0 = time.perf_counter()
    res = refine(sc, sc.method, None)
    wall = time.perf_counter() - t0
    pc = res.get("power_check") or power_check(res)
    t = np.linspace(0.0, res.tof, 4001)
    R = np.linalg.norm(res.state(t)[:, :3], axis=1) / AU
    F = np.linalg.norm(res.thrust(t), axis=1) * res.mass(t)
    law = sc.transfer.power.thrust(R)
    full = np.flatnonzero(F > (1 - 1e-3) * law)  # at full thrust: the nearest, a middle, the farthest point
    order = full[np.argsort(R[full])]
    sep = [[f"{R[k]:.4f}", f"{F[k] * 1e3:.2f}", f"{law[k] * 1e3:.2f}", f"{F[k] / law[k]:.5f}"]
           for k in order[[0, order.size // 2, -1]]]
    print(sep, pc, flush=True)

    body = (
        "## Hyperbolic excess and a power-limited thruster (`python benchmarks/vinf.py`)\n\n"
        "Earth-Mars on the built-in dates (JD 2461102.0), TOF free in 700-1100 d, a_max = 1.5e-4 m/s^2, "
        "rendezvous at Mars. `earth-mars-c3` lets the launch give up to C3 = 4 km^2/s^2 (|v_inf| <= 2 km/s, "
        "any direction). Shape and GPM are `shaping refine`'s pipeline in one process. pykep: "
        f"`trajopt.sf_pl2pl`, {SF_SEGMENTS} segments, 1000 kg, 0.15 N, Isp 3000 s, NLopt's SLSQP from our GPM "
        f"solution sampled onto the segments, and IPOPT then SLSQP from {args.starts} random starts (best feasible; "
        "its delta-V is veff ln(m0/mf), the thrust limit a force, so its acceleration limit grows as mass "
        "is spent).\n\n"
        + markdown_table(["scenario", "shape dV [km/s]", "GPM dV [km/s]", "GPM TOF [d]", "v_inf dep [km/s]",
                          "on bound", "flight miss [km]", "time [s]", "pykep SF dV [km/s]", "pykep TOF [d]",
                          "pykep feasible"], rows)
        + "\n\n### `earth-mars-sep`: NEXT on a 10 kW array, min-fuel\n\n"
        f"Refined in {wall:.1f} s: final mass {res.final_mass:.3f} kg, delta-V {res.delta_v / 1e3:.4f} km/s, "
        f"C3 {res.summary().get('c3_km2_s2', 0.0):.4f} km^2/s^2, {res.problem.K} segments. The flight "
        "(`power_check`: the result's acceleration, the rocket equation with the exhaust velocity at the flown "
        f"distance) misses by {pc['position_error_km']:.3f} km, burns {pc['propellant_flown_kg']:.4f} kg "
        f"against the collocation's {pc.get('propellant_kg', math.nan):.4f} kg "
        f"({100 * pc.get('propellant_rel_error', math.nan):.3f} %), and its thrust peaks at "
        f"{pc['thrust_law_ratio_max']:.5f} x what the law gives. Full thrust at the nearest, a middle and the "
        "farthest distance it is flown at:\n\n"
        + markdown_table(["R [AU]", "thrust flown [mN]", "law [mN]", "ratio"], sep))
    print(body)
    if not args.no_write:
        update_section("vinf", body)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
