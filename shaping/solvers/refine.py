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
from dataclasses import dataclass, replace

import casadi as ca
import numpy as np
from scipy.optimize import OptimizeResult
from scipy.special import roots_legendre

from ..core.backend import CASADI
from ..core.constants import DAY, G0, R_MIN
from ..core.frames import cartesian_to_cylindrical, cylindrical_to_cartesian, cylindrical_vector_to_cartesian
from ..core.kepler import TWO_PI, wrap_pi
from ..core.resources import check_memory
from ..shapes.boundary import BoundaryModel, Transfer, arrival_cylindrical
from ..shapes.shape import ShapedStates
from . import graph_cache
from .status import TEXT as STATUS
from .status import Status, converged, from_ipopt, ipopt_options
from .verify import VERIFY_TOL_DU

PROBLEMS = ("min-dv", "min-fuel")

#: How the control limit applies: to the magnitude (|u| <= a_max, the issue's and the physical
#: reading) or to each inertial Cartesian component (|u_x|, |u_y|, |u_z| <= a_max, the box
#: bounds of a GPOPS-style setup; the reading that reproduces Fan et al.'s Earth-Dionysus GPM
#: row, docs/conventions.md).
BOUNDS = ("magnitude", "components")

#: Smoothing of |u| in the slack constraint sqrt(|u|^2 + eps^2) <= s (units of the control
#: bound): a convex, smooth form of the cone |u| <= s, which IPOPT handles far better than the
#: equivalent but nonconvex |u|^2 - s^2 <= 0. It biases delta-V by at most eps * a_max * T.
EPS = 1e-3

_INFEASIBLE = "no trajectory meets the limits and the boundary conditions"

#: Starting mesh when none is given: segments per revolution (plus one) of the transfer's class,
#: and the fewest segments.
SEGMENTS_PER_REV = 4
MIN_SEGMENTS = 8

#: SI units of one canonical cylindrical state (r, theta, z, r_dot, theta_dot, z_dot).
def _cyl_si(u) -> np.ndarray:
    """SI per canonical unit of the cylindrical state (r, theta, z, r_dot, theta_dot, z_dot)."""
    return np.array([u.L, 1.0, u.L, u.V, 1.0 / u.TIME, u.V])

#: Memory of the GPM's SX graph and derivatives (bytes): per segment, per point and per point
#: squared (the segment's dense differentiation matrix), and once: a bound fitted to the peak
#: resident memory of building the Earth-Mars graph (8, 32, 64 segments of 10 points: 16, 43,
#: 80 MB; 16 of 20: 59 MB; min-fuel 32 x 10: 50 MB).
GPM_BYTES_PER_POINT = 1e5
GPM_BYTES_PER_POINT2 = 6e3
GPM_BYTES_BASE = 20e6


def gpm_memory(segments: int, nodes: int) -> float:
    """The memory (bytes) that building the GPM of ``segments`` segments of ``nodes`` LG points
    would take, from its sizes alone."""
    return GPM_BYTES_BASE + int(segments) * (GPM_BYTES_PER_POINT * int(nodes) + GPM_BYTES_PER_POINT2 * int(nodes) ** 2)


#: Most re-solves on the bodies' local models (:meth:`GPMProblem._recentre`)
RECENTRE_MAX = 4


@dataclass(frozen=True)
class Spacecraft:
    """Mass, specific impulse and (optionally) maximum thrust for the min-fuel problem.

    ``max_thrust_n = None`` takes F_max = max over the shaped trajectory of a(t) m(t), as
    Taheri (2014) section 4.4 does.
    """

    mass_kg: float
    isp_s: float
    max_thrust_n: float | None = None

    def __post_init__(self) -> None:
        for key in ("mass_kg", "isp_s"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
                raise ValueError(f"spacecraft.{key}: must be a finite number > 0, got {v!r}")
        v = self.max_thrust_n
        if v is not None and (isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v)
                              or v <= 0):
            raise ValueError(f"spacecraft.max_thrust_n: must be a finite number > 0, got {v!r}")


@dataclass(frozen=True)
class RefineOptions:
    """GPM settings.

    Parameters
    ----------
    nodes
        LG points per segment (>= 4).
    segments
        Number of equal-length phases (mesh segments) of the starting mesh; ``None``:
        ``SEGMENTS_PER_REV`` per revolution of the transfer's class plus one, at least
        ``MIN_SEGMENTS`` (a bang-bang control switches a few times per revolution).
    problem
        ``"min-dv"`` or ``"min-fuel"``.
    departure_window_days
        ``(lo, hi)`` offsets in days of a free departure date around the transfer's, or None.
    tol, max_iter
        IPOPT tolerance and iteration limit.
    bound
        ``"magnitude"`` (|u| <= limit) or ``"components"`` (each inertial component within
        +-limit): see :data:`BOUNDS`.
    fixed_tof_first
        With T free, first solve with T held at the guess's, then free T from that solution
        (iterations are summed). Freeing T at once let IPOPT run T to its bound on finer meshes.
    mesh_tol_km, mesh_rounds, max_segments
        Adaptive mesh of :func:`shaping.strategies.pipeline.refine`: split segments until the forward
        integration meets the target within ``mesh_tol_km``, in at most ``mesh_rounds`` rounds
        and ``max_segments`` segments (``nodes`` x ``segments`` is the starting mesh).
    """

    nodes: int = 10
    segments: int | None = None
    problem: str = "min-dv"
    departure_window_days: tuple[float, float] | None = None
    tol: float = 1e-8
    max_iter: int = 3000
    bound: str = "magnitude"
    fixed_tof_first: bool = True
    mesh_tol_km: float = 5.0
    mesh_rounds: int = 10
    max_segments: int = 96

    def __post_init__(self) -> None:
        if isinstance(self.nodes, bool) or not isinstance(self.nodes, int) or self.nodes < 4:
            raise ValueError(f"nodes: the GPM needs an integer >= 4 LG points, got {self.nodes!r}")
        if self.segments is not None and (isinstance(self.segments, bool) or not isinstance(self.segments, int)
                                          or self.segments < 1):
            raise ValueError(f"segments: need an integer >= 1, got {self.segments!r}")
        if self.problem not in PROBLEMS:
            raise ValueError(f"problem: unknown problem {self.problem!r}; choose from {', '.join(PROBLEMS)}")
        if self.bound not in BOUNDS:
            raise ValueError(f"bound: unknown control bound {self.bound!r}; choose from {', '.join(BOUNDS)}")
        if not (isinstance(self.mesh_tol_km, int | float) and math.isfinite(self.mesh_tol_km)
                and self.mesh_tol_km > 0):
            raise ValueError(f"mesh_tol_km: must be a finite number > 0, got {self.mesh_tol_km!r}")
        for key in ("mesh_rounds", "max_segments"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int) or v < (0 if key == "mesh_rounds" else 1):
                raise ValueError(f"{key}: expected a whole number >= {0 if key == 'mesh_rounds' else 1}, got {v!r}")
        w = self.departure_window_days
        if w is not None and (len(w) != 2 or not all(math.isfinite(float(v)) for v in w) or w[0] > w[1]):
            raise ValueError(f"departure_window_days: expected (lo, hi) with lo <= hi, got {w!r}")


def lagrange_weights(points: np.ndarray) -> np.ndarray:
    """Barycentric weights of a set of interpolation points."""
    diff = points[:, None] - points[None, :]
    np.fill_diagonal(diff, 1.0)
    return 1.0 / np.prod(diff, axis=1)


def differentiation_matrix(points: np.ndarray) -> np.ndarray:
    """D with D[i, j] = l_j'(points[i]) for the Lagrange basis of ``points``."""
    c = lagrange_weights(points)
    diff = points[:, None] - points[None, :]
    np.fill_diagonal(diff, 1.0)
    D = (c[None, :] / c[:, None]) / diff
    np.fill_diagonal(D, 0.0)
    np.fill_diagonal(D, -D.sum(axis=1))
    return D


def lagrange_interpolate(points: np.ndarray, values: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Values of the Lagrange interpolant through ``(points, values)`` (rows) at ``x``."""
    c = lagrange_weights(points)
    x = np.atleast_1d(np.asarray(x, dtype=float))
    d = x[:, None] - points[None, :]
    exact = np.isclose(d, 0.0, atol=1e-14)
    d[exact] = 1.0
    k = c[None, :] / d
    out = (k @ values) / k.sum(axis=1)[:, None]
    rows, cols = np.nonzero(exact)
    out[rows] = values[cols]
    return out


class _Objective:
    """What an objective owns in the transcription: the state size (the mass is a seventh state
    in min-fuel), how the control becomes an acceleration, its extra rows, the cost, the control
    bound and the outcome reported. Min-dV and min-fuel are the two; min-time would be a third."""

    name: str
    ns: int

    def control_unit(self, gpm) -> float:
        """SI per canonical control unit."""
        return gpm.units.A

    def acceleration(self, U, X):
        """The thrust acceleration at the LG points of a segment (CasADi) from its controls."""
        return U

    def initial_rows(self, X0) -> list:
        return []

    def thrust_of(self, u: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Thrust acceleration (canonical) from interpolated controls and states (numpy)."""
        return u

    def segment_rows(self, DX, S, h, gpm) -> list:
        return []

    def cost(self, integral, end):
        return integral

    def lower_bounds(self, lbx, start: int, N: int) -> None:
        """Bounds of the extra states of one segment block starting at ``start``."""

    def limit(self, gpm, guess) -> float:
        if gpm.transfer.max_accel is None:
            return math.inf
        return gpm.transfer.max_accel_canonical

    def with_mass(self, gpm, X, A, times, T: float, result=None):
        """``(X, U)`` of a guess from cylindrical states and accelerations per segment (at the
        mesh's ``times``, TOF ``T``) and the trajectory they came from."""
        return X, A


class _MinDV(_Objective):
    name, ns = "min-dv", 6


class _MinFuel(_Objective):
    name, ns = "min-fuel", 7

    def control_unit(self, gpm) -> float:
        return gpm.thrust_unit

    def acceleration(self, U, X):
        return U / ca.repmat(X[1:, 6], 1, 3)

    def initial_rows(self, X0) -> list:
        return [X0[0, 6] - 1.0]

    def thrust_of(self, u: np.ndarray, x: np.ndarray) -> np.ndarray:
        return u / x[:, 6:7]

    def segment_rows(self, DX, S, h, gpm) -> list:
        return [DX[:, 6] + h / 2 * S / gpm.c]

    def cost(self, integral, end):
        return -end[6]

    def lower_bounds(self, lbx, start: int, N: int) -> None:
        lbx[start + 6 * (N + 1):start + 7 * (N + 1)] = 1e-3

    def limit(self, gpm, guess) -> float:
        if gpm.spacecraft.max_thrust_n is not None:
            return gpm.spacecraft.max_thrust_n / gpm.thrust_unit
        if guess.kind == "naive":
            raise ValueError("spacecraft.max_thrust_n: needed when the min-fuel refinement starts from the naive "
                             "guess (otherwise F_max = max a(t) m(t) of the shaped trajectory)")
        return gpm.peak_control(guess)

    def with_mass(self, gpm, X, A, times, T: float, result=None):
        """The mass: the result's own where it has one, otherwise from integrating
        m' = -m |a| / (Isp g0) along its acceleration (constant 1 without a result)."""
        if result is None:
            mass = [np.ones(len(tk)) for tk in times]
        else:
            own = getattr(result, "mass", None)
            if callable(own) and own(0.0) is not None:
                mass = [own(tk * gpm.units.TIME) / gpm.spacecraft.mass_kg for tk in times]
            else:
                from scipy.integrate import cumulative_trapezoid

                fine = np.linspace(0.0, T, 4001)
                amag = np.linalg.norm(result.thrust_cylindrical(fine * gpm.units.TIME), axis=1) / gpm.units.A
                m = np.exp(-cumulative_trapezoid(amag, fine, initial=0.0) / gpm.c)
                mass = [np.interp(tk, fine, m) for tk in times]
        X = [np.column_stack([x, mk]) for x, mk in zip(X, mass, strict=True)]
        return X, [a * mk[1:, None] for a, mk in zip(A, mass, strict=True)]


#: The objectives by ``RefineOptions.problem``.
OBJECTIVES = {o.name: o for o in (_MinDV(), _MinFuel())}


@dataclass(frozen=True)
class _Layout:
    """Where each variable sits in the GPM's decision vector, shared by the graph, the packing
    of a guess and the unpacking of a solution: per segment the states (N + 1) x ns column-major,
    then per segment the controls N x 3, then the slacks N per segment, then T / T_ref and the
    departure offset."""

    K: int
    N: int
    ns: int
    P: int = 1  # duration variables (phases); one: the scaled time of flight

    @property
    def x_size(self) -> int:
        return (self.N + 1) * self.ns

    def x_start(self, k: int) -> int:
        return k * self.x_size

    @property
    def s_start(self) -> int:
        return self.K * self.x_size + self.K * self.N * 3

    @property
    def durations(self) -> slice:
        """The duration variables (T / T_ref, or each phase's duration / T_ref)."""
        return slice(-(self.P + 1), -1)

    def variables(self, Xv, Uv, Sv, Ts, dts):
        """``Ts``: the scaled time of flight, or a list of the phases' scaled durations."""
        Ts = list(Ts) if isinstance(Ts, list | tuple) else [Ts]
        return ca.vertcat(*[ca.vec(X) for X in Xv], *[ca.vec(U) for U in Uv], *Sv, *Ts, dts)

    def pack(self, Xs, Us, Ss, Ts, dts: float) -> np.ndarray:
        Ts = list(Ts) if isinstance(Ts, list | tuple) else [Ts]
        return np.concatenate([*(x.ravel(order="F") for x in Xs), *(u.ravel(order="F") for u in Us), *Ss, Ts, [dts]])

    def unpack(self, w: np.ndarray) -> tuple[list, list, list, float]:
        """``(X, U, Ts, dts)``: states and (scaled) controls per segment, the scaled durations
        (one: T / T_ref), the departure offset."""
        N, ns = self.N, self.ns
        X = [w[self.x_start(k):self.x_start(k) + self.x_size].reshape(N + 1, ns, order="F") for k in range(self.K)]
        u0 = self.K * self.x_size
        U = [w[u0 + k * N * 3:u0 + (k + 1) * N * 3].reshape(N, 3, order="F") for k in range(self.K)]
        return X, U, [float(v) for v in w[self.durations]], float(w[-1])


@dataclass(frozen=True)
class Guess:
    """A starting point of the GPM: the time of flight ``T`` (canonical), per segment the states
    ``X`` ((N + 1, ns) cylindrical, theta unwrapped; a seventh column of mass in min-fuel) and the
    controls ``U`` ((N, 3) radial / transverse / axial, canonical), and where it came from
    (``kind``: "shaping", "naive", "user", a pipeline route...)."""

    T: float
    X: tuple
    U: tuple
    kind: str = "user"
    durations: tuple | None = None  # per phase (canonical); None: the phases' fractions of T

    @classmethod
    def of(cls, guess) -> Guess:
        """A :class:`Guess` from a Guess or a mapping with ``T``, ``X``, ``U`` (and ``kind``)."""
        if isinstance(guess, Guess):
            return guess
        try:
            for key in ("T", "X", "U"):
                if key not in guess:
                    raise ValueError(f"guess: missing {key!r}")
        except TypeError:
            raise ValueError(f"guess: expected a Guess or a mapping with T, X, U, got {type(guess).__name__}") from None
        d = guess.get("durations")
        return cls(float(guess["T"]), tuple(guess["X"]), tuple(guess["U"]), str(guess.get("kind", "user")),
                   None if d is None else tuple(float(v) for v in d))

@dataclass(frozen=True)
class Phase:
    """One phase of a GPM trajectory: its share of the time of flight in the guess
    (``fraction``), its equal-length mesh segments, and whether it is a coast arc (controls
    held at zero). Each phase's duration is a decision variable; the states are continuous
    across phases (the way dymos links the phases of a trajectory) and the durations add up to
    the time of flight, within its bounds."""

    fraction: float
    segments: int = 4
    coast: bool = False

    def __post_init__(self) -> None:
        if not (isinstance(self.fraction, int | float) and 0.0 < self.fraction < 1.0 + 1e-12):
            raise ValueError(f"phase.fraction: a share of the time of flight in (0, 1], got {self.fraction!r}")
        if isinstance(self.segments, bool) or not isinstance(self.segments, int) or self.segments < 1:
            raise ValueError(f"phase.segments: need an integer >= 1, got {self.segments!r}")


@dataclass(frozen=True)
class _Mesh:
    """LG points of one segment on [-1, 1], with the start point -1 prepended for the state."""

    tau: np.ndarray
    w: np.ndarray
    D: np.ndarray  # (N, N + 1) on the points [-1, tau]
    state_points: np.ndarray

    @classmethod
    def build(cls, n: int) -> _Mesh:
        tau, w = roots_legendre(n)
        pts = np.concatenate([[-1.0], tau])
        return cls(tau, w, differentiation_matrix(pts)[1:], pts)


class RefineResult(OptimizeResult):
    """Outcome of :meth:`GPMProblem.solve`, in the style of :class:`shaping.ShapingResult`.

    Attributes: ``success, status, message, nit, fun, delta_v`` (m/s; min-fuel: the rocket
    equation's), ``tof`` (s), ``final_mass`` (kg, None for min-dv), ``max_thrust`` (N, min-fuel),
    ``max_accel_ratio`` (min-dv: peak |u| / a_max, or peak inertial component / a_max with
    ``bound = "components"``), ``n_rev`` (whole revolutions flown), ``solve_time``,
    ``departure_jd``; ``X`` and ``U`` are the canonical cylindrical states and controls per
    segment. Sampling methods take times in seconds from departure and use the Lagrange
    interpolants of each segment.
    """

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
        return self._interp(t, "x")[:, :6] * _cyl_si(self.problem.units)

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
            **({"phases": [{"duration_days": d * self.problem.units.TIME / DAY, "segments": p.segments,
                            "coast": p.coast} for p, d in zip(self.problem.phases, self["durations"], strict=True)]}
               if self.get("durations") is not None else {}),
            **{k: self[k] for k in ("route", "refine_candidates", "n_rev_candidates", "mesh_history") if k in self},
        }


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
        self.mesh = _Mesh.build(self.options.nodes)
        self.objective = OBJECTIVES[self.options.problem]
        self.ns = self.objective.ns
        self.layout = _Layout(self.K, self.options.nodes, self.ns, 1 if self.phases is None else len(self.phases))
        self.T_ref = self.boundary.tof_ref
        if spacecraft is not None:
            self.thrust_unit = spacecraft.mass_kg * self.units.A  # N per canonical thrust unit
            self.c = spacecraft.isp_s * G0 / self.units.V
        self.setup_time = time.perf_counter() - t0
        self._graph = None
        self._u_ref = None
        self.eps = EPS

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
        """States, controls and T of a trajectory at this mesh's points: a shaping result, or a
        refinement (another mesh, problem or limit; anything with ``tof``, ``cylindrical(t)``
        and ``thrust_cylindrical(t)``). The mass (min-fuel) is the result's own where it has
        one, otherwise from integrating m' = -m |a| / (Isp g0) along its acceleration."""
        T = float(result.tof) / self.units.TIME
        times = self.node_times(T)
        X = [result.cylindrical(tk * self.units.TIME) / _cyl_si(self.units) for tk in times]
        A = [result.thrust_cylindrical(tk * self.units.TIME) / self.units.A for tk in times[:, 1:]]
        # a planar source (a_r, a_theta) seeds the 3D transcription with zero out-of-plane thrust
        A = [a if a.shape[1] == 3 else np.pad(a, ((0, 0), (0, 3 - a.shape[1]))) for a in A]
        X, U = self.objective.with_mass(self, X, A, times, T, result)
        return Guess(T, tuple(X), tuple(U), kind)

    def guess_from_cartesian(self, T: float, state, control=None, kind: str = "user") -> Guess:
        """A guess from functions of time: ``state(t)`` gives Cartesian ``[x, y, z, vx, vy, vz]``
        (m, m/s) at times t (s) as rows; ``control(t)`` (optional, zero by default) the Cartesian
        control (m/s^2 for min-dv, N for min-fuel). The azimuth is unwrapped from the departure's.
        The mass guess (min-fuel) is constant."""
        times = self.node_times(T)
        flat = times.ravel() * self.units.TIME
        y = np.asarray(state(flat), dtype=float)
        u = self.units
        r, th, z, rd, thd, zd = cartesian_to_cylindrical((y[:, 0] / u.L, y[:, 1] / u.L, y[:, 2] / u.L),
                                                          (y[:, 3] / u.V, y[:, 4] / u.V, y[:, 5] / u.V))
        th = np.unwrap(th)
        th = th + TWO_PI * np.round((self.boundary.departure[1] - th[0]) / TWO_PI)
        cyl = np.column_stack([r, th, z, rd, thd, zd, np.ones((len(flat), self.ns - 6))])  # mass 1 (min-fuel)
        X = list(cyl.reshape(self.K, self.options.nodes + 1, self.ns))
        ctrl = times[:, 1:].ravel()
        if control is None:
            U = [np.zeros((self.options.nodes, 3)) for _ in range(self.K)]
        else:
            c = np.asarray(control(ctrl * self.units.TIME), dtype=float)
            unit = self.objective.control_unit(self)
            ang = th.reshape(times.shape)[:, 1:].ravel()
            loc = np.column_stack(cylindrical_vector_to_cartesian(-ang, *c.T)) / unit  # rotation by -theta
            U = list(loc.reshape(self.K, self.options.nodes, 3))
        return Guess(float(T), tuple(X), tuple(U), kind)

    def naive_guess(self) -> Guess:
        """Straight interpolation of the boundary states in cylindrical coordinates (r, theta with
        the revolutions of the transfer, z and their rates), zero control, T at its reference."""
        T = self.T_ref
        dep = np.array(self.boundary.departure)
        arr = np.array([float(v) for v in self.boundary.arrival_state(T)])
        X = []
        for tk in self.node_times(T):
            f = (tk / T)[:, None]
            x = dep[None, :] * (1 - f) + arr[None, :] * f
            X.append(np.column_stack([x, np.ones((len(tk), self.ns - 6))]))  # mass 1 (min-fuel)
        U = [np.zeros((self.options.nodes, 3)) for _ in range(self.K)]
        return Guess(T, tuple(X), tuple(U), "naive")

    # ------------------------------------------------------------------ the NLP
    def _limit(self, guess: Guess) -> float:
        """The control bound in canonical units: a_max (min-dv) or F_max (min-fuel)."""
        return self.objective.limit(self, guess)

    @staticmethod
    def peak_control(guess) -> float:
        """Largest |u| of a guess at the collocation points (canonical; for a shaping guess in
        min-fuel: max a(t) m(t), Taheri 2014 section 4.4)."""
        return max(float(np.max(np.linalg.norm(u, axis=1))) for u in Guess.of(guess).U)

    def _departure(self, dts):
        """Cylindrical departure state (CasADi) at the departure offset ``dts`` (TU), theta kept
        continuous with the fixed-date departure azimuth."""
        jd = self.transfer.departure_jd + dts * (self.units.TIME / DAY)
        cyl = list(cartesian_to_cylindrical(*self.transfer.departure.state(jd, CASADI), CASADI))
        th0 = self.boundary.departure[1]
        cyl[1] = th0 + wrap_pi(cyl[1] - th0, CASADI)
        return cyl

    def _build(self, u_ref: float) -> None:
        N, K, ns = self.options.nodes, self.K, self.ns
        mesh = self.mesh
        Xv = [ca.SX.sym(f"X{k}", N + 1, ns) for k in range(K)]
        Uv = [ca.SX.sym(f"U{k}", N, 3) for k in range(K)]
        Sv = [ca.SX.sym(f"S{k}", N) for k in range(K)]
        if self.phases is None:
            Ts = ca.SX.sym("Ts")
            T = Ts * self.T_ref
        else:  # one duration per phase; T is their sum
            Ts = [ca.SX.sym(f"D{p}") for p in range(len(self.phases))]
            T = ca.sum1(ca.vertcat(*Ts)) * self.T_ref
        dts = ca.SX.sym("dt0")
        turns = ca.SX.sym("turns")
        dep = self._departure(dts)
        arr = arrival_cylindrical(self.boundary.kind, self.boundary.target, turns, T + dts, CASADI)
        D = ca.DM(mesh.D)
        w = ca.DM(mesh.w)
        g, lbg, ubg = [], [], []
        comp_rows = []

        def eq(expr):
            g.append(ca.vec(expr))
            n = g[-1].shape[0]
            lbg.append(np.zeros(n))
            ubg.append(np.zeros(n))

        eq(Xv[0][0, :6].T - ca.vertcat(*dep))
        for row in self.objective.initial_rows(Xv[0]):
            eq(row)
        obj = 0
        edges = self.edges(T)
        h_uniform = T / K  # one expression for every segment of a uniform mesh
        for k in range(K):
            if self.phases is not None:
                p = self.segment_phase[k]
                h = Ts[p] * self.T_ref / self.phases[p].segments
            else:
                h = h_uniform if self.uniform else edges[k + 1] - edges[k]
            X, U, S = Xv[k], Uv[k] * u_ref, Sv[k] * u_ref
            DX = ca.mtimes(D, X)
            q, qd, qdd = X[1:, 0:3], X[1:, 3:6], DX[:, 3:6] * (2.0 / h)
            eq(DX[:, 0:3] - h / 2 * qd)
            st = ShapedStates(self.dynamics.coordinates, [q[:, 0], qd[:, 0], qdd[:, 0], q[:, 1], qd[:, 1], qdd[:, 1],
                                                          q[:, 2], qd[:, 2], qdd[:, 2]])
            need = ca.horzcat(*self.dynamics.control(st, 1.0, CASADI))
            eq(h / 2 * (need - self.objective.acceleration(U, X)))
            for row in self.objective.segment_rows(DX, S, h, self):
                eq(row)
            end = X[0, :] + ca.mtimes(w.T, DX)
            if k + 1 < K:
                eq(Xv[k + 1][0, :] - end)
            else:
                eq(end[:6].T - ca.vertcat(*arr))
                final = end
            g.append(ca.sqrt(ca.sum2(Uv[k] * Uv[k]) + self.eps**2) - Sv[k])
            lbg.append(np.full(N, -np.inf))
            ubg.append(np.zeros(N))
            if self.options.bound == "components":  # inertial components within +-limit (rows)
                g.append(ca.vec(ca.horzcat(*cylindrical_vector_to_cartesian(q[:, 1], *(Uv[k][:, i] for i in range(3)),
                                                                             CASADI))))
                bound = 1.0 if math.isfinite(self.u_limit) else np.inf  # units of u_ref = the limit
                comp_rows.append((sum(gi.shape[0] for gi in g[:-1]), 3 * N))
                lbg.append(np.full(3 * N, -bound))
                ubg.append(np.full(3 * N, bound))
            if not self.coasting[k]:
                obj = obj + h / 2 * ca.dot(w, S)
        if self.phases is not None:  # the durations add up to a time of flight within its bounds
            lo, hi = self.transfer.tof_bounds
            g.append(ca.sum1(ca.vertcat(*Ts)))
            lbg.append(np.array([lo / self.T_ref]))
            ubg.append(np.array([hi / self.T_ref]))
        f = self.objective.cost(obj, final)
        wvars = self.layout.variables(Xv, Uv, Sv, Ts, dts)
        self._graph = {
            "solver": graph_cache.nlpsol("gpm", {"x": wvars, "p": turns, "f": f, "g": ca.vertcat(*g)},
                                         ipopt_options(self.options.tol, self.options.max_iter)),
            "lbg": np.concatenate(lbg), "ubg": np.concatenate(ubg), "component_rows": comp_rows,
        }
        self._u_ref = u_ref

    def _pack(self, guess: Guess, u_ref: float, limit: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        N, K, ns = self.options.nodes, self.K, self.ns
        Xs = [np.asarray(x, float).reshape(N + 1, ns) for x in guess.X]
        Us = [np.asarray(u, float).reshape(N, 3) / u_ref for u in guess.U]
        Ss = [np.sqrt(np.sum(u * u, axis=1) + self.eps**2) for u in Us]
        if math.isfinite(limit):
            Ss = [np.minimum(s, limit / u_ref) for s in Ss]
        lay = self.layout
        scaled = [d / self.T_ref for d in self.durations_of(guess.T, guess.durations)]
        w0 = lay.pack(Xs, Us, Ss, scaled if self.phases is not None else scaled[0], 0.0)
        n = w0.size
        lbx, ubx = np.full(n, -np.inf), np.full(n, np.inf)
        for k in range(K):  # radius off the axis; mass positive
            start = lay.x_start(k)
            lbx[start:start + N + 1] = self.R_MIN
            self.objective.lower_bounds(lbx, start, N)
        # Slack bound at eps / 2: never active at a feasible point (the cone gives s >= eps),
        # but it keeps IPOPT's barrier on s; a bound at 0 let IPOPT stall with s = 0 < eps on
        # Earth-1989ML, and no bound at all stalls every case.
        off = lay.s_start
        lbx[off:off + K * N] = 0.5 * self.eps
        if math.isfinite(limit) and self.options.bound == "magnitude":
            ubx[off:off + K * N] = limit / u_ref
        lo, hi = self.transfer.tof_bounds
        if self.phases is None:
            lbx[-2], ubx[-2] = lo / self.T_ref, hi / self.T_ref
        else:  # each phase at least 1e-4 of the reference time; their sum is a constraint row
            lbx[lay.durations], ubx[lay.durations] = 1e-4, hi / self.T_ref
            u0 = K * lay.x_size
            for k in np.flatnonzero(self.coasting):  # a coast arc: zero control, the slack at eps
                lbx[u0 + k * N * 3:u0 + (k + 1) * N * 3] = ubx[u0 + k * N * 3:u0 + (k + 1) * N * 3] = 0.0
                lbx[off + k * N:off + (k + 1) * N] = ubx[off + k * N:off + (k + 1) * N] = self.eps
                w0[u0 + k * N * 3:u0 + (k + 1) * N * 3] = 0.0
                w0[off + k * N:off + (k + 1) * N] = self.eps
        win = self.options.departure_window_days
        t_unit = self.units.TIME
        lbx[-1], ubx[-1] = (0.0, 0.0) if win is None else (win[0] * DAY / t_unit, win[1] * DAY / t_unit)
        return w0, lbx, ubx

    def turns_of(self, guess) -> float:
        """The 2 pi K of the revolution class a guess flies: its final azimuth against the
        target's continuous azimuth at the guess's T."""
        X, T = (guess.X, guess.T) if isinstance(guess, Guess) else (guess["X"], guess["T"])
        th_end = float(self._end_state(X[-1])[1])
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
        limit = self._limit(guess)
        u_ref = limit if math.isfinite(limit) else max(1e-3, max(float(np.max(np.abs(u))) for u in guess.U))
        self.u_limit = limit  # read by _build (component rows) and _result
        if self._graph is None or self._u_ref != u_ref:
            self._build(u_ref)
        w0, lbx, ubx = self._pack(guess, u_ref, limit * limit_scale)
        lbg, ubg = self._graph["lbg"], self._graph["ubg"]
        if limit_scale != 1.0 and self._graph["component_rows"]:
            lbg, ubg = lbg.copy(), ubg.copy()
            for start, n in self._graph["component_rows"]:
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
                sol = self._graph["solver"](x0=x0, p=turns, lbx=lo, ubx=hi, lbg=lbg, ubg=ubg)
                stats = self._graph["solver"].stats()
                wopt, err = np.asarray(sol["x"]).ravel(), None
            except RuntimeError as exc:
                stats, wopt, err = {"return_status": "evaluation error", "iter_count": 0}, x0, str(exc).splitlines()[0]
            nit += int(stats.get("iter_count", 0))
            if k + 1 < len(stages):
                if converged(stats):
                    stages[k + 1] = (wopt, *stages[k + 1][1:])
        stats = {**stats, "iter_count": nit}
        dt = time.perf_counter() - t0
        res = self._result(wopt, stats, dt, setup, guess.kind, err)
        if res.success and check and recentre and limit_scale == 1.0:
            res = self.recentre(res)
        if res.success and check:
            self.check(res)
        return res

    def recentre(self, res: RefineResult) -> RefineResult:
        """Solve again, from ``res``, with each body that offers a local model about its solved
        epoch (:meth:`shaping.ephem.de421.DE421Body.recentred`) replaced by it, until the epochs stay
        within the models' tolerance; at most ``RECENTRE_MAX`` times (as
        :meth:`shaping.solvers.nlp.ShapingProblem._recentre`). Iterations and times add up; a re-solve
        that fails keeps ``res`` and says so."""
        problem = self
        for _ in range(RECENTRE_MAX):
            tr = problem.transfer
            ends = {}
            for key, jd in (("departure", res.departure_jd), ("arrival", res.departure_jd + res.tof / DAY)):
                body = getattr(tr, key).recentred(jd)
                if body is not None:
                    ends[key] = body
            if not ends:
                return res
            nxt = GPMProblem(replace(tr, **ends), problem.options, problem.spacecraft,
                             breaks=None if problem.phases is not None else problem.breaks, phases=problem.phases)
            guess = Guess(res.T, tuple(res.X), tuple(res.U), res.guess_kind,
                          None if res.durations is None else tuple(res.durations))
            new = nxt.solve(guess, fix_tof_first=False, check=False, recentre=False)
            if not new.success:
                res["message"] += (f"; the re-solve on DE421's states at the solved epochs failed ({new.message}): "
                                   "the ends are the window fit's")
                return res
            new["nit"] += res.nit
            new["solve_time"] += res.solve_time
            new["setup_time"] += res.setup_time
            res, problem = new, nxt
        return res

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
        return res

    def unsolved(self, guess, message: str, status: int = Status.INFEASIBLE) -> RefineResult:
        """An unsuccessful result that says why, at ``guess``, without running IPOPT (the
        pipeline's answer to a limit shown out of reach before any GPM solve)."""
        guess = Guess.of(guess)
        limit = self._limit(guess)
        self.u_limit = limit
        self._u_ref = limit if math.isfinite(limit) else 1.0
        self._graph = None
        w0, _, _ = self._pack(guess, self._u_ref, limit)
        res = self._result(w0, {"return_status": "not solved", "iter_count": 0}, 0.0, self.setup_time,
                           guess.kind, None)
        detail = f"{_INFEASIBLE}: " if status == Status.INFEASIBLE else ""
        res["success"], res["status"], res["message"] = False, status, f"{STATUS[status]}: {detail}{message}"
        return res

    def with_breaks(self, breaks) -> GPMProblem:
        """The same problem on another mesh (segment edges as fractions of the time of flight)."""
        if self.phases is not None:
            raise ValueError("breaks: a phased problem's mesh is set per phase (Phase.segments)")
        return GPMProblem(self.transfer, self.options, self.spacecraft, breaks=breaks)

    def _result(self, w, stats, solve_time, setup, kind, err) -> RefineResult:
        X, U, Ts, dts = self.layout.unpack(w)
        U = [u * self._u_ref for u in U]
        durations = [d * self.T_ref for d in Ts]
        T = durations[0] if self.phases is None else float(sum(durations))
        jd0 = self.transfer.departure_jd + dts * self.units.TIME / DAY
        st = str(stats.get("return_status", ""))
        status = from_ipopt(st)
        msg = STATUS[status] + (": " + _INFEASIBLE if status == Status.INFEASIBLE else "")
        msg += "" if status in (0, 1) else f" (IPOPT: {st}{'; ' + err if err else ''})"
        umag = np.concatenate([np.linalg.norm(u, axis=1) for u in U])
        end = self._end_state(X[-1])
        if self.objective.name == "min-fuel":
            mf = float(end[6])
            final_mass = mf * self.spacecraft.mass_kg
            dv = self.c * self.units.V * math.log(1.0 / mf) if mf > 0 else math.inf
            ratio, fmax = None, float(np.max(umag)) * self.thrust_unit
        else:
            final_mass, fmax = None, None
            edges = self.edges(T, durations)
            dv = float(sum((edges[k + 1] - edges[k]) / 2 * self.mesh.w @ np.linalg.norm(u, axis=1)
                           for k, u in enumerate(U))) * self.units.V
            peak = umag
            if self.options.bound == "components":
                peak = np.abs(np.concatenate([np.column_stack(cylindrical_vector_to_cartesian(x[1:, 1], *u.T))
                                              for x, u in zip(X, U, strict=True)]))
            ratio = None if not math.isfinite(self.u_limit) else float(np.max(peak)) / self.u_limit
        n_rev = int(math.floor((float(end[1]) - float(X[0][0, 1])) / TWO_PI))
        return RefineResult(success=status in (0, 1), status=status, message=msg, nit=int(stats.get("iter_count", 0)),
                            fun=dv / self.units.V, x=w, delta_v=dv, tof=T * self.units.TIME, final_mass=final_mass,
                            max_thrust=fmax,
                            max_accel_ratio=ratio, n_rev=n_rev, solve_time=solve_time, setup_time=setup,
                            departure_jd=jd0, X=X, U=U, T=T, problem=self, guess_kind=kind,
                            durations=None if self.phases is None else durations)

    def _end_state(self, X):
        """Gauss-quadrature end state of a segment from its state points (numpy): X_0 + w^T D X."""
        X = np.asarray(X, dtype=float)
        return X[0] + self.mesh.w @ (self.mesh.D @ X)
