"""The on/off settings (``OnOffOptions``) and result (``OnOffResult``: the intervals, the flown
thrust, the verification)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..result import OfProblem
from ..status import Result


@dataclass(frozen=True)
class OnOffOptions:
    """Settings of :func:`solve_onoff`.

    threshold
        ``|T_a| / T_a,max`` above which a point of the continuous solution counts as thrusting.
    min_arc
        Intervals shorter than this fraction of the time of flight merge into their neighbours.
    samples
        Points of the dense grid the continuous solution is rounded on.
    steps_per_turn
        Runge-Kutta steps per 2 pi of the smallest orbit's angular motion (the step is
        ``2 pi r_min^1.5 / steps_per_turn`` in canonical time), at least ``min_steps`` per arc.
    intervals_per_turn
        Intervals of the relaxation per revolution of the continuous solution (``grid =
        "angle"``, default: equal steps of its polar angle) or per period of the lowest orbit
        (``grid = "time"``: equal times).
    structure
        ``"relaxed"`` (the relaxation rounded, default) or ``"cff"`` (the continuous solution
        rounded directly).
    pulse_per_turn, pulse_refine
        When the switch times from the relaxation fail: cells per period of the lowest orbit of
        the relaxation's pulse-width modulation (:func:`pulse_width`), and the factor on the
        Runge-Kutta steps of the solve that puts its durations on the arrival
        (:func:`_least_change`).
    """

    threshold: float = 0.5
    min_arc: float = 0.002
    samples: int = 2000
    steps_per_turn: int = 80
    min_steps: int = 4
    intervals_per_turn: float = 16.0
    full_tol: float = 1e-3
    split: str = "adjacent"
    structure: str = "relaxed"
    grid: str = "angle"
    pulse_per_turn: float = 32.0
    pulse_refine: float = 3.0
    tol: float = 1e-10
    max_iter: int = 500

    def __post_init__(self) -> None:
        if not 0.0 < self.threshold < 1.0:
            raise ValueError(f"on/off threshold: expected a value in (0, 1), got {self.threshold}")
        if not 0.0 <= self.min_arc < 0.5:
            raise ValueError(f"on/off min_arc: expected a fraction in [0, 0.5), got {self.min_arc}")
        if self.structure not in ("relaxed", "cff"):
            raise ValueError(f"on/off structure: expected 'relaxed' or 'cff', got {self.structure!r}")
        for name in ("pulse_per_turn", "pulse_refine"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"on/off {name}: expected a number > 0, got {v}")
        if self.grid not in ("time", "angle"):
            raise ValueError(f"on/off grid: expected 'time' or 'angle', got {self.grid!r}")
        for name in ("samples", "steps_per_turn", "min_steps", "max_iter"):
            if int(getattr(self, name)) < 1:
                raise ValueError(f"on/off {name}: expected a whole number >= 1, got {getattr(self, name)}")


#: The settings a call without ``options`` uses.
DEFAULT_OPTIONS = OnOffOptions()


class OnOffResult(OfProblem, Result):
    """An on/off tangential-thrust trajectory: interval values, durations and its verification."""

    FIELDS = {
        "signs": "each interval's value (+1, 0, -1)", "edges": "interval edges (canonical time, 0 to T)",
        "delta_v": "m/s", "tof": "time of flight (s)", "nit": "IPOPT iterations",
        "solve_time": "wall-clock seconds: structure, NLP build and IPOPT",
        "continuous": "the relaxed (continuous) solution the switches start from",
        "problem": "the on/off problem", "verification": "the forward flight (shaping.solvers.verify)",
        "states": "canonical [x, y, vx, vy] at the Runge-Kutta steps", "node_times": "their canonical times",
        "radius_min": "smallest radius at the Runge-Kutta steps (m)",
    }
    DEFAULTS = {"verification": None, "states": None, "node_times": None, "radius_min": math.nan}

    def switch_edges(self) -> list[float]:
        """Interval edges in canonical time (the pieces :func:`shaping.solvers.verify.verify` restarts at)."""
        return [float(e) for e in self.edges]

    def sign(self, t) -> np.ndarray:
        """The interval value (+1, 0, -1) at times ``t`` (s)."""
        tc = np.atleast_1d(np.asarray(t, dtype=float)) / self.problem.units.TIME
        k = np.clip(np.searchsorted(self.edges, tc, side="right") - 1, 0, len(self.signs) - 1)
        return np.asarray(self.signs)[k]

    def state(self, t) -> np.ndarray:
        """Cartesian ``[x, y, z, vx, vy, vz]`` (m, m/s) at times ``t``, linear between the
        integrator's steps (for plots and the thrust direction)."""
        u = self.problem.units
        tc = np.atleast_1d(np.asarray(t, dtype=float)) / u.TIME
        X = np.column_stack([np.interp(tc, self.node_times, self.states[:, i]) for i in range(4)])
        zero = np.zeros(tc.size)
        return np.column_stack([X[:, 0] * u.L, X[:, 1] * u.L, zero, X[:, 2] * u.V, X[:, 3] * u.V, zero])

    def thrust(self, t) -> np.ndarray:
        """Cartesian thrust acceleration (m/s^2): T_a,max times the interval value along the
        velocity (the integrator realigns it with its own velocity)."""
        s = self.state(t)
        v = s[:, 3:]
        n = np.linalg.norm(v, axis=1)[:, None]
        return (self.sign(t) * self.problem.a_max * self.problem.units.A)[:, None] * v / n

    def thrust_magnitude(self, t) -> np.ndarray:
        """Signed T_a (m/s^2) at times ``t``."""
        return self.sign(t) * self.problem.a_max * self.problem.units.A

    def summary(self) -> dict:
        u = self.problem.units
        v = self.verification
        return {
            "thrust": "on-off",
            "success": bool(self.success), "status": int(self.status), "message": self.message,
            "delta_v_km_s": self.delta_v / 1e3, "tof_days": self.tof / 86400.0,
            "intervals": [{"value": int(s), "start_s": float(a * u.TIME), "end_s": float(b * u.TIME)}
                          for s, a, b in zip(self.signs, self.edges[:-1], self.edges[1:], strict=True)],
            "iterations": int(self.nit), "solve_time_s": self.solve_time,
            "radius_min_km": self.radius_min / 1e3 if math.isfinite(self.radius_min) else None,
            "central_body_radius_km": u.surface / 1e3,
            "verify": v.as_dict() if v is not None else None,
            "continuous_delta_v_km_s": self.continuous.delta_v / 1e3,
            "continuous_solve_time_s": self.continuous.solve_time,
        }
