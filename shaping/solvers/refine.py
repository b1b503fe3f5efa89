"""Optimal-control refinement by the Gauss pseudospectral method (GPM), warm-started from a
shaping result, a user guess or a naive guess.

Transcription (Benson 2005; Rao et al. 2010, GPOPS): the time of flight is split into
``segments`` equal phases; on each, the state is a Lagrange polynomial through the phase start
and the N Legendre-Gauss (LG) points, the dynamics are collocated at the LG points and the phase
end follows by Gauss quadrature. Phases are joined by continuity; the first starts at the
departure body's state, the last ends at the target's state at t0 + T (the same CasADi kernels
as the shaping NLP's: differentiable in T and in a free departure date).

The state is the shaping's own: cylindrical ``(r, theta, z, r_dot, theta_dot, z_dot[, m])`` with
theta unwrapped, the control the thrust in the radial / transverse / axial frame, and the
dynamics the shaping's inverse dynamics (the model's ``control``, :mod:`shaping.models`) written
as collocation residuals ``h/2 (a_required(q, q_dot, q_ddot) - u) = 0`` with q_ddot = (2/h) D V.
The arrival azimuth is the target's continuous azimuth plus the 2 pi K of the revolution class
(taken from the warm start), so the optimiser cannot shed or add revolutions: in Cartesian
coordinates a multi-revolution transfer (Earth-Dionysus) wandered between revolution classes and
ended infeasible or in poor optima (docs/conventions.md).

Problems
--------
``min-dv``
    Minimise the integral of |u| subject to |u| <= a_max (Fan et al. 2020's GPM), in the exact
    smooth slack form sqrt(|u_k|^2 + eps^2) <= s_k <= a_max, minimise sum w_k s_k.
``min-fuel``
    Thrust-limited minimum fuel (Taheri 2014's GPOPS runs): state (r, v, m), control the thrust
    vector F, m' = -s / (Isp g0) with |F| <= s <= F_max; maximise the final mass.

Everything is canonical inside: DU, TU, masses in units of the initial mass, thrust in units of
m0 * DU / TU^2.
"""

from __future__ import annotations

import math
import time

import numpy as np

from ..core.constants import G0, R_MIN
from ..core.kepler import TWO_PI
from ..core.resources import check_memory
from ..shapes.boundary import BoundaryModel, Transfer, arrival_cylindrical
from .gpm_collocation import Layout, Mesh
from .gpm_graph import build, pack
from .gpm_guess import guess_from_cartesian, guess_from_shaping, naive_guess
from .gpm_objectives import OBJECTIVES
from .gpm_options import (
    BOUNDS,
    EPS,
    MIN_SEGMENTS,
    POWER_EPS,
    PROBLEMS,
    SEGMENTS_PER_REV,
    Guess,
    Phase,
    RefineOptions,
    Spacecraft,
    gpm_memory,
)
from .gpm_result import RefineResult, recentre, result_of, unsolved
from .status import TEXT as STATUS
from .status import Status, converged
from .verify import VERIFY_TOL_DU


class GPMProblem:
    """A Gauss pseudospectral transcription of a transfer.

    NLP variables (canonical, scaled as noted): per segment the cylindrical states at the start
    and the N LG points (ns = 6 or 7 per point), the controls (3 per LG point, radial /
    transverse / axial, in units of ``u_ref``), the slacks (1 per LG point, units of ``u_ref``);
    then T (units of ``T_ref``) and the departure offset (TU, fixed at 0 without a window). The
    revolution class (the 2 pi K added to the target's azimuth) is an NLP parameter.

    Parameters
    ----------
    transfer
        The transfer (its time-of-flight bounds bound T; its limit is the min-dv limit; its
        revolutions set the class of the naive guess).
    options
        :class:`RefineOptions`.
    spacecraft
        Required for ``min-fuel``.
    """

    #: Lower bound (AU) on the radius of every state point: keeps the iterates off the z axis.
    R_MIN = R_MIN

    def __init__(self, transfer: Transfer, options: RefineOptions | None = None,
                 spacecraft: Spacecraft | None = None, breaks=None, phases=None) -> None:
        t0 = time.perf_counter()
        if transfer.dynamics.coordinates != ("r", "theta", "z"):
            raise ValueError(f"dynamics: the GPM refines 3D cylindrical models (r, theta, z), not "
                             f"{transfer.dynamics.name!r} {transfer.dynamics.coordinates}")
        if transfer.free_theta_f:
            raise ValueError("theta_f: the GPM refines rendezvous transfers (a fixed final angle); fix theta_f "
                             "at the shape's value to refine an orbit-raising case")
        self.transfer = transfer
        self.dynamics, self.units = transfer.dynamics, transfer.units
        self.options = options or RefineOptions()
        self.spacecraft = spacecraft
        self.boundary = BoundaryModel(transfer)
        self.phases = None
        if phases is not None:
            if breaks is not None:
                raise ValueError("phases: give phases or breaks, not both (each phase has its own segments)")
            self.phases = tuple(phases)
            if not self.phases or not all(isinstance(p, Phase) for p in self.phases):
                raise ValueError("phases: expected a non-empty sequence of Phase")
            total = sum(p.fraction for p in self.phases)
            if abs(total - 1.0) > 1e-9:
                raise ValueError(f"phases: the fractions must add up to 1, got {total!r}")
            if all(p.coast for p in self.phases):
                raise ValueError("phases: at least one phase must thrust")
            cuts = np.concatenate([[0.0], np.cumsum([p.fraction for p in self.phases])])
            breaks = np.concatenate([[0.0], *[cuts[i] + p.fraction * np.arange(1, p.segments + 1) / p.segments
                                              for i, p in enumerate(self.phases)]])
            breaks[-1] = 1.0
        if breaks is None:
            K = self.options.segments
            if K is None:
                K = max(MIN_SEGMENTS, SEGMENTS_PER_REV * (self.boundary.n_rev + 1))
            breaks = np.linspace(0.0, 1.0, K + 1)
        breaks = np.asarray(breaks, dtype=float)
        if (breaks.ndim != 1 or breaks.size < 2 or not np.all(np.isfinite(breaks)) or breaks[0] != 0.0
                or breaks[-1] != 1.0 or np.any(np.diff(breaks) <= 0.0)):
            raise ValueError(f"breaks: expected increasing fractions of the time of flight from 0 to 1, got {breaks!r}")
        self.breaks = breaks
        self.K = breaks.size - 1
        check_memory("refine.segments", gpm_memory(self.K, self.options.nodes),
                     f"the GPM on {self.K} segments of {self.options.nodes} points")
        #: Equal segments: lengths computed as T / K (bit-for-bit the transcription before meshes
        #: could be non-uniform, so benchmark iterations stay the same).
        self.uniform = self.phases is None and bool(np.allclose(np.diff(breaks), 1.0 / self.K, rtol=0.0, atol=1e-15))
        #: per segment: its phase (0 without phases) and whether it coasts
        self.segment_phase = (np.zeros(self.K, int) if self.phases is None else
                              np.repeat(np.arange(len(self.phases)), [p.segments for p in self.phases]))
        self.coasting = (np.zeros(self.K, bool) if self.phases is None else
                         np.array([self.phases[i].coast for i in self.segment_phase]))
        if self.options.problem == "min-fuel" and spacecraft is None:
            raise ValueError("spacecraft: the min-fuel problem needs a [spacecraft] table (mass_kg, isp_s)")
        self.mesh = Mesh.build(self.options.nodes)
        self.objective = OBJECTIVES[self.options.problem]
        self.ns = self.objective.ns
        self.layout = Layout(self.K, self.options.nodes, self.ns, 1 if self.phases is None else len(self.phases))
        self.T_ref = self.boundary.tof_ref
        if spacecraft is not None:
            self.thrust_unit = spacecraft.mass_kg * self.units.A  # N per canonical thrust unit
            self.c = spacecraft.isp_s * G0 / self.units.V
        self.setup_time = time.perf_counter() - t0
        self.built = None  # the NLP built for a control scale (gpm_graph.build): solver, bounds, rows
        self.u_ref = None  # that control scale
        #: the cone's smoothing: a power-limited thruster's propellant is checked against its flight
        #: to 0.1 %, and eps costs up to eps x F_max over every coast (0.2 % at 1e-3 on Earth-Mars)
        self.eps = EPS if transfer.power is None else POWER_EPS

    # ------------------------------------------------------------------ guesses
    def node_times(self, T: float, durations=None) -> np.ndarray:
        """Times (TU) of every state point, segment by segment: shape (segments, N + 1)."""
        if self.uniform:
            h = T / self.K
            return np.array([k * h + (self.mesh.state_points + 1.0) * h / 2.0 for k in range(self.K)])
        b = self.edges(T, durations)
        return np.array([b[k] + (self.mesh.state_points + 1.0) * (b[k + 1] - b[k]) / 2.0 for k in range(self.K)])

    def durations_of(self, T, durations=None) -> list:
        """The phases' durations (the units of T): ``durations``, or their fractions of T."""
        if self.phases is None:
            return [T]
        if durations is None:
            return [T * p.fraction for p in self.phases]
        if len(durations) != len(self.phases):
            raise ValueError(f"durations: expected {len(self.phases)} phase durations, got {len(durations)}")
        return list(durations)

    def edges(self, T, durations=None):
        """Segment edges in time (the units of T): ``K + 1`` values from 0 to T. With phases the
        segments split each phase's duration (``durations``; default its fraction of T)."""
        if self.uniform:
            h = T / self.K
            return [k * h for k in range(self.K + 1)]
        if self.phases is None:
            return [T * float(b) for b in self.breaks]
        out, start = [0.0 * T], 0.0 * T
        for p, d in zip(self.phases, self.durations_of(T, durations), strict=True):
            out.extend(start + d * (j / p.segments) for j in range(1, p.segments + 1))
            start = start + d
        return out

    def guess_from_shaping(self, result, kind: str = "shaping") -> Guess:
        """:func:`shaping.solvers.gpm_guess.guess_from_shaping` of this problem."""
        return guess_from_shaping(self, result, kind)

    def guess_from_cartesian(self, T: float, state, control=None, kind: str = "user") -> Guess:
        """:func:`shaping.solvers.gpm_guess.guess_from_cartesian` of this problem."""
        return guess_from_cartesian(self, T, state, control, kind)

    def naive_guess(self) -> Guess:
        """:func:`shaping.solvers.gpm_guess.naive_guess` of this problem."""
        return naive_guess(self)

    # ------------------------------------------------------------------ the NLP
    def limit_of(self, guess: Guess) -> float:
        """The control bound in canonical units: a_max (min-dv) or F_max (min-fuel)."""
        return self.objective.limit(self, guess)

    @staticmethod
    def peak_control(guess) -> float:
        """Largest |u| of a guess at the collocation points (canonical; for a shaping guess in
        min-fuel: max a(t) m(t), Taheri 2014 section 4.4)."""
        return max(float(np.max(np.linalg.norm(u, axis=1))) for u in Guess.of(guess).U)




    def turns_of(self, guess) -> float:
        """The 2 pi K of the revolution class a guess flies: its final azimuth against the
        target's continuous azimuth at the guess's T."""
        X, T = (guess.X, guess.T) if isinstance(guess, Guess) else (guess["X"], guess["T"])
        th_end = float(self.end_state(X[-1])[1])
        base = float(arrival_cylindrical(self.boundary.kind, self.boundary.target, 0.0, T)[1])
        return TWO_PI * round((th_end - base) / TWO_PI)

    def solve(self, guess, limit_scale: float = 1.0, fix_tof_first: bool | None = None,
              check: bool = True, recentre: bool = True) -> RefineResult:
        """Solve from a guess (:meth:`guess_from_shaping`, :meth:`naive_guess`,
        :meth:`guess_from_cartesian`: a :class:`Guess`, or a mapping with its fields). The
        refinement flies the guess's revolution class.

        ``limit_scale`` multiplies the control bound (a homotopy step: the scaling, the graph
        and the reported ratio stay those of the real limit); ``fix_tof_first`` overrides
        :attr:`RefineOptions.fixed_tof_first`; ``check=False`` skips the forward-integration
        verification (intermediate homotopy and mesh steps). A verified solve with the real
        limit whose bodies offer a local model (DE421) is then put on their true states at the
        solved epochs (:meth:`recentre`; ``recentre=False`` skips it)."""
        if not (isinstance(limit_scale, int | float) and math.isfinite(limit_scale) and limit_scale > 0):
            raise ValueError(f"limit_scale: must be a finite number > 0, got {limit_scale!r}")
        t_start = time.perf_counter()
        guess = Guess.of(guess)
        if len(guess.X) != self.K or len(guess.U) != self.K:
            raise ValueError(f"guess: expected {self.K} segments of X and U")
        limit = self.limit_of(guess)
        u_ref = limit if math.isfinite(limit) else max(1e-3, max(float(np.max(np.abs(u))) for u in guess.U))
        self.u_limit = limit  # read by _build (component rows) and _result
        if self.built is None or self.u_ref != u_ref:
            build(self, u_ref)
        w0, lbx, ubx = pack(self, guess, u_ref, limit * limit_scale)
        lbg, ubg = self.built["lbg"], self.built["ubg"]
        if limit_scale != 1.0 and self.built["component_rows"]:
            lbg, ubg = lbg.copy(), ubg.copy()
            for start, n in self.built["component_rows"]:
                lbg[start:start + n] *= limit_scale
                ubg[start:start + n] *= limit_scale
        turns = self.turns_of(guess)
        setup = time.perf_counter() - t_start + self.setup_time
        t0 = time.perf_counter()
        stages = [(w0, lbx, ubx)]
        fix_first = self.options.fixed_tof_first if fix_tof_first is None else fix_tof_first
        dur = self.layout.durations
        if fix_first and np.any(lbx[dur] < ubx[dur]):
            fixed = (lbx.copy(), ubx.copy())
            fixed[0][dur] = fixed[1][dur] = w0[dur]
            stages.insert(0, (w0, *fixed))
        nit, err = 0, None
        for k, (x0, lo, hi) in enumerate(stages):
            try:
                sol = self.built["solver"](x0=x0, p=turns, lbx=lo, ubx=hi, lbg=lbg, ubg=ubg)
                stats = self.built["solver"].stats()
                wopt, err = np.asarray(sol["x"]).ravel(), None
            except RuntimeError as exc:
                stats, wopt, err = {"return_status": "evaluation error", "iter_count": 0}, x0, str(exc).splitlines()[0]
            nit += int(stats.get("iter_count", 0))
            if k + 1 < len(stages):
                if converged(stats):
                    stages[k + 1] = (wopt, *stages[k + 1][1:])
        stats = {**stats, "iter_count": nit}
        dt = time.perf_counter() - t0
        res = result_of(self, wopt, stats, dt, setup, guess.kind, err)
        if res.success and check and recentre and limit_scale == 1.0:
            res = self.recentre(res)
        if res.success and check:
            self.check(res)
        return res

    def recentre(self, res: RefineResult) -> RefineResult:
        """:func:`shaping.solvers.gpm_result.recentre` of this problem."""
        return recentre(self, res)

    @staticmethod
    def check(res: RefineResult) -> RefineResult:
        """Verify a converged result by forward integration (``res.verification``); one that
        misses the target by more than ``VERIFY_TOL_DU`` becomes unsuccessful
        (``Status.UNDER_RESOLVED``)."""
        from .verify import verify

        v = verify(res)
        res["verification"] = v
        if v.position_error_km > VERIFY_TOL_DU * res.transfer.units.L / 1e3:
            res["success"], res["status"] = False, Status.UNDER_RESOLVED
            res["message"] = (f"{STATUS[Status.UNDER_RESOLVED]}: the mesh does not resolve the trajectory: the "
                              f"forward integration of the interpolated control misses the target by "
                              f"{v.position_error_km:.3g} km; use more LG points per segment")
        elif res.transfer.power is not None:
            from .verify import LAW_RTOL, PROPELLANT_RTOL, power_check

            pc = power_check(res)
            res["power_check"] = pc
            bad = pc["thrust_law_ratio_max"] > 1.0 + LAW_RTOL or pc.get("propellant_rel_error", 0.0) > PROPELLANT_RTOL
            if bad:
                res["success"], res["status"] = False, Status.UNDER_RESOLVED
                res["message"] = (f"{STATUS[Status.UNDER_RESOLVED]}: the mesh does not resolve the thrust law: flown, "
                                  f"the thrust reaches {pc['thrust_law_ratio_max']:.4f} x what the array gives and "
                                  f"burns {pc['propellant_flown_kg']:.3f} kg against the collocation's "
                                  f"{pc.get('propellant_kg', math.nan):.3f} kg")
        return res

    def unsolved(self, guess, message: str, status: int = Status.INFEASIBLE) -> RefineResult:
        """:func:`shaping.solvers.gpm_result.unsolved` of this problem."""
        return unsolved(self, guess, message, status)

    def with_breaks(self, breaks) -> GPMProblem:
        """The same problem on another mesh (segment edges as fractions of the time of flight)."""
        if self.phases is not None:
            raise ValueError("breaks: a phased problem's mesh is set per phase (Phase.segments)")
        return GPMProblem(self.transfer, self.options, self.spacecraft, breaks=breaks)


    def end_state(self, X):
        """Gauss-quadrature end state of a segment from its state points (numpy): X_0 + w^T D X."""
        X = np.asarray(X, dtype=float)
        return X[0] + self.mesh.w @ (self.mesh.D @ X)


__all__ = ["BOUNDS", "PROBLEMS", "GPMProblem", "Guess", "Phase", "RefineOptions", "RefineResult", "Spacecraft",
           "gpm_memory"]
