"""One outer point solved: the three phases as an ``EarthMoonResult``; ``densify`` holds the limit
on the dense grid."""

from __future__ import annotations

import math
import time

from ...core.constants import DAY
from ...solvers.status import Result, Status
from .case import PHASES, PROBLEMS, EarthMoonCase, Outer, phase_keys
from .phases import solve_phase, within_dense
from .settings import SETTINGS
from .spirals import Legs, legs


class EarthMoonResult(Result):
    """The three phases' results (:class:`shaping.solvers.result.ShapingResult`, each flown in the
    CR3BP) and the outer level's point; ``success`` when every phase flies and (once the
    continuous flights are solved, :meth:`add_flight`) the free-steering one reaches the target
    orbit."""

    FIELDS = {
        "case": "the Earth-Moon case (EarthMoonCase)", "outer": "the outer level's point (Outer)",
        "phases": "phase name -> its ShapingResult (or WindowedPhase)", "time": "wall-clock seconds",
        "evaluations": "outer points solved", "phases_success": "whether every phase flies within the limit",
        "flights": "per problem of PROBLEMS solved, the phases made one continuous flight (FlightResult)",
    }
    DEFAULTS = {"evaluations": 1, "message": ""}

    def __init__(self, case: EarthMoonCase, outer: Outer, phases: dict, time: float, **fields) -> None:
        failed = next((phases[k] for k in PHASES if k in phases and not phases[k].success), None)
        super().__init__(case=case, outer=outer, phases=phases, time=time, flights={},
                         phases_success=failed is None, success=failed is None,
                         status=Status.CONVERGED if failed is None else failed.status, **fields)

    def add_flight(self, name: str, flight) -> None:
        """Keep the continuous flight of problem ``name``; the free-steering one decides
        ``success``."""
        self.flights[name] = flight
        if name == "free-steering":
            self.success = self.phases_success and flight.success
            self.status = flight.status if self.phases_success else self.status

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
            row["spiral_bounds_te"] = list(PROBLEMS[name][1] or (min(SETTINGS.grid_fractions), 1.0))
            row["reference_tof_days"] = ref
            flights[name] = row
        return {"case": self.case.name, "success": self.success, "status": int(self.status), "message": self.message,
                "phases_success": self.phases_success, "continuous": flights,
                "tof_days": self.tof_days, "T_e_days": self.outer.T_e / DAY, "T_c_days": self.outer.T_c / DAY,
                "theta_fe_deg": math.degrees(self.outer.theta_fe) % 360.0,
                "theta_fc_deg": math.degrees(self.outer.fc(self.case)) % 360.0, "time_s": self.time,
                "evaluations": self.evaluations, "phases": rows}


def _point(case: EarthMoonCase, outer: Outer, phases: dict, t0: float) -> EarthMoonResult:
    failed = [k for k in PHASES if not phases[k].success]
    msg = "every phase flies within the limit" if not failed else "; ".join(
        f"{k}: {phases[k].message}" for k in failed)
    return EarthMoonResult(case, outer, {k: phases[k] for k in PHASES}, time.perf_counter() - t0, message=msg)


def solve_inner(case: EarthMoonCase, outer: Outer, options=None, cache: dict | None = None,
                dense: bool = True, windows_first: bool = False, lg: Legs | None = None) -> EarthMoonResult:
    """The inner level (section 5.6.3): each phase's Fourier coefficients for the outer point,
    each flown in the CR3BP, and (``dense``) within the limit on the dense grid
    (:func:`within_dense`; the outer level's search leaves that to its best points).
    ``cache`` keeps the phases between calls that share their times; ``windows_first``: as
    :func:`solve_phase`; ``lg`` the point's :func:`legs` when the caller has them."""
    t0 = time.perf_counter()
    lg = lg or legs(case, outer)
    keys = phase_keys(outer, case)
    res = {}
    for name in ("capture", "escape", "intermediate"):
        key = keys[name]
        if cache is not None and key is not None and key in cache:
            res[name] = cache[key]
            continue
        res[name] = solve_phase(case, outer, name, lg, options, windows_first=windows_first)
        if cache is not None and key is not None:
            cache[key] = res[name]
    r = _point(case, outer, res, t0)
    return densify(r, options, cache, lg) if dense else r


def densify(point: EarthMoonResult, options=None, cache: dict | None = None, lg: Legs | None = None) -> EarthMoonResult:
    """``point`` with each phase within the limit on the dense grid (:func:`within_dense`),
    the cache's entries replaced; ``lg`` the point's :func:`legs` when the caller has them."""
    t0 = time.perf_counter() - point.time
    keys = phase_keys(point.outer, point.case)
    lg = lg or legs(point.case, point.outer)
    phases = {}
    for name in PHASES:
        key = keys[name]
        if cache is not None and key is not None and key in cache and cache[key] is not point.phases[name]:
            phases[name] = cache[key]  # densified already (another point shares the phase)
        else:
            res = within_dense(point.case, point.outer, name, point.phases[name], lg, options)
            if not res.success and point.phases[name].success:  # the next richer shapes, the dense grid required
                more = solve_phase(point.case, point.outer, name, lg, options,
                                    start=point.phases[name].get("rung", 0) + 1, dense=True)
                res = more if more is not None and more.success else res
            phases[name] = res
        if cache is not None and key is not None:
            cache[key] = phases[name]
    return _point(point.case, point.outer, phases, t0)
