"""pykep's Sims-Flanagan leg between two of its JPL low-precision planets with a departure and an
arrival v-infinity bound (``pykep.trajopt.sf_pl2pl``), solved from several random starts (pygmo's
IPOPT, then NLopt's SLSQP) and from a given guess (SLSQP): the optional comparison column of
``benchmarks/vinf.py``.

It imports nothing of ``shaping`` so that it runs in any interpreter that has pykep and pygmo
(``python benchmarks/pykep_leg.py --json ...``); pykep is never a dependency of the package.
The pykep 3.0.1 wheel lacks ``trajopt/gym/tops/*.json`` and fails on import; its gym subpackage
(unused here) is replaced by an empty module first.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
import types


def solve(departure: str, arrival: str, mjd2000: float, tof_days: tuple[float, float], mass_kg: float,
          thrust_n: float, isp_s: float, vinf_dep_km_s: float, vinf_arr_km_s: float, nseg: int,
          starts: int, guess: list[float] | None = None) -> dict:
    """The best feasible leg of ``starts`` random starts and, when given, ``guess`` (a decision
    vector ``[t0, mf, vinf_s (3, m/s), vinf_f (3), throttles (3 nseg), tof (days)]``)."""
    sys.modules.setdefault("pykep.trajopt.gym", types.ModuleType("pykep.trajopt.gym"))
    import pygmo as pg
    import pykep as pk

    udp = pk.trajopt.sf_pl2pl(pls=pk.planet(pk.udpla.jpl_lp(departure)), plf=pk.planet(pk.udpla.jpl_lp(arrival)),
                              ms=mass_kg, mu=pk.MU_SUN, max_thrust=thrust_n, veff=isp_s * pk.G0,
                              t0_bounds=[mjd2000, mjd2000], tof_bounds=list(tof_days),
                              mf_bounds=[0.3 * mass_kg, mass_kg], vinfs=vinf_dep_km_s, vinff=vinf_arr_km_s,
                              nseg=nseg)
    prob = pg.problem(udp)
    prob.c_tol = 1e-8
    algo = pg.algorithm(pg.ipopt())
    polish = pg.nlopt("slsqp")  # IPOPT without a Hessian stalls near SF's mismatch; SLSQP closes it
    polish.xtol_rel, polish.ftol_rel, polish.maxeval = 0.0, 0.0, 5000
    polish = pg.algorithm(polish)
    best, feasible = None, 0
    t0 = time.perf_counter()
    pops = [pg.population(prob, 1, seed=seed) for seed in range(starts)]
    if guess is not None:
        lb, ub = udp.get_bounds()
        warm = pg.population(prob)
        warm.push_back([min(max(v, lo), hi) for v, lo, hi in zip(guess, lb, ub, strict=True)])
        pops.insert(0, warm)
    warm_result = None
    for k, pop in enumerate(pops):  # z = [t0, mf, vinf_s (3), vinf_f (3), throttles, tof]
        x = polish.evolve(pop if guess is not None and k == 0 else algo.evolve(pop)).champion_x
        ok = prob.feasibility_x(x)
        if guess is not None and k == 0:
            warm_result = {"feasible": bool(ok), "final_mass_kg": float(x[1])}
        if ok:
            feasible += 1
            if best is None or x[1] > best[1]:
                best = x
    wall = time.perf_counter() - t0
    if best is None:
        return {"feasible": 0, "starts": starts, "time_s": wall, "warm": warm_result}
    mf = float(best[1])
    return {"feasible": feasible, "starts": starts, "time_s": wall, "final_mass_kg": mf,
            "delta_v_km_s": isp_s * pk.G0 * math.log(mass_kg / mf) / 1e3, "tof_days": float(best[-1]),
            "vinf_departure_km_s": math.sqrt(sum(float(v) ** 2 for v in best[2:5])) / 1e3, "warm": warm_result}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--departure", default="earth")
    ap.add_argument("--arrival", default="mars")
    ap.add_argument("--mjd2000", type=float, required=True)
    ap.add_argument("--tof-days", type=float, nargs=2, required=True)
    ap.add_argument("--mass-kg", type=float, required=True)
    ap.add_argument("--thrust-n", type=float, required=True)
    ap.add_argument("--isp-s", type=float, required=True)
    ap.add_argument("--vinf-departure-km-s", type=float, default=0.0)
    ap.add_argument("--vinf-arrival-km-s", type=float, default=0.0)
    ap.add_argument("--nseg", type=int, default=20)
    ap.add_argument("--starts", type=int, default=5, help="random starts (besides the guess)")
    ap.add_argument("--guess", help="a JSON file with a decision vector to start from as well")
    a = ap.parse_args(argv)
    guess = None
    if a.guess:
        with open(a.guess, encoding="utf-8") as fh:
            guess = [float(v) for v in json.load(fh)]
    out = solve(a.departure, a.arrival, a.mjd2000, tuple(a.tof_days), a.mass_kg, a.thrust_n, a.isp_s,
                a.vinf_departure_km_s, a.vinf_arrival_km_s, a.nseg, a.starts, guess)
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
