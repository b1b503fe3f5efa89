"""The Earth escape phase of Taheri (2014) Table 5.6, case 1, tried as one shape NLP: what
blocks it (issue 14; docs/conventions.md, "Earth-Moon CR3BP"). Prints only.

    python benchmarks/earth_moon_escape.py

From a 315 km circular orbit with 0.03237 m/s^2 along the velocity, the end state is Perkins'
mean path (`shaping.missions.perkins`) at a fraction of its escape time, at theta_f,e = 270 deg in the
Earth-centred rotating frame; the phase is a `ShapingProblem` of `CR3BP_EARTH` with `FixedState`
ends, Fourier 6/8 and 8/10 on 10 points per turn, started from the papers' cubic and from a
boundary-forced fit of Perkins' spiral, with (CFF) and without (UFF) the limit.
"""

from __future__ import annotations

import math
import os
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

#: Table 5.6's cases: (initial altitude, final lunar altitude, T_a,max, the dissertation's N_rev,e
#: and N_rev,c (section 5.9; eq. (5.20)'s N_rev,max for cases 1-2), its T_e and T_c in days)
TABLE_5_6 = [(315e3, 100e3, 3.237e-2, (12, 2), (2.1938, 0.4415)),
             (35863e3, 6710e3, 2.7e-3, (4, 1), (7.9314, 2.4427)),
             (407e3, 100e3, 1.53e-3, (269, 50), (54.735, 11.27)),
             (407e3, 100e3, 5.6e-4, (798, 149), (158.6, 34.32))]


def perkins_table() -> None:
    """Each case's escape and capture spirals on the mean path (`shaping.missions.perkins`): the
    non-dimensional acceleration, Perkins' escape time TE (eq. (5.35)) and the turns flown to
    escape (1 / (4 a) + 0.726 rad), beside the dissertation's revolutions and phase times."""
    from shaping.core.constants import MU_EARTH, MU_MOON, R_EARTH, R_MOON
    from shaping.missions.perkins import A_MAX, mean_path, nondimensional_acceleration

    mp = mean_path()
    print("case | spiral | a | TE [d] | turns to escape | dissertation: N_rev, T [d]")
    for k, (h_i, h_f, acc, nrev, times) in enumerate(TABLE_5_6, start=1):
        spirals = (("escape", MU_EARTH, R_EARTH, h_i), ("capture", MU_MOON, R_MOON, h_f))
        for j, (name, mu, radius, h) in enumerate(spirals):
            r0 = radius + h
            a = nondimensional_acceleration(acc, mu, r0)
            # the mean path's formulas, also past a = A_MAX where it is only an extrapolation
            te_s = (a**-0.25 - mp.escape["TE_offset"]) * r0 / math.sqrt(mu / r0) / a**0.75
            angle = 0.25 / a + mp.total_angle_offset
            note = "" if a <= A_MAX else f" (a above the mean path's {A_MAX})"
            print(f"{k} | {name} | {a:.4g}{note} | {te_s / 86400:.3f} | {angle / (2 * math.pi):.2f} | "
                  f"{nrev[j]}, {times[j]}")


def main() -> int:
    perkins_table()
    from shaping import ShapingProblem, SolverOptions, Transfer, build_shape, verify
    from shaping.core.constants import MU_EARTH, R_EARTH
    from shaping.ephem.ephemeris import FixedState
    from shaping.missions.perkins import mean_path, nondimensional_acceleration
    from shaping.models import CR3BP_EARTH
    from shaping.models import EARTH_MOON as U
    from shaping.models.cr3bp import circular_orbit_state

    mp = mean_path()
    r0, acc = R_EARTH + 315e3, 0.03237
    a = nondimensional_acceleration(acc, MU_EARTH, r0)
    TE = mp.T_escape_of(a)
    v0 = math.sqrt(MU_EARTH / r0)
    scale_t = r0 / v0 / a**0.75  # seconds per Perkins time unit
    print(f"a = {a:.4g}, Perkins' escape after {TE * scale_t / 86400:.3f} d")

    def flown(t):
        """Polar angle flown (inertial) after t seconds on the mean path."""
        return mp.angle_to_escape(a) - np.interp(t / scale_t - TE, mp.sigma, mp.to_escape)

    rows = []
    for frac in (0.9, 0.95):
        T = frac * TE * scale_t
        st = mp.states(r0, MU_EARTH, acc, [T])
        r, vr, vth = st["r"][0], st["v_r"][0], st["v_theta"][0]
        turn = float(flown(T)) - T / U.TIME  # rotating frame
        thf = math.radians(270.0)
        R, thd = r / U.L, vth / r * U.TIME - 1.0
        c, s = math.cos(thf), math.sin(thf)
        end = np.array([R * c, R * s, 0.0, vr / U.V * c - R * thd * s, vr / U.V * s + R * thd * c, 0.0])
        start = circular_orbit_state(r0, thf - turn)
        n_rev = int(math.floor(turn / (2 * math.pi)))
        print(f"end at {frac} of the escape time: {r / 1e3:,.0f} km, {turn / (2 * math.pi):.2f} turns (rotating), "
              f"the spiral's delta-V {acc * T / 1e3:.3f} km/s")
        for limit in (acc, None):
            tr = Transfer(FixedState("leo", tuple(start[:3]), tuple(start[3:]), U),
                          FixedState("escape", tuple(end[:3]), tuple(end[3:]), U), 2451545.0,
                          (T / 86400, T / 86400), n_rev, limit, dynamics=CR3BP_EARTH)
            for orders in ((6, 8), (8, 10)):
                nodes = 10 * (n_rev + 1)
                p = ShapingProblem(tr, build_shape("fourier", orders, nodes), SolverOptions(max_iter=2000,
                                                                                             limit_check=False))
                cond = p.boundary.tau_conditions(T / U.TIME)
                tau = np.linspace(0.0, 1.0, 400)
                ts = tau * T
                rs = mp.states(r0, MU_EARTH, acc, ts)["r"] / U.L
                ths = float(cond[1][0]) + flown(ts) - ts / U.TIME
                x_fit = np.concatenate([p.shape.fit(tau, [rs, ths], cond), [T / U.TIME]])
                for start_name, x0 in (("papers' cubic", None), ("Perkins fit", x_fit)):
                    t0 = time.perf_counter()
                    res = p.solve(x0)
                    v = res.get("verification") or verify(res)
                    guess = p.evaluate(p.x_paper if x0 is None else x0)["delta_v"] / 1e3
                    rows.append((frac, "CFF" if limit else "UFF", orders, start_name, guess, res))
                    print(f"  {'CFF' if limit else 'UFF'} {orders[0]}/{orders[1]} on {nodes}, from the {start_name} "
                          f"(its delta-V {guess:.4g} km/s): status {res.status}, delta-V {res.delta_v / 1e3:.4g} km/s, "
                          f"miss {v.position_error_km:.3g} km, {time.perf_counter() - t0:.1f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
