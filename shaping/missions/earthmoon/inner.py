"""One outer point solved: the three phases as an ``EarthMoonResult``; ``densify`` holds the limit
on the dense grid."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

from ...core.constants import DAY
from .case import GRID_FRACTIONS, PHASES, PROBLEMS, EarthMoonCase, Outer, phase_keys
from .phases import solve_phase, within_dense
from .spirals import Legs, legs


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
