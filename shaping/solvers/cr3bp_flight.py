"""One continuous low-thrust flight in the planar Earth-Moon CR3BP: a circular Earth orbit to a
circular lunar orbit as a single optimal-control problem, and its verification by one forward
flight.

The phases of :mod:`shaping.missions.earthmoon` (escape spiral, intermediate arc, capture spiral) are
each shaped and flown from their own start; they meet only within a per-phase tolerance, and an
error at the end of the escape grows along the arc. This module makes them one trajectory.

Transcription: direct multiple shooting in the Earth-centred rotating frame (canonical
:data:`shaping.models.cr3bp.EARTH_MOON` units), state ``[x, y, vx, vy]`` at the edges of ``n``
intervals, one control per interval, ``substeps`` classical Runge-Kutta steps of the model's own
forward equations (:meth:`shaping.models.cr3bp.CR3BPPlanar.rhs`, no second copy) across each. An
interval is a fixed fraction of its phase; each phase's duration is a variable, so the grid
stretches with it. Controls:

- ``"free"``: the thrust acceleration in the rotating frame, constant on the interval, as its
  magnitude (a fraction of a_max, bounded to [0, 1]: a bound of the variable, not a constraint)
  and its direction (an angle, unbounded): the free-steering variant. The interval function takes
  the Cartesian parts. As ``(a_x, a_y)`` under ``|a|^2 <= a_max^2`` IPOPT's path from case 2's
  joins left feasibility within 25 iterations (violation 4.6e2 canonical); in this form it stays
  within 1e-2 of it to the optimum's neighbourhood.
- ``"tangential"``: a signed magnitude along the rotating-frame velocity (Taheri 2014, eq. (5.5),
  the direction following the velocity within the interval), ``|s| <= a_max``: the
  dissertation's problem in every phase.

``side`` (free steering only) bounds the thrust across the rotating velocity at each interval's
first edge to ``side x a_max``: ``0`` thrusts along (or against) that velocity, the step a
continuation takes from free steering to the tangential law (:mod:`shaping.missions.earthmoon`).
Under it the free thrust is held as its Cartesian parts with ``|a| <= a_max`` (a constraint): in
magnitude and direction the bound reads ``u sin(phi - phi_v) = 0``, whose gradient vanishes at
``u = 0``, and case 1's stage wandered to 12.5 d where the Cartesian one converges in 72 iterations.

Conditions: the first state on the initial circular orbit at a free polar angle; the last on
the target orbit about the Moon (radius, zero radial velocity, the circular speed in the
prograde or retrograde sense, Moon-centred inertial velocity: the rotating velocity plus the
frame's turn); at every edge the distance to the Earth above its surface and to the Moon above
``LUNAR_FLOOR_KM`` of altitude; each phase's duration within its bounds. Objective: the total
time of flight.

Verification (:func:`fly`): DOP853 from the initial orbit through every interval with its
control, restarted only at the interval edges (where the control may jump), never reset; the
arrival's osculating two-body orbit about the Moon gives the radius, eccentricity and lowest
altitude reported. When the flight misses the target orbit by more than the tolerances, the
intervals whose own defect (DOP853 across the interval from its edge state, against the next
edge) is largest are halved and the problem solved again from the last point (``MESH_ROUNDS``).
"""

from __future__ import annotations

import functools
import math
import os
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..core.backend import CASADI, MATH
from ..core.budget import Heartbeat
from ..core.constants import DAY, R_EARTH, R_MOON
from ..models.cr3bp import CR3BP_EARTH, CR3BP_EARTH_FREE, EARTH_MOON, MU_RATIO
from .status import Result, Status, from_ipopt, ipopt_options

STEERINGS = ("free", "tangential")

#: The lowest altitude above the Moon any edge may have (km): the target's own bar.
LUNAR_FLOOR_KM = 50.0
#: The arrival orbit counts within this much of the target radius (km) and below this
#: eccentricity.
RADIUS_TOL_KM = 1.0
ECC_TOL = 0.005
#: The C compiler's optimisation level of each steering's interval function: -O1 evaluates the
#: free-steering Hessian 4 x faster than -O0 for 15-30 s of compiling; the tangential law's
#: derivatives (the direction through every Runge-Kutta stage) compile for minutes at -O1.
JIT_OPT = {"free": "-O1", "tangential": "-O0"}
#: The IPOPT settings tried in turn, each from the same start, until one converges: ``tol`` and
#: ``constr_viol_tol`` (canonical: 1e-8 DU is 3.8 m, 1e-8 DU/TU 1e-5 m/s), the adaptive barrier's
#: rule (``mu_oracle``) and the iterations allowed (at most ``solve``'s ``max_iter``). IPOPT's
#: path from the phases' joins depends on the rule and on the last bits of rounding: on case 1
#: the quality function converges in about 300 iterations where LOQO wanders; on case 2 LOQO
#: converges in about 1,500 where the quality function, near the optimum, raises its barrier
#: parameter and leaves (docs/conventions.md, "One continuous flight").
ATTEMPTS = ((1e-8, 1e-8, "quality-function", 1000), (1e-8, 1e-8, "loqo", 3000), (1e-9, 1e-10, "quality-function", 3000))
#: Seconds between the progress lines a running solve sends (its iteration, time of flight and
#: largest constraint violation): case 1's solves take seconds, a struggling case 2 tens of minutes.
HEARTBEAT_S = 30.0
#: Mesh rounds: solve, fly, halve the worst intervals, solve again.
MESH_ROUNDS = 4
#: :func:`law_mesh`: an optimised interval whose tangential flight misses the next state of the
#: free flight it starts from by more than ``LAW_DEFECT`` (canonical, 1e-3 DU = 384 km) is
#: halved, in up to ``LAW_ROUNDS`` rounds.
LAW_DEFECT = 1e-3
LAW_ROUNDS = 2
#: The share of intervals halved per round (those with the largest defects).
SPLIT_SHARE = 0.25


@dataclass(frozen=True)
class Target:
    """The transfer's ends: circular orbits of radius ``r_initial`` (m) about the Earth and
    ``r_final`` (m) about the Moon (``prograde`` or not), the thrust-acceleration limit (m/s^2)."""

    r_initial: float
    r_final: float
    max_accel: float
    prograde: bool = True


@dataclass
class FlightGuess:
    """A start for :func:`solve`: ``times`` (s, the interval edges from departure, increasing),
    ``states`` (edges x 4, canonical Earth-centred rotating ``[x, y, vx, vy]``), ``controls``
    (intervals x 2, canonical rotating-frame thrust acceleration), ``phases`` (per interval its
    phase index) and per phase the duration bounds (s)."""

    times: np.ndarray
    states: np.ndarray
    controls: np.ndarray
    phases: np.ndarray
    bounds: list[tuple[float, float]]
    names: tuple[str, ...] = ("escape", "intermediate", "capture")
    laws: np.ndarray | None = None
    """Per interval whether it is a fixed law (tangential thrust of the interval's signed
    magnitude, flown, not optimised): a leading and a trailing block at most, some interval
    between them not (None: none)."""

    def __post_init__(self) -> None:
        n = len(self.times) - 1
        if n < 1 or self.states.shape != (n + 1, 4) or self.controls.shape != (n, 2) or self.phases.shape != (n,):
            raise ValueError("guess: times, states (edges x 4), controls and phases (intervals x 2, intervals) "
                             "disagree in size")
        if not np.all(np.diff(self.times) > 0):
            raise ValueError("guess: the interval edges must increase")
        if not (np.all(np.isfinite(self.states)) and np.all(np.isfinite(self.controls))):
            raise ValueError("guess: states and controls must be finite")
        if len(self.bounds) != int(self.phases.max()) + 1 or np.any(np.diff(self.phases) < 0):
            raise ValueError("guess: phases must be 0, 1, ... in order with one duration range each")
        self.laws = np.zeros(n, dtype=bool) if self.laws is None else np.asarray(self.laws, dtype=bool)
        if self.laws.shape != (n,):
            raise ValueError("guess: laws must have one entry per interval")
        _law_blocks(self.laws)


class FlightResult(Result):
    """A solved continuous flight and its verification."""

    FIELDS = {
        "steering": "'free' or 'tangential'", "target": "the lunar orbit aimed at (Target)",
        "times": "interval edges (s from the start)", "states": "canonical rotating states at the edges",
        "controls": "canonical controls per interval", "phases": "each interval's phase index",
        "names": "the phases' names", "durations": "each phase's duration (s)",
        "substeps": "RK4 substeps per interval", "iterations": "IPOPT iterations over the mesh rounds",
        "solve_time": "wall-clock seconds", "arrival": "the flight's osculating lunar orbit at the end",
        "peak_ratio": "peak |a| over the limit", "mesh": "one row per mesh round",
        "shaped_tof_days": "the total time of flight of the shaped phases it started from (days; NaN: not known)",
        "laws": "per interval whether it is a fixed tangential law (its control the signed magnitude; None: none)",
    }
    DEFAULTS = {"iterations": 0, "solve_time": 0.0, "peak_ratio": math.nan, "shaped_tof_days": math.nan,
                "laws": None}

    def steering_of(self, k: int) -> str:
        """The steering of interval ``k``: tangential on a law interval, else the flight's."""
        return "tangential" if self.laws is not None and self.laws[k] else self.steering

    @property
    def tof_days(self) -> float:
        return float(self.times[-1]) / 86400.0

    @property
    def converged(self) -> bool:
        """Whether IPOPT converged on the last mesh (whether or not the flight then flies)."""
        return self.status in (Status.CONVERGED, Status.UNDER_RESOLVED)

    def as_guess(self, bounds: list[tuple[float, float]] | None = None) -> FlightGuess:
        """This flight as the start of another :func:`solve` (its mesh, states and thrust
        vectors; a tangential control along its interval's first velocity), with the phases'
        duration ``bounds`` (default: each phase's own duration)."""
        controls = np.array(self.controls, float)
        laws = np.zeros(len(controls), dtype=bool) if self.laws is None else np.asarray(self.laws, dtype=bool)
        along = laws | (self.steering == "tangential")
        v = self.states[:-1, 2:4]
        controls[along] = controls[along, :1] * v[along] / np.linalg.norm(v[along], axis=1)[:, None]
        bounds = bounds if bounds is not None else [(float(d), float(d)) for d in self.durations]
        return FlightGuess(np.array(self.times, float), np.array(self.states, float), controls,
                           np.array(self.phases, int), list(bounds), tuple(self.names), laws.copy())

    def record(self) -> dict:
        """What :func:`from_record` rebuilds the flight from (plain JSON types): the steering,
        the target, the mesh, the edge states, the controls and the phases, with the summary."""
        t = self.target
        return {**self.summary(), "target": {"r_initial_m": t.r_initial, "r_final_m": t.r_final,
                                             "max_accel_m_s2": t.max_accel, "prograde": t.prograde},
                "names": list(self.names), "times_s": np.asarray(self.times, float).tolist(),
                "states": np.asarray(self.states, float).tolist(),
                "controls": np.asarray(self.controls, float).tolist(),
                "phases": np.asarray(self.phases, int).tolist(),
                "durations_s": np.asarray(self.durations, float).tolist(),
                **({"laws": np.asarray(self.laws, bool).tolist()}
                   if self.laws is not None and np.any(self.laws) else {})}

    def sample(self, jd_tdb: float, step: float | None = None) -> dict:
        """:func:`sample`."""
        return sample(self, jd_tdb, step)

    def summary(self) -> dict:
        return {"success": bool(self.success), "status": int(self.status), "message": self.message,
                "steering": self.steering,
                "tof_days": self.tof_days, "shaped_tof_days": float(self.shaped_tof_days),
                "phase_days": {n: float(d) / 86400.0 for n, d in zip(self.names, self.durations, strict=True)},
                "intervals": int(len(self.controls)), "substeps": int(self.substeps),
                "iterations": int(self.iterations), "solve_time_s": float(self.solve_time),
                "peak_accel_ratio": float(self.peak_ratio), "arrival": dict(self.arrival),
                "mesh": list(self.mesh)}


def from_record(rec: dict) -> FlightResult:
    """The flight a :meth:`FlightResult.record` describes, checked: a missing or malformed
    entry raises ``ValueError`` naming it (``steering``, ``target.max_accel_m_s2``, ``states``,
    ...). Its verification (``arrival``) is the record's; :func:`fly` flies it again."""
    if not isinstance(rec, dict):
        raise ValueError("flight: expected a JSON object")
    missing = [k for k in ("steering", "target", "times_s", "states", "controls", "phases", "durations_s",
                           "substeps") if k not in rec]
    if missing:
        raise ValueError(f"{missing[0]}: missing")
    if rec["steering"] not in STEERINGS:
        raise ValueError(f"steering: expected one of {', '.join(STEERINGS)}, got {rec['steering']!r}")
    t = rec["target"]
    if not isinstance(t, dict):
        raise ValueError("target: expected an object")
    vals = {}
    for key in ("r_initial_m", "r_final_m", "max_accel_m_s2"):
        v = t.get(key)
        if isinstance(v, bool) or not isinstance(v, int | float) or not (math.isfinite(v) and v > 0):
            raise ValueError(f"target.{key}: expected a positive finite number, got {v!r}")
        vals[key] = float(v)
    target = Target(vals["r_initial_m"], vals["r_final_m"], vals["max_accel_m_s2"], bool(t.get("prograde", True)))
    arrays = {}
    for key, kind in (("times_s", float), ("states", float), ("controls", float), ("phases", int),
                      ("durations_s", float)):
        try:
            arrays[key] = np.asarray(rec[key], dtype=kind)
        except (TypeError, ValueError):
            raise ValueError(f"{key}: expected a list of numbers (of lists)") from None
    names = tuple(str(n) for n in rec.get("names") or ())
    laws = rec.get("laws")
    if laws is not None and (not isinstance(laws, list) or not all(isinstance(v, bool) for v in laws)):
        raise ValueError("laws: expected a list of true/false, one per interval")
    try:
        g = FlightGuess(arrays["times_s"], arrays["states"], arrays["controls"], arrays["phases"],
                        [(d, d) for d in arrays["durations_s"]], names or ("escape", "intermediate", "capture"),
                        None if laws is None else np.array(laws, dtype=bool))
    except ValueError as exc:
        raise ValueError(f"states/controls/phases: {str(exc).removeprefix('guess: ')}") from None
    except IndexError:
        raise ValueError("durations_s: expected one duration per phase") from None
    if len(g.names) != len(g.bounds) or not np.all(np.isfinite(arrays["durations_s"])):
        raise ValueError("names/durations_s: expected one name and one finite duration per phase")
    substeps = rec["substeps"]
    if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
        raise ValueError(f"substeps: expected a whole number >= 1, got {substeps!r}")
    peak = rec.get("peak_accel_ratio")
    try:
        status = Status(int(rec.get("status", Status.CONVERGED)))
    except (TypeError, ValueError):
        raise ValueError(f"status: expected a status code, got {rec.get('status')!r}") from None
    return FlightResult(success=bool(rec.get("success")), status=status,
                        message=str(rec.get("message", "")), steering=rec["steering"], target=target,
                        times=g.times, states=g.states, controls=g.controls, phases=g.phases, names=g.names,
                        durations=arrays["durations_s"], substeps=substeps,
                        arrival=dict(rec.get("arrival") or {}), mesh=list(rec.get("mesh") or []),
                        peak_ratio=float(peak) if isinstance(peak, int | float) else math.nan,
                        laws=g.laws if np.any(g.laws) else None)


def _applied(steering: str, control, vel):
    """The thrust the interval's ``control`` applies at rotating velocity ``vel`` (numbers)."""
    if steering == "free":
        return np.asarray(control, float)
    v = math.hypot(float(vel[0]), float(vel[1]))
    return float(control[0]) * np.asarray(vel, float) / v


def _model(steering: str):
    return CR3BP_EARTH_FREE if steering == "free" else CR3BP_EARTH


def _derivative(steering: str, state, control, ops):
    """The canonical state derivative ``(x', y', vx', vy')`` from the model's SI equations with
    the interval's control (along the rotating velocity when tangential); ``ops`` the backend."""
    model, u = _model(steering), EARTH_MOON
    pos = (state[0] * u.L, state[1] * u.L, 0.0)
    vel = (state[2] * u.V, state[3] * u.V, 0.0)
    if steering == "free":
        acc = (control[0] * u.A, control[1] * u.A, 0.0)
    else:
        acc = model.along_velocity(vel, control[0] * u.A, ops)
    rd, vd = model.rhs(pos, vel, acc, ops)
    return rd[0] / u.V, rd[1] / u.V, vd[0] / u.A, vd[1] / u.A


def _rhs_canonical(steering: str):
    """``f(state, control) -> state_dot`` (CasADi, canonical): :func:`_derivative`."""
    x = ca.SX.sym("x", 4)
    c = ca.SX.sym("c", 2)
    return ca.Function("cr3bp_rhs", [x, c], [ca.vertcat(*_derivative(steering, x, c, CASADI))])


def _jit(opt: str) -> dict:
    """CasADi options that compile a function and its derivatives with the system C compiler
    (13 x faster evaluations of the interval's Hessian than CasADi's virtual machine, for about
    30 s of compiling the first time: the objects are kept in the graph cache's folder,
    :func:`shaping.solvers.graph_cache.jit_compiler`, so a later process loads them); none without a
    compiler."""
    import shutil

    from . import graph_cache

    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        return {}
    return {"jit": True, "compiler": "shell", "jit_cleanup": True,
            "jit_options": {"flags": [opt], "verbose": False, "directory": _jit_dir(),
                            "compiler": graph_cache.jit_compiler(cc)}}


@functools.lru_cache(maxsize=1)
def _jit_dir() -> str:
    """The folder for the compiler's sources and libraries (never the working directory,
    CasADi's default): one per user under the system's temporary folder; CasADi removes its
    files when the functions go."""
    import tempfile

    path = os.path.join(tempfile.gettempdir(), f"shaping-jit-{os.getuid() if hasattr(os, 'getuid') else 'user'}")
    os.makedirs(path, exist_ok=True)
    return path + os.sep


@functools.lru_cache(maxsize=8)
def _step(steering: str, substeps: int, opt: str = "-O1") -> ca.Function:
    """One interval: ``substeps`` classical Runge-Kutta steps of length h / substeps, compiled
    at optimisation level ``opt`` (:func:`_jit`)."""
    f = _rhs_canonical(steering)
    x = ca.SX.sym("x", 4)
    c = ca.SX.sym("c", 2)
    h = ca.SX.sym("h")
    dt = h / substeps
    y = x
    for _ in range(substeps):
        k1 = f(y, c)
        k2 = f(y + 0.5 * dt * k1, c)
        k3 = f(y + 0.5 * dt * k2, c)
        k4 = f(y + dt * k3, c)
        y = y + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return ca.Function("cr3bp_interval", [x, c, h], [y], _jit(opt))


def _rhs_numpy(steering: str, state, control) -> np.ndarray:
    """:func:`_derivative` in numbers (what :func:`fly` integrates): Python floats through
    ``math``, a third of numpy scalars' cost and the same IEEE operations."""
    return np.array(_derivative(steering, np.asarray(state, float).tolist(), np.asarray(control, float).tolist(),
                                MATH), dtype=float)


def _circular(r: float, angle, m_c: float, prograde: bool):
    """Rotating-frame state (canonical) of a circular orbit of radius ``r`` (DU) about the Earth
    at polar ``angle`` (symbolic): inertial speed sqrt(m_c / r), the frame's rate removed."""
    v = math.sqrt(m_c / r) * (1.0 if prograde else -1.0)
    thd = v / r - 1.0
    c, s = ca.cos(angle), ca.sin(angle)
    return ca.vertcat(r * c, r * s, -r * thd * s, r * thd * c)


def osculating_lunar(state_c) -> dict:
    """The osculating two-body orbit about the Moon of a canonical Earth-centred rotating state:
    radius (km), eccentricity, periapsis and apoapsis altitudes (km; apoapsis inf when not
    bound), Moon-centred inertial speed (m/s)."""
    x, y, vx, vy = (float(v) for v in state_c[:4])
    u = EARTH_MOON
    rho = np.array([x - 1.0, y])
    w = np.array([vx - y, vy + (x - 1.0)])  # + omega x rho, omega = 1
    r = float(np.linalg.norm(rho))
    mu = MU_RATIO
    energy = 0.5 * float(w @ w) - mu / r
    h = float(rho[0] * w[1] - rho[1] * w[0])
    e = math.sqrt(max(0.0, 1.0 + 2.0 * energy * h * h / mu**2))
    p = h * h / mu
    rp = p / (1.0 + e)
    ra = p / (1.0 - e) if e < 1.0 else math.inf
    return {"radius_km": r * u.L / 1e3, "eccentricity": e, "periapsis_alt_km": (rp * u.L - R_MOON) / 1e3,
            "apoapsis_alt_km": (ra * u.L - R_MOON) / 1e3 if math.isfinite(ra) else math.inf,
            "speed_m_s": float(np.linalg.norm(w)) * u.V, "prograde": h > 0.0}


class _Transcription:
    """The NLP of one mesh (fractions of each phase per interval) and steering."""

    def __init__(self, target: Target, steering: str, fractions: np.ndarray, phases: np.ndarray,
                 bounds: list[tuple[float, float]], substeps: int, max_iter: int, warm: bool = False,
                 tolerances: tuple[float, float] = (1e-8, 1e-8), side: float | None = None,
                 say=None, oracle: str = "quality-function", start=None, end=None,
                 max_seconds: float | None = None) -> None:
        """``tolerances``: IPOPT's ``tol`` and ``constr_viol_tol`` (canonical units); ``oracle``:
        the adaptive barrier's ``mu_oracle``; ``side``:
        the bound on the thrust across the velocity (see the module); ``say``: called with
        ``(iteration, tof_days, violation)`` every ``HEARTBEAT_S`` s of the solve (None: silent);
        ``start`` / ``end``: a fixed first / last state (canonical; a leading / trailing law's
        end / start) in place of the initial orbit / the lunar orbit; ``max_seconds``: IPOPT's
        wall-time limit (None: none)."""
        u = EARTH_MOON
        self.n = n = len(fractions)
        self.n_phase = n_p = len(bounds)
        self.steering, self.substeps = steering, substeps
        n_c = 2 if steering == "free" else 1
        self.n_c = n_c
        # free steering as magnitude and direction; under a side bound (the continuation's stages)
        # as Cartesian parts under |a| <= a_max: there u sin(phi - phi_v) = 0 loses its gradient at u = 0
        self.polar = polar = n_c == 2 and side is None
        a_max = target.max_accel / u.A
        self.a_max = a_max
        # MX over the mapped interval function: the derivatives of one interval, evaluated n times
        X = ca.MX.sym("X", 4, n + 1)
        C = ca.MX.sym("C", n_c, n)  # controls / a_max
        T = ca.MX.sym("T", n_p)  # phase durations, TU
        th0 = ca.MX.sym("th0")
        step = _step(steering, substeps, JIT_OPT[steering]).map(n)
        select = np.zeros((n_p, n))
        select[phases.astype(int), np.arange(n)] = fractions
        h = T.T @ ca.DM(select)
        if polar:  # magnitude and direction: the Cartesian thrust the interval function takes
            Cfull = ca.vertcat(C[0, :] * ca.cos(C[1, :]), C[0, :] * ca.sin(C[1, :])) * a_max
        elif n_c == 2:
            Cfull = C * a_max
        else:
            Cfull = ca.vertcat(C * a_max, ca.DM.zeros(1, n))
        nxt = step(X[:, :n], Cfull, h)
        r0 = target.r_initial / u.L
        rf = target.r_final / u.L
        g, lbg, ubg = [], [], []

        def rows(expr, lo, hi):
            g.append(ca.vec(expr))
            k = int(ca.vec(expr).shape[0])
            lbg.extend([lo] * k)
            ubg.extend([hi] * k)

        rows(X[:, 0] - (_circular(r0, th0, 1.0 - MU_RATIO, True) if start is None else ca.DM(start)), 0.0, 0.0)
        rows(X[:, 1:] - nxt, 0.0, 0.0)
        if n_c == 2 and not polar:
            rows(ca.sum1(C * C), -ca.inf, 1.0)
            v = X[2:4, :n]  # the thrust across the velocity at the interval's first edge
            across = (C[0, :] * v[1, :] - C[1, :] * v[0, :]) / ca.sqrt(ca.sum1(v * v))
            rows(across, -side, side)
        # keep out of both bodies at the edges
        rows(ca.sum1(X[:2, :] ** 2) / r0**2, (R_EARTH / target.r_initial) ** 2, ca.inf)
        dm = ca.vertcat(X[0, :] - 1.0, X[1, :])
        floor = (R_MOON + LUNAR_FLOOR_KM * 1e3) / target.r_final
        rows(ca.sum1(dm ** 2) / rf**2, floor**2, ca.inf)
        # the target orbit (or the trailing law's start)
        xe = X[:, n]
        if end is None:
            rho = ca.vertcat(xe[0] - 1.0, xe[1])
            w = ca.vertcat(xe[2] - xe[1], xe[3] + xe[0] - 1.0)
            h_t = math.sqrt(MU_RATIO * rf) * (1.0 if target.prograde else -1.0)
            rows(ca.dot(rho, rho) / rf**2 - 1.0, 0.0, 0.0)
            rows(ca.dot(rho, w) / (rf * abs(h_t) / rf), 0.0, 0.0)
            rows((rho[0] * w[1] - rho[1] * w[0]) / h_t - 1.0, 0.0, 0.0)
        else:
            rows(xe - ca.DM(end), 0.0, 0.0)
        self.w = ca.vertcat(ca.vec(X), ca.vec(C), T, th0)
        f = ca.sum1(T)
        self.lbg, self.ubg = np.array(lbg, float), np.array(ubg, float)
        nlp = {"x": self.w, "f": f, "g": ca.vertcat(*g)}
        self.heartbeat = None if say is None else Heartbeat(
            self.lbg, self.ubg, lambda k, f, v: say(k, f * u.TIME / DAY, v), HEARTBEAT_S)
        opts = ipopt_options(tolerances[0], max_iter, callback=self.heartbeat)
        opts["ipopt.constr_viol_tol"] = tolerances[1]
        opts["ipopt.mu_oracle"] = oracle
        if max_seconds is not None:
            opts["ipopt.max_wall_time"] = float(max_seconds)
        if warm:  # a re-solve from the last mesh's optimum: keep IPOPT near it
            opts.update({"ipopt.mu_init": 1e-6, "ipopt.warm_start_init_point": "yes",
                         "ipopt.warm_start_bound_push": 1e-9, "ipopt.warm_start_mult_bound_push": 1e-9})
        self.solver = ca.nlpsol("cr3bp_flight", "ipopt", nlp, opts)
        lbx = np.full(self.w.shape[0], -np.inf)
        ubx = np.full(self.w.shape[0], np.inf)
        i_c = 4 * (n + 1)
        if n_c == 1:
            lbx[i_c:i_c + n], ubx[i_c:i_c + n] = -1.0, 1.0
        elif polar:  # the magnitudes; the directions between them are free
            lbx[i_c:i_c + 2 * n:2], ubx[i_c:i_c + 2 * n:2] = 0.0, 1.0
        i_t = i_c + n_c * n
        for k, (lo, hi) in enumerate(bounds):
            lbx[i_t + k], ubx[i_t + k] = lo / u.TIME, hi / u.TIME
        if start is not None:  # the initial angle has no part
            lbx[-1], ubx[-1] = 0.0, 0.0
        self.lbx, self.ubx = lbx, ubx
        self.i_c, self.i_t = i_c, i_t

    def pack(self, states, controls, durations, th0) -> np.ndarray:
        """The NLP's variables from edge states, Cartesian thrusts (canonical; magnitudes over
        the limit clipped to it), phase durations (s) and the initial angle."""
        c = np.asarray(controls, float)[:, :self.n_c] / self.a_max
        if self.polar:
            c = np.column_stack([np.minimum(np.hypot(c[:, 0], c[:, 1]), 1.0), np.arctan2(c[:, 1], c[:, 0])])
        return np.concatenate([np.asarray(states, float).ravel(), c.ravel(),
                               np.asarray(durations, float) / EARTH_MOON.TIME, [th0]])

    def unpack(self, w):
        n = self.n
        X = w[:self.i_c].reshape(n + 1, 4)
        C = w[self.i_c:self.i_t].reshape(n, self.n_c)
        if self.polar:
            C = C[:, :1] * np.column_stack([np.cos(C[:, 1]), np.sin(C[:, 1])])
        elif self.n_c == 1:
            C = np.column_stack([C[:, 0], np.zeros(n)])
        C = C * self.a_max
        T = w[self.i_t:self.i_t + self.n_phase] * EARTH_MOON.TIME
        return X, C, T, float(w[-1])


def _tangential_controls(states: np.ndarray, controls: np.ndarray) -> np.ndarray:
    """Free controls as signed magnitudes along each interval's starting velocity (column 0)."""
    v = states[:-1, 2:4]
    s = np.sum(controls * v, axis=1) / np.linalg.norm(v, axis=1)
    return np.column_stack([s, np.zeros_like(s)])


def _law_blocks(laws: np.ndarray) -> tuple[int, int]:
    """``(i0, i1)``: the intervals before ``i0`` and from ``i1`` on are laws, those between not
    (at least one); ``ValueError`` for laws anywhere else."""
    n = len(laws)
    i0 = int(np.argmin(laws)) if not np.all(laws) else n
    i1 = n - (int(np.argmin(laws[::-1])) if not np.all(laws) else n)
    if i0 >= i1 or np.any(laws[i0:i1]):
        raise ValueError("guess: laws must be a leading and a trailing block of intervals with some interval "
                         "between them optimised")
    return i0, i1


def _flown(steering: str, y0, times_c, controls, rtol: float = 1e-12, backward: bool = False) -> np.ndarray:
    """The edge states of intervals of ``controls`` (canonical) flown from ``y0`` at the first
    edge of ``times_c`` (canonical), or (``backward``) from ``y0`` at the last edge back. The
    continuation's stages fly the same laws: each flight is kept (:func:`_flown_kept`)."""
    arrays = [np.ascontiguousarray(v, dtype=float) for v in (y0, times_c, controls)]
    key = tuple((v.shape, v.tobytes()) for v in arrays)
    return _flown_kept(steering, key, rtol, backward).copy()


@functools.lru_cache(maxsize=8)
def _flown_kept(steering: str, key: tuple, rtol: float, backward: bool) -> np.ndarray:
    from scipy.integrate import solve_ivp

    y0, times_c, controls = (np.frombuffer(b, dtype=float).reshape(shape) for shape, b in key)
    n = len(controls)
    out = np.empty((n + 1, 4))
    order = range(n - 1, -1, -1) if backward else range(n)
    y = np.asarray(y0, float)
    out[n if backward else 0] = y
    for k in order:
        span = (times_c[k + 1], times_c[k]) if backward else (times_c[k], times_c[k + 1])
        sol = solve_ivp(lambda _t, s, c=controls[k]: _rhs_numpy(steering, s, c), span, y, method="DOP853",
                        rtol=rtol, atol=1e-13)
        y = sol.y[:, -1]
        out[k if backward else k + 1] = y
    return out


def lunar_orbit_state(target: Target, angle: float) -> np.ndarray:
    """The canonical Earth-centred rotating state on the target's circular lunar orbit at the
    Moon-centred polar ``angle`` (rad)."""
    rf = target.r_final / EARTH_MOON.L
    w = math.sqrt(MU_RATIO / rf) * (1.0 if target.prograde else -1.0)
    rho = rf * np.array([math.cos(angle), math.sin(angle)])
    wv = w * np.array([-math.sin(angle), math.cos(angle)])  # Moon-centred inertial velocity
    return np.array([1.0 + rho[0], rho[1], wv[0] + rho[1], wv[1] - rho[0]])


def _energy(state, about_moon: bool) -> float:
    """Two-body energy (canonical) of a rotating state about the Earth or the Moon."""
    x, y, vx, vy = (float(v) for v in state[:4])
    cx = 1.0 if about_moon else 0.0
    w = (vx - y, vy + x - cx)
    return 0.5 * (w[0] ** 2 + w[1] ** 2) - (MU_RATIO if about_moon else 1.0 - MU_RATIO) / math.hypot(x - cx, y)


def _polar(state, about_moon: bool) -> float:
    return math.atan2(float(state[1]), float(state[0]) - (1.0 if about_moon else 0.0))


def matched_law(target: Target, state, magnitude: float, escape: bool, t_guess: float,
                iterations: int = 6) -> tuple[np.ndarray, float]:
    """A spiral's inner turns as one law interval (tangential thrust of signed ``magnitude``,
    canonical) that meets ``state`` (canonical) in two-body energy and polar angle: for the
    escape (``escape``) flown from the initial orbit to ``state``'s energy about the Earth, for
    the capture backward from the lunar orbit to its energy about the Moon (the integration ends
    there), the orbit's starting angle moved by the angle missed until it is met (to 1e-9 rad).
    Returns the orbit's state and the law's duration (canonical); the search reaches at most
    twice ``t_guess`` (canonical)."""
    from scipy.integrate import solve_ivp

    moon = not escape
    goal_e, goal_a = _energy(state, moon), _polar(state, moon)
    angle = goal_a
    c = np.array([magnitude, 0.0])

    def reached(_t, y):
        return _energy(y, moon) - goal_e

    reached.terminal = True
    for _ in range(iterations):
        y0 = (np.asarray(ca.DM(_circular(target.r_initial / EARTH_MOON.L, angle, 1.0 - MU_RATIO, True))).ravel()
              if escape else lunar_orbit_state(target, angle))
        span = (0.0, 2.0 * t_guess) if escape else (0.0, -2.0 * t_guess)
        sol = solve_ivp(lambda _t, s: _rhs_numpy("tangential", s, c), span, y0, method="DOP853", rtol=1e-12,
                        atol=1e-13, events=reached)
        if not sol.t_events[0].size:
            raise ValueError("the law does not reach the state's energy within twice the guess's time")
        t_star, y_star = float(sol.t_events[0][0]), sol.y_events[0][0]
        miss = (goal_a - _polar(y_star, moon) + math.pi) % (2.0 * math.pi) - math.pi
        angle += miss
        if abs(miss) < 1e-9:
            break
    return y0, abs(t_star)


def fly(result: FlightResult, rtol: float = 1e-12):
    """The flight of ``result`` from its first state (on the initial orbit) through every
    interval with its control (DOP853, restarted at the edges, never reset): the final canonical
    state, the interval defects (km: each interval flown from its own edge state against the
    next edge) and the lowest altitudes above the Earth and the Moon (km) at the integrator's
    steps."""
    from scipy.integrate import solve_ivp

    t_c = result.times / EARTH_MOON.TIME
    y = result.states[0].copy()
    defects = np.empty(len(result.controls))
    lowest_e, lowest_m = math.inf, math.inf
    for k, c in enumerate(result.controls):
        steering = result.steering_of(k)

        def rhs(_t, s, c=c, steering=steering):
            return _rhs_numpy(steering, s, c)

        span = (t_c[k], t_c[k + 1])
        same = np.array_equal(y, result.states[k])  # the chain is the interval's own flight
        sol = solve_ivp(rhs, span, y, method="DOP853", rtol=rtol, atol=1e-13)
        y = sol.y[:, -1]
        lowest_e = min(lowest_e, float(np.min(np.hypot(sol.y[0], sol.y[1]))))
        lowest_m = min(lowest_m, float(np.min(np.hypot(sol.y[0] - 1.0, sol.y[1]))))
        own = sol if same else solve_ivp(rhs, span, result.states[k], method="DOP853", rtol=rtol, atol=1e-13)
        defects[k] = float(np.linalg.norm(own.y[:2, -1] - result.states[k + 1][:2])) * EARTH_MOON.L / 1e3
    u = EARTH_MOON
    return y, defects, ((lowest_e * u.L - R_EARTH) / 1e3, (lowest_m * u.L - R_MOON) / 1e3)


# Long by design: the mesh rounds and the tolerance retries share one transcription and its last
# point.
def solve(target: Target, guess: FlightGuess, steering: str = "free", substeps: int = 8,
          max_iter: int = 3000, progress=None, side: float | None = None,
          mesh_rounds: int = MESH_ROUNDS, max_seconds: float | None = None) -> FlightResult:
    """Minimum time of flight from ``guess`` (see the module), then :func:`fly` and up to
    ``mesh_rounds`` mesh rounds. The result is successful when IPOPT converged and the flight
    arrives within ``RADIUS_TOL_KM`` of the target radius with eccentricity below ``ECC_TOL`` and
    above ``LUNAR_FLOOR_KM`` at periapsis. ``side``: the bound on the free thrust across the
    velocity (see the module); ``max_seconds``: the wall time each IPOPT attempt may take
    (None: no limit; an attempt stopped there has not converged).

    The guess's law intervals (``guess.laws``) are flown, not optimised: the leading block from
    the guess's first state on the initial orbit, the trailing block backward from the lunar
    orbit at the polar angle of the guess's last state about the Moon, each with its signed
    magnitude along the velocity; the problem is the intervals between them, from the one's end
    to the other's start, each phase's duration bounds less its laws' time."""
    if steering not in STEERINGS:
        raise ValueError(f"steering: expected one of {', '.join(STEERINGS)}, got {steering!r}")
    if side is not None and (steering != "free" or not (isinstance(side, int | float) and 0.0 <= side <= 1.0)):
        raise ValueError(f"side: expected a number in [0, 1] with free steering, got {side!r} ({steering})")
    if max_seconds is not None and not (isinstance(max_seconds, int | float) and not isinstance(max_seconds, bool)
                                        and math.isfinite(max_seconds) and max_seconds > 0):
        raise ValueError(f"max_seconds: expected a positive number of seconds or None, got {max_seconds!r}")
    if isinstance(mesh_rounds, bool) or not isinstance(mesh_rounds, int) or mesh_rounds < 1:
        raise ValueError(f"mesh_rounds: expected a whole number >= 1, got {mesh_rounds!r}")
    if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
        raise ValueError(f"substeps: expected a whole number >= 1, got {substeps!r}")
    for key in ("r_initial", "r_final", "max_accel"):
        v = getattr(target, key)
        if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
            raise ValueError(f"{key}: expected a positive finite number, got {v!r}")
    t0 = time.perf_counter()
    a_max = target.max_accel / EARTH_MOON.A
    laws = _Laws(target, guess, a_max)
    n_p = len(guess.bounds)
    i0, i1 = laws.i0, laws.i1
    phases = guess.phases[i0:i1].astype(int)
    steps = np.diff(guess.times)[i0:i1]
    durations = np.array([np.sum(steps[phases == p]) for p in range(n_p)])
    if np.any(durations <= 0.0):
        raise ValueError("guess: every phase needs an interval that is not a law")
    fractions = steps / durations[phases]
    bounds = [(max(lo - laws.time[p], 0.0), max(hi - laws.time[p], 0.0)) for p, (lo, hi) in enumerate(guess.bounds)]
    if laws.count:  # the phases keep their durations: a flight between fixed states, not a minimum
        bounds = [(d, d) for d in np.clip(durations, [b[0] for b in bounds], [b[1] for b in bounds])]
    states, controls = guess.states[i0:i1 + 1], guess.controls[i0:i1]
    if steering == "tangential":
        controls = _tangential_controls(states, controls)
    controls = _clip(controls, a_max, steering)
    th0 = 0.0 if laws.start is not None else math.atan2(states[0][1], states[0][0])
    durations = np.clip(durations, [b[0] for b in bounds], [b[1] for b in bounds])
    iterations, mesh = 0, []
    result = None
    for rnd in range(mesh_rounds):
        w0 = None
        for attempt, (tol, viol, oracle, cap) in enumerate(ATTEMPTS, 1):
            say = None if progress is None else (
                lambda k, days, v, r=rnd: progress(f"continuous flight ({steering}) mesh {r + 1}: iteration {k}, "
                                                   f"{days + laws.days:.4f} d, constraint violation {v:.2g}"))
            tr = _Transcription(target, steering, fractions, phases, bounds, substeps, min(cap, max_iter),
                                warm=rnd > 0, tolerances=(tol, viol), side=side, say=say, oracle=oracle,
                                start=laws.start, end=laws.end, max_seconds=max_seconds)
            w0 = tr.pack(states, controls, durations, th0) if w0 is None else w0
            sol = tr.solver(x0=w0, lbx=tr.lbx, ubx=tr.ubx, lbg=tr.lbg, ubg=tr.ubg)
            stats = tr.solver.stats()
            iterations += int(stats.get("iter_count", 0))
            if stats.get("success"):
                break
            if progress is not None:
                progress(f"continuous flight ({steering}) mesh {rnd + 1}: {stats.get('return_status')} at tolerances "
                         f"({tol:g}, {viol:g}) with the {oracle} barrier rule"
                         + ("; again at the next settings" if attempt < len(ATTEMPTS) else ""))
        states, controls, durations, th0 = tr.unpack(np.asarray(sol["x"]).ravel())
        ok = bool(stats.get("success"))
        result = laws.assembled(steering, fractions, phases, states, controls, durations, substeps, iterations,
                                guess.names)
        result.status = from_ipopt(stats.get("return_status"))
        end, defects, lowest = fly(result)
        arrival = osculating_lunar(end)
        arrival["radius_error_km"] = arrival["radius_km"] - target.r_final / 1e3
        arrival["lowest_earth_alt_km"], arrival["lowest_moon_alt_km"] = lowest
        arrival["defect_max_km"] = float(np.max(defects))
        result.arrival = arrival
        peak = np.max(np.where(result.laws, np.abs(result.controls[:, 0]), np.hypot(*result.controls.T))
                      if steering == "free" else np.abs(result.controls[:, 0]))
        result.peak_ratio = float(peak / a_max)
        flies = (abs(arrival["radius_error_km"]) <= RADIUS_TOL_KM and arrival["eccentricity"] < ECC_TOL
                 and arrival["periapsis_alt_km"] > LUNAR_FLOOR_KM and arrival["prograde"] == target.prograde)
        mesh.append({"stage": "the phases' times" if laws.count else "minimum time", "intervals": int(len(fractions)),
                     "ipopt": stats.get("return_status"),
                     "iterations": int(stats.get("iter_count", 0)), "tof_days": result.tof_days,
                     "radius_error_km": arrival["radius_error_km"], "eccentricity": arrival["eccentricity"],
                     "defect_max_km": arrival["defect_max_km"]})
        if laws.count:
            mesh[-1]["law_intervals"] = laws.count
        if progress is not None:
            progress(f"continuous flight ({steering}) mesh {rnd + 1}: {len(fractions)} intervals"
                     + (f" (and {laws.count} law intervals)" if laws.count else "")
                     + f", {stats.get('return_status')}, {result.tof_days:.4f} d, arrival radius off by "
                     f"{arrival['radius_error_km']:.3g} km, e = {arrival['eccentricity']:.2g}")
        if not ok:
            result.message = f"the continuous flight's NLP did not converge ({stats.get('return_status')})"
            break
        if flies and result.peak_ratio <= 1.0 + 1e-6:
            result.success, result.status = True, Status.CONVERGED
            result.message = (f"one continuous flight from the initial orbit reaches the lunar orbit: radius off by "
                              f"{arrival['radius_error_km']:.3g} km, e = {arrival['eccentricity']:.2g}, periapsis "
                              f"{arrival['periapsis_alt_km']:.1f} km")
            break
        # halve the optimised intervals whose own defect is largest, and solve again from this point
        own = defects[i0:i0 + len(fractions)]
        order = np.argsort(own)[::-1]
        split = set(order[:max(1, int(SPLIT_SHARE * len(own)))].tolist())
        times_c = result.times[i0:i0 + len(fractions) + 1] / EARTH_MOON.TIME
        fractions, phases, states, controls = _split(fractions, phases, states, controls, split, times_c, steering)
        result.status = Status.UNDER_RESOLVED
        result.message = (f"the continuous flight misses the lunar orbit: radius off by "
                          f"{arrival['radius_error_km']:.3g} km, e = {arrival['eccentricity']:.2g}")
    result.mesh = mesh
    result.solve_time = time.perf_counter() - t0
    return result


class _Laws:
    """A guess's law intervals, flown: the leading block's edge states from the guess's first
    state, the trailing block's backward from the lunar orbit at the angle of the guess's last
    state about the Moon; ``start`` / ``end`` the problem's fixed ends (None without such a
    block), ``time`` each phase's law time (s)."""

    def __init__(self, target: Target, guess: FlightGuess, a_max: float) -> None:
        self.i0, self.i1 = _law_blocks(guess.laws)
        n = len(guess.controls)
        self.count = self.i0 + n - self.i1
        law_c = _clip(_tangential_controls(guess.states, guess.controls), a_max, "tangential")
        t_c = guess.times / EARTH_MOON.TIME
        self.head_c, self.tail_c = law_c[:self.i0], law_c[self.i1:]
        self.head_t, self.tail_t = guess.times[:self.i0 + 1], guess.times[self.i1:]
        self.head = _flown("tangential", guess.states[0], t_c[:self.i0 + 1], self.head_c) if self.i0 else None
        end = guess.states[-1]
        self.angle = math.atan2(end[1], end[0] - 1.0)
        self.tail = (_flown("tangential", lunar_orbit_state(target, self.angle), t_c[self.i1:], self.tail_c,
                            backward=True) if self.i1 < n else None)
        self.start = None if self.head is None else self.head[-1]
        self.end = None if self.tail is None else self.tail[0]
        self.phases = guess.phases.astype(int)
        steps = np.diff(guess.times)
        mask = guess.laws
        self.time = np.array([float(np.sum(steps[mask & (self.phases == p)])) for p in range(len(guess.bounds))])
        self.days = float(np.sum(self.time)) / DAY
        self.target = target

    def assembled(self, steering, fractions, phases, states, controls, durations, substeps, iterations, names):
        """The whole flight: the leading law, the optimised intervals (``durations`` their phases'
        times), the trailing law."""
        mid = np.concatenate([[0.0], np.cumsum(durations[phases] * fractions)])
        head_len = self.head_t[-1] - self.head_t[0] if self.head is not None else 0.0
        times = [self.head_t[:-1] - self.head_t[0]] if self.head is not None else []
        times.append(head_len + mid)
        if self.tail is not None:
            times.append(head_len + mid[-1] + (self.tail_t[1:] - self.tail_t[0]))
        st = ([self.head[:-1]] if self.head is not None else []) + [states] + \
            ([self.tail[1:]] if self.tail is not None else [])
        ctl = np.column_stack([controls[:, 0], controls[:, 1]]) if steering == "free" else controls
        law_rows = [np.column_stack([c[:, 0], np.zeros(len(c))]) for c in (self.head_c, self.tail_c)]
        co = [law_rows[0], ctl, law_rows[1]]
        ph = [self.phases[:self.i0], phases, self.phases[self.i1:]]
        laws = np.concatenate([np.ones(self.i0, bool), np.zeros(len(fractions), bool),
                               np.ones(len(self.tail_c), bool)])
        return FlightResult(success=False, status=Status.CONVERGED, message="", steering=steering, target=self.target,
                            times=np.concatenate(times), states=np.concatenate(st), controls=np.concatenate(co),
                            phases=np.concatenate(ph).astype(int), names=names,
                            durations=np.asarray(durations, float) + self.time, substeps=substeps,
                            iterations=iterations, arrival={}, mesh=[], laws=laws if self.count else None)


def _clip(controls: np.ndarray, a_max: float, steering: str) -> np.ndarray:
    out = np.array(controls, float)
    if steering == "free":
        norm = np.hypot(out[:, 0], out[:, 1])
        scale = np.minimum(1.0, a_max / np.maximum(norm, 1e-300))
        return out * scale[:, None]
    out[:, 0] = np.clip(out[:, 0], -a_max, a_max)
    return out


def _split(fractions, phases, states, controls, split: set, t_c: np.ndarray, steering: str):
    """The mesh with each interval of ``split`` halved: the midpoint state flown from the
    interval's start with its control, the control kept (``t_c`` the edges, canonical)."""
    from scipy.integrate import solve_ivp

    fr, ph, st, co = [], [], [states[0]], []
    for k in range(len(fractions)):
        if k in split:
            mid = 0.5 * (t_c[k] + t_c[k + 1])
            sol = solve_ivp(lambda _t, s, c=controls[k]: _rhs_numpy(steering, s, c), (t_c[k], mid),
                            states[k], method="DOP853", rtol=1e-12, atol=1e-13)
            fr += [0.5 * fractions[k]] * 2
            ph += [phases[k]] * 2
            co += [controls[k], controls[k]]
            st += [sol.y[:, -1], states[k + 1]]
        else:
            fr.append(fractions[k])
            ph.append(phases[k])
            co.append(controls[k])
            st.append(states[k + 1])
    return np.array(fr), np.array(ph, int), np.array(st), np.array(co)


def law_defects(guess: FlightGuess, substeps: int = 8) -> np.ndarray:
    """Per interval of ``guess``, the largest component (canonical) of the defect the
    tangential law's interval function (the NLP's own, :func:`_step`) leaves: flown from the
    interval's first state with its thrust's signed magnitude along that state's velocity
    (:func:`_tangential_controls`), against the next state."""
    n = len(guess.controls)
    c = _tangential_controls(guess.states, guess.controls)
    h = np.diff(guess.times) / EARTH_MOON.TIME
    step = _step("tangential", substeps, JIT_OPT["tangential"]).map(n)
    ends = np.asarray(step(guess.states[:-1].T, c.T, h[None, :])).T
    return np.max(np.abs(ends - guess.states[1:]), axis=1)


def law_mesh(guess: FlightGuess, substeps: int = 8, tol: float = LAW_DEFECT, rounds: int = LAW_ROUNDS) -> FlightGuess:
    """A free-steering ``guess`` whose thrust lies along each interval's first velocity (the
    continuation's side-thrust stage) on a mesh fit for the tangential law: the optimised
    intervals whose :func:`law_defects` exceed ``tol`` halved, up to ``rounds`` times (the
    midpoint flown with the interval's free thrust, so the guess stays the free flight).

    Along the velocity at an interval's start is not along it through the interval: where the
    velocity turns within one (the intermediate arc's long intervals, the spirals' perigees) the
    law's flight departs from the free one by up to 0.15 DU on case 1's mesh, and IPOPT's path
    from such joins to a tangential flight depends on the last bits of the start; on the halved
    mesh it converges from either (docs/conventions.md, "One continuous flight")."""
    for _ in range(rounds):
        d = law_defects(guess, substeps)
        split = {k for k in np.flatnonzero(d > tol).tolist() if not guess.laws[k]}
        if not split:
            break
        t_c = guess.times / EARTH_MOON.TIME
        fractions = np.diff(t_c)
        fr, ph, st, co = _split(fractions, guess.phases, guess.states, guess.controls, split, t_c, "free")
        laws = np.concatenate([[guess.laws[k]] * (2 if k in split else 1) for k in range(len(fractions))])
        times = guess.times[0] + np.concatenate([[0.0], np.cumsum(fr)]) * EARTH_MOON.TIME
        guess = FlightGuess(times, st, co, ph, list(guess.bounds), tuple(guess.names), laws.astype(bool))
    return guess


def dense_flight(result: FlightResult, rtol: float = 1e-12) -> list:
    """:func:`fly`'s flight with the integrator's dense output: per interval ``(t0, t1, sol)``
    (s; ``sol`` maps canonical time to the canonical rotating state)."""
    from scipy.integrate import solve_ivp

    t_c = result.times / EARTH_MOON.TIME
    y = result.states[0].copy()
    pieces = []
    for k, c in enumerate(result.controls):
        st = result.steering_of(k)
        sol = solve_ivp(lambda _t, s, c=c, st=st: _rhs_numpy(st, s, c), (t_c[k], t_c[k + 1]), y,
                        method="DOP853", rtol=rtol, atol=1e-13, dense_output=True)
        y = sol.y[:, -1]
        pieces.append((float(result.times[k]), float(result.times[k + 1]), sol.sol))
    return pieces


def moon_axes(jd_tdb: float) -> np.ndarray:
    """The CR3BP's axes in ICRF (columns: x along the Earth-Moon line, y, z along the Moon's
    orbit normal) from DE421's geocentric Moon at ``jd_tdb``: where the rotating frame stands at
    departure."""
    from ..ephem.de421 import kernel

    k = kernel()
    pm, vm = k[3, 301].compute_and_differentiate(jd_tdb)
    pe, ve = k[3, 399].compute_and_differentiate(jd_tdb)
    r, v = pm - pe, vm - ve
    x = r / np.linalg.norm(r)
    z = np.cross(r, v)
    z /= np.linalg.norm(z)
    return np.column_stack([x, np.cross(z, x), z])


def sample(result: FlightResult, jd_tdb: float, step: float | None = None, points: int = 4001) -> dict:
    """The continuous flight sampled from its dense output at ``step`` s (or ``points`` even
    samples, every interval edge added), Earth-centred inertial with ICRF axes
    (:func:`moon_axes` at the departure epoch ``jd_tdb``; the frame turns at 1 rad/TU about z):
    ``t`` (s), ``jd_tdb``, ``state`` (n x 6, m and m/s), ``thrust`` (n x 3, m/s^2), ``phase``
    (index per sample; an edge belongs to the phase that starts there)."""
    u = EARTH_MOON
    tof = float(result.times[-1])
    if step is not None:
        if not (math.isfinite(step) and step > 0.0) or tof / step > 1e6:
            raise ValueError(f"step: expected a positive number of seconds giving at most 1e6 samples, got {step}")
        t = np.arange(0.0, tof, step)
    else:
        t = np.linspace(0.0, tof, points)
    t = np.unique(np.concatenate([t, result.times]))
    pieces = dense_flight(result)
    k = np.clip(np.searchsorted(result.times, t, side="right") - 1, 0, len(pieces) - 1)
    rot = np.array([pieces[j][2](ti / u.TIME) for ti, j in zip(t, k, strict=True)])
    acc = np.array([_applied(result.steering_of(j), result.controls[j], s[2:4]) for s, j in zip(rot, k, strict=True)])
    ang = t / u.TIME
    c, s = np.cos(ang), np.sin(ang)
    x, y, vx, vy = rot.T
    vxi, vyi = vx - y, vy + x  # + omega x r
    pos = np.column_stack([c * x - s * y, s * x + c * y, 0.0 * x]) * u.L
    vel = np.column_stack([c * vxi - s * vyi, s * vxi + c * vyi, 0.0 * x]) * u.V
    thr = np.column_stack([c * acc[:, 0] - s * acc[:, 1], s * acc[:, 0] + c * acc[:, 1], 0.0 * x]) * u.A
    axes = moon_axes(jd_tdb)
    return {"t": t, "jd_tdb": jd_tdb + t / 86400.0, "state": np.column_stack([pos @ axes.T, vel @ axes.T]),
            "thrust": thr @ axes.T, "phase": result.phases[k]}
