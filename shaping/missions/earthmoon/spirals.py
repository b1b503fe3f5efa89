"""The spirals' end conditions: each spiral flown in the CR3BP from its circular orbit at a fraction
of the limit (the escape forward, the capture backward), its start angle found so that it ends
at theta_f, and the phases' boundary states (``legs``)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from ...core.constants import DAY, MU_EARTH, MU_MOON
from ...models.cr3bp import (
    CR3BP_EARTH,
    CR3BP_MOON,
    EARTH_MOON,
    EARTH_MOON_LUNAR,
    circular_orbit_state,
)
from ..perkins import nondimensional_acceleration, spiral
from .case import OMEGA, TWO_PI, EarthMoonCase, Outer, wrap_angle
from .settings import SETTINGS


def polar_to_cartesian(r_m, theta, r_dot, theta_dot, units) -> np.ndarray:
    """A rotating-frame polar state (m, rad, m/s, rad/s) as a canonical Cartesian one."""
    R, c, s = r_m / units.L, math.cos(theta), math.sin(theta)
    rd, w = r_dot / units.V, theta_dot * units.TIME
    return np.array([R * c, R * s, 0.0, rd * c - R * w * s, rd * s + R * w * c, 0.0])


@dataclass
class Legs:
    """The three phases' end states (canonical rotating Cartesian), their turns and first
    guesses' samples."""

    escape: tuple[np.ndarray, np.ndarray]
    capture: tuple[np.ndarray, np.ndarray]
    intermediate: tuple[np.ndarray, np.ndarray]
    turns_e: float
    turns_c: float
    samples_e: tuple
    samples_c: tuple
    flown_e: tuple | None = None
    """The spirals' CR3BP flights (:func:`flown_spiral`'s polar samples, SI; None for
    ``spirals_in = "two-body"``): the states the windows of :func:`solve_windows` run between."""
    flown_c: tuple | None = None


def _motion(r, rd, rdd, th, thd, thdd, T_s, units) -> tuple:
    """Samples of a phase's motion (SI: radius, polar angle in the rotating frame and their time
    derivatives) as the shape's tau-samples and fit weights: each row weighed by what its error
    does to the thrust the shape needs (canonical acceleration per unit error), so the fit
    reproduces the spiral's thrust, not only its path."""
    L, TU = units.L, units.TIME
    T = T_s / TU
    rc, w = r / L, 1.0 + thd * TU  # radius (DU), inertial angular rate (rad/TU)
    r_s = (rc, rd * T_s / L, rdd * T_s**2 / L)
    th_s = (th, thd * T_s, thdd * T_s**2)
    w_r = (3.0 * w * w, 2.0 * np.abs(w) / T, np.full_like(rc, 1.0 / T**2))
    w_th = (1e-2 * rc * w * w, 2.0 * rc * np.abs(w) / T, rc / T**2)
    return r_s, th_s, (w_r, w_th)


def _spiral_rates(p: dict, mu: float, accel: float) -> tuple:
    """A two-body spiral's radial acceleration and inertial angular rate and acceleration (SI)."""
    r, vr, vt = p["r"], p["v_r"], p["v_theta"]
    v = np.hypot(vr, vt)
    accel = accel * p["thrust_factor"]
    rdd = vt * vt / r - mu / (r * r) + accel * vr / v
    phid = vt / r
    phidd = (-vr * vt / r + accel * vt / v) / r - vt * vr / (r * r)
    return rdd, phid, phidd


def _tangential(magnitude, sign: float):
    """The thrust ``sign * magnitude(t)`` (m/s^2) along the rotating-frame velocity, as a
    function of ``(t, vel)`` (eq. (5.5))."""
    def thrust(t, vel):
        v = np.sqrt(vel[0] * vel[0] + vel[1] * vel[1] + vel[2] * vel[2])
        m = sign * magnitude(t) / v
        return (m * vel[0], m * vel[1], m * vel[2])

    return thrust


def _spiral_ivp(model, y_start, t_span, thrust, **kwargs):
    """DOP853 (``SETTINGS.spiral_rtol``) on ``model``'s forward equations in SI with ``thrust(t,
    vel)``, from ``y_start`` (canonical); ``kwargs`` to ``solve_ivp``."""
    from scipy.integrate import solve_ivp

    u = model.units

    def rhs(t, y):
        y = y.tolist()  # Python floats: the model's scalar arithmetic at a third of numpy scalars' cost
        rd, vd = model.rhs(y[:3], y[3:], thrust(t, y[3:]))
        return [*rd, *vd]

    y0 = np.asarray(y_start, float) * np.array([u.L] * 3 + [u.V] * 3)
    sol = solve_ivp(rhs, t_span, y0, method="DOP853", rtol=SETTINGS.spiral_rtol,
                    atol=np.array([1e-3] * 3 + [1e-9] * 3), **kwargs)
    if sol.status != 0:
        raise ValueError(f"the spiral's flight in the CR3BP failed: {sol.message}")
    return sol


class SpiralFlight:
    """A tangential-thrust spiral flown forward in the CR3BP with DOP853's dense output (the
    flight of :func:`flown_spiral`): :meth:`state` and :meth:`thrust` in SI, the model's
    rotating frame about its primary."""

    def __init__(self, model, y_start, duration: float, magnitude, sign: float = 1.0) -> None:
        self._thrust = _tangential(magnitude, sign)
        self._sol = _spiral_ivp(model, y_start, (0.0, float(duration)), self._thrust, dense_output=True).sol

    def state(self, t) -> np.ndarray:
        """``[x, y, z, vx, vy, vz]`` (m, m/s) at times ``t`` (s from the spiral's start)."""
        return self._sol(np.atleast_1d(np.asarray(t, float))).T

    def thrust(self, t) -> np.ndarray:
        """The thrust acceleration (m/s^2) applied at times ``t`` to the flown state."""
        t = np.atleast_1d(np.asarray(t, float))
        y = self.state(t)
        return np.array([self._thrust(float(ti), yi[3:]) for ti, yi in zip(t, y, strict=True)])


def flown_spiral(model, y_start, t_span, magnitude, sign: float, samples: int, times=None):
    """Fly a tangential-thrust spiral in the CR3BP ``model`` (its own forward equations) from
    ``y_start`` (canonical rotating Cartesian about the model's primary) over ``t_span`` (s; a
    decreasing span flies backwards in time), the thrust ``sign * magnitude(t)`` (m/s^2) along
    the rotating-frame velocity (eq. (5.5)). Returns ``(end, polar)``: the canonical state at
    ``t_span[1]`` and the samples ``(t, r, r_dot, r_ddot, theta, theta_dot, theta_ddot)`` (SI,
    the rotating-frame polar angle unwrapped) at ``samples`` times in increasing order (or at
    ``times``, increasing, within the span: :func:`screen`'s states at several fractions of one
    flight)."""
    u = model.units
    scale = np.array([u.L] * 3 + [u.V] * 3)
    thrust = _tangential(magnitude, sign)
    t = np.linspace(min(t_span), max(t_span), samples) if times is None else np.asarray(times, float)
    sol = _spiral_ivp(model, y_start, t_span, thrust, t_eval=t if t_span[1] > t_span[0] else t[::-1])
    Y = sol.y if t_span[1] > t_span[0] else sol.y[:, ::-1]
    pos, vel = Y[:3], Y[3:]
    acc = np.array(model.rhs(pos, vel, thrust(t, vel))[1])
    x, y, vx, vy, ax, ay = pos[0], pos[1], vel[0], vel[1], acc[0], acc[1]
    r = np.hypot(x, y)
    rd = (x * vx + y * vy) / r
    thd = (x * vy - y * vx) / (r * r)
    rdd = (vx * vx + vy * vy + x * ax + y * ay) / r - rd * rd / r
    thdd = (x * ay - y * ax) / (r * r) - 2.0 * rd * thd / r
    th = np.unwrap(np.arctan2(y, x))
    end = Y[:, -1] if t_span[1] > t_span[0] else Y[:, 0]
    return end / scale, (t, r, rd, rdd, th, thd, thdd)


def escape_thrust(r0: float, accel: float):
    """The escape spiral from the circular orbit of ``r0`` (m) at ``accel`` (m/s^2) and its
    thrust magnitude in time from the start (m/s^2; switched on smoothly)."""
    sp = spiral(nondimensional_acceleration(accel, MU_EARTH, r0))
    t_unit = math.sqrt(r0**3 / MU_EARTH)

    def magnitude(t):
        return accel * sp.thrust_factor(t / t_unit)

    return sp, magnitude


@lru_cache(maxsize=32)
def _escape_flight(r0: float, accel: float, T: float, theta_fe: float, samples: int):
    """The escape spiral flown in the CR3BP from the circular orbit of ``r0`` (m) for ``T`` s,
    its start angle found (secant on the near-rotation the start angle makes of the end) so
    that it ends at the rotating-frame polar angle ``theta_fe``; cached."""
    sp, magnitude = escape_thrust(r0, accel)
    p = sp.states(r0, MU_EARTH, np.array([T]))
    th0 = theta_fe - float(p["angle"][0] - OMEGA * T)  # the two-body spiral's start
    slope, last = 1.0, None
    for _ in range(SETTINGS.angle_iterations):
        end, polar = flown_spiral(CR3BP_EARTH, circular_orbit_state(r0, th0, "earth"), (0.0, T), magnitude, 1.0,
                                   samples)
        miss = wrap_angle(math.atan2(end[1], end[0]) - theta_fe)
        if abs(miss) < SETTINGS.angle_tol:
            break
        if last is not None and last[1] != miss:
            slope = (miss - last[1]) / (th0 - last[0])
        last = (th0, miss)
        th0 -= miss / slope
    else:
        if abs(miss) <= SETTINGS.angle_noise * abs(float(polar[4][-1] - polar[4][0])):
            return circular_orbit_state(r0, last[0], "earth"), end, polar  # the last flight's start: its rounding
        raise ValueError(f"theta_fe: the escape spiral flown in the CR3BP does not end at "
                         f"{math.degrees(theta_fe):.6g} deg "
                         f"within {SETTINGS.angle_iterations} flights (last miss {miss:.3g} rad)")
    return circular_orbit_state(r0, th0, "earth"), end, polar


@lru_cache(maxsize=32)
def capture_flight(r_final: float, accel: float, T: float, theta_fc: float, prograde: bool, samples: int):
    """The capture spiral flown backwards in the CR3BP from the final lunar orbit at
    ``theta_fc`` (the thrust against the velocity, switched off smoothly at arrival); cached."""
    sp = spiral(nondimensional_acceleration(accel, MU_MOON, r_final))
    t_unit = math.sqrt(r_final**3 / MU_MOON)

    def magnitude(t):
        return accel * sp.thrust_factor((T - t) / t_unit)

    end = circular_orbit_state(r_final, theta_fc, "moon", prograde=prograde)
    start, polar = flown_spiral(CR3BP_MOON, end, (T, 0.0), magnitude, -1.0, samples)
    return start, end, polar


def polar_fit(polar, T_s, units):
    """A flown spiral's samples as the shape's tau-samples and fit weights (:func:`_motion`)."""
    t, r, rd, rdd, th, thd, thdd = polar
    return (t - t[0]) / T_s, _motion(r, rd, rdd, th, thd, thdd, T_s, units)


def legs(case: EarthMoonCase, outer: Outer, samples: int = 2000) -> Legs:
    """The phases' boundary states for the outer variables (section 5.6.2) and the spirals'
    samples for the first guesses (section 5.7.1): the spirals flown in the CR3BP
    (``case.spirals_in``; the escape from the circular orbit, the capture backwards from the
    lunar orbit) or about the central body alone."""
    te_max, tc_max = case.escape_times()
    for key, T, hi in (("T_e", outer.T_e, te_max), ("T_c", outer.T_c, tc_max)):
        if not (math.isfinite(T) and 0 < T <= hi * (1 + 1e-12)):
            raise ValueError(f"{key}: expected a phase time in (0, {hi / DAY:.6g}] days (the spiral escapes then), "
                             f"got {T / DAY if math.isfinite(T) else T!r} days")
    for key in ("theta_fe", "theta_fc"):
        v = getattr(outer, key)
        if v is not None and not math.isfinite(v):
            raise ValueError(f"{key}: expected a finite angle in rad, got {v!r}")
    if outer.T_m is not None and not (math.isfinite(outer.T_m) and outer.T_m > 0):
        raise ValueError(f"T_m: expected a time > 0 s for the intermediate arc, got {outer.T_m!r}")
    acc = case.margin * case.max_accel
    pe = pc = None
    if case.spirals_in == "cr3bp":
        n = max(samples, int(SETTINGS.samples_per_rev * sum(case.n_rev_max())))
        start_e, end_e, pe = _escape_flight(case.r_initial, acc, float(outer.T_e), float(outer.theta_fe), n)
        start_c, end_c, pc = capture_flight(case.r_final, acc, float(outer.T_c), outer.fc(case),
                                             bool(case.prograde), n)
        turns_e, turns_c = float(pe[4][-1] - pe[4][0]), float(pc[4][-1] - pc[4][0])
        tau_e, fit_e = polar_fit(pe, outer.T_e, EARTH_MOON)
        tau_c, fit_c = polar_fit(pc, outer.T_c, EARTH_MOON_LUNAR)
    else:
        se, sc = case.spirals()
        # escape: the spiral from the circular orbit, its rotating-frame turn ending at theta_f,e
        t = np.linspace(0.0, outer.T_e, samples)
        p = se.states(case.r_initial, MU_EARTH, t)
        rot = p["angle"] - OMEGA * t
        turns_e = float(rot[-1])
        th_e = outer.theta_fe - turns_e + rot
        start_e = circular_orbit_state(case.r_initial, float(th_e[0]), "earth")
        end_e = polar_to_cartesian(p["r"][-1], outer.theta_fe, p["v_r"][-1], p["v_theta"][-1] / p["r"][-1] - OMEGA,
                                    EARTH_MOON)
        rdd, phid, phidd = _spiral_rates(p, MU_EARTH, acc)
        fit_e = _motion(p["r"], p["v_r"], rdd, th_e, phid - OMEGA, phidd, outer.T_e, EARTH_MOON)
        # capture: the Moon's spiral from the final orbit flown backwards (inward, decelerating)
        sign = 1.0 if case.prograde else -1.0
        th_fc = outer.fc(case)
        tc = np.linspace(0.0, outer.T_c, samples)
        q = sc.states(case.r_final, MU_MOON, outer.T_c - tc)  # the spiral's state at the time still to fly
        phi_total = float(q["angle"][0])
        rot_c = sign * (phi_total - q["angle"]) - OMEGA * tc
        turns_c = float(rot_c[-1])
        th_c = th_fc - turns_c + rot_c
        start_c = polar_to_cartesian(q["r"][0], float(th_c[0]), -q["v_r"][0],
                                      sign * q["v_theta"][0] / q["r"][0] - OMEGA, EARTH_MOON_LUNAR)
        end_c = circular_orbit_state(case.r_final, th_fc, "moon", prograde=case.prograde)
        rdd, phid, phidd = _spiral_rates(q, MU_MOON, acc)
        fit_c = _motion(q["r"], -q["v_r"], rdd, th_c, sign * phid - OMEGA, -sign * phidd, outer.T_c, EARTH_MOON_LUNAR)
        tau_e, tau_c = t / outer.T_e, tc / outer.T_c
    start_m = end_e
    end_m = start_c.copy()
    end_m[0] += 1.0  # the Moon at (1, 0) from the Earth
    return Legs((start_e, end_e), (start_c, end_c), (start_m, end_m), turns_e, turns_c, (tau_e, fit_e),
                (tau_c, fit_c), pe, pc)


def revolutions_of(turn: float) -> int:
    return int(math.floor(turn / TWO_PI))
