"""Earth-Moon low-thrust transfers in the planar CR3BP as three shaped phases: an Earth escape
spiral, an intermediate arc and a lunar capture spiral (Taheri 2014, chapter 5).

Each phase is one :class:`shaping.nlp.ShapingProblem` of the tangential-thrust CR3BP model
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
we integrate the spiral itself (:func:`shaping.perkins.spiral`, exact in two-body for every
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

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from .constants import DAY, MU_EARTH, MU_MOON, R_EARTH, R_MOON
from .ephemeris import FixedState
from .models.cr3bp import CR3BP_EARTH, CR3BP_EARTH_FREE, CR3BP_MOON, EARTH_MOON, EARTH_MOON_LUNAR, circular_orbit_state
from .perkins import nondimensional_acceleration, spiral

TWO_PI = 2.0 * math.pi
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
    reference: dict = field(default_factory=dict)
    """The dissertation's numbers for the case (reports only)."""

    def __post_init__(self) -> None:
        for key in ("h_initial_km", "h_final_km", "max_accel", "margin", "theta_fc_deg"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ValueError(f"{key}: expected a finite number, got {v!r}")
        if not self.max_accel > 0:
            raise ValueError(f"max_accel: the thrust-acceleration limit must be > 0 m/s^2, got {self.max_accel!r}")
        if not 0.0 < self.margin <= 1.0:
            raise ValueError(f"margin: expected a fraction in (0, 1], got {self.margin!r}")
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
        """The escape and capture spirals at ``margin`` x the limit (:func:`shaping.perkins.spiral`)."""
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


def legs(case: EarthMoonCase, outer: Outer, samples: int = 2000) -> Legs:
    """The phases' boundary states for the outer variables (section 5.6.2) and the spirals'
    samples for the first guesses (section 5.7.1)."""
    se, sc = case.spirals()
    te_max, tc_max = case.escape_times()
    for key, T, hi in (("T_e", outer.T_e, te_max), ("T_c", outer.T_c, tc_max)):
        if not (math.isfinite(T) and 0 < T <= hi * (1 + 1e-12)):
            raise ValueError(f"{key}: expected a phase time in (0, {hi / DAY:.6g}] days (the spiral escapes then), "
                             f"got {T / DAY if math.isfinite(T) else T!r} days")
    if not math.isfinite(outer.theta_fe):
        raise ValueError(f"theta_fe: expected a finite angle in rad, got {outer.theta_fe!r}")
    if outer.T_m is not None and not (math.isfinite(outer.T_m) and outer.T_m > 0):
        raise ValueError(f"T_m: expected a time > 0 s for the intermediate arc, got {outer.T_m!r}")
    acc = case.margin * case.max_accel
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
    th_fc = math.radians(case.theta_fc_deg)
    tc = np.linspace(0.0, outer.T_c, samples)
    q = sc.states(case.r_final, MU_MOON, outer.T_c - tc)  # the spiral's state at the time still to fly
    phi_total = float(q["angle"][0])
    rot_c = sign * (phi_total - q["angle"]) - OMEGA * tc
    turns_c = float(rot_c[-1])
    th_c = th_fc - turns_c + rot_c
    start_c = _polar_to_cartesian(q["r"][0], float(th_c[0]), -q["v_r"][0], sign * q["v_theta"][0] / q["r"][0] - OMEGA,
                                  EARTH_MOON_LUNAR)
    end_c = circular_orbit_state(case.r_final, th_fc, "moon", prograde=case.prograde)
    rdd, phid, phidd = _spiral_rates(q, MU_MOON, acc)
    fit_c = _motion(q["r"], -q["v_r"], rdd, th_c, sign * phid - OMEGA, -sign * phidd, outer.T_c, EARTH_MOON_LUNAR)
    start_m = end_e
    end_m = start_c.copy()
    end_m[0] += 1.0  # the Moon at (1, 0) from the Earth
    return Legs((start_e, end_e), (start_c, end_c), (start_m, end_m), turns_e, turns_c,
                (t / outer.T_e, fit_e), (tc / outer.T_c, fit_c))


def _n_rev(turn: float) -> int:
    return int(math.floor(turn / TWO_PI))


PHASES = ("escape", "intermediate", "capture")


def phase_problems(case: EarthMoonCase, outer: Outer, options=None) -> dict:
    """The three phases as shape NLPs of the CR3BP tangential-thrust model, each with its first
    guess: ``{phase: (problem, x0)}`` (``x0`` None: the papers' cubic, section 5.7.2)."""
    from .boundary import Transfer
    from .nlp import ShapingProblem, SolverOptions, build_shape

    opts = options or SolverOptions(max_iter=1000, limit_check=False)
    lg = legs(case, outer)
    n_e, n_c = case.n_rev_max()
    out = {}
    specs = (("escape", lg.escape, CR3BP_EARTH, EARTH_MOON, (outer.T_e / DAY,) * 2, _n_rev(lg.turns_e), case.escape,
              n_e, lg.samples_e),
             ("intermediate", lg.intermediate,
              CR3BP_EARTH_FREE if case.intermediate_steering == "free" else CR3BP_EARTH, EARTH_MOON,
              case.tm_days if outer.T_m is None else (outer.T_m / DAY,) * 2, 0, case.intermediate, 0, None),
             ("capture", lg.capture, CR3BP_MOON, EARTH_MOON_LUNAR, (outer.T_c / DAY,) * 2, _n_rev(lg.turns_c),
              case.capture, n_c, lg.samples_c))
    for name, (a, b), dyn, units, tof, n_rev, ps, nmax, samples in specs:
        tr = Transfer(FixedState(f"{name} start", tuple(a[:3]), tuple(a[3:]), units),
                      FixedState(f"{name} end", tuple(b[:3]), tuple(b[3:]), units), EPOCH, tof, n_rev,
                      case.max_accel, name=f"{case.name} {name}", dynamics=dyn)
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
        out[name] = (prob, x0)
    return out


@dataclass
class EarthMoonResult:
    """The three phases' results (:class:`shaping.result.ShapingResult`, each flown in the
    CR3BP) and the outer level's point."""

    case: EarthMoonCase
    outer: Outer
    phases: dict
    time: float
    evaluations: int = 1
    message: str = ""

    @property
    def success(self) -> bool:
        return all(r.success for r in self.phases.values())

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
                          "end_error_m_s": None if v is None else v.velocity_error_m_s}
        return {"case": self.case.name, "success": self.success, "message": self.message,
                "tof_days": self.tof_days, "T_e_days": self.outer.T_e / DAY, "T_c_days": self.outer.T_c / DAY,
                "theta_fe_deg": math.degrees(self.outer.theta_fe), "time_s": self.time,
                "evaluations": self.evaluations, "phases": rows}


def _verified(res):
    """``res`` with its CR3BP flight (:func:`shaping.verify.verify`; a least-squares phase
    already has it) and unsuccessful when the flight misses the next phase's start by more
    than ``VERIFY_TOL_DU``."""
    from .verify import VERIFY_TOL_DU, verify

    if res.get("verification") is None and res.status in (0, 1, 2, 3):
        v = res["verification"] = verify(res)
        tol_km = VERIFY_TOL_DU * res.problem.units.L / 1e3
        if v.position_error_km > tol_km and res.success:
            res["success"], res["status"] = False, 7
            res["message"] = (f"the flight misses the phase's end by {v.position_error_km:.4g} km "
                              f"(tolerance {tol_km:.4g} km)")
    return res


def solve_inner(case: EarthMoonCase, outer: Outer, options=None, cache: dict | None = None) -> EarthMoonResult:
    """The inner level (section 5.6.3): each phase's Fourier coefficients for the outer point,
    each flown in the CR3BP. ``cache`` keeps the spirals' phases between calls that share
    their times (the capture depends on T_c only, the escape on T_e and theta_f,e)."""
    t0 = time.perf_counter()
    probs = phase_problems(case, outer, options)
    keys = {"escape": ("escape", outer.T_e, outer.theta_fe), "capture": ("capture", outer.T_c), "intermediate": None}
    res = {}
    for name in ("capture", "escape", "intermediate"):
        key = keys[name]
        if cache is not None and key is not None and key in cache:
            res[name] = cache[key]
            continue
        prob, x0 = probs[name]
        res[name] = _verified(prob.solve(x0))
        if cache is not None and key is not None:
            cache[key] = res[name]
    phases = {k: res[k] for k in PHASES}
    failed = [k for k in PHASES if not phases[k].success]
    msg = "every phase flies within the limit" if not failed else "; ".join(
        f"{k}: {phases[k].message}" for k in failed)
    return EarthMoonResult(case, outer, phases, time.perf_counter() - t0, message=msg)


#: The outer level's grid (``method="grid"``): the escape's final polar angle (deg; the range
#: of section 5.6.2) and the spirals' times as fractions of their escape times (eq. (5.26): 0.8
#: to 1; below that only when nothing flies there: the dissertation's own case 2 has T_e at 0.71
#: of this TE, and from GEO the escape at 0.8 TE ends 201,000 km out).
GRID_THETA_FE = tuple(range(180, 361, 30))
GRID_FRACTIONS = (0.9, 0.8, 0.7, 0.6)
#: The intermediate arc's times (days) the grid tries, shortest first, within the case's range.
GRID_TM_DAYS = (3.0, 4.0, 5.0, 7.0, 10.0)


def _merit(r: EarthMoonResult) -> float:
    """Total time of flight (days) of a feasible point; infeasible ones rank after every
    feasible one by how many phases fail."""
    return r.tof_days if r.success else 1e3 * (1 + sum(not p.success for p in r.phases.values()))


def solve(case: EarthMoonCase, method: str = "grid", seed: int = 0, options=None, maxiter: int = 10,
          popsize: int = 5) -> EarthMoonResult:
    """The outer level: choose T_e, T_c and theta_f,e (and T_m for ``"de"``) for the shortest
    total time of flight with every phase feasible.

    ``"grid"`` (default): a deterministic multistart: the spirals at ``GRID_FRACTIONS`` of their
    escape times (the next fraction only when no point of the previous one flies), theta_f,e on
    ``GRID_THETA_FE`` and for each the intermediate's time on ``GRID_TM_DAYS`` (within
    ``case.tm_days``), shortest first, up to the first that flies (the spirals' phases are
    solved once per angle and time, not per T_m). ``"de"``: scipy's differential evolution over
    (T_e / TE_e, T_c / TE_c, theta_f,e, T_m) within eq. (5.26)'s bounds and section 5.6.2's
    angles (population ``popsize`` x 4, ``maxiter`` generations, ``seed``), the dissertation's
    genetic algorithm with exact-derivative inner solves."""
    if method not in ("grid", "de"):
        raise ValueError(f"method: expected 'grid' or 'de', got {method!r}")
    t0 = time.perf_counter()
    te, tc = case.escape_times()
    cache: dict = {}
    evaluated: list[EarthMoonResult] = []

    def run(outer: Outer) -> EarthMoonResult:
        try:
            r = solve_inner(case, outer, options, cache)
        except ValueError as exc:  # an outer point whose phases cannot be set up
            raise ValueError(f"outer point {outer}: {exc}") from exc
        evaluated.append(r)
        return r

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
    else:
        from scipy.optimize import differential_evolution

        lo_m, hi_m = case.tm_days

        def merit(v):
            return _merit(run(Outer(v[0] * te, v[1] * tc, math.radians(v[2]), v[3] * DAY)))

        differential_evolution(merit, [(0.8, 1.0), (0.8, 1.0), (180.0, 360.0), (lo_m, hi_m)], seed=seed,
                               maxiter=maxiter, popsize=popsize, polish=False, tol=0.0, atol=0.0)
    best = min(evaluated, key=_merit)
    best.time = time.perf_counter() - t0
    best.evaluations = len(evaluated)
    feasible = sum(r.success for r in evaluated)
    best.message = f"{method}: {feasible} of {len(evaluated)} outer points feasible; best: {best.message}"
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
              "theta_fc_deg", "margin", "tm_days", "intermediate_steering"}
_PHASE_KEYS = {"n_r", "n_theta", "ppr", "points"}


def load_case(name_or_path: str) -> EarthMoonCase:
    """An Earth-Moon scenario by built-in name or TOML path (``[earth_moon]`` and an optional
    ``[reference]`` table); a bad key or value is named (``earth_moon.escape.n_r: ...``)."""
    import tomllib
    from pathlib import Path

    from .config import ConfigError, _read_toml, _subtable, _unknown

    text = str(name_or_path)
    if text in builtin_cases():
        raw = (_case_dir() / f"{text}.toml").read_text(encoding="utf-8")
        data, name = tomllib.loads(raw), text
    else:
        path = Path(text)
        if not path.is_file():
            raise ConfigError(f"scenario: no such file {text!r}")
        data, name = _read_toml(path), path.stem
    table = _subtable(data, "earth_moon", _CASE_KEYS, required=True)
    for key in ("h_initial_km", "h_final_km", "max_accel_m_s2"):
        if key not in table:
            raise ConfigError(f"earth_moon.{key}: required")
    kwargs = {"name": name, "h_initial_km": table["h_initial_km"], "h_final_km": table["h_final_km"],
              "max_accel": table["max_accel_m_s2"], "reference": dict(data.get("reference", {}))}
    for key in ("prograde", "theta_fc_deg", "margin", "intermediate_steering"):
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
        _unknown(spec, _PHASE_KEYS, f"earth_moon.{phase}")
        try:
            kwargs[phase] = PhaseShape(**spec)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"earth_moon.{phase}.{exc}") from None
    try:
        return EarthMoonCase(**kwargs)
    except ValueError as exc:
        key = str(exc).split(":")[0]
        raise ConfigError(f"earth_moon.{key.replace('max_accel', 'max_accel_m_s2')}{str(exc)[len(key):]}") from None
