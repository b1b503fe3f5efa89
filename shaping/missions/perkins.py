"""Perkins' mean path of a tangential-thrust escape spiral: the escape and capture end conditions
and first guesses of the Earth-Moon transfers (Taheri 2014, section 5.8).

Perkins' non-dimensional variables (eq. (5.33)) of a spiral that starts on a circular orbit of
radius r0 about a body of gravitational parameter mu, with a constant acceleration T_a along the
velocity, are, with ``a = T_a / (mu / r0^2)`` (eq. (5.34)) and ``V0 = sqrt(mu / r0)``::

    X = a^0.5 r / r0,    Y = a^-0.25 V / V0,    T = (V0 / r0) a^0.75 t.

For a <= 0.01 every such spiral follows one curve in (X, Y, gamma) against ``sigma = T - TE``
(the mean path), with TE the escape time of eq. (5.35), ``TE = a^-0.25 - 0.809``. The
dissertation gives TE, the escape conditions and a quintic for the change in polar angle (eq.
(5.38)), but not the curves P1-P3 of eq. (5.36) (radius, radial and transverse velocity): we
derive all of them by integrating the non-dimensional two-body equations with tangential thrust
once (:class:`MeanPath`, at ``a = 1e-4``) and tabulating them against sigma; before the table
begins the spiral is on the circle asymptote, ``Y = 0.809 - sigma`` and ``X = Y^-2`` (the
Edelbaum spiral, ``V = V0 - T_a t``).

What the integration says about the dissertation's numbers (tests pin them;
docs/conventions.md):

* escape (zero two-body energy) at ``T = a^-0.25 - 0.808`` (eq. (5.35): 0.809), with
  ``X = 0.8786`` (0.879) and ``gamma = 39.21 deg`` (39.2 deg);
* ``Y = 1.5088`` at escape, where the text prints 0.509: the escape asymptote is
  ``Y = sqrt(2 / X)`` (zero energy), which at X = 0.879 is 1.508, so the printed value has lost
  its leading 1;
* the polar angle flown from the circular orbit to escape is ``1 / (4 a) + 0.7260`` rad (every a
  we tried, 1e-5 to 1e-3); the quintic of eq. (5.38) tracks minus the angle still to fly to
  escape, less 1.06 rad, within 0.3 rad for sigma in [-5, -1] and is not used here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

#: The dissertation's escape conditions and the constant of its escape time (section 5.8).
DISSERTATION_ESCAPE = {"X": 0.879, "Y": 0.509, "gamma_deg": 39.2, "TE_offset": 0.809}
#: The quintic of eq. (5.38), highest power first (for comparison only).
DISSERTATION_QUINTIC = (8.168e-06, -0.2496, 0.818, -0.8943, 0.922, -1.062)
#: The mean path is universal for non-dimensional accelerations up to this (Perkins).
A_MAX = 0.01
#: The acceleration of the tabulating integration (its TE = 9.19: the table covers sigma >= -8.2;
#: before that the circle asymptote, within 1e-3 of the table at sigma = -5).
A_TABLE = 1e-4


def escape_time(a: float) -> float:
    """Perkins' non-dimensional escape time, eq. (5.35): ``a^-0.25 - 0.809``."""
    if not (isinstance(a, int | float) and 0 < a <= A_MAX):
        raise ValueError(f"a: the mean path needs a non-dimensional acceleration in (0, {A_MAX}], got {a!r}")
    return a**-0.25 - DISSERTATION_ESCAPE["TE_offset"]


def nondimensional_acceleration(accel_m_s2: float, mu: float, r0_m: float) -> float:
    """``a = T_a / (mu / r0^2)`` (eq. (5.34))."""
    for key, v in (("max_accel_m_s2", accel_m_s2), ("mu", mu), ("radius", r0_m)):
        if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
            raise ValueError(f"{key}: must be a finite number > 0, got {v!r}")
    return accel_m_s2 / (mu / r0_m**2)


@dataclass(frozen=True)
class MeanPath:
    """The tabulated mean path against ``sigma = T - T_escape`` (sigma <= 0)."""

    sigma: np.ndarray
    X: np.ndarray
    Y: np.ndarray
    gamma: np.ndarray  # flight-path angle (rad)
    to_escape: np.ndarray  # polar angle still to fly to escape (rad)
    T_escape: float
    escape: dict
    total_angle_offset: float  # angle to escape = 1 / (4 a) + this

    def at(self, sigma) -> dict:
        """X, Y, gamma and the angle to escape at ``sigma`` (the circle asymptote before the
        table begins)."""
        s = np.atleast_1d(np.asarray(sigma, float))
        if np.any(s > 1e-12):
            raise ValueError(f"sigma: the mean path ends at escape (sigma <= 0), got max {s.max()!r}")
        inside = s >= self.sigma[0]
        Y = np.where(inside, np.interp(s, self.sigma, self.Y), 0.809 - s)
        X = np.where(inside, np.interp(s, self.sigma, self.X), Y**-2.0)
        gamma = np.where(inside, np.interp(s, self.sigma, self.gamma), 0.0)
        return {"X": X, "Y": Y, "gamma": gamma, "inside": inside}

    def states(self, r0_m: float, mu: float, accel_m_s2: float, t_s) -> dict:
        """Dimensional radius (m), radial and transverse velocity (m/s) of the spiral from a
        circular orbit of ``r0_m`` after ``t_s`` seconds (eq. (5.36)'s P1-P3), and the polar angle
        flown (rad, by quadrature of V_theta / r, eq. (5.37))."""
        a = nondimensional_acceleration(accel_m_s2, mu, r0_m)
        TE = self.T_escape_of(a)
        v0 = math.sqrt(mu / r0_m)
        t = np.atleast_1d(np.asarray(t_s, float))
        T = v0 / r0_m * a**0.75 * t
        if np.any(T > TE * (1 + 1e-9)):
            raise ValueError(f"t: the spiral escapes after {TE * r0_m / v0 / a**0.75:.6g} s, got {t.max():.6g}")
        p = self.at(T - TE)
        r = p["X"] * r0_m / math.sqrt(a)
        v = p["Y"] * v0 * a**0.25
        vr, vth = v * np.sin(p["gamma"]), v * np.cos(p["gamma"])
        return {"r": r, "v_r": vr, "v_theta": vth, "a": a, "T_escape": TE}

    def T_escape_of(self, a: float) -> float:
        """The escape time from our integration (``a^-0.25 - 0.808``; eq. (5.35): 0.809)."""
        escape_time(a)  # validates a
        return a**-0.25 - self.escape["TE_offset"]

    def angle_to_escape(self, a: float) -> float:
        """The polar angle (rad) flown from the circular orbit to escape: ``1 / (4 a) + 0.726``."""
        escape_time(a)
        return 0.25 / a + self.total_angle_offset


@lru_cache(maxsize=1)
def mean_path(a: float = A_TABLE, points: int = 20001) -> MeanPath:
    """Integrate the spiral once (DOP853, rtol 1e-11) at acceleration ``a`` from the circular orbit
    to zero energy and tabulate it against sigma (a few seconds; cached per process): the
    :func:`spiral` of ``a`` switched on at once."""
    sp = spiral(a, 0.0)
    te = sp.t_escape
    T_esc = te * a**0.75
    # the table: the last sigma span well inside the universal part (sigma >= 1 - TE)
    s_lo = 1.0 - T_esc
    ts = (T_esc + np.linspace(s_lo, 0.0, points)) / a**0.75
    Yv = sp.solution(ts)
    r = np.hypot(Yv[0], Yv[1])
    v = np.hypot(Yv[2], Yv[3])
    vr = (Yv[0] * Yv[2] + Yv[1] * Yv[3]) / r
    th_all = Yv[4]  # the polar angle, integrated with the state (eq. (5.37))
    total = float(sp.solution(te)[4])
    X = a**0.5 * r
    Y = a**-0.25 * v
    gamma = np.arcsin(np.clip(vr / v, -1.0, 1.0))
    esc = {"X": float(X[-1]), "Y": float(Y[-1]), "gamma_deg": math.degrees(float(gamma[-1])),
           "TE_offset": float(a**-0.25 - T_esc)}
    sigma = (ts * a**0.75) - T_esc
    return MeanPath(sigma, X, Y, gamma, total - th_all, T_esc, esc, total - 0.25 / a)


def ramp(x):
    """The thrust's smooth switch-on, 0 at x <= 0 to 1 at x >= 1 (quintic smootherstep: the
    thrust and its first two derivatives continuous)."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * x * (10.0 + x * (-15.0 + 6.0 * x))


@dataclass(frozen=True)
class Spiral:
    """One tangential-thrust spiral from a circular orbit (two-body, thrust ``a`` along the
    velocity, switched on smoothly over ``ramp_turns`` turns of the initial orbit), integrated
    to zero energy. Lengths in the orbit's radius, times in ``sqrt(r0^3 / mu)``.

    From the exact circular velocity a thrust switched on at once leaves the radius oscillating
    with relative amplitude about 2 a once per revolution (a radial acceleration of about twice
    the thrust, which no smooth shape can follow); switched on over a few turns the spiral is
    the smooth mean path (Perkins' circle asymptote) within about 1 % of that amplitude."""

    a: float
    ramp_turns: float
    t_escape: float
    solution: object  # scipy's dense output over [0, t_escape]

    def thrust_factor(self, t):
        """The fraction of ``a`` flown at non-dimensional time ``t`` (a float for a float: the
        integrators call it per step)."""
        if isinstance(t, float):
            if self.ramp_turns <= 0:
                return 1.0
            x = min(max(t / (2.0 * math.pi * self.ramp_turns), 0.0), 1.0)
            return x * x * x * (10.0 + x * (-15.0 + 6.0 * x))
        if self.ramp_turns <= 0:
            return np.ones_like(np.asarray(t, float))
        return ramp(np.asarray(t, float) / (2.0 * math.pi * self.ramp_turns))

    def at(self, t) -> dict:
        """Radius, radial and transverse velocity and the polar angle flown at non-dimensional
        times ``t`` (0 <= t <= t_escape)."""
        t = np.atleast_1d(np.asarray(t, float))
        if np.any(t < 0) or np.any(t > self.t_escape * (1 + 1e-12)):
            raise ValueError(f"t: the spiral is defined on [0, {self.t_escape:.6g}], "
                             f"got [{t.min():.6g}, {t.max():.6g}]")
        x, y, vx, vy, phi = self.solution(np.minimum(t, self.t_escape))
        r = np.hypot(x, y)
        return {"r": r, "v_r": (x * vx + y * vy) / r, "v_theta": (x * vy - y * vx) / r, "angle": phi}

    def states(self, r0_m: float, mu: float, t_s) -> dict:
        """:meth:`at` in SI for an orbit of ``r0_m`` about a body of ``mu`` after ``t_s`` seconds."""
        t_unit = math.sqrt(r0_m**3 / mu)
        v0 = math.sqrt(mu / r0_m)
        p = self.at(np.asarray(t_s, float) / t_unit)
        return {"r": p["r"] * r0_m, "v_r": p["v_r"] * v0, "v_theta": p["v_theta"] * v0, "angle": p["angle"],
                "thrust_factor": self.thrust_factor(np.asarray(t_s, float) / t_unit)}

    def escape_time_s(self, r0_m: float, mu: float) -> float:
        """Seconds from the circular orbit of ``r0_m`` to zero two-body energy."""
        return self.t_escape * math.sqrt(r0_m**3 / mu)


#: :func:`spiral` switches the thrust on over this many turns of the initial orbit at least,
RAMP_TURNS = 2.0
#: and over this fraction of the time to escape (about 1 / a) at least: a spiral of hundreds of
#: turns (Table 5.6, cases 3-4) is shaped on a few points per hundred turns, where two turns
#: would be a jump.
RAMP_FRACTION = 0.05


def ramp_turns_for(a: float) -> float:
    """The switch-on of :func:`spiral`: ``max(RAMP_TURNS, RAMP_FRACTION / (2 pi a))`` turns."""
    return max(RAMP_TURNS, RAMP_FRACTION / (2.0 * math.pi * a))


@lru_cache(maxsize=16)
def spiral(a: float, ramp_turns: float | None = None) -> Spiral:
    """Integrate the tangential-thrust spiral of non-dimensional acceleration ``a`` (eq. (5.34))
    from the circular orbit to zero energy, the thrust switched on over ``ramp_turns`` turns
    (default :func:`ramp_turns_for`; DOP853, rtol 1e-11; cached). Unlike the mean path it needs
    no universality: Table 5.6's capture spirals of cases 1 and 2 and the escape of case 2 have
    a above 0.01."""
    if ramp_turns is None:
        ramp_turns = ramp_turns_for(a) if isinstance(a, int | float) and a > 0 else RAMP_TURNS
    if not (isinstance(a, int | float) and math.isfinite(a) and 0.0 < a < 1.0):
        raise ValueError(f"a: the spiral needs a non-dimensional acceleration in (0, 1), got {a!r}")
    if not (isinstance(ramp_turns, int | float) and math.isfinite(ramp_turns) and ramp_turns >= 0):
        raise ValueError(f"ramp_turns: expected a number of turns >= 0, got {ramp_turns!r}")
    from scipy.integrate import solve_ivp

    t_ramp = 2.0 * math.pi * ramp_turns

    def rhs(t, y):
        x, yy, vx, vy, _ = y
        r = math.hypot(x, yy)
        v = math.hypot(vx, vy)
        k = -1.0 / r**3
        f = a * (float(ramp(t / t_ramp)) if t_ramp > 0 else 1.0)
        return [vx, vy, k * x + f * vx / v, k * yy + f * vy / v, (x * vy - yy * vx) / (r * r)]

    def escape(t, y):
        return 0.5 * (y[2] ** 2 + y[3] ** 2) - 1.0 / math.hypot(y[0], y[1])

    escape.terminal = True
    sol = solve_ivp(rhs, (0.0, 10.0 / a + t_ramp), [1.0, 0.0, 0.0, 1.0, 0.0], method="DOP853", rtol=1e-11,
                    atol=1e-12, events=escape, dense_output=True)
    if not sol.t_events[0].size:
        raise ValueError(f"a: the spiral of a = {a!r} does not reach escape within {10.0 / a:.4g} time units")
    return Spiral(float(a), float(ramp_turns), float(sol.t_events[0][0]), sol.sol)


__all__ = ["A_MAX", "DISSERTATION_ESCAPE", "DISSERTATION_QUINTIC", "MeanPath", "Spiral", "escape_time", "mean_path",
           "nondimensional_acceleration", "ramp_turns_for", "spiral"]
