"""Earth-Moon low-thrust transfers in the planar CR3BP as three shaped phases: an Earth escape
spiral, an intermediate arc and a lunar capture spiral (Taheri 2014, chapter 5).

Each phase is one :class:`shaping.solvers.nlp.ShapingProblem` of the tangential-thrust CR3BP model
(:mod:`shaping.models.cr3bp`): a finite Fourier series in r and theta of scaled time with the
phase's eight boundary conditions eliminated (eqs. (5.13)-(5.18), the shape module's Fourier
family), the equation of motion met in least squares at the nodes and the limit at the nodes
(eqs. (5.24)-(5.25)), then flown in the CR3BP before it counts. The phases meet by
construction (section 5.6.2): the escape phase ends where the intermediate begins, the capture
begins where the intermediate ends (the Moon-centred state moved to the Earth-centred frame).

**End conditions** (section 5.6.2, Table 5.1). The outer variables are the phase times
``T_e, T_m, T_c`` and the escape's final polar angle ``theta_f,e`` (``theta_f,c`` fixed at 270
deg, as the dissertation). The escape's end state is a tangential-thrust two-body spiral's at
``T_e`` from the initial circular orbit; the capture's start is the same construction about the
Moon flown backwards from the final orbit. The dissertation reads them from Perkins' mean path;
we integrate the spiral itself (:func:`shaping.missions.perkins.spiral`, exact in two-body for every
acceleration, where the mean path holds only for a <= 0.01: three of Table 5.6's spirals have a
above that). The spiral is flown at ``margin`` x the limit (default 0.95): at the full limit the
end state at ``T_e`` is reachable only by thrusting at the limit all the way, the edge of the
feasible set, where the least squares cannot move without leaving it (docs/conventions.md,
"Earth-Moon CR3BP").

**Times** (eq. (5.26)): ``0.8 TE <= T <= TE`` for the spirals, TE the spiral's escape time,
and 3 to 10 days for the intermediate arc. The intermediate's time is folded into its own NLP
(a free time of flight within those bounds: the CR3BP is autonomous, so the phases' ends do not
depend on when it starts); the outer level chooses the rest (:func:`solve`).
"""

from __future__ import annotations

import copy
import logging
import math
import time
from dataclasses import dataclass, field, replace
from functools import lru_cache

import numpy as np

from ..core.constants import DAY, MU_EARTH, MU_MOON, R_EARTH, R_MOON
from ..ephem.ephemeris import FixedState
from ..models.cr3bp import CR3BP_EARTH, CR3BP_EARTH_FREE, CR3BP_MOON, EARTH_MOON, EARTH_MOON_LUNAR, circular_orbit_state
from ..solvers.cr3bp_flight import FlightGuess, FlightResult
from ..solvers.cr3bp_flight import Target as FlightTarget
from ..solvers.cr3bp_flight import solve as solve_flight
from .perkins import nondimensional_acceleration, spiral

TWO_PI = 2.0 * math.pi
_log = logging.getLogger(__name__)
#: The rotating frame's rate (rad/s).
OMEGA = 1.0 / EARTH_MOON.TIME
#: The reference epoch of the phases' transfers (the CR3BP is autonomous; it only labels).
EPOCH = 2451545.0


#: The fewest nodes a phase takes per free Fourier coefficient (:meth:`PhaseShape.nodes`).
NODES_PER_FREE = 2


@dataclass(frozen=True)
class PhaseShape:
    """A phase's Fourier terms and nodes: ``ppr`` points per revolution of the spiral's
    largest revolution count (eq. (5.19)) or a fixed number of ``points``."""

    n_r: int
    n_theta: int
    ppr: float | None = None
    points: int | None = None

    def __post_init__(self) -> None:
        for key in ("n_r", "n_theta"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int) or v < 2:
                raise ValueError(f"{key}: expected a whole number of Fourier terms >= 2, got {v!r}")
        if (self.ppr is None) == (self.points is None):
            raise ValueError("ppr: give either points per revolution (ppr) or a number of points")
        v = self.ppr if self.ppr is not None else self.points
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
            raise ValueError(f"{'ppr' if self.ppr is not None else 'points'}: expected a number > 0, got {v!r}")

    @property
    def n_free(self) -> int:
        return 2 * (self.n_r + self.n_theta) - 6

    def nodes(self, n_rev_max: int) -> int:
        """Eq. (5.19)'s points, and never fewer than ``NODES_PER_FREE`` per free coefficient:
        with fewer nodes than coefficients (the dissertation's intermediate arcs: 20 points for
        34 coefficients) the equations hold at the nodes and nowhere between them."""
        m = int(self.points) if self.points is not None else int(round((n_rev_max + 1) * self.ppr))
        return max(m, NODES_PER_FREE * self.n_free)


@dataclass(frozen=True)
class EarthMoonCase:
    """A transfer from a circular Earth orbit to a circular lunar orbit (Table 5.6's inputs)."""

    name: str
    h_initial_km: float
    h_final_km: float
    max_accel: float
    """Thrust-acceleration limit (m/s^2), every phase."""
    prograde: bool = True
    """Whether the final lunar orbit is prograde."""
    escape: PhaseShape = PhaseShape(6, 8, ppr=10)
    intermediate: PhaseShape = PhaseShape(10, 10, points=20)
    capture: PhaseShape = PhaseShape(4, 6, ppr=10)
    theta_fc_deg: float = 270.0
    margin: float = 0.95
    """The spirals of the end conditions fly at this fraction of the limit."""
    tm_days: tuple[float, float] = (3.0, 10.0)
    intermediate_steering: str = "free"
    """The intermediate arc's thrust: ``"free"`` in direction (default; it flies exactly) or
    ``"tangential"`` as the dissertation (least squares: docs/conventions.md)."""
    verify_tol_km: float = 100.0
    """A phase counts only if its CR3BP flight ends within this of the next phase's start (or
    the lunar orbit): the issue's bar; Table 5.6's long spirals (cases 3-4) set the package's
    1e-3 DU (384.4 km) in their scenarios."""
    spirals_in: str = "cr3bp"
    """Where the spirals of the end conditions are flown: ``"cr3bp"`` (default: the model's own
    equations, the other primary's pull included) or ``"two-body"`` (about the central body
    alone, as Perkins' mean path the dissertation reads them from)."""
    reference: dict = field(default_factory=dict)
    """The dissertation's numbers for the case (reports only)."""
    description: str = ""
    expected_time_s: float | None = None
    """Whole-process time of ``shaping solve`` on one core (``shaping list`` shows it)."""

    def __post_init__(self) -> None:
        for key in ("h_initial_km", "h_final_km", "max_accel", "margin", "theta_fc_deg", "verify_tol_km"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ValueError(f"{key}: expected a finite number, got {v!r}")
        if not self.max_accel > 0:
            raise ValueError(f"max_accel: the thrust-acceleration limit must be > 0 m/s^2, got {self.max_accel!r}")
        if not self.verify_tol_km > 0:
            raise ValueError(f"verify_tol_km: expected a tolerance > 0 km, got {self.verify_tol_km!r}")
        if not 0.0 < self.margin <= 1.0:
            raise ValueError(f"margin: expected a fraction in (0, 1], got {self.margin!r}")
        if self.spirals_in not in ("cr3bp", "two-body"):
            raise ValueError(f"spirals_in: expected 'cr3bp' or 'two-body', got {self.spirals_in!r}")
        if self.intermediate_steering not in ("free", "tangential"):
            raise ValueError(f"intermediate_steering: expected 'free' or 'tangential', "
                             f"got {self.intermediate_steering!r}")
        if self.h_initial_km <= 0:
            raise ValueError(f"h_initial_km: the initial orbit's altitude must be above the Earth's surface, "
                             f"got {self.h_initial_km!r} km")
        if self.h_final_km <= 0:
            raise ValueError(f"h_final_km: the final orbit's altitude must be above the Moon's surface, "
                             f"got {self.h_final_km!r} km")
        lo, hi = self.tm_days
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi):
            raise ValueError(f"tm_days: expected 0 < min <= max days for the intermediate arc, got {self.tm_days!r}")

    @property
    def r_initial(self) -> float:
        return R_EARTH + self.h_initial_km * 1e3

    @property
    def r_final(self) -> float:
        return R_MOON + self.h_final_km * 1e3

    def spirals(self):
        """The escape and capture spirals at ``margin`` x the limit (:func:`shaping.missions.perkins.spiral`)."""
        a_e = nondimensional_acceleration(self.margin * self.max_accel, MU_EARTH, self.r_initial)
        a_c = nondimensional_acceleration(self.margin * self.max_accel, MU_MOON, self.r_final)
        return spiral(a_e), spiral(a_c)

    def escape_times(self) -> tuple[float, float]:
        """The spirals' escape times TE (s): the upper bounds of eq. (5.26)."""
        se, sc = self.spirals()
        return se.escape_time_s(self.r_initial, MU_EARTH), sc.escape_time_s(self.r_final, MU_MOON)

    def n_rev_max(self) -> tuple[int, int]:
        """Eq. (5.20): whole turns of each spiral to escape (inertial)."""
        se, sc = self.spirals()
        return (int(se.at(se.t_escape)["angle"][0] // TWO_PI), int(sc.at(sc.t_escape)["angle"][0] // TWO_PI))


@dataclass(frozen=True)
class Outer:
    """The outer level's variables: the spirals' times (s) and the escape's final angle (rad)."""

    T_e: float
    T_c: float
    theta_fe: float
    T_m: float | None = None
    """The intermediate arc's time (s); None: free within ``EarthMoonCase.tm_days``."""
    theta_fc: float | None = None
    """The capture's final polar angle (rad, Moon-centred rotating frame); None: the case's
    ``theta_fc_deg`` (the dissertation's fixed 270 deg)."""

    def fc(self, case: EarthMoonCase) -> float:
        """theta_f,c (rad) of this point for ``case``."""
        return math.radians(case.theta_fc_deg) if self.theta_fc is None else float(self.theta_fc)


def _polar_to_cartesian(r_m, theta, r_dot, theta_dot, units) -> np.ndarray:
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
    """The spirals' CR3BP flights (:func:`_flown_spiral`'s polar samples, SI; None for
    ``spirals_in = "two-body"``): the states the windows of :func:`_solve_windows` run between."""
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


#: DOP853's relative tolerance for the spirals flown in the CR3BP (:func:`_flown_spiral`).
SPIRAL_RTOL = 1e-10
#: The escape spiral's end angle (rad) within this of theta_f,e (4 m at the Moon's distance; the
#: flights' own rounding over 1,600 rad of turning is about 1e-9),
#: in at most this many flights.
ANGLE_TOL = 1e-8
ANGLE_ITERATIONS = 8
#: ... or, after those flights, within this fraction of the spiral's turning (10x the flights'
#: relative tolerance): case 4's 704 turns (4,424 rad) stall at a miss of 1.2e-7 rad, their
#: rounding, where cases 1-3 reach ANGLE_TOL.
ANGLE_NOISE = 10 * SPIRAL_RTOL
#: Samples per revolution of a flown spiral handed to the shape's fit (at least ``samples``).
SAMPLES_PER_REV = 8


def _flown_spiral(model, y_start, t_span, magnitude, sign: float, samples: int, times=None):
    """Fly a tangential-thrust spiral in the CR3BP ``model`` (its own forward equations) from
    ``y_start`` (canonical rotating Cartesian about the model's primary) over ``t_span`` (s; a
    decreasing span flies backwards in time), the thrust ``sign * magnitude(t)`` (m/s^2) along
    the rotating-frame velocity (eq. (5.5)). Returns ``(end, polar)``: the canonical state at
    ``t_span[1]`` and the samples ``(t, r, r_dot, r_ddot, theta, theta_dot, theta_ddot)`` (SI,
    the rotating-frame polar angle unwrapped) at ``samples`` times in increasing order (or at
    ``times``, increasing, within the span: :func:`screen`'s states at several fractions of one
    flight)."""
    from scipy.integrate import solve_ivp

    u = model.units
    scale = np.array([u.L] * 3 + [u.V] * 3)

    def thrust(t, vel):
        v = np.sqrt(vel[0] * vel[0] + vel[1] * vel[1] + vel[2] * vel[2])
        m = sign * magnitude(t) / v
        return (m * vel[0], m * vel[1], m * vel[2])

    def rhs(t, y):
        y = y.tolist()  # Python floats: the model's scalar arithmetic at a third of numpy scalars' cost
        rd, vd = model.rhs(y[:3], y[3:], thrust(t, y[3:]))
        return [*rd, *vd]

    y0 = np.asarray(y_start, float) * scale
    t = np.linspace(min(t_span), max(t_span), samples) if times is None else np.asarray(times, float)
    sol = solve_ivp(rhs, t_span, y0, method="DOP853", rtol=SPIRAL_RTOL, atol=np.array([1e-3] * 3 + [1e-9] * 3),
                    t_eval=t if t_span[1] > t_span[0] else t[::-1])
    if sol.status != 0:
        raise ValueError(f"the spiral's flight in the CR3BP failed: {sol.message}")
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


def _wrap(angle: float) -> float:
    return (angle + math.pi) % TWO_PI - math.pi


def _escape_thrust(r0: float, accel: float):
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
    sp, magnitude = _escape_thrust(r0, accel)
    p = sp.states(r0, MU_EARTH, np.array([T]))
    th0 = theta_fe - float(p["angle"][0] - OMEGA * T)  # the two-body spiral's start
    slope, last = 1.0, None
    for _ in range(ANGLE_ITERATIONS):
        end, polar = _flown_spiral(CR3BP_EARTH, circular_orbit_state(r0, th0, "earth"), (0.0, T), magnitude, 1.0,
                                   samples)
        miss = _wrap(math.atan2(end[1], end[0]) - theta_fe)
        if abs(miss) < ANGLE_TOL:
            break
        if last is not None and last[1] != miss:
            slope = (miss - last[1]) / (th0 - last[0])
        last = (th0, miss)
        th0 -= miss / slope
    else:
        if abs(miss) <= ANGLE_NOISE * abs(float(polar[4][-1] - polar[4][0])):
            return circular_orbit_state(r0, last[0], "earth"), end, polar  # the last flight's start: its rounding
        raise ValueError(f"theta_fe: the escape spiral flown in the CR3BP does not end at "
                         f"{math.degrees(theta_fe):.6g} deg "
                         f"within {ANGLE_ITERATIONS} flights (last miss {miss:.3g} rad)")
    return circular_orbit_state(r0, th0, "earth"), end, polar


@lru_cache(maxsize=32)
def _capture_flight(r_final: float, accel: float, T: float, theta_fc: float, prograde: bool, samples: int):
    """The capture spiral flown backwards in the CR3BP from the final lunar orbit at
    ``theta_fc`` (the thrust against the velocity, switched off smoothly at arrival); cached."""
    sp = spiral(nondimensional_acceleration(accel, MU_MOON, r_final))
    t_unit = math.sqrt(r_final**3 / MU_MOON)

    def magnitude(t):
        return accel * sp.thrust_factor((T - t) / t_unit)

    end = circular_orbit_state(r_final, theta_fc, "moon", prograde=prograde)
    start, polar = _flown_spiral(CR3BP_MOON, end, (T, 0.0), magnitude, -1.0, samples)
    return start, end, polar


def _polar_fit(polar, T_s, units):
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
        n = max(samples, int(SAMPLES_PER_REV * sum(case.n_rev_max())))
        start_e, end_e, pe = _escape_flight(case.r_initial, acc, float(outer.T_e), float(outer.theta_fe), n)
        start_c, end_c, pc = _capture_flight(case.r_final, acc, float(outer.T_c), outer.fc(case),
                                             bool(case.prograde), n)
        turns_e, turns_c = float(pe[4][-1] - pe[4][0]), float(pc[4][-1] - pc[4][0])
        tau_e, fit_e = _polar_fit(pe, outer.T_e, EARTH_MOON)
        tau_c, fit_c = _polar_fit(pc, outer.T_c, EARTH_MOON_LUNAR)
    else:
        se, sc = case.spirals()
        # escape: the spiral from the circular orbit, its rotating-frame turn ending at theta_f,e
        t = np.linspace(0.0, outer.T_e, samples)
        p = se.states(case.r_initial, MU_EARTH, t)
        rot = p["angle"] - OMEGA * t
        turns_e = float(rot[-1])
        th_e = outer.theta_fe - turns_e + rot
        start_e = circular_orbit_state(case.r_initial, float(th_e[0]), "earth")
        end_e = _polar_to_cartesian(p["r"][-1], outer.theta_fe, p["v_r"][-1], p["v_theta"][-1] / p["r"][-1] - OMEGA,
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
        start_c = _polar_to_cartesian(q["r"][0], float(th_c[0]), -q["v_r"][0],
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


def _n_rev(turn: float) -> int:
    return int(math.floor(turn / TWO_PI))


PHASES = ("escape", "intermediate", "capture")


def _phase(case: EarthMoonCase, outer: Outer, name: str, ps: PhaseShape, lg: Legs, options=None,
           max_accel: float | None = None, window: tuple[int, int] | None = None):
    """One phase as a shape NLP of its CR3BP model on the shape ``ps`` (the limit
    ``max_accel``, default the case's) and its first guess ``x0`` (None: the papers' cubic);
    ``window``: only the spiral's flight between those two samples (:func:`_solve_windows`)."""
    from ..shapes.boundary import Transfer
    from ..solvers.nlp import ShapingProblem, SolverOptions, build_shape

    opts = options or SolverOptions(max_iter=1000, limit_check=False)
    if name == "escape":
        ends, dyn, units, tof, n_rev, nmax, samples = (lg.escape, CR3BP_EARTH, EARTH_MOON, (outer.T_e / DAY,) * 2,
                                                       _n_rev(lg.turns_e), case.n_rev_max()[0], lg.samples_e)
    elif name == "capture":
        ends, dyn, units, tof, n_rev, nmax, samples = (lg.capture, CR3BP_MOON, EARTH_MOON_LUNAR,
                                                       (outer.T_c / DAY,) * 2, _n_rev(lg.turns_c),
                                                       case.n_rev_max()[1], lg.samples_c)
    else:
        ends, units, n_rev, nmax, samples = lg.intermediate, EARTH_MOON, 0, 0, None
        dyn = CR3BP_EARTH_FREE if case.intermediate_steering == "free" else CR3BP_EARTH
        tof = case.tm_days if outer.T_m is None else (outer.T_m / DAY,) * 2
    if window is not None:
        ends, tof, n_rev, nmax, samples = _window(lg, name, units, window)
    a, b = ends
    tr = Transfer(FixedState(f"{name} start", tuple(a[:3]), tuple(a[3:]), units),
                  FixedState(f"{name} end", tuple(b[:3]), tuple(b[3:]), units), EPOCH, tof, n_rev,
                  case.max_accel if max_accel is None else max_accel, name=f"{case.name} {name}", dynamics=dyn)
    nodes = ps.nodes(nmax)
    prob = ShapingProblem(tr, build_shape("fourier", (ps.n_r, ps.n_theta), nodes),
                          replace(opts, n_app=max(opts.n_app, 2 * nodes)))
    x0 = None
    if samples is not None:  # the boundary-forced fit of the spiral (section 5.7.1)
        tau, (r_s, th_s, weights) = samples
        T = tof[0] * DAY / units.TIME
        cond = prob.boundary.tau_conditions(T)
        th_s = (th_s[0] - th_s[0][0] + float(cond[1][0]),) + th_s[1:]
        x0 = np.concatenate([prob.shape.fit(tau, [r_s, th_s], cond, weights), [T]])
    return prob, x0


def _window(lg: Legs, name: str, units, window: tuple[int, int]):
    """A spiral's flight between samples ``window``: its end states (the phase's own at the
    phase's ends), time (days, fixed), turns, nodes' turns and first-guess samples."""
    polar = _flown(name, lg)
    if polar is None:
        raise ValueError("window: the spirals' windows need their CR3BP flights (spirals_in = 'cr3bp')")
    t, r, rd, rdd, th, thd, thdd = polar
    i, j = window
    phase = lg.escape if name == "escape" else lg.capture
    a = phase[0] if i == 0 else _polar_to_cartesian(r[i], th[i], rd[i], thd[i], units)
    b = phase[1] if j == len(t) - 1 else _polar_to_cartesian(r[j], th[j], rd[j], thd[j], units)
    span = slice(i, j + 1)
    T_s = float(t[j] - t[i])
    samples = _polar_fit(tuple(v[span] for v in polar), T_s, units)
    n_rev = _n_rev(float(th[j] - th[i]))
    return (a, b), (T_s / DAY,) * 2, n_rev, abs(n_rev), samples


def phase_problems(case: EarthMoonCase, outer: Outer, options=None) -> dict:
    """The three phases as shape NLPs of the CR3BP models on the case's shapes, each with its
    first guess: ``{phase: (problem, x0)}`` (``x0`` None: the papers' cubic, section 5.7.2)."""
    lg = legs(case, outer)
    return {name: _phase(case, outer, name, getattr(case, name), lg, options) for name in PHASES}


#: A spiral phase whose shape fails (its NLP, its flight in the CR3BP, or the limit on the dense
#: grid) is solved again on richer shapes, in this order: (more Fourier terms per coordinate,
#: nodes x the table's) (docs/conventions.md, "Earth-Moon CR3BP": the table's shapes of case 3
#: fly, or meet the limit between the nodes, only so).
LADDER = ((0, 2.5), (2, 2.5), (4, 2.5), (6, 6.25))


def shape_ladder(ps: PhaseShape) -> list[PhaseShape]:
    """The shapes a spiral phase tries, the case's own first (:data:`LADDER`)."""
    out = [ps]
    for k, f in LADDER:
        nodes = {"ppr": ps.ppr * f} if ps.ppr is not None else {"points": int(math.ceil(ps.points * f))}
        out.append(replace(ps, n_r=ps.n_r + k, n_theta=ps.n_theta + k, **nodes))
    return out


#: A phase whose thrust exceeds the limit between its nodes (on the dense grid) is solved again,
#: from its solution, with the NLP's limit lowered by twice the excess and ``DENSE_MARGIN`` more
#: (the excess moves with the shape): at most ``DENSE_PASSES`` times.
DENSE_PASSES = 4
DENSE_MARGIN = 1e-4


def _true_ratios(res, limit: float):
    """``res``'s peak ratios against ``limit`` (m/s^2), the case's, whatever limit its NLP had."""
    res["limit_factor"] = res.problem.transfer.max_accel / limit
    if res.get("peak_accel") is not None and math.isfinite(res.peak_accel):
        res["max_accel_ratio"] = res.peak_accel / limit
    if res.get("peak_accel_dense") is not None and math.isfinite(res.peak_accel_dense):
        res["max_accel_ratio_dense"] = res.peak_accel_dense / limit
    return res


def _solved(case: EarthMoonCase, prob, x0):
    """``prob`` solved from ``x0``, flown (:func:`_verified`) and its peaks against the case's limit."""
    return _true_ratios(_verified(prob.solve(x0), case.verify_tol_km), case.max_accel)


def _solve_phase(case: EarthMoonCase, outer: Outer, name: str, lg: Legs, options=None, start: int = 0,
                 dense: bool = False, windows_first: bool = False):
    """A phase's shape solved and flown (:func:`_verified`; and within the limit on the dense
    grid when ``dense``: :func:`_within_dense`) on :func:`shape_ladder`'s shapes from rung
    ``start`` for the spirals until one succeeds (the free intermediate arc flies exactly: its
    own shape only). The result keeps ``shape``, ``rung`` and ``shapes_tried``.

    A spiral that flies on none of them and whose far end feels the other primary's tide at
    ``WINDOW_TIDE`` x the limit or more (:func:`tide_ratio`) is then solved in windows
    (:func:`_solve_windows`, rung ``len(shape_ladder(...))``): no single series follows the
    swings the tide drives there. An escape under such a tide goes to its windows only (its
    quiet head is solved on the ladder's shapes there, :func:`_escape_head`), not to the ladder
    on the whole spiral: case 4's escape at 0.9 TE failed on every rung in 31 minutes and flew as
    a head and two windows in 4.5, and where its windows failed the ladder took 30 minutes more
    to fail too. ``windows_first``: a capture under such a tide too tries its
    windows before the ladder (the screen's regime, :func:`solve`: the spirals end near escape,
    and case 4's captures flew in windows only, at 0.8 and 0.95 TE, their ladders failing in
    5-6 minutes; case 3's at 0.9 TE flies on the ladder and not in windows, so the grid keeps
    the ladder first)."""
    shapes = [getattr(case, name)]
    spiral = name != "intermediate"
    if spiral or case.intermediate_steering == "tangential":
        shapes = shape_ladder(shapes[0])
    tidal = (spiral and case.spirals_in == "cr3bp" and start <= len(shapes)
             and tide_ratio(case, name, lg)[1] >= WINDOW_TIDE)
    windows = None
    if tidal and start == 0 and (name == "escape" or windows_first):
        # an escape under the Moon's tide: its quiet head on the ladder's shapes and the tidal
        # turns in windows (case 4 at 0.9 TE: the whole spiral fails on every rung, 31 min)
        windows = _solve_windows(case, outer, name, lg, options)
        windows["rung"], windows["shapes_tried"] = len(shapes), 1
        if windows.success:
            return windows
        if name == "escape":
            windows = copy.copy(windows)
            windows["message"] += _tide_note(case, name, lg, "in windows (the ladder's shapes on the whole spiral "
                                                             "are not tried under such a tide)")
            return windows
    first = None
    for k in range(start, len(shapes)):
        ps = shapes[k]
        prob, x0 = _phase(case, outer, name, ps, lg, options)
        res = _solved(case, prob, x0)
        res["shape"], res["rung"] = ps, k
        _log.debug("%s %s: %s", name, ps, res.message)
        if dense:
            res = _within_dense(case, outer, name, res, lg, options)
        if res.success:
            res["shapes_tried"] = k + 1 + (windows is not None)
            return res
        first = first or res
    if tidal and not (name == "escape" and start == 0):
        res = windows or _solve_windows(case, outer, name, lg, options)
        res["rung"], res["shapes_tried"] = len(shapes), len(shapes) - start + 1
        if res.success:
            return res
        first = copy.copy(first or res)
        first["message"] += _tide_note(case, name, lg, "on the ladder's shapes nor in windows")
        return first
    if first is None:
        return None
    first["shapes_tried"] = len(shapes)
    if spiral:
        first = copy.copy(first)
        first["message"] += _tide_note(case, name, lg, f"on any of the ladder's {len(shapes)} shapes")
    return first


def _tide_note(case: EarthMoonCase, name: str, lg: Legs, how: str) -> str:
    other, ratio = tide_ratio(case, name, lg)
    return (f"; the spiral does not fly {how}: the {other}'s tide at its far end is {ratio:.2f} x the limit over "
            f"{abs(_turns(name, lg)) / TWO_PI:.0f} turns (docs/conventions.md, \"Earth-Moon CR3BP\")")


#: The ladder's last rung for a spiral (:func:`_solve_windows`): the CR3BP flight cut into
#: windows of about ``WINDOW_TURNS`` turns, each a shape of ``WINDOW_SHAPE`` between the
#: flight's states; a window that fails is solved first at ``WINDOW_LOOSE`` x the limit and
#: then at the limit from there (docs/conventions.md, "Earth-Moon CR3BP": case 4's capture).
WINDOW_TURNS = 1.0
#: Windows after the ladder where the tide (:func:`tide_ratio`) is at least this: case 4's
#: capture (0.52) flies so and on no single shape; case 3's (0.16-0.28) flies on the ladder's
#: top rung (and did not in windows at 0.9 TE: windows come after the ladder).
WINDOW_TIDE = 0.25
WINDOW_SHAPE = PhaseShape(10, 10, points=60)
WINDOW_LOOSE = 100.0
#: The flight's samples per turn a window's first guess needs (its fit has some 30 coefficients):
#: a spiral flown with fewer (case 4's escape: 10 per turn) is flown again for its windows.
WINDOW_SAMPLES = 40


@dataclass
class WindowFlight:
    """The worst of a windowed spiral's flights (each window flown from its own start)."""

    position_error_km: float
    velocity_error_m_s: float
    window: int


class WindowedPhase(dict):
    """A spiral phase as consecutive windows (:func:`_solve_windows`): each a
    :class:`shaping.solvers.result.ShapingResult`; read as one phase (its time, delta-V and turns the
    windows' sums, its peaks and flight errors their worst) by the summary, the plots and the
    benchmark."""

    def __init__(self, windows: list, turns: float, n_windows: int, head_turns: float = 0.0) -> None:
        bad = next((w for w in windows if not w.success), None)
        worst = max(range(len(windows)), key=lambda k: windows[k]["verification"].position_error_km
                    if windows[k].get("verification") is not None else math.inf)
        v = windows[worst].get("verification")
        super().__init__(
            windows=windows, success=bad is None and len(windows) == n_windows, status=0 if bad is None else bad.status,
            message=((f"a head of {head_turns:.0f} turns and " if head_turns else "")
                     + (f"{n_windows - bool(head_turns)} windows of about {WINDOW_TURNS:g} turn fly within the limit"
                        if bad is None else f"piece {len(windows)} of {n_windows}: {bad.message}")),
            tof=sum(w.tof for w in windows), n_rev=_n_rev(turns), delta_v=sum(w.delta_v for w in windows),
            max_accel_ratio=_worst(w.get("max_accel_ratio") for w in windows),
            max_accel_ratio_dense=_worst(w.get("max_accel_ratio_dense") for w in windows),
            peak_accel=_worst(w.get("peak_accel") for w in windows),
            residual_max=_worst(w.get("residual_max") for w in windows),
            verification=None if v is None else WindowFlight(
                max(w["verification"].position_error_km for w in windows if w.get("verification") is not None),
                max(w["verification"].velocity_error_m_s for w in windows if w.get("verification") is not None),
                worst),
            problem=windows[0].problem, shape=WINDOW_SHAPE, limit_factor=1.0, head_turns=head_turns)

    def __getattr__(self, key):
        try:
            return self[key]
        except KeyError as exc:
            raise AttributeError(key) from exc

    def pieces(self) -> list:
        """The windows, in time order (what the plots draw)."""
        return self["windows"]


def _worst(values) -> float | None:
    """The largest of the values that are numbers (None when there is none: a window that
    failed before it had a peak)."""
    nums = [float(v) for v in values if v is not None and math.isfinite(v)]
    return max(nums) if nums else None


def _window_cuts(polar, turns_per_window: float) -> list[int]:
    """Sample indices that cut a flight into windows of about ``turns_per_window`` turns."""
    th = polar[4]
    turns = np.abs(th - th[0]) / TWO_PI
    k = max(1, int(math.ceil(turns[-1] / turns_per_window)))
    cuts = sorted({0, len(th) - 1, *(int(np.searchsorted(turns, j * turns[-1] / k)) for j in range(1, k))})
    return cuts


def _solve_windows(case: EarthMoonCase, outer: Outer, name: str, lg: Legs, options=None):
    """A spiral phase solved window by window (:data:`WINDOW_TURNS`), each within the limit on
    its dense grid; stops at the first window that fails. None without the CR3BP flights."""
    polar = _flown(name, lg)
    if polar is None:
        return None
    turns = abs(_turns(name, lg)) / TWO_PI
    if len(polar[0]) < WINDOW_SAMPLES * turns:  # too few samples for a window's fit: fly it again, denser
        lg = legs(case, outer, samples=int(math.ceil(WINDOW_SAMPLES * turns)) + 1)
        polar = _flown(name, lg)
    cuts = _window_cuts(polar, WINDOW_TURNS)
    out = []
    head = _escape_head(case, polar, cuts) if name == "escape" else 0
    # the escape's quiet turns as one piece, the windows after it; a window shorter when it does not fly
    for k in range(head, max(head - HEAD_BACKOFF, 2) - 1, -1) if head else ():
        res = _fly_head(case, outer, lg, options, cuts[k])
        if res is not None:
            out.append(res)
            cuts = cuts[k:]
            break
    for i, j in zip(cuts[:-1], cuts[1:], strict=True):
        prob, x0 = _phase(case, outer, name, WINDOW_SHAPE, lg, options, window=(i, j))
        res = _solved(case, prob, x0)
        if not res.success:  # IPOPT lost from the fit near a body: from the loose limit's solution
            loose, _ = _phase(case, outer, name, WINDOW_SHAPE, lg, options, case.max_accel * WINDOW_LOOSE, (i, j))
            first = _solved(case, loose, x0)
            if first.status in (0, 1, 2, 3):
                again = _solved(case, prob, first.x)
                res = again if again.success else res
        res["shape"], res["window"] = WINDOW_SHAPE, (i, j)
        res = _within_dense(case, outer, name, res, lg, options)
        out.append(res)
        if not res.success:
            break
    head_turns = abs(float(polar[4][cuts[0]] - polar[4][0])) / TWO_PI  # 0 without a head
    return WindowedPhase(out, _turns(name, lg), len(cuts) - 1 + (head_turns > 0), head_turns)


#: The escape's turns where the Moon's tide stays below this fraction of the limit are one piece
#: of its windowed flight (:func:`_escape_head`).
HEAD_TIDE = 0.05
#: A head that meets the limit at its nodes but not between them, and does not solve again from
#: its solution at the lowered limit, is solved from its fit at this fraction of the limit (case
#: 4's: 1.0020 x on the dense grid; from its solution at 0.9959 x IPOPT failed, from the fit at
#: 0.9959 x it missed by 3,614 km, from the fit at 0.99 x it flew, 0.991 x on the dense grid).
HEAD_LIMIT = 0.99
#: A head that flies on none of the ladder's shapes is tried again up to this many windows
#: shorter, one at a time (:func:`_solve_windows`): its last turn, at the ``HEAD_TIDE`` edge,
#: decides. Case 4 at the screen's second candidate: 705 windows flew on no shape (the closest
#: missed its end by 3,815 km); 704 and 703 met the limit at the nodes on the third (8/8 terms),
#: and in `solve` the head of 703 flew (its dense grid, or from its fit at ``HEAD_LIMIT``:
#: 0.9898 x, 9.4 km from its end).
HEAD_BACKOFF = 2


def _fly_head(case: EarthMoonCase, outer: Outer, lg: Legs, options, end: int):
    """The escape's head, its flight's samples up to ``end``, on the ladder's shapes, cheapest
    first: the first that flies within the limit on its dense grid (at the limit, or from the fit
    at ``HEAD_LIMIT`` x the limit when it meets the limit at its nodes only); None when none does."""
    for ps in shape_ladder(case.escape):
        prob, x0 = _phase(case, outer, "escape", ps, lg, options, window=(0, end))
        res = _solved(case, prob, x0)
        res["shape"], res["window"] = ps, (0, end)
        at_nodes = res.success
        res = _within_dense(case, outer, "escape", res, lg, options)
        if at_nodes and not res.success:  # over the limit between the nodes: from the fit, a lower limit
            tight, _ = _phase(case, outer, "escape", ps, lg, options, case.max_accel * HEAD_LIMIT, (0, end))
            again = _solved(case, tight, x0)
            again["shape"], again["window"] = ps, (0, end)
            res = _within_dense(case, outer, "escape", again, lg, options)
        if res.success:
            return res
    return None


def _escape_head(case: EarthMoonCase, polar, cuts: list[int]) -> int:
    """How many of the escape's windows (``cuts``) to merge into its head: those whose far
    end feels the Moon's tide below ``HEAD_TIDE`` x the limit (the Moon's pull at the
    sample's distance on the primaries' line less its pull at the Earth, as :func:`tide_ratio`).
    A window there is a turn near the Earth, where the thrust is some 1e-4 of gravity or less:
    a one-turn shape's error exceeds the limit (case 4's second window: 416 x), while the quiet
    spiral flies on the ladder's shapes. 0: no head (fewer than two windows quiet)."""
    tide = _tide(MU_MOON, np.asarray(polar[1], float)) / case.max_accel
    quiet = int(np.argmax(tide >= HEAD_TIDE)) if np.any(tide >= HEAD_TIDE) else len(tide) - 1
    k = int(np.searchsorted(cuts, quiet, side="right")) - 1  # the last cut within the quiet turns
    return k if k >= 2 else 0


def _turns(name: str, lg: Legs) -> float:
    return lg.turns_e if name == "escape" else lg.turns_c


def _flown(name: str, lg: Legs):
    """A spiral's CR3BP flight samples (None for two-body spirals)."""
    return lg.flown_e if name == "escape" else lg.flown_c


def tide_ratio(case: EarthMoonCase, name: str, lg: Legs) -> tuple[str, float]:
    """The other primary's tidal acceleration at a spiral's far end (the escape's end, the
    capture's start) over the case's limit: the difference of its pull at the far end's
    distance ``r`` on the primaries' line towards it and at the central body,
    ``mu_other / (d - r)^2 - mu_other / d^2`` (about ``2 mu_other r / d^3`` for ``r << d``,
    which understates it 5x for case 4's escape at 0.9 TE, r = 0.62 d);
    the perturbation a tangential spiral's shape must follow (the captures at 0.8 TE: case 3
    0.17, case 4 0.57). Infinite where the far end is as far as the other primary."""
    state, other, mu = (lg.escape[1], "Moon", MU_MOON) if name == "escape" else (lg.capture[0], "Earth", MU_EARTH)
    return other, float(_tide(mu, math.hypot(float(state[0]), float(state[1])) * EARTH_MOON.L)) / case.max_accel


def _tide(mu: float, r):
    """The pull (m/s^2) of a primary of ``mu`` at distance ``d - r`` on the primaries' line less
    its pull at ``d`` (``r`` in m from the other primary; infinite from ``d`` on)."""
    d = EARTH_MOON.L
    r = np.asarray(r, float)
    with np.errstate(divide="ignore"):
        return np.where(r < d, mu / np.maximum(d - r, 0.0) ** 2 - mu / d**2, np.inf)


def _within_dense(case: EarthMoonCase, outer: Outer, name: str, res, lg: Legs, options=None):
    """``res`` solved again from its own solution with the NLP's limit lowered by its excess
    on the dense grid until it meets the limit there (at most :data:`DENSE_PASSES` times); a
    phase that still exceeds it is unsuccessful and says so."""
    from ..solvers.status import within_limit

    if not res.success or within_limit(res.get("max_accel_ratio_dense")):
        return res
    for _ in range(DENSE_PASSES):
        ratio = res["max_accel_ratio_dense"]
        a_nlp = res.problem.transfer.max_accel / ratio**2 * (1.0 - DENSE_MARGIN)
        tight, _ = _phase(case, outer, name, res["shape"], lg, options, a_nlp, res.get("window"))
        new = _solved(case, tight, res.x)
        new["shape"], new["rung"], new["shapes_tried"] = res["shape"], res.get("rung", 0), res.get("shapes_tried", 1)
        new["window"] = res.get("window")
        _log.debug("%s %s at %.6g x the limit: %s", name, res["shape"], new["limit_factor"], new.message)
        if not new.success:
            res = _unsuccessful(res, f"the thrust exceeds the limit between the nodes ({ratio:.4f} x a_max on "
                                      f"the dense grid) and the phase does not solve with a lower limit "
                                      f"({new['limit_factor']:.4f} x: {new.message})")
            return res
        res = new
        if within_limit(res["max_accel_ratio_dense"]):
            return res
    return _unsuccessful(res, f"the thrust exceeds the limit between the nodes ({res['max_accel_ratio_dense']:.4f} "
                               f"x a_max on the dense grid after {DENSE_PASSES} passes with a lower limit)")


def _unsuccessful(res, message: str):
    """A copy of ``res`` marked unsuccessful (status 2, the limit not met) with ``message``."""
    out = copy.copy(res)
    out["success"], out["status"], out["message"] = False, 2, message
    return out


@dataclass
class EarthMoonResult:
    """The three phases' results (:class:`shaping.solvers.result.ShapingResult`, each flown in the
    CR3BP) and the outer level's point."""

    case: EarthMoonCase
    outer: Outer
    phases: dict
    time: float
    evaluations: int = 1
    message: str = ""
    flights: dict = field(default_factory=dict)
    """Per problem of :data:`PROBLEMS` solved, the phases made one continuous flight
    (:func:`continuous`)."""

    @property
    def phases_success(self) -> bool:
        return all(r.success for r in self.phases.values())

    @property
    def success(self) -> bool:
        """Every phase flies, and (when the continuous flights were solved) the free-steering
        one reaches the target orbit."""
        main = self.flights.get("free-steering")
        return self.phases_success and (main is None or main.success)

    @property
    def tof_days(self) -> float:
        return sum(r.tof for r in self.phases.values()) / DAY

    def summary(self) -> dict:
        rows = {}
        for name, r in self.phases.items():
            v = r.get("verification")
            rows[name] = {"success": bool(r.success), "status": int(r.status), "message": r.message,
                          "tof_days": r.tof / DAY, "n_rev": int(r.n_rev), "delta_v_km_s": r.delta_v / 1e3,
                          "max_accel_ratio": r.max_accel_ratio, "max_accel_ratio_dense": r.max_accel_ratio_dense,
                          "residual_max": float(r.get("residual_max", 0.0)),
                          "end_error_km": None if v is None else v.position_error_km,
                          "end_error_m_s": None if v is None else v.velocity_error_m_s,
                          "fourier_terms": [int(r.problem.shape.orders[0]), int(r.problem.shape.orders[1])],
                          "nodes": int(r.problem.shape.nodes.size), "shapes_tried": int(r.get("shapes_tried", 1)),
                          "windows": len(r["windows"]) if "windows" in r else None,
                          "limit_factor": float(r.get("limit_factor", 1.0))}
        flights = {}
        ref = self.case.reference.get("tof_days")
        for name, f in self.flights.items():
            row = f.summary()
            row["steering"] = PROBLEMS[name][0]
            row["spiral_bounds_te"] = list(PROBLEMS[name][1] or (min(GRID_FRACTIONS), 1.0))
            row["reference_tof_days"] = ref
            flights[name] = row
        return {"case": self.case.name, "success": self.success, "message": self.message,
                "phases_success": self.phases_success, "continuous": flights,
                "tof_days": self.tof_days, "T_e_days": self.outer.T_e / DAY, "T_c_days": self.outer.T_c / DAY,
                "theta_fe_deg": math.degrees(self.outer.theta_fe) % 360.0,
                "theta_fc_deg": math.degrees(self.outer.fc(self.case)) % 360.0, "time_s": self.time,
                "evaluations": self.evaluations, "phases": rows}


def _verified(res, tol_km: float):
    """``res`` with its CR3BP flight (:func:`shaping.solvers.verify.verify`; a least-squares phase
    already has it) and unsuccessful when the flight misses the phase's end (the next phase's
    start, or the lunar orbit) by more than ``tol_km``."""
    from ..solvers.verify import verify

    if res.get("verification") is None and res.status in (0, 1, 2, 3):
        res["verification"] = verify(res)
    v = res.get("verification")
    free = getattr(res.problem.dynamics, "steering", "") == "free"
    if free and res.status == 3 and v is not None and v.position_error_km <= tol_km:
        # the intermediate arc at the iteration limit within the limit and flying to its end:
        # a trajectory within every constraint, its delta-V not converged (the case's merit
        # is the time of flight; docs/conventions.md, "Earth-Moon CR3BP")
        res["success"] = True
        res["message"] += "; it flies within the limit: kept, its delta-V not converged"
    if v is not None and v.position_error_km > tol_km and res.success:
        res["success"], res["status"] = False, 7
        res["message"] = (f"the flight misses the phase's end by {v.position_error_km:.4g} km "
                          f"(tolerance {tol_km:.4g} km)")
    return res


def _angle_key(angle: float) -> float:
    """An angle as a cache key: wrapped to [-pi, pi) and rounded to 1e-12 rad, so that the same
    direction written as 195 deg or -165 deg is one key."""
    return round(_wrap(float(angle)), 12)


def _phase_keys(outer: Outer, case: EarthMoonCase) -> dict:
    """The cache keys of the phases' results (the capture depends on T_c and theta_f,c, the
    escape on T_e and theta_f,e; the intermediate on all of them and T_m); the angles as
    :func:`_angle_key`, an unset theta_f,c as the case's."""
    fe, fc = _angle_key(outer.theta_fe), _angle_key(outer.fc(case))
    return {"escape": ("escape", outer.T_e, fe), "capture": ("capture", outer.T_c, fc),
            "intermediate": ("intermediate", outer.T_e, fe, outer.T_m, outer.T_c, fc)}


#: The order in which :func:`_ruled_out` solves a point's phases: cheapest first.
RULE_OUT_ORDER = ("intermediate", "capture", "escape")
#: An intermediate arc that IPOPT leaves within ``ARC_NEAR`` x the limit (status 2) is solved
#: again from that point at ``ARC_LIMIT`` x the limit (:func:`_ruled_out`): case 4's arc at the
#: screen's second candidate ended at 1.00034 x, the same point to four digits in theta_f,e
#: having met the limit (1.00000002) elsewhere; from its point at the limit lowered by its
#: excess (0.99932 x) IPOPT ended at 0.99922 x, status 2 again; at 0.99 x it met that limit
#: (status 3, kept as the arcs at the iteration limit are).
ARC_NEAR = 1.01
ARC_LIMIT = 0.99


def _near_miss(case: EarthMoonCase, outer: Outer, res, lg: Legs, options=None):
    """The free arc ``res`` solved again from its own point at ``ARC_LIMIT`` x the limit when
    IPOPT left it infeasible within ``ARC_NEAR`` x the limit; ``res`` itself otherwise, or when
    that solve does not fly either."""
    ratio = res.get("max_accel_ratio")
    if res.success or res.status != 2 or ratio is None or not 1.0 < ratio <= ARC_NEAR or res.get("x") is None:
        return res
    tight, _ = _phase(case, outer, "intermediate", case.intermediate, lg, options, case.max_accel * ARC_LIMIT)
    again = _solved(case, tight, res.x)
    if not again.success:
        return res
    again["shape"], again["rung"], again["shapes_tried"] = case.intermediate, 0, 1
    again["message"] += f" (solved again at {again['limit_factor']:.4f} x the limit after ending at {ratio:.4f} x)"
    return again


def _ruled_out(case: EarthMoonCase, outer: Outer, options, cache: dict) -> tuple[str | None, Legs | None]:
    """The first phase of ``outer`` that does not fly, solved one at a time, cheapest first
    (the intermediate arc: its legs and its NLP, some 30-60 s on case 4, and again from a near
    miss, :func:`_near_miss`; then the capture and the escape, minutes each; the screen's
    regime: spirals' windows first), each kept in ``cache`` for the point's full solve; None
    when all three fly. Also the point's :func:`legs` when they were computed (None when every
    phase came from the cache), so that its full solve does not fly them again."""
    keys, lg = _phase_keys(outer, case), None
    for name in RULE_OUT_ORDER:
        if keys[name] not in cache:
            lg = lg or legs(case, outer)
            res = _solve_phase(case, outer, name, lg, options, windows_first=True)
            cache[keys[name]] = _near_miss(case, outer, res, lg, options) if name == "intermediate" else res
        if not cache[keys[name]].success:
            return name, lg
    return None, lg


def _point(case: EarthMoonCase, outer: Outer, phases: dict, t0: float) -> EarthMoonResult:
    failed = [k for k in PHASES if not phases[k].success]
    msg = "every phase flies within the limit" if not failed else "; ".join(
        f"{k}: {phases[k].message}" for k in failed)
    return EarthMoonResult(case, outer, {k: phases[k] for k in PHASES}, time.perf_counter() - t0, message=msg)


def solve_inner(case: EarthMoonCase, outer: Outer, options=None, cache: dict | None = None,
                dense: bool = True, windows_first: bool = False, lg: Legs | None = None) -> EarthMoonResult:
    """The inner level (section 5.6.3): each phase's Fourier coefficients for the outer point,
    each flown in the CR3BP, and (``dense``) within the limit on the dense grid
    (:func:`_within_dense`; the outer level's search leaves that to its best points).
    ``cache`` keeps the phases between calls that share their times; ``windows_first``: as
    :func:`_solve_phase`; ``lg`` the point's :func:`legs` when the caller has them."""
    t0 = time.perf_counter()
    lg = lg or legs(case, outer)
    keys = _phase_keys(outer, case)
    res = {}
    for name in ("capture", "escape", "intermediate"):
        key = keys[name]
        if cache is not None and key is not None and key in cache:
            res[name] = cache[key]
            continue
        res[name] = _solve_phase(case, outer, name, lg, options, windows_first=windows_first)
        if cache is not None and key is not None:
            cache[key] = res[name]
    r = _point(case, outer, res, t0)
    return densify(r, options, cache, lg) if dense else r


def densify(point: EarthMoonResult, options=None, cache: dict | None = None, lg: Legs | None = None) -> EarthMoonResult:
    """``point`` with each phase within the limit on the dense grid (:func:`_within_dense`),
    the cache's entries replaced; ``lg`` the point's :func:`legs` when the caller has them."""
    t0 = time.perf_counter() - point.time
    keys = _phase_keys(point.outer, point.case)
    lg = lg or legs(point.case, point.outer)
    phases = {}
    for name in PHASES:
        key = keys[name]
        if cache is not None and key is not None and key in cache and cache[key] is not point.phases[name]:
            phases[name] = cache[key]  # densified already (another point shares the phase)
        else:
            res = _within_dense(point.case, point.outer, name, point.phases[name], lg, options)
            if not res.success and point.phases[name].success:  # the next richer shapes, the dense grid required
                more = _solve_phase(point.case, point.outer, name, lg, options,
                                    start=point.phases[name].get("rung", 0) + 1, dense=True)
                res = more if more is not None and more.success else res
            phases[name] = res
        if cache is not None and key is not None:
            cache[key] = phases[name]
    return _point(point.case, point.outer, phases, t0)


#: The outer level's grid (``method="grid"``): the escape's final polar angle (deg; the range
#: of section 5.6.2) and the spirals' times as fractions of their escape times: eq. (5.26)'s
#: lower bound 0.8 first (the shortest spirals it allows: the merit is the total time), 0.9 when
#: nothing flies there, below the range only when nothing flies in it (the dissertation's own
#: case 2 has T_e at 0.71 of this TE).
GRID_THETA_FE = tuple(range(180, 361, 30))
GRID_FRACTIONS = (0.8, 0.9, 0.7, 0.6)
#: The intermediate arc's times (days) the grid tries, shortest first, within the case's range.
GRID_TM_DAYS = (3.0, 4.0, 5.0, 7.0, 10.0)


#: The local descent after the grid (``polish``): from the best feasible point, each time in
#: turn (T_m, then the escape's and the capture's fraction of their escape times) is shortened
#: by its step; the shorter point is tried at the current angles, then with theta_f,c moved by
#: +-90 deg and theta_f,e by +-30 deg (``POLISH_ANGLES``: offsets in deg), and the first
#: feasible one is kept; a time none of them flies has its step halved, down to its last step.
#: It spends as many outer points as the global stage did (at least ``POLISH_MIN``, at most
#: ``solve``'s ``polish``, default ``POLISH_TRIALS``): each costs a few seconds (an
#: intermediate arc the limit rules out takes 3-8 s to say so), and the descent should cost
#: about what the search did. Times stay within ``case.tm_days`` and ``min(GRID_FRACTIONS)``..1
#: of the escape times.
POLISH_STEPS = (("T_m", 1.0 * DAY, 0.25 * DAY), ("f_e", 0.1, 0.025), ("f_c", 0.1, 0.025))
POLISH_ANGLES = ((0.0, 0.0), (0.0, 90.0), (0.0, -90.0), (30.0, 0.0), (-30.0, 0.0))
POLISH_TRIALS = 30
POLISH_MIN = 4


def _polish(case: EarthMoonCase, best: EarthMoonResult, run, te: float, tc: float, trials: int) -> EarthMoonResult:
    """Compass descent on the total time from the feasible point ``best`` (``POLISH_STEPS``);
    ``run`` solves one outer point (and records it; None: ruled out without a full solve).
    Returns the shortest feasible point met."""
    o = best.outer
    x = {"T_m": best.phases["intermediate"].tof, "f_e": o.T_e / te, "f_c": o.T_c / tc}
    low = {"T_m": case.tm_days[0] * DAY, "f_e": min(GRID_FRACTIONS), "f_c": min(GRID_FRACTIONS)}
    step = {k: s0 for k, s0, _ in POLISH_STEPS}
    last = {k: m for k, _, m in POLISH_STEPS}
    angles = (o.theta_fe, o.fc(case))
    used = 0
    while used < trials and any(step[k] >= last[k] * (1 - 1e-9) for k in step):
        for k in step:
            if step[k] < last[k] * (1 - 1e-9) or used >= trials:
                continue
            v = max(x[k] - step[k], low[k])
            if v >= x[k] * (1 - 1e-12):  # at its bound already
                step[k] = 0.0
                continue
            trial = {**x, k: v}
            for d_fe, d_fc in POLISH_ANGLES:
                if used >= trials:
                    break
                th = (_wrap(angles[0] + math.radians(d_fe)), _wrap(angles[1] + math.radians(d_fc)))
                r = run(Outer(trial["f_e"] * te, trial["f_c"] * tc, th[0], trial["T_m"], th[1]))
                used += 1
                if r is not None and r.success and r.tof_days < best.tof_days:
                    best, x, angles = r, trial, th
                    break
            else:
                step[k] *= 0.5
    return best


def _coast_stm(model, state, times):
    """A coasting arc of ``model`` (planar, canonical rotating Cartesian ``x, y, vx, vy`` about
    its primary) from ``state`` with its state-transition matrix, at ``times`` (canonical,
    increasing from 0): ``(X, Phi)`` of shapes ``(n, 4)`` and ``(n, 4, 4)``, or None where the
    flight fails (it meets a primary)."""
    from scipy.integrate import solve_ivp

    u = model.units
    A = np.zeros((4, 4))
    A[0, 2] = A[1, 3] = 1.0
    A[2, 3], A[3, 2] = 2.0, -2.0  # Coriolis (the model's clockwise rotating frame)

    def rhs(t, z):
        _, acc = model.rhs((z[0] * u.L, z[1] * u.L, 0.0), (z[2] * u.V, z[3] * u.V, 0.0), (0.0, 0.0, 0.0))
        A[2:, :2] = model.gravity_jacobian(z[0], z[1])
        return np.concatenate([[z[2], z[3], acc[0] / u.A, acc[1] / u.A], (A @ z[4:].reshape(4, 4)).ravel()])

    sol = solve_ivp(rhs, (0.0, float(times[-1])), np.concatenate([np.asarray(state, float), np.eye(4).ravel()]),
                    t_eval=times, method="DOP853", rtol=1e-9, atol=1e-11)
    if sol.status != 0 or sol.y.shape[1] != len(times):
        return None
    return sol.y[:4].T, sol.y[4:].T.reshape(-1, 4, 4)


#: Samples per canonical time unit of :func:`arc_need`'s Gramian quadrature.
NEED_SAMPLES = 100


def arc_need(start, targets, times, limit: float, model=CR3BP_EARTH_FREE) -> np.ndarray:
    """The thrust an intermediate arc needs, linearised: for each of ``times`` (canonical) and
    each row of ``targets`` (planar canonical states ``x, y, vx, vy``, Earth-centred), the
    peak of the minimum-energy steering that takes the coasting arc from ``start`` there, over
    ``limit`` (canonical acceleration). Shape ``(len(times), len(targets))``; inf where the
    coast fails.

    The steering ``u(t) = B^T Phi(T, t)^T W^-1 d`` with ``d`` the target less the coast's state
    at ``T`` and ``W`` the controllability Gramian (trapezoidal rule on ``NEED_SAMPLES``
    samples per time unit). It ranks the outer points by how nearly the escape's end and the
    capture's start lie on one natural arc (:func:`screen`); it is a linearisation, not a
    bound: at the top of case 4's ranking the full solve's arcs needed 0.6-1.0 of it (2.23 ->
    1.33, 2.89 -> 2.18, 7.6 -> 7.8; docs/conventions.md, "Earth-Moon CR3BP"), and where the
    thrust bends the arc far from its coast (case 1) it is far off."""
    times = np.asarray(times, float)
    targets = np.atleast_2d(np.asarray(targets, float))
    grid = np.union1d(np.linspace(0.0, times.max(), max(2, int(NEED_SAMPLES * times.max()) + 1)), times)
    out = np.full((times.size, targets.shape[0]), np.inf)
    flight = _coast_stm(model, start, grid)
    if flight is None:
        return out
    X, Phi = flight
    inv = np.linalg.inv(Phi)
    for i, T in enumerate(times):
        k = int(np.searchsorted(grid, T))
        M = np.einsum("ij,kjl->kil", Phi[k], inv[:k + 1])[:, :, 2:]  # Phi(T, t) B at the samples
        h = np.diff(grid[:k + 1])
        w = np.zeros(k + 1)
        w[:-1] += h / 2
        w[1:] += h / 2
        W = np.einsum("k,kij,klj->il", w, M, M)
        lam = np.linalg.solve(W, (targets - X[k]).T)
        u = np.einsum("kij,in->knj", M, lam)
        out[i] = np.max(np.hypot(u[..., 0], u[..., 1]), axis=0) / limit
    return out


#: The phasing screen (:func:`screen`): start angles of the escape and final angles of the
#: capture (each every 360 / ``SCREEN_ANGLES`` deg), the spirals' fractions of their escape
#: times, and the linearised need (:func:`arc_need`) a candidate may have.
SCREEN_ANGLES = 24
SCREEN_FRACTIONS = (0.86, 0.88, 0.9, 0.92, 0.95, 1.0)
SCREEN_NEED = 1.5
#: The candidates the outer level solves in full, best need first (``method="screen"``), and
#: the candidates whose intermediate arc it solves first to choose them (the arc decides there:
#: it costs some 30-60 s on case 4, a spiral 5-30 minutes).
SCREEN_TRIES = 6
SCREEN_ARCS = 24


def _planar(polar, i: int, shift: float = 0.0) -> np.ndarray:
    """Sample ``i`` of a flight's polar samples (SI) as a planar canonical state ``x, y, vx, vy``
    (``shift``: added to x, the Moon-centred state moved to the Earth-centred frame)."""
    _, r, rd, _, th, thd, _ = polar
    x = _polar_to_cartesian(r[i], th[i], rd[i], thd[i], EARTH_MOON)[[0, 1, 3, 4]]
    x[0] += shift
    return x


def screen(case: EarthMoonCase, angles: int = SCREEN_ANGLES, fractions=SCREEN_FRACTIONS, tm_days=None,
           need: float = SCREEN_NEED) -> list[tuple[float, Outer]]:
    """Outer points whose escape end and capture start lie nearly on one natural arc: the
    escape flown in the CR3BP from ``angles`` start angles and the capture backwards from
    ``angles`` final angles (each once, to its longest fraction: the thrust does not depend on
    the phase's time), their states at ``fractions`` of the escape times paired, and each pair
    and intermediate time (``GRID_TM_DAYS`` within ``case.tm_days``, or ``tm_days``) ranked by
    :func:`arc_need`. Returns ``(need, Outer)`` with a need of at most ``need``, smallest first;
    theta_f,e is the flight's own end angle (the inner level's secant finds its start again).

    At a low limit the spirals must end near escape (the arc cannot make up their energy,
    :func:`jacobi_time`) and the outer level's question becomes one of phasing: the
    dissertation's case 4 spends 0.998 and 1.06 of its escape times in the spirals, and the
    30-deg grid with theta_f,c fixed found no arc within 23 x the limit there."""
    if isinstance(angles, bool) or not isinstance(angles, int) or angles < 1:
        raise ValueError(f"angles: expected a number of angles >= 1, got {angles!r}")
    fr = sorted({float(f) for f in fractions})
    if not fr or not all(0.0 < f <= 1.0 for f in fr):
        raise ValueError(f"fractions: expected fractions of the escape times in (0, 1], got {fractions!r}")
    lo_m, hi_m = case.tm_days
    days = [t for t in (tm_days or GRID_TM_DAYS) if lo_m <= t <= hi_m] or [lo_m]
    te, tc = case.escape_times()
    acc = case.margin * case.max_accel
    n = max(2000, int(SAMPLES_PER_REV * sum(case.n_rev_max())))
    _, magnitude = _escape_thrust(case.r_initial, acc)
    escapes = []  # (fraction, start angle, end angle, state)
    for k in range(angles):
        th0 = TWO_PI * k / angles
        try:
            _, polar = _flown_spiral(CR3BP_EARTH, circular_orbit_state(case.r_initial, th0, "earth"),
                                     (0.0, fr[-1] * te), magnitude, 1.0, n, times=[f * te for f in fr])
        except ValueError:  # the flight meets the Moon (or its velocity vanishes): no candidates from it
            continue
        escapes += [(f, th0, float(polar[4][i]), _planar(polar, i)) for i, f in enumerate(fr) if i < len(polar[0])]
    captures = []  # (fraction, theta_fc, state)
    for k in range(angles):
        thc = TWO_PI * k / angles
        try:
            _, _, polar = _capture_flight(case.r_final, acc, fr[-1] * tc, thc, bool(case.prograde), n)
        except ValueError:
            continue
        # the capture at fraction f starts (1 - f / f_max) of the longest one's time into its flight
        idx = [int(round((1.0 - f / fr[-1]) * (len(polar[0]) - 1))) for f in fr]
        captures += [(f, thc, _planar(polar, i, shift=1.0)) for f, i in zip(fr, idx, strict=True)]
    if not escapes or not captures:
        return []
    targets = np.array([c[2] for c in captures])
    limit = case.max_accel / EARTH_MOON.A
    times = np.array(days) * DAY / EARTH_MOON.TIME
    found = []
    for f_e, _, th_end, x_e in escapes:
        needs = arc_need(x_e, targets, times, limit)
        for i, j in zip(*np.nonzero(needs <= need), strict=True):
            f_c, thc, _ = captures[j]
            found.append((float(needs[i, j]), Outer(f_e * te, f_c * tc, _wrap(th_end), days[i] * DAY, thc)))
    found.sort(key=lambda c: (c[0], c[1].T_e + c[1].T_c + c[1].T_m))
    return found


def jacobi_time(case: EarthMoonCase, fraction: float, theta_fe: float = math.pi) -> float:
    """The intermediate arc's time (s) that the change of the Jacobi constant between the
    escape's end and the capture's start takes at the limit, the spirals at ``fraction`` of
    their escape times: ``|C_c - C_e| / (2 a_max v)`` with ``v`` the mean of the two states'
    rotating-frame speeds (the thrust changes C at ``-2 v . a``). An estimate of the
    shortest arc, not a bound; the outer level's test of whether the grid's spirals end near
    enough to escape (:func:`solve`)."""
    from ..models.cr3bp import jacobi

    te, tc = case.escape_times()
    lg = legs(case, Outer(fraction * te, fraction * tc, theta_fe))
    (xe, xm) = lg.intermediate
    c_e, c_c = jacobi(xe, "earth"), jacobi(xm, "earth")
    v = 0.5 * (math.hypot(xe[3], xe[4]) + math.hypot(xm[3], xm[4]))
    return abs(float(c_c - c_e)) / (2.0 * case.max_accel / EARTH_MOON.A * v) * EARTH_MOON.TIME


def _describe(case: EarthMoonCase, outer: Outer) -> str:
    """An outer point in words (the progress lines)."""
    te, tc = case.escape_times()
    tm = "free" if outer.T_m is None else f"{outer.T_m / DAY:g} d"
    return (f"T_e {outer.T_e / te:.3g} TE, T_c {outer.T_c / tc:.3g} TE, theta_f,e {math.degrees(outer.theta_fe):.1f}, "
            f"theta_f,c {math.degrees(outer.fc(case)):.1f} deg, T_m {tm}")


def _merit(r: EarthMoonResult) -> float:
    """Total time of flight (days) of a feasible point; infeasible ones rank after every
    feasible one by how many phases fail."""
    return r.tof_days if r.success else 1e3 * (1 + sum(not p.success for p in r.phases.values()))


def solve(case: EarthMoonCase, method: str = "grid", seed: int = 0, options=None, maxiter: int = 10,
          popsize: int = 4, polish: int = POLISH_TRIALS, progress=None,
          flights: tuple[str, ...] = ("free-steering",)) -> EarthMoonResult:
    """The outer level: choose T_e, T_m, T_c and theta_f,e (and theta_f,c for ``"de"``) for the shortest
    total time of flight with every phase feasible.

    ``"grid"`` (default): a deterministic multistart: the spirals at ``GRID_FRACTIONS`` of their
    escape times (the next fraction only when no point of the previous one flies), theta_f,e on
    ``GRID_THETA_FE`` and for each the intermediate's time on ``GRID_TM_DAYS`` (within
    ``case.tm_days``), shortest first, up to the first that flies (the spirals' phases are
    solved once per angle and time, not per T_m). ``"de"``: scipy's differential evolution over
    (T_e / TE_e, T_c / TE_c, theta_f,e, T_m, theta_f,c) within eq. (5.26)'s bounds and section
    5.6.2's angles (population ``popsize`` x 5, ``maxiter`` generations, ``seed``), the dissertation's
    genetic algorithm with exact-derivative inner solves; theta_f,c stays the case's on the
    grid and is a fifth variable (0-360 deg) of the evolution.

    ``"screen"``: the outer points of :func:`screen` (the spirals near escape, phased so the arc
    between them is nearly natural), best first, each ruled out at its first phase that does not
    fly (:func:`_ruled_out`: the arc, the capture, the escape, the spirals' windows first; the
    descent's points too), up to ``SCREEN_ARCS`` candidates, ``SCREEN_TRIES`` points whose
    phases all fly, or the first feasible one. ``"grid"`` turns to it by itself where the arc
    cannot make up the spirals' energy at the grid's first fraction (:func:`jacobi_time` longer
    than ``case.tm_days``' upper end: case 4 at 16.6 d, cases 1-3 at 0.18-6.8 d); the screen
    falls back to the grid if no pair passes.

    Each is followed by the local descent :func:`_polish` from its best feasible point (as
    many outer points as the search used, at least ``POLISH_MIN`` and at most ``polish``; 0:
    none).

    ``progress``: called with one line of text per stage and per outer point solved (the
    command prints them on stderr: case 4 takes about an hour).

    ``flights``: the problems of :data:`PROBLEMS` whose continuous flight (:func:`continuous`)
    follows from the best point when its phases fly (none: the phases alone)."""
    if method not in ("grid", "de", "screen"):
        raise ValueError(f"method: expected 'grid', 'de' or 'screen', got {method!r}")
    if isinstance(polish, bool) or not isinstance(polish, int) or polish < 0:
        raise ValueError(f"polish: expected a number of outer points >= 0, got {polish!r}")
    if progress is not None and not callable(progress):
        raise ValueError(f"progress: expected a callable taking one line of text or None, got {progress!r}")
    unknown = [f for f in flights if f not in PROBLEMS]
    if unknown:
        raise ValueError(f"flights: unknown problem {unknown[0]!r}; choose from {', '.join(PROBLEMS)}")
    t0 = time.perf_counter()
    te, tc = case.escape_times()
    cache: dict = {}
    evaluated: list[EarthMoonResult] = []

    def say(text: str) -> None:
        if progress is not None:
            progress(f"[{time.perf_counter() - t0:7.1f} s] {text}")

    arc_first = False  # the screen's regime: one phase at a time, the arc first (:func:`_ruled_out`)
    rejected = []

    def run(outer: Outer) -> EarthMoonResult | None:
        t1 = time.perf_counter()
        failed, lg = _ruled_out(case, outer, options, cache) if arc_first else (None, None)
        if failed is not None:
            rejected.append(outer)
            later = RULE_OUT_ORDER[RULE_OUT_ORDER.index(failed) + 1:]
            skipped = " and ".join(n for n in later if _phase_keys(outer, case)[n] not in cache)
            say(f"outer point ({_describe(case, outer)}): its {failed} does not fly"
                + (f"; {skipped} not solved" if skipped else "") + f" ({time.perf_counter() - t1:.0f} s)")
            return None
        try:
            r = solve_inner(case, outer, options, cache, dense=False, windows_first=arc_first, lg=lg)
        except ValueError as exc:  # an outer point whose phases cannot be set up
            raise ValueError(f"outer point {outer}: {exc}") from exc
        evaluated.append(r)
        say(f"outer point {len(evaluated)} ({_describe(case, outer)}): "
            + (f"feasible, {r.tof_days:.3f} d" if r.success else
               "infeasible in " + ", ".join(k for k in PHASES if not r.phases[k].success))
            + f" ({time.perf_counter() - t1:.0f} s)")
        return r

    if method == "grid" and jacobi_time(case, GRID_FRACTIONS[0]) > case.tm_days[1] * DAY:
        method = "screen"  # the grid's spirals end too deep in their wells for any arc of the range
    if method == "screen":
        say(f"screen: the spirals from {SCREEN_ANGLES} angles each, paired by arc_need")
        found = screen(case)
        say(f"screen: {len(found)} candidates within {SCREEN_NEED:g}"
            + (f", the best need {found[0][0]:.2f}" if found else "")
            + f"; up to {SCREEN_ARCS} arcs, up to {SCREEN_TRIES} points in full")
        arc_first = True
        for _, outer in found[:SCREEN_ARCS]:
            r = run(outer)
            if (r is not None and r.success) or len(evaluated) >= SCREEN_TRIES:
                break
        arc_first = bool(found)  # the descent too (case 4: a spiral costs minutes, its arc seconds)
        if found and not evaluated:  # no candidate's arc flies: the best one in full, to say why
            arc_first = False
            run(found[0][1])
            arc_first = True
        if not evaluated:  # no pair within SCREEN_NEED: the grid as usual
            method = "grid"
    if method == "grid":
        lo_m, hi_m = case.tm_days
        times = [t for t in GRID_TM_DAYS if lo_m <= t <= hi_m] or [lo_m]
        for f in GRID_FRACTIONS:
            if any(r.success for r in evaluated):
                break
            for th in GRID_THETA_FE:
                for tm in times:
                    r = run(Outer(f * te, f * tc, math.radians(th), tm * DAY))
                    if r.success or not (r.phases["escape"].success and r.phases["capture"].success):
                        break
                if r.success and tm == times[0]:  # no angle of this fraction is shorter: the descent goes on
                    break
    elif method == "de":
        from scipy.optimize import differential_evolution

        lo_m, hi_m = case.tm_days

        def merit(v):
            return _merit(run(Outer(v[0] * te, v[1] * tc, math.radians(v[2]), v[3] * DAY, math.radians(v[4]))))

        differential_evolution(merit, [(0.8, 1.0), (0.8, 1.0), (180.0, 360.0), (lo_m, hi_m), (0.0, 360.0)],
                               seed=seed, maxiter=maxiter, popsize=popsize, polish=False, tol=0.0, atol=0.0)
    start = min(evaluated, key=_merit)
    if polish and start.success:
        say(f"descent from {start.tof_days:.3f} d")
        _polish(case, start, run, te, tc, min(polish, max(POLISH_MIN, len(evaluated) + len(rejected))))
    # the best points within the limit between their nodes too: the first that stays feasible
    ranked = sorted(evaluated, key=_merit)
    say("the best points on the dense grid")
    best, dropped = None, 0
    for r in ranked:
        if not r.success:
            break
        d = densify(r, options, cache)
        if d.success:
            best = d
            break
        dropped += 1
    if best is None:
        best = ranked[0] if not ranked[0].success else densify(ranked[0], options, cache)
    best.time = time.perf_counter() - t0
    best.evaluations = len(evaluated)
    feasible = sum(r.success for r in evaluated) - dropped
    note = f" ({dropped} more met the limit at the nodes only)" if dropped else ""
    if rejected:
        note += f" ({len(rejected)} more ruled out phase by phase before a full solve)"
    best.message = (f"{method}: {feasible} of {len(evaluated)} outer points feasible{note}; "
                    f"best: {best.message}")
    if best.phases_success and flights:
        guess = flight_guess(best)
        if len(guess.controls) > FLIGHT_MAX_INTERVALS:  # cases 3-4: tens of thousands of intervals
            best.message += (f"; no continuous flight: its mesh would have {len(guess.controls)} intervals (at most "
                             f"{FLIGHT_MAX_INTERVALS})")
            say(best.message)
            flights = ()
        for name in flights:
            say(f"the phases as one continuous flight: {name} ({PROBLEMS[name][0]} thrust)")
            best.flights[name] = continuous(best, name, progress=say)
            say(f"{name}: {best.flights[name].message}")
        best.time = time.perf_counter() - t0
    return best


# ---------------------------------------------------------------------------- scenarios


def _case_dir():
    from importlib import resources

    return resources.files("shaping") / "scenarios" / "earth-moon"


def builtin_cases() -> list[str]:
    """The built-in Earth-Moon scenarios (Table 5.6: ``earth-moon-1`` .. ``earth-moon-4``)."""
    return sorted(p.name[:-5] for p in _case_dir().iterdir() if p.name.endswith(".toml"))


def is_case(name_or_path: str) -> bool:
    """Whether ``name_or_path`` is a built-in Earth-Moon scenario or a file with an
    ``[earth_moon]`` table."""
    from pathlib import Path

    text = str(name_or_path)
    if text in builtin_cases():
        return True
    path = Path(text)
    if path.is_file() and path.suffix == ".toml":
        import tomllib

        try:
            return "earth_moon" in tomllib.loads(path.read_text(encoding="utf-8"))
        except (tomllib.TOMLDecodeError, UnicodeDecodeError, OSError):
            return False
    return False


_CASE_KEYS = {"h_initial_km", "h_final_km", "max_accel_m_s2", "prograde", "escape", "intermediate", "capture",
              "theta_fc_deg", "margin", "tm_days", "intermediate_steering", "spirals_in", "verify_tol_km"}
_PHASE_KEYS = {"n_r", "n_theta", "ppr", "points"}
_CASE_TOP_KEYS = {"description", "expected_time_s", "earth_moon", "reference"}


def load_case(name_or_path: str) -> EarthMoonCase:
    """An Earth-Moon scenario by built-in name or TOML path (``[earth_moon]`` and an optional
    ``[reference]`` table); a bad key or value is named (``earth_moon.escape.n_r: ...``)."""
    import tomllib
    from pathlib import Path

    from ..config import ConfigError, expected_time, read_toml, reject_unknown, subtable

    text = str(name_or_path)
    if text in builtin_cases():
        raw = (_case_dir() / f"{text}.toml").read_text(encoding="utf-8")
        data, name = tomllib.loads(raw), text
    else:
        path = Path(text)
        if not path.is_file():
            raise ConfigError(f"scenario: no such file {text!r}")
        data, name = read_toml(path), path.stem
    reject_unknown(data, _CASE_TOP_KEYS, "")
    table = subtable(data, "earth_moon", _CASE_KEYS, required=True)
    for key in ("h_initial_km", "h_final_km", "max_accel_m_s2"):
        if key not in table:
            raise ConfigError(f"earth_moon.{key}: required")
    kwargs = {"name": name, "h_initial_km": table["h_initial_km"], "h_final_km": table["h_final_km"],
              "max_accel": table["max_accel_m_s2"], "reference": dict(data.get("reference", {})),
              "description": str(data.get("description", "")),
              "expected_time_s": expected_time(data)}
    for key in ("prograde", "theta_fc_deg", "margin", "intermediate_steering", "spirals_in", "verify_tol_km"):
        if key in table:
            kwargs[key] = table[key]
    if "tm_days" in table:
        tm = table["tm_days"]
        if not (isinstance(tm, list) and len(tm) == 2):
            raise ConfigError(f"earth_moon.tm_days: expected [min, max] days, got {tm!r}")
        kwargs["tm_days"] = tuple(tm)
    for phase in PHASES:
        if phase not in table:
            continue
        spec = table[phase]
        if not isinstance(spec, dict):
            raise ConfigError(f"earth_moon.{phase}: expected a table {{ n_r, n_theta, ppr | points }}")
        reject_unknown(spec, _PHASE_KEYS, f"earth_moon.{phase}")
        try:
            kwargs[phase] = PhaseShape(**spec)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"earth_moon.{phase}.{exc}") from None
    try:
        return EarthMoonCase(**kwargs)
    except ValueError as exc:
        key = str(exc).split(":")[0]
        raise ConfigError(f"earth_moon.{key.replace('max_accel', 'max_accel_m_s2')}{str(exc)[len(key):]}") from None


# ---------------------------------------------------------------------------- one continuous flight

#: Intervals of the continuous flight per turn about the nearer primary (and the fewest per phase).
FLIGHT_PER_TURN = 40
FLIGHT_MIN_INTERVALS = 30
#: The largest mesh the continuous flight is tried on (case 1: 652 intervals, 74-107 s; case 2:
#: 289, 418 s; cases 3-4, whose spirals turn hundreds of times, would need 10,000-30,000).
FLIGHT_MAX_INTERVALS = 5000
#: The two problems of a case: Taheri's (tangential thrust in every phase, eq. (5.26)'s spiral
#: times) and the free-steering variant (the outer search's spiral fractions).
PROBLEMS = {"dissertation": ("tangential", (0.8, 1.0)), "free-steering": ("free", None)}


def _pieces(res) -> list:
    return res.pieces() if hasattr(res, "pieces") else [res]


def flight_guess(point: EarthMoonResult, problem: str = "free-steering",
                 per_turn: int = FLIGHT_PER_TURN) -> FlightGuess:
    """The phases of ``point`` as the start of :func:`shaping.solvers.cr3bp_flight.solve`: each phase
    (each window) flown from its own start, sampled on intervals of at most 1 / ``per_turn`` of a
    turn about either primary (at least ``FLIGHT_MIN_INTERVALS`` per phase), states in the
    Earth-centred rotating frame, the flown thrust at each interval's midpoint; the phases'
    duration bounds those of ``problem`` (:data:`PROBLEMS`)."""
    from ..solvers.verify import fly

    if problem not in PROBLEMS:
        raise ValueError(f"problem: expected one of {', '.join(PROBLEMS)}, got {problem!r}")
    u = EARTH_MOON
    case = point.case
    te, tc = case.escape_times()
    fractions = PROBLEMS[problem][1] or (min(GRID_FRACTIONS), 1.0)
    bounds = [(fractions[0] * te, fractions[1] * te), (case.tm_days[0] * DAY, case.tm_days[1] * DAY),
              (fractions[0] * tc, fractions[1] * tc)]
    times, states, controls, phases = [0.0], [], [], []
    offset = 0.0
    for p, name in enumerate(PHASES):
        edges_p = []
        for piece in _pieces(point.phases[name]):
            fl = fly(piece, dense=True)
            moon = piece.problem.dynamics.primary == "moon"
            T = float(piece.tof)
            t = np.linspace(0.0, T, 4001)
            y = fl.state(t)
            xy = y[:, :2] / u.L + (np.array([1.0, 0.0]) if moon else 0.0)
            activity = (np.abs(np.diff(np.unwrap(np.arctan2(xy[:, 1], xy[:, 0]))))
                        + np.abs(np.diff(np.unwrap(np.arctan2(xy[:, 1], xy[:, 0] - 1.0)))))
            total = np.concatenate([[0.0], np.cumsum(activity)])
            k = max(int(math.ceil(total[-1] / (TWO_PI / per_turn))), 1)
            cuts = np.interp(np.linspace(0.0, total[-1], k + 1), total, t)
            edges_p.append((offset, cuts, fl, moon))
            offset += T
        n_p = sum(len(c) - 1 for _, c, _, _ in edges_p)
        refine = max(1, int(math.ceil(FLIGHT_MIN_INTERVALS / n_p)))
        for start, cuts, fl, moon in edges_p:
            fine = np.interp(np.linspace(0, len(cuts) - 1, refine * (len(cuts) - 1) + 1), np.arange(len(cuts)), cuts)
            shift = np.array([1.0, 0.0, 0.0, 0.0]) if moon else 0.0
            y = fl.state(fine)
            edge_states = np.column_stack([y[:, 0] / u.L, y[:, 1] / u.L, y[:, 3] / u.V, y[:, 4] / u.V]) + shift
            mid = 0.5 * (fine[:-1] + fine[1:])
            a = fl.thrust(mid)[:, :2] / u.A
            if not states:
                states.append(edge_states[0])
            states.extend(edge_states[1:])
            controls.extend(a)
            phases.extend([p] * (len(fine) - 1))
            times.extend(start + fine[1:])
    return FlightGuess(np.array(times), np.array(states), np.array(controls), np.array(phases), bounds)


def continuous(point: EarthMoonResult, problem: str = "free-steering", progress=None) -> FlightResult:
    """The phases of ``point`` made one trajectory (:func:`shaping.solvers.cr3bp_flight.solve` from
    :func:`flight_guess`) for ``problem`` (:data:`PROBLEMS`)."""
    case = point.case
    target = FlightTarget(case.r_initial, case.r_final, case.max_accel, case.prograde)
    return solve_flight(target, flight_guess(point, problem), PROBLEMS[problem][0], progress=progress)
