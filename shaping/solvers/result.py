"""The result of a shaping solve, shaped like :class:`scipy.optimize.OptimizeResult`."""

from __future__ import annotations

import numpy as np

from ..core.backend import NUMPY
from ..core.constants import AU, DAY
from ..core.frames import cylindrical_to_cartesian
from ..shapes.boundary import excess_report
from .status import TEXT as STATUS  # noqa: F401  (the one table of outcomes, re-exported)
from .status import Result


class OfProblem:
    """The transfer and departure of a result that keeps its ``problem``."""

    @property
    def transfer(self):
        return self.problem.transfer

    @property
    def departure_jd(self) -> float:
        return self.problem.transfer.departure_jd


class ShapingResult(OfProblem, Result):
    """Outcome of :meth:`shaping.solvers.nlp.ShapingProblem.solve`.

    Attributes (besides ``x, success, status, message, fun, nit, nfev, maxcv``)
    ----------
    delta_v : float
        Delta-V in m/s (quadrature of |a| on the nodes).
    delta_v_dense : float
        Delta-V in m/s by Simpson's rule on a dense grid (a check of the nodes' resolution).
    tof : float
        Time of flight in s.
    n_rev : int
        Whole revolutions actually flown.
    max_accel_ratio, max_accel_ratio_dense : float or None
        Peak |a| over the limit on the nodes and on a dense grid (None when unconstrained).
    peak_accel, peak_accel_dense : float
        Peak |a| in m/s^2 on the nodes and on the dense grid.
    radius_min : float
        Smallest distance from the central body on the dense grid (m).
    solve_time, setup_time : float
        Wall-clock seconds in IPOPT (all starts) and in building the problem.

    ``x`` is the decision vector ``[X_r, X_theta, X_z, v_inf, T]`` in canonical units (the layout of
    :class:`shaping.solvers.nlp.ShapingProblem`). The sampling methods take times in seconds from
    departure, anywhere in [0, tof].
    """

    FIELDS = {
        "x": "the decision vector [X_r, X_theta, X_z, v_inf, T] (canonical)",
        "fun": "the objective at x (canonical delta-V)", "nit": "IPOPT iterations (all starts)",
        "nfev": "objective evaluations", "maxcv": "the peak |a| above the limit (m/s^2; 0 within it)",
        "delta_v": "m/s on the nodes", "delta_v_dense": "m/s on the dense grid", "tof": "time of flight (s)",
        "n_rev": "whole revolutions flown", "max_accel_ratio": "peak |a| / a_max on the nodes (None: no limit)",
        "max_accel_ratio_dense": "peak |a| / a_max on the dense grid", "peak_accel": "peak |a| on the nodes (m/s^2)",
        "peak_accel_dense": "peak |a| on the dense grid (m/s^2)", "radius_min": "smallest radius (m)",
        "residual_max": "a least-squares model's largest residual at the nodes",
        "solve_time": "seconds in IPOPT", "setup_time": "seconds building the problem",
        "problem": "the ShapingProblem solved", "ipopt_status": "IPOPT's return status of the best run",
        "n_solves": "IPOPT runs (the limit check's included)",
        "verification": "the forward flight (shaping.solvers.verify)",
        "trim": "the flown trim's report (least-squares models)", "thrust_trim": "the trim's coefficients, applied",
        "limit_multiple_needed": "an infeasible problem: the multiple of a_max that the relaxed optimum needs",
        # set by the revolution search (shaping.strategies.revolutions)
        "n_rev_candidates": "one row per revolution class screened or solved",
        "class_results": "revolution class -> its result", "n_rev_class": "the class chosen",
        "search_iterations": "IPOPT iterations over the search",
    }

    #: The fields :meth:`__repr__` shows (the problem, the decision vector and nested results are
    #: left out: scipy's repr cannot print a dict keyed by revolution class).
    REPR_KEYS = ("success", "status", "message", "delta_v", "tof", "n_rev", "max_accel_ratio", "peak_accel",
                 "nit", "solve_time")

    def __repr__(self) -> str:
        shown = [k for k in self.REPR_KEYS if k in self]
        width = max(map(len, shown), default=0) + 1
        return "\n".join(f"{k.rjust(width)}: {self[k]!r}" for k in shown)

    @property
    def vinf(self) -> dict:
        """Each end's hyperbolic excess (m/s, Cartesian): ``{"departure": v, "arrival": v}``
        (zeros at an end without one)."""
        return self.problem.excess_si(self.x)

    def mass(self, t):
        """Mass (kg) at times ``t`` of a power-limited transfer: the rocket equation integrated
        along the shape's thrust, ``m' = -|a| m / c(R)`` with the thruster's exhaust velocity at
        each point's distance from the Sun (trapezoid on 4,001 points, interpolated); None
        without a power law (the shape itself has no mass)."""
        power = self.problem.transfer.power
        if power is None:
            return None
        if getattr(self, "_mass_table", None) is None:
            from scipy.integrate import cumulative_trapezoid

            grid = np.linspace(0.0, float(self.tof), 4001)
            a = np.linalg.norm(self.thrust_cylindrical(grid), axis=1)
            R = np.linalg.norm(self.state(grid)[:, :3], axis=1) / AU
            m = power.mass_kg * np.exp(-cumulative_trapezoid(a / power.exhaust_velocity(R), grid, initial=0.0))
            self._mass_table = (grid, m)
        grid, m = self._mass_table
        return np.interp(np.atleast_1d(np.asarray(t, dtype=float)), grid, m)

    def states_at(self, t):
        problem = self.problem
        t = np.atleast_1d(np.asarray(t, dtype=float))
        T = float(self.x[-1])
        tau = np.clip(t / (T * problem.units.TIME), 0.0, 1.0)
        return problem.shape.states(problem.conditions(self.x), problem.coefficients(self.x), tau), T

    def _z(self, st):
        """z and its tau-derivative (zeros for a planar model)."""
        if hasattr(st, "z"):
            return st.z, st.z1
        return 0.0 * st.r, 0.0 * st.r

    def cylindrical(self, t) -> np.ndarray:
        """``[r, theta, z, r_dot, theta_dot, z_dot]`` at times ``t`` (m, rad, m/s, rad/s)."""
        st, T = self.states_at(t)
        u = self.problem.units
        z, z1 = self._z(st)
        return np.column_stack([st.r * u.L, st.th, z * u.L, st.r1 / T * u.V, st.th1 / (T * u.TIME), z1 / T * u.V])

    def state(self, t) -> np.ndarray:
        """Cartesian ``[x, y, z, vx, vy, vz]`` at times ``t`` (m, m/s), ecliptic J2000."""
        st, T = self.states_at(t)
        u = self.problem.units
        z, z1 = self._z(st)
        pos, vel = cylindrical_to_cartesian(st.r, st.th, z, st.r1 / T, st.th1 / T, z1 / T)
        return np.column_stack([*(p * u.L for p in pos), *(v * u.V for v in vel)])

    def position(self, t) -> np.ndarray:
        """Cartesian position (m) at times ``t``."""
        return self.state(t)[:, :3]

    def velocity(self, t) -> np.ndarray:
        """Cartesian velocity (m/s) at times ``t``."""
        return self.state(t)[:, 3:]

    def thrust_cylindrical(self, t) -> np.ndarray:
        """Thrust acceleration in the model's components (``[a_r, a_theta, a_z]``, m/s^2) at
        times ``t``."""
        st, T = self.states_at(t)
        return np.column_stack(self.problem.dynamics.control(st, T, NUMPY)) * self.problem.units.A

    def thrust(self, t) -> np.ndarray:
        """Cartesian thrust acceleration (m/s^2) at times ``t``: the shape's, with the flown
        correction of a least-squares shape (``thrust_trim``, :mod:`shaping.solvers.trim`) where it has one."""
        if self.get("thrust_trim") is None:
            return self.shape_thrust(t)
        from .trim import trimmed_thrust

        return trimmed_thrust(self, self["thrust_trim"], t)

    def shape_thrust(self, t) -> np.ndarray:
        """Cartesian thrust acceleration (m/s^2) of the shape itself at times ``t``."""
        st, T = self.states_at(t)
        dyn = self.problem.dynamics
        a = dyn.control(st, T, NUMPY)
        return np.column_stack(dyn.control_cartesian(st, a, NUMPY)) * self.problem.units.A

    @property
    def tof_days(self) -> float:
        return self.tof / DAY

    def summary(self) -> dict:
        """A JSON-ready dict of the scalar outcome (the keys of ``shaping solve --json``)."""
        tr = self.problem.transfer
        return {
            "method": self.problem.shape.method,
            "success": bool(self.success),
            "status": int(self.status),
            "message": self.message,
            "delta_v_km_s": self.delta_v / 1e3,
            "delta_v_dense_km_s": self.delta_v_dense / 1e3,
            "tof_days": self.tof_days,
            "n_rev": int(self.n_rev),
            "accel_limit_m_s2": tr.max_accel,
            "peak_accel_m_s2": self.peak_accel,
            "peak_accel_dense_m_s2": self.peak_accel_dense,
            "max_accel_ratio": self.max_accel_ratio,
            "max_accel_ratio_dense": self.max_accel_ratio_dense,
            "radius_min_km": (self.radius_min / 1e3 if np.isfinite(self.get("radius_min", np.nan)) else None),
            "central_body_radius_km": tr.units.surface / 1e3,
            "residual_max": float(self.get("residual_max", 0.0)),
            "model": tr.dynamics.name,
            **({"theta_f_rad": self.problem.theta_f(self.x)} if tr.free_theta_f else {}),
            **excess_report(tr, self.vinf),
            "iterations": int(self.nit),
            "evaluations": int(self.nfev),
            "solve_time_s": self.solve_time,
            "setup_time_s": self.setup_time,
            "departure_jd": tr.departure_jd,
            "orders": list(self.problem.shape.orders),
            "nodes": int(self.problem.shape.nodes.size),
            "x": [float(v) for v in self.x],
            **({"n_rev_candidates": self["n_rev_candidates"]} if "n_rev_candidates" in self else {}),
            **({"trim": self["trim"]} if "trim" in self else {}),
        }
