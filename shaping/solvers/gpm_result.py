"""A GPM solve's result (``RefineResult``: sampled at any time, verified by forward flight), how it
is read from IPOPT's point (``result_of``), an unsolved result that says why (``unsolved``) and the
re-solves on the bodies' local models (``recentre``).
"""

from __future__ import annotations

import math

import numpy as np

from ..core.backend import NUMPY
from ..core.constants import DAY
from ..core.frames import cylindrical_to_cartesian, cylindrical_vector_to_cartesian
from ..core.kepler import TWO_PI
from ..core.power import law_ratio
from ..shapes.boundary import Transfer, excess_report
from .gpm_collocation import lagrange_interpolate
from .gpm_graph import pack
from .gpm_objectives import sun_distance
from .gpm_options import Guess
from .recentring import recentre_loop, recentred_transfer
from .status import SOLVED, Result, Status, from_ipopt
from .status import TEXT as STATUS


def result_of(problem, w, stats, solve_time, setup, kind, err) -> RefineResult:
    X, U, Ts, dts = problem.layout.unpack(w)
    U = [u * problem.u_ref for u in U]
    durations = [d * problem.T_ref for d in Ts]
    T = durations[0] if problem.phases is None else float(sum(durations))
    jd0 = problem.transfer.departure_jd + dts * problem.units.TIME / DAY
    st = str(stats.get("return_status", ""))
    status = from_ipopt(st)
    msg = STATUS[status] + (": " + INFEASIBLE if status == Status.INFEASIBLE else "")
    msg += "" if status in SOLVED else f" (IPOPT: {st}{'; ' + err if err else ''})"
    umag = np.concatenate([np.linalg.norm(u, axis=1) for u in U])
    end = problem.end_state(X[-1])
    power = problem.transfer.power
    if problem.objective.name == "min-fuel":
        mf = float(end[6])
        final_mass = mf * problem.spacecraft.mass_kg
        if power is None:
            dv = problem.c * problem.units.V * math.log(1.0 / mf) if mf > 0 else math.inf
        else:  # the exhaust velocity varies: the delta-V is the integral of |F| / m
            edges = problem.edges(T, durations)
            dv = float(sum((edges[k + 1] - edges[k]) / 2 * problem.mesh.w @ (np.linalg.norm(u, axis=1) / x[1:, 6])
                           for k, (u, x) in enumerate(zip(U, X, strict=True)))) * problem.units.V
        ratio, fmax = None, float(np.max(umag)) * problem.thrust_unit
    else:
        final_mass, fmax = None, None
        edges = problem.edges(T, durations)
        dv = float(sum((edges[k + 1] - edges[k]) / 2 * problem.mesh.w @ np.linalg.norm(u, axis=1)
                       for k, u in enumerate(U))) * problem.units.V
        peak = umag
        if problem.options.bound == "components":
            peak = np.abs(np.concatenate([np.column_stack(cylindrical_vector_to_cartesian(x[1:, 1], *u.T))
                                          for x, u in zip(X, U, strict=True)]))
        ratio = None if not math.isfinite(problem.u_limit) else float(np.max(peak)) / problem.u_limit
    if power is not None and math.isfinite(problem.u_limit):  # against the law at each LG point
        lim = np.concatenate([problem.objective.power_limit(problem, sun_distance(problem, x[1:]), NUMPY)
                              for x in X])
        ratio = law_ratio(umag, lim, 1e-12)
    n_rev = int(math.floor((float(end[1]) - float(X[0][0, 1])) / TWO_PI))
    return RefineResult(success=status in SOLVED, status=status, message=msg, nit=int(stats.get("iter_count", 0)),
                        fun=dv / problem.units.V, x=w, delta_v=dv, tof=T * problem.units.TIME, final_mass=final_mass,
                        max_thrust=fmax,
                        max_accel_ratio=ratio, n_rev=n_rev, solve_time=solve_time, setup_time=setup,
                        departure_jd=jd0, X=X, U=U, T=T, problem=problem, guess_kind=kind,
                        durations=None if problem.phases is None else durations)


def recentre(problem, res: RefineResult) -> RefineResult:
    """Solve again, from ``res``, with each body that offers a local model about its solved
    epoch replaced by it (:func:`shaping.solvers.recentring.recentre_loop`, as the shaping NLP
    does for its arrival). Iterations and times add up; a re-solve that fails keeps ``res`` and
    says so."""

    def recentred(r):
        return recentred_transfer(r.problem.transfer, {"departure": r.departure_jd,
                                                       "arrival": r.departure_jd + r.tof / DAY})

    def resolve(r, transfer):
        p = r.problem
        nxt = type(p)(transfer, p.options, p.spacecraft, breaks=None if p.phases is not None else p.breaks,
                      phases=p.phases)
        guess = Guess(r.T, tuple(r.X), tuple(r.U), r.guess_kind, None if r.durations is None else tuple(r.durations))
        new = nxt.solve(guess, fix_tof_first=False, check=False, recentre=False)
        if new.success:
            new["nit"] += r.nit
            new["solve_time"] += r.solve_time
            new["setup_time"] += r.setup_time
        return new

    return recentre_loop(res, recentred, resolve, ("states at the solved epochs", "the ends are the window fit's"))


def unsolved(problem, guess, message: str, status: int = Status.INFEASIBLE) -> RefineResult:
    """An unsuccessful result that says why, at ``guess``, without running IPOPT (the
    pipeline's answer to a limit shown out of reach before any GPM solve)."""
    guess = Guess.of(guess)
    limit = problem.limit_of(guess)
    problem.u_limit = limit
    problem.u_ref = limit if math.isfinite(limit) else 1.0
    problem.built = None
    w0, _, _ = pack(problem, guess, problem.u_ref, limit)
    res = result_of(problem, w0, {"return_status": "not solved", "iter_count": 0}, 0.0, problem.setup_time,
                       guess.kind, None)
    detail = f"{INFEASIBLE}: " if status == Status.INFEASIBLE else ""
    res["success"], res["status"], res["message"] = False, status, f"{STATUS[status]}: {detail}{message}"
    return res


INFEASIBLE = "no trajectory meets the limits and the boundary conditions"


#: SI units of one canonical cylindrical state (r, theta, z, r_dot, theta_dot, z_dot).
def cylindrical_si(u) -> np.ndarray:
    """SI per canonical unit of the cylindrical state (r, theta, z, r_dot, theta_dot, z_dot)."""
    return np.array([u.L, 1.0, u.L, u.V, 1.0 / u.TIME, u.V])




class RefineResult(Result):
    """Outcome of :meth:`GPMProblem.solve`, in the style of :class:`shaping.ShapingResult`.

    Attributes: ``success, status, message, nit, fun, delta_v`` (m/s; min-fuel: the rocket
    equation's), ``tof`` (s), ``final_mass`` (kg, None for min-dv), ``max_thrust`` (N, min-fuel),
    ``max_accel_ratio`` (min-dv: peak |u| / a_max, or peak inertial component / a_max with
    ``bound = "components"``), ``n_rev`` (whole revolutions flown), ``solve_time``,
    ``departure_jd``; ``X`` and ``U`` are the canonical cylindrical states and controls per
    segment. Sampling methods take times in seconds from departure and use the Lagrange
    interpolants of each segment.
    """

    FIELDS = {
        "x": "IPOPT's point (the packed decision vector)", "fun": "the objective (canonical)",
        "nit": "IPOPT iterations", "delta_v": "m/s (min-fuel: the rocket equation's)", "tof": "time of flight (s)",
        "final_mass": "kg (min-fuel; None for min-dv)", "max_thrust": "peak thrust (N, min-fuel)",
        "max_accel_ratio": "min-dv: peak |u| (or inertial component) / a_max", "n_rev": "whole revolutions flown",
        "solve_time": "seconds in IPOPT", "setup_time": "seconds building the problem",
        "departure_jd": "departure (JD, TDB)", "X": "canonical states per segment", "U": "controls per segment",
        "T": "canonical time of flight", "problem": "the GPMProblem solved", "guess_kind": "where the guess came from",
        "durations": "each phase's duration (canonical; phased problems)",
        "verification": "the forward flight (shaping.solvers.verify)",
        # set by the refinement pipeline (shaping.strategies.pipeline)
        "mesh_history": "one row per mesh round", "route": "the stages that led here, joined by ' + '",
        "shaped": "the shaping result the refinement started from",
        "power_check": "a power-limited thruster's flight of the thrust law (shaping.solvers.verify.power_check)",
        "refine_candidates": "one row per revolution class refined", "n_rev_candidates": "the shape search's rows",
    }

    @property
    def vinf(self) -> dict:
        """Each end's hyperbolic excess (m/s, Cartesian): the trajectory's velocity at the end
        less the body's (``{"departure": v, "arrival": v}``; zeros at an end without one)."""
        tr, u = self.transfer, self.problem.units
        jds = {"departure": self.departure_jd, "arrival": self.departure_jd + self.tof / DAY}
        ends = {"departure": np.asarray(self.X[0][0, :6], float), "arrival": self.problem.end_state(self.X[-1])[:6]}
        out = {"departure": np.zeros(3), "arrival": np.zeros(3)}
        for end in tr.excess_ends:
            _, vel = cylindrical_to_cartesian(*ends[end])
            out[end] = np.asarray(vel, float) * u.V - tr.excess_body(end).state_si(jds[end])[3:]
        return out

    def _segment(self, t):
        t = np.atleast_1d(np.asarray(t, dtype=float)) / self.problem.units.TIME
        b = np.asarray(self.edges())
        k = np.clip(np.searchsorted(b, t, side="right") - 1, 0, self.problem.K - 1)
        h = b[k + 1] - b[k]
        tau = 2.0 * (t - b[k]) / h - 1.0
        return k, tau

    def _interp(self, t, which: str) -> np.ndarray:
        k, tau = self._segment(t)
        mesh = self.problem.mesh
        out = np.empty((k.size, self.X[0].shape[1] if which == "x" else 3))
        for seg in np.unique(k):
            sel = k == seg
            if which == "x":
                out[sel] = lagrange_interpolate(mesh.state_points, self.X[seg], tau[sel])
            else:
                out[sel] = lagrange_interpolate(mesh.tau, self.U[seg], tau[sel])
        return out

    def cylindrical(self, t) -> np.ndarray:
        """``[r, theta, z, r_dot, theta_dot, z_dot]`` at times ``t`` (m, rad, m/s, rad/s)."""
        return self._interp(t, "x")[:, :6] * cylindrical_si(self.problem.units)

    def state(self, t) -> np.ndarray:
        """Cartesian ``[x, y, z, vx, vy, vz]`` (m, m/s) at times ``t``."""
        x = self._interp(t, "x")
        pos, vel = cylindrical_to_cartesian(*x[:, :6].T)
        return np.column_stack([*(p * self.problem.units.L for p in pos), *(v * self.problem.units.V for v in vel)])

    def mass(self, t) -> np.ndarray | None:
        """Mass (kg) at times ``t`` (min-fuel only)."""
        if self.problem.options.problem != "min-fuel":
            return None
        return self._interp(t, "x")[:, 6] * self.problem.spacecraft.mass_kg

    def _cartesian(self, t, u) -> np.ndarray:
        theta = self._interp(t, "x")[:, 1]
        return np.column_stack(cylindrical_vector_to_cartesian(theta, *u.T))

    def control_cylindrical(self, t) -> np.ndarray:
        """The control ``[radial, transverse, axial]`` at times ``t``: acceleration (m/s^2) for
        min-dv, thrust (N) for min-fuel."""
        u = self._interp(t, "u")
        return u * self.problem.objective.control_unit(self.problem)

    def control(self, t) -> np.ndarray:
        """The Cartesian control at times ``t``: acceleration (m/s^2) for min-dv, thrust (N) for
        min-fuel."""
        return self._cartesian(t, self.control_cylindrical(t))

    def thrust_cylindrical(self, t) -> np.ndarray:
        """Thrust acceleration ``[a_r, a_theta, a_z]`` (m/s^2) at times ``t``."""
        return self.problem.objective.thrust_of(self._interp(t, "u"), self._interp(t, "x")) * self.problem.units.A

    def thrust(self, t) -> np.ndarray:
        """Cartesian thrust acceleration (m/s^2) at times ``t``."""
        return self._cartesian(t, self.thrust_cylindrical(t))

    def control_times(self) -> np.ndarray:
        """Times (s) of the LG collocation points, where the control is a decision variable."""
        return self.problem.node_times(self.T, self.get("durations"))[:, 1:].ravel() * self.problem.units.TIME

    def edges(self) -> list[float]:
        """Segment edges (canonical time) of this solution (with phases: of its durations)."""
        return self.problem.edges(self.T, self.get("durations"))

    @property
    def transfer(self) -> Transfer:
        return self.problem.transfer

    @property
    def tof_days(self) -> float:
        return self.tof / DAY

    def summary(self) -> dict:
        return {
            "success": bool(self.success), "status": int(self.status), "message": self.message,
            "problem": self.problem.options.problem, "delta_v_km_s": self.delta_v / 1e3,
            "tof_days": self.tof_days, "final_mass_kg": self.final_mass,
            "max_thrust_n": self.max_thrust, "max_accel_ratio": self.max_accel_ratio, "n_rev": self.n_rev,
            "iterations": int(self.nit), "solve_time_s": self.solve_time, "setup_time_s": self.setup_time,
            "departure_jd": self.departure_jd, "nodes": self.problem.options.nodes,
            "segments": self.problem.K, "bound": self.problem.options.bound,
            "mesh_breaks": [float(e) / float(self.T) for e in self.edges()],
            "warm_start": self.guess_kind,
            **excess_report(self.transfer, self.vinf),
            **({"phases": [{"duration_days": d * self.problem.units.TIME / DAY, "segments": p.segments,
                            "coast": p.coast} for p, d in zip(self.problem.phases, self["durations"], strict=True)]}
               if self.get("durations") is not None else {}),
            **{k: self[k] for k in ("route", "refine_candidates", "n_rev_candidates", "mesh_history") if k in self},
        }
