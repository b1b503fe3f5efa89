"""The shaping NLP: minimum delta-V subject to a thrust-acceleration limit (eq. (16) of Fan et
al. 2020), over the free shape coefficients and the time of flight, solved by IPOPT via CasADi
with exact first and second derivatives.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, field, replace
from functools import reduce
from pathlib import Path

import casadi as ca
import numpy as np

from ..core import budget
from ..core.backend import CASADI, NUMPY
from ..core.constants import DAY, R_MIN
from ..core.nodes import lgl_nodes
from ..core.resources import check_memory
from ..shapes.bezier import CUBIC
from ..shapes.boundary import BoundaryModel, Transfer, arrival_cylindrical, conditions
from ..shapes.families import family_spec, make_family
from ..shapes.shape import ShapeModel
from . import graph_cache
from .result import ShapingResult
from .status import IPOPT_CONVERGED as _CONVERGED
from .status import TEXT as STATUS
from .status import Status, check_setup, ipopt_options, within_limit

#: CasADi expression kinds the NLP graph can be built in (:class:`SolverOptions`).
GRAPH_KINDS = ("sx", "mx")

#: Dense grid (points) on which the limit is checked after a solve.
DENSE_POINTS = 2001


#: Largest relative gap between the node-quadrature and the dense-grid delta-V for a shape to
#: count as resolved by its nodes (too few nodes let the coefficients zero the thrust at the
#: nodes and do anything in between).
RESOLUTION_TOL = 0.02

#: A model that constrains the thrust direction (tangential thrust, eq. (2.10) of Taheri 2014)
#: holds only in least squares at the nodes, so its shapes are flown forward
#: (:func:`shaping.solvers.verify.verify`, the thrust realigned with the velocity) before they count:
#: one missing the target by more than ``VERIFY_TOL_DU`` (the GPM's tolerance) is status 7.
#: Earth-Mars (Table 2.1): at the dissertation's n_r = 2, n_theta = 5 the CFF shape misses Mars
#: by 17 million km, at 8 / 10 terms by 22 km (docs/conventions.md).

#: Peak |a| / a_max of the papers' guess above which a solve checks, by one solve with the
#: limit removed, whether the limit can be met at all before its first start (below it, the
#: check runs only when the first start fails; :meth:`ShapingProblem.solve`).
PRECHECK_RATIO = 1000.0

#: The limit check ends a solve only when its bound needs more than this multiple of a_max. The
#: bound holds at a local minimum of the shape family, and a shape solved just beyond it is a
#: better start for the refinement than the bound's least-squares shape (earth-encke, whose
#: classes need 1.12-2.4 x: ``shaping refine`` from the bound's shapes 567.5 kg, from the
#: solved shapes 572.2 kg).
VERDICT_MARGIN = 1.5

#: Most re-solves on an arrival body's local model (:meth:`ShapingProblem._recentre`; DE421
#: needs one or two).
RECENTRE_MAX = 4


@dataclass(frozen=True)
class SolverOptions:
    """Settings of a shaping solve.

    Parameters
    ----------
    n_app
        Points of the cubic initial-guess fit (n_APP of Fan et al.; must exceed the nodes).
    limit_nodes
        Enforce the limit on this many extra Lobatto points as well (``None``: on the nodes
        only, as the papers). A denser set closes the between-node excess.
    tof_starts
        Fractions of the time-of-flight range at which extra starts are always tried when the
        time is free (see :meth:`ShapingProblem.solve`).
    fallback_starts
        Fractions tried only when the first start fails or ends on a time-of-flight bound.
    tol, max_iter
        IPOPT tolerance and iteration limit.
    radius_floor
        Keep r >= this radius (DU) at the nodes, for every family (``None``: only the
        ``R_MIN`` guard of families whose curve can leave its coefficients' range). The relaxed
        route of the refinement pipeline uses it to keep an unconstrained shape physical.
    limit_check
        Whether a solve may prove the limit out of reach by a solve without it
        (:meth:`ShapingProblem.solve`).
    guess, guess_width, guess_join, guess_extreme
        The radius profile of the first start (:mod:`shaping.shapes.guesses`): ``"cubic"`` (the
        papers'), ``"tanh"`` (width ``guess_width`` TU/rad) or ``"two-cubic"`` for phasing
        (joined at scaled time ``guess_join`` at radius ``guess_extreme`` DU; default from the
        phase the transfer needs).
    graph
        ``"sx"`` (default): the NLP in CasADi's scalar expressions, its derivatives built
        symbolically (about 0.5 s for Earth-Mars, once per shape model and process); ``"mx"``:
        the same NLP as matrix operations, built in about 0.05 s and about 1.3x faster per IPOPT
        iteration. The two give the same derivatives up to rounding, which is enough to move
        IPOPT's path on the rounding-sensitive cases (docs/conventions.md, "The shaping
        NLP"): the benchmark tables are the SX graph's; the sweeps use MX.
    """

    n_app: int = 300
    limit_nodes: int | None = None
    tof_starts: tuple[float, ...] = ()
    fallback_starts: tuple[float, ...] = (0.25, 0.5, 0.75)
    tol: float = 1e-9
    max_iter: int = 3000
    ipopt: dict = field(default_factory=dict)
    radius_floor: float | None = None
    limit_check: bool = True
    graph: str = "sx"
    guess: str = "cubic"
    guess_width: float = 2.0
    guess_join: float = 0.5
    guess_extreme: float | None = None

    #: Fields added after sweeps began storing option fingerprints: :meth:`fingerprint` names
    #: them only when they differ from their defaults, so stored sweeps stay resumable.
    _LATER = ("guess", "guess_width", "guess_join", "guess_extreme")

    def fingerprint(self) -> str:
        """A stable text of the settings (the sweeps' resume check): the dataclass repr of the
        original fields, then any later field that is not at its default."""
        from dataclasses import fields

        parts, later = [], []
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name in self._LATER:
                if v != f.default:
                    later.append(f"{f.name}={v!r}")
            else:
                parts.append(f"{f.name}={v!r}")
        return f"SolverOptions({', '.join(parts + later)})"

    def __post_init__(self) -> None:
        from ..shapes.guesses import GUESSES

        if self.guess not in GUESSES:
            raise ValueError(f"guess: expected one of {', '.join(GUESSES)}, got {self.guess!r}")
        for key, lo, hi in (("guess_width", 0.0, math.inf), ("guess_join", 0.0, 1.0), ("guess_extreme", 0.0, math.inf)):
            v = getattr(self, key)
            if key == "guess_extreme" and v is None:
                continue
            if isinstance(v, bool) or not isinstance(v, int | float) or not (lo < v < hi):
                raise ValueError(f"{key}: expected a number in ({lo:g}, {hi:g}), got {v!r}")
        if self.graph not in GRAPH_KINDS:
            raise ValueError(f"graph: expected one of {', '.join(GRAPH_KINDS)}, got {self.graph!r}")
        if not isinstance(self.n_app, int) or self.n_app < 4:
            raise ValueError(f"n_app: need an integer >= 4, got {self.n_app!r}")
        if self.limit_nodes is not None and (not isinstance(self.limit_nodes, int) or self.limit_nodes < 3):
            raise ValueError(f"limit_nodes: need an integer >= 3, got {self.limit_nodes!r}")
        for f in (*self.tof_starts, *self.fallback_starts):
            if not (isinstance(f, int | float) and 0.0 <= f <= 1.0):
                raise ValueError(f"tof_starts: fractions must lie in [0, 1], got {f!r}")
        rf = self.radius_floor
        if rf is not None and (isinstance(rf, bool) or not isinstance(rf, int | float) or not math.isfinite(rf)
                               or rf <= 0):
            raise ValueError(f"radius_floor: must be a finite number > 0 (DU), got {rf!r}")


#: Memory of the SX graph and its derivatives per node, per (free and fixed) coefficient of the
#: shape and per coefficient squared (bytes): a bound fitted to the peak resident memory of
#: building Earth-Mars NLPs (Bezier 6/6/4, 12/12/8 and 20/20/12 on 90 nodes: 33, 68, 134 MB;
#: 12/12/8 on 180 and 400 nodes: 132 and 294 MB; Fourier 6/6/4 on 40 and 160 nodes: 35, 117 MB).
NLP_BYTES_PER_NODE_COEF = 20e3
NLP_BYTES_PER_NODE_COEF2 = 200.0


def nlp_memory(method: str, orders, nodes: int, limit_nodes: int | None = None) -> float:
    """The memory (bytes) that building the shaping NLP of this shape would take, from its
    sizes alone (nothing is built): the nodes and the extra limit points, times the shape's
    coefficients."""
    family = family_spec(method).family
    n_coef = sum(family.n_coef_of(o) for o in orders)
    points = int(nodes) + int(limit_nodes or 0)
    return points * (NLP_BYTES_PER_NODE_COEF * n_coef + NLP_BYTES_PER_NODE_COEF2 * n_coef**2)


def build_shape(method: str, orders, nodes: int, free_ends: tuple[str, ...] = ()) -> ShapeModel:
    """A :class:`ShapeModel` of ``method`` with ``orders = (n_r, n_theta, n_z)`` at ``nodes``
    Lobatto points (two orders: the planar model's r and theta); ``free_ends`` names the
    coordinates whose final value is free (``("theta",)`` for an orbit-raising transfer)."""
    if not isinstance(nodes, int) or isinstance(nodes, bool) or nodes < 3:
        raise ValueError(f"nodes: need an integer >= 3, got {nodes!r}")
    from ..shapes.shape import COORDS

    coords = COORDS[:len(tuple(orders))]
    unknown = [q for q in free_ends if q not in coords]
    if unknown:
        raise ValueError(f"free_ends: no coordinate {unknown[0]!r}; choose from {', '.join(coords)}")
    fams = tuple(make_family(method, o, free_end=q in free_ends) for o, q in zip(orders, coords, strict=True))
    return ShapeModel(fams, lgl_nodes(nodes)[0])


class ShapingProblem:
    """A shaped rendezvous transfer as an NLP.

    Decision vector (canonical units: DU, rad, TU)::

        x = [X_r, X_theta, X_z, T]

    with ``X_q`` the free coefficients of coordinate q (see :class:`shaping.shapes.shape.ShapeModel`)
    and ``T`` the time of flight. IPOPT sees ``w = [x / scale, sigma]``: ``scale`` is
    :attr:`scale` (1 DU for r, the arrival azimuth for theta, the larger |z| boundary value for
    z, the reference time of flight for T) and ``sigma`` are slacks, ``s_k = a_ref sigma_k``,
    of the exact smooth form of min T sum_k w_k |a_k|: ``a_k^2 <= s_k^2``, ``0 <= s_k <= a_max``.
    At a solution ``s_k = |a_k|``. ``a_ref`` is a_max (or, unconstrained, the initial peak).

    Parameters
    ----------
    transfer
        The transfer.
    shape
        The shape model; its nodes are the discretisation (quadrature with Lobatto weights).
    options
        :class:`SolverOptions`.
    tof_ref
        Reference time of flight (TU) of the boundary model (the papers' guess and the
        revolution class are taken there); default :meth:`Transfer.tof_estimate`.
    """

    def __init__(self, transfer: Transfer, shape: ShapeModel, options: SolverOptions | None = None,
                 tof_ref: float | None = None) -> None:
        t_start = time.perf_counter()
        self.transfer = transfer
        self.shape = shape
        self.options = options or SolverOptions()
        self.dynamics, self.units = transfer.dynamics, transfer.units
        if shape.coordinates != self.dynamics.coordinates:
            raise ValueError(f"shape: the model {self.dynamics.name!r} shapes {self.dynamics.coordinates}, the shape "
                             f"model has {shape.coordinates}")
        wanted = ("theta",) if transfer.free_theta_f else ()
        if shape.free_ends != wanted:
            raise ValueError(f"shape: the transfer's theta_f is {'free' if wanted else 'fixed'} but the shape has "
                             f"free ends {shape.free_ends or 'none'}; build it with build_shape(..., free_ends="
                             f"{wanted})")
        m = shape.nodes.size
        check_memory("shape.nodes", nlp_memory(shape.method, shape.orders, m, self.options.limit_nodes),
                     f"the shaping NLP on {m} nodes")
        tau, w = lgl_nodes(m)
        if not np.allclose(tau, shape.nodes):
            raise ValueError("shape: the NLP needs a shape model built on Lobatto nodes (build_shape)")
        if self.options.n_app <= m:
            raise ValueError(f"n_app: must exceed the number of nodes ({m}), got {self.options.n_app}")
        self.weights = w
        self.boundary = BoundaryModel(transfer, tof_ref)
        self.n_x = shape.n_free + 1
        self.a_max = transfer.max_accel_canonical
        self.x_paper = self.paper_initial_guess()
        self.scale, self.y_scale = self._scales()
        self._build()
        self.setup_time = time.perf_counter() - t_start

    # ------------------------------------------------------------------ guesses and scaling
    def paper_initial_guess(self) -> np.ndarray:
        """The initial decision vector of the papers: :meth:`cubic_guess` at T_APP (eq. (17) of
        Fan et al., clipped to the bounds; the fixed time when the time of flight is fixed)."""
        return self.cubic_guess(self.boundary.tof_ref)

    def cubic_guess(self, T: float) -> np.ndarray:
        """The cubic Bezier of eqs. (18)-(19) of Fan et al. (equal to Taheri's cubic polynomial,
        eq. (4.21)) at time of flight T, sampled at n_APP Lobatto points and fitted by least
        squares with the boundary conditions forced (Taheri eq. (4.19)). Fourier z coefficients
        start at zero, as Taheri section 4.3 does."""
        cond = self.boundary.tau_conditions(T)
        if self.transfer.free_theta_f:
            # theta_f is free: the guess flies N_rev whole turns (theta_0 = 0, Taheri appendix B.2)
            th = list(cond[1])
            th[1] = self.boundary.departure[1] + 2.0 * math.pi * self.boundary.n_rev
            cond = (cond[0], tuple(th), *cond[2:])
        tau_app = lgl_nodes(self.options.n_app)[0]
        cubic = CUBIC
        samples = [cubic.basis(tau_app) @ cubic.coefficients(b, []) for b in cond]
        if self.options.guess != "cubic":
            samples[0] = self._radius_profile(tau_app, cond, T)
        spec = family_spec(self.shape.method)
        samples = [q if spec.fitted(c) else None for q, c in zip(samples, self.shape.coordinates, strict=True)]
        return np.concatenate([self.shape.fit(tau_app, samples, cond), [T]])

    def _radius_profile(self, tau, cond, T: float) -> np.ndarray:
        """The radius samples of a ``tanh`` or ``two-cubic`` first guess (:mod:`shaping.shapes.guesses`)."""
        from ..shapes import guesses

        o = self.options
        if o.guess == "tanh":
            return guesses.tanh_profile(tau, cond[0], T, o.guess_width)
        r_m = o.guess_extreme
        if r_m is None:
            r_m = guesses.phasing_extreme(float(cond[0][0]), float(cond[1][1] - cond[1][0]), T)
        return guesses.two_cubic_profile(tau, cond[0], o.guess_join, r_m)

    def _scales(self) -> tuple[np.ndarray, np.ndarray]:
        """Variable scales of the decision vector and of the auxiliary arrival state."""
        d = self.boundary.departure
        a = self.boundary.arrival_state(self.boundary.tof_ref)
        s_th = max(1.0, abs(d[1]), abs(float(a[1])))
        s_z = max(0.01, abs(d[2]), abs(float(a[2])))
        by_name = {"r": 1.0, "theta": s_th, "z": s_z}
        parts = [np.full(n, by_name.get(q, 1.0)) for n, q in zip(self.shape.sizes, self.shape.coordinates, strict=True)]
        floors = np.array([1.0, 1.0, 0.01, 0.01, 0.1, 0.01])
        y_scale = np.maximum(np.abs(np.array([float(v) for v in a])), floors)
        return np.concatenate([*parts, [self.boundary.tof_ref]]), y_scale

    # ------------------------------------------------------------------ the graph
    def parameters(self) -> np.ndarray:
        """Numeric parameters of the cached graph: departure state, arrival body, turns,
        scale, a_ref and a_max (1 when unconstrained)."""
        bm = self.boundary
        return np.concatenate([bm.departure, bm.target, [bm.turns], self.scale, self.y_scale,
                               [self.a_ref, self.a_max if self.a_max is not None else 1.0]])

    def _build(self) -> None:
        key = (self.shape.method, self.shape.orders, self.shape.free_ends, self.shape.nodes.size,
               self.options.limit_nodes, self.boundary.kind, tuple(sorted(self.options.ipopt.items())),
               self.options.tol, self.options.max_iter, self.options.radius_floor is not None, self.options.graph,
               self.dynamics)
        if key not in _GRAPHS:
            _GRAPHS[key] = _Graph(self.shape, self.boundary.kind, self.weights, self.options, self.dynamics)
        self.graph = _GRAPHS[key]
        # Slack scale: a_max, or (unconstrained) the initial guess's peak |a| on the nodes.
        if self.a_max is not None:
            self.a_ref = self.a_max
        else:
            T = float(self.x_paper[-1])
            st = self.shape.states(self.boundary.tau_conditions(T), self.x_paper[:-1])
            a0 = np.sqrt(sum(c**2 for c in self.dynamics.control(st, T, NUMPY)))
            self.a_ref = max(float(np.max(a0)), 1e-6)
        self._p = self.parameters()
        # the guard: the central body's surface where the units have one (R_MIN is heliocentric,
        # 0.1 AU: in the Earth-Moon units' 384,400 km it would forbid every low orbit)
        guard = self.units.surface_du if self.units.surface > 0 else R_MIN
        self.r_floor = max(guard, self.options.radius_floor or 0.0)
        self._lbg, self._ubg = self.graph.constraint_bounds(self.a_max is not None, self.r_floor)

    def _accel_norm(self, x) -> np.ndarray:
        n = len(self.dynamics.controls)
        return np.sqrt(sum(np.asarray(v).ravel() ** 2 for v in self.graph.eval_fn(x / self.scale, self._p)[:n]))

    # ------------------------------------------------------------------ evaluation
    def evaluate(self, x) -> dict:
        """Evaluate a decision vector with the NLP's own graph: thrust acceleration at the nodes
        (m/s^2), delta-V (m/s), time of flight (days), peak ratio to the limit, whether the
        shape is physical (r > 0 and finite everywhere on the nodes) and the radii at the nodes
        (``r``, DU)."""
        x = np.asarray(x, dtype=float)
        if x.shape != (self.n_x,):
            raise ValueError(f"x: expected {self.n_x} entries [X_r, X_theta, X_z, T], got shape {x.shape}")
        if not np.all(np.isfinite(x)):
            raise ValueError("x: contains NaN or infinite entries")
        *acc, r, dv = (np.asarray(v).ravel() for v in self.graph.eval_fn(x / self.scale, self._p))
        u = self.units
        a = np.sqrt(sum(c**2 for c in acc)) * u.A
        physical = bool(np.all(r > 0.0) and np.all(np.isfinite(a)) and x[-1] > 0)
        peak = float(np.max(a)) if physical else math.inf
        ratio = None if self.transfer.max_accel is None else peak / self.transfer.max_accel
        return {"accel": a, "delta_v": float(dv[0]) * u.V if physical else math.inf,
                "tof_days": x[-1] * u.TIME / 86400.0, "peak_accel": peak, "max_accel_ratio": ratio,
                "physical": physical, "r": r}

    def dense_check(self, x, points: int = DENSE_POINTS) -> tuple[float, float, float]:
        """Peak |a| (m/s^2), delta-V (m/s, Simpson's rule) and the smallest radius (DU) on
        ``points`` evenly spaced scaled times: what the nodes do not see."""
        from scipy.integrate import simpson

        tau = np.linspace(0.0, 1.0, points)
        T = float(x[-1])
        st = self.shape.states(self.boundary.tau_conditions(T), x[:-1], tau)
        a = np.sqrt(sum(c**2 for c in self.dynamics.control(st, T, NUMPY)))
        r_min = float(np.min(self.dynamics.radius(st)))
        return float(np.max(a)) * self.units.A, float(simpson(a, x=tau)) * T * self.units.V, r_min

    # ------------------------------------------------------------------ solving
    def _bounds(self, T_fixed: float | None):
        lo, hi = self.transfer.tof_bounds
        if T_fixed is not None:
            lo = hi = T_fixed
        n, m = self.n_x, self.shape.nodes.size
        lbx = np.full(n + 6 + m, -np.inf)
        ubx = np.full_like(lbx, np.inf)
        lbx[n - 1], ubx[n - 1] = lo / self.scale[-1], hi / self.scale[-1]
        lbx[n + 6:] = 0.0
        if self.a_max is not None:
            ubx[n + 6:] = 1.0
        return lbx, ubx

    def _run(self, x0: np.ndarray, T_fixed: float | None):
        lbx, ubx = self._bounds(T_fixed)
        lbg, ubg = self._lbg, self._ubg
        xs0 = np.clip(x0 / self.scale, lbx[: self.n_x], ubx[: self.n_x])
        x0 = xs0 * self.scale
        sig0 = self._accel_norm(x0) / self.a_ref
        if self.a_max is not None:
            sig0 = np.clip(sig0, 0.0, 1.0)
        arr0 = np.array([float(v) for v in self.boundary.arrival_state(x0[-1])]) / self.y_scale
        w0 = np.concatenate([xs0, arr0, sig0])
        t0 = time.perf_counter()
        try:
            sol = self.graph.solver(x0=w0, p=self._p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
            stats = self.graph.solver.stats()
            check_setup(stats, self.options.ipopt)
        except RuntimeError as exc:  # CasADi raises on NaN in evaluation, among others
            first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            return None, {"return_status": f"evaluation error: {first}", "iter_count": 0}, time.perf_counter() - t0
        x = np.asarray(sol["x"]).ravel()[: self.n_x] * self.scale
        return x, stats, time.perf_counter() - t0

    def solve(self, x0=None) -> ShapingResult:
        """Solve from ``x0`` (decision vector, canonical units) or from the papers' guess.

        The first start is ``x0`` or the papers' guess, with T free when the transfer allows it.
        With a limit, a solve without it first shows whether the limit can be met at all (the
        integral of |a| is at most a_max T_max): before the first start when the papers' guess
        needs more than ``PRECHECK_RATIO`` x a_max, otherwise when the first start fails; an
        unreachable limit returns at once, unsuccessful, with the multiple of a_max needed.
        When that start does not converge to a point within the limit, or (time free) ends with T
        on a bound, the cubic guess is redone at the times of ``SolverOptions.fallback_starts``
        (fractions of the time-of-flight range) and each is solved with T free; the best
        converged feasible point wins. ``SolverOptions.tof_starts`` adds such starts always.
        Everything is deterministic: the same problem gives the same answer run after run.
        An arrival body with a local model (DE421) is then put on its true state at the solved
        epoch (:meth:`_recentre`).
        """
        return self._recentre(self._solve(x0))

    def _solve(self, x0=None) -> ShapingResult:
        if x0 is not None:
            x0 = np.asarray(x0, dtype=float)
            if x0.shape != (self.n_x,):
                raise ValueError(f"x0: expected {self.n_x} entries [X_r, X_theta, X_z, T], got shape {x0.shape}")
            if not np.all(np.isfinite(x0)):
                raise ValueError("x0: contains NaN or infinite entries")
        runs = []
        totals = {"time": 0.0, "iter": 0, "eval": 0, "solves": 0}
        free = self.transfer.tof_free
        lo, hi = self.transfer.tof_bounds

        def run(guess):
            xf, stats, dt = self._run(guess, None if free else guess[-1])
            totals["solves"] += 1
            totals["time"] += dt
            totals["iter"] += int(stats.get("iter_count", 0))
            totals["eval"] += int(stats.get("n_call_nlp_f", 0))
            if xf is not None:
                runs.append((xf, stats))
            return xf, stats

        checked = not self.options.limit_check
        if not checked and x0 is None and self.a_max is not None:
            ratio0 = self.evaluate(self.x_paper)["max_accel_ratio"]
            if ratio0 is None or not ratio0 <= PRECHECK_RATIO:
                checked = True
                verdict = self.limit_verdict(totals)
                if verdict is not None:
                    verdict["n_solves"] = totals["solves"]
                    return verdict
        xf, stats = run(self.x_paper if x0 is None else x0)
        good = xf is not None and self._score(xf)[0] and stats.get("return_status") in _CONVERGED
        if x0 is None and self.dynamics.residual_objective and self.a_max is not None \
                and not (good and self._flies(xf)):
            # least squares with a limit (CFF) whose first point does not fly: the unconstrained
            # least-squares optimum (UFF), itself when it meets the limit, else as the start of
            # the constrained problem (Taheri 2014, section 2.4.3: "the UFF solution has the
            # capability to be used as an initial guess for the CFF method")
            xr, st_r = self._relaxed_optimum(totals)
            if xr is not None and self._score(xr)[0]:
                runs.append((xr, st_r))
            elif xr is not None:
                run(xr)
        if not good and not checked and self.a_max is not None:
            verdict = self.limit_verdict(totals)
            if verdict is not None:
                verdict["n_solves"] = totals["solves"]
                return verdict
        on_bound = xf is not None and self.on_tof_bound(xf)
        fractions = list(self.options.tof_starts)
        if free and (not good or on_bound):
            fractions += [f for f in self.options.fallback_starts if f not in fractions]
        for f in fractions:
            if budget.expired():
                break
            run(self.cubic_guess(lo + f * (hi - lo)))
        res = self._result(runs, totals["time"], totals["iter"], totals["eval"], free)
        res["n_solves"] = totals["solves"]  # IPOPT runs, the limit check's included
        return res

    def _recentre(self, res: ShapingResult) -> ShapingResult:
        """Solve again, from ``res``, on the arrival body's local model about the solved arrival
        epoch when the body offers one (:meth:`shaping.ephem.de421.DE421Body.recentred`: the NLP's
        arrival is then DE421's state, not the window fit's), until the epoch stays within the
        model's tolerance; at most ``RECENTRE_MAX`` times. The result counts every solve's
        iterations and time; a re-solve that fails keeps ``res`` and says so."""
        problem = self
        for _ in range(RECENTRE_MAX):
            if not res.success:
                return res
            body = problem.transfer.arrival.recentred(problem.transfer.departure_jd + res.tof / DAY)
            if body is None:
                return res
            t0 = time.perf_counter()
            problem = ShapingProblem(replace(problem.transfer, arrival=body), self.shape, self.options,
                                     tof_ref=self.boundary.tof_ref)
            new = problem._solve(res.x)
            setup = time.perf_counter() - t0 - new.solve_time
            if not new.success:
                res["message"] += (f"; the re-solve on DE421's state at the arrival epoch failed ({new.message}): "
                                   "the arrival is the window fit's")
                return res
            for key in ("nit", "nfev", "n_solves"):
                new[key] = new[key] + res[key]
            new["solve_time"] += res.solve_time
            new["setup_time"] = res.setup_time + setup
            res = new
        return res

    def residual_max(self, x) -> float:
        """Largest |residual| of the model's equality conditions at the nodes (0 for a model
        without them: the thrust free in direction)."""
        T = float(x[-1])
        res = self.dynamics.residuals(self.shape.states(self.boundary.tau_conditions(T), x[:-1]), T)
        return float(max((np.max(np.abs(r)) for r in res), default=0.0))

    def theta_f(self, x) -> float:
        """The final polar angle of decision vector ``x`` (rad; the target's unless it is free)."""
        T = float(x[-1])
        return float(self.shape.states(self.boundary.tau_conditions(T), x[:-1], [1.0]).th[0])

    def n_rev_flown(self, x) -> int:
        """Whole revolutions flown by decision vector ``x``."""
        if not self.transfer.free_theta_f:
            return self.boundary.n_rev_at(float(x[-1]))
        return int(math.floor((self.theta_f(x) - self.boundary.departure[1]) / (2.0 * math.pi)))

    def _flight(self, x):
        """:func:`shaping.solvers.verify.verify` of decision vector ``x`` flown as the model says, once
        per point (the start check, the ranking and the result ask for the same points)."""
        from .verify import verify

        cache = self.__dict__.setdefault("_flights", {})
        key = np.asarray(x, float).tobytes()
        if key not in cache:
            cache[key] = verify(ShapingResult(x=x, problem=self, tof=float(x[-1]) * self.units.TIME))
        return cache[key]

    def _flies(self, x) -> bool:
        """Whether ``x`` flown as the model says meets the target within ``VERIFY_TOL_DU``."""
        from .verify import VERIFY_TOL_DU

        return self._flight(x).position_error_km <= VERIFY_TOL_DU * self.units.L / 1e3

    def _relaxed_optimum(self, totals: dict):
        """The optimum of :meth:`relaxed` from the papers' guess and IPOPT's statistics (the
        point None unless it converged)."""
        rel = self.relaxed()
        xr, st, dt = rel._run(rel.x_paper, None if self.transfer.tof_free else rel.x_paper[-1])
        totals["solves"] += 1
        totals["time"] += dt
        totals["iter"] += int(st.get("iter_count", 0))
        totals["eval"] += int(st.get("n_call_nlp_f", 0))
        return (xr, st) if xr is not None and st.get("return_status") in _CONVERGED else (None, st)

    def on_tof_bound(self, x) -> bool:
        """Whether a free time of flight ended on (within 0.1 % of the range of) a bound: the
        case in which :meth:`solve` tries its fallback starts."""
        if not self.transfer.tof_free:
            return False
        lo, hi = self.transfer.tof_bounds
        return min(x[-1] - lo, hi - x[-1]) < 1e-3 * (hi - lo)

    def limit_bound(self, classes: tuple[int, int] | None = None
                    ) -> tuple[float | None, np.ndarray | None, dict, float]:
        """The smallest root-mean-square thrust acceleration (over scaled time, canonical units)
        of any shape of this family within the time-of-flight bounds, the thrust limit removed:
        ``(rms, x, stats, seconds)``, ``rms`` None when the solve did not converge.

        A shape that meets the limit has |a| <= a_max everywhere, so its mean square is at most
        a_max^2: an ``rms`` above a_max shows the limit out of reach, and ``rms / a_max`` is a
        multiple the limit must at least be raised by. The mean square is a smooth least-squares
        objective (no slacks), so the solve takes a few dozen iterations, and it bounds the
        delta-V check's ``(integral |a| dt) / (a_max T)`` from above (Cauchy-Schwarz): it is the
        tighter test. ``classes = (k_lo, k_hi)`` frees the arrival azimuth over those revolution
        classes (:meth:`_run`), so one solve bounds every class between them; ``x`` is then the
        point of the class its azimuth ended nearest (``stats["theta_shift"]`` the shift)."""
        free = self.transfer.tof_free
        lbx, ubx = self._bounds(None if free else self.x_paper[-1])
        n = self.n_x
        lbx, ubx = lbx[:n + 6], ubx[:n + 6]
        lbg, ubg = self.graph.bound_rows(self.r_floor)
        if classes is not None:
            lbg[1], ubg[1] = (2.0 * math.pi * (k - self.boundary.n_rev) / self.y_scale[1] for k in classes)
        xs0 = np.clip(self.x_paper / self.scale, lbx[:n], ubx[:n])
        arr0 = np.array([float(v) for v in self.boundary.arrival_state(xs0[-1] * self.scale[-1])]) / self.y_scale
        solver = self.graph.bound_solver
        t0 = time.perf_counter()
        try:
            sol = solver(x0=np.concatenate([xs0, arr0]), p=self._p, lbx=lbx, ubx=ubx,
                                          lbg=lbg, ubg=ubg)
            stats = dict(solver.stats())
        except RuntimeError as exc:  # CasADi raises on NaN in evaluation, among others
            first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            return None, None, {"return_status": f"evaluation error: {first}", "iter_count": 0}, \
                time.perf_counter() - t0
        dt = time.perf_counter() - t0
        x = np.asarray(sol["x"]).ravel()[:n] * self.scale
        if classes is not None:
            stats["theta_shift"] = float(sol["g"][1]) * self.y_scale[1]
        f = float(sol["f"])
        if stats.get("return_status") not in _CONVERGED or not math.isfinite(f):
            return None, x, stats, dt
        return math.sqrt(max(f, 0.0)) * self.a_ref, x, stats, dt

    def limit_verdict(self, totals: dict | None = None, classes: tuple[int, int] | None = None
                      ) -> ShapingResult | None:
        """The limit check: an unsuccessful result (status 2, ``limit_multiple_needed``) when
        :meth:`limit_bound` shows the limit out of reach, else None. ``totals`` gathers the
        solve's time, iterations and evaluations when given, and ``need``: the multiple of a_max
        the bound asks for (None when nothing was judged: the bound's solve did not converge).
        ``classes`` as in :meth:`limit_bound`: the verdict then holds for every class between.

        The papers' guess is a point of the bound's problem, so its mean square bounds the
        minimum from above: within a_max^2, the limit is within reach without a solve. The
        bound holds for the shape family at the solve's (local) minimum."""
        if totals is None:
            totals = {"time": 0.0, "iter": 0, "eval": 0, "solves": 0}
        T = float(self.x_paper[-1])
        st = self.shape.states(self.boundary.tau_conditions(T), self.x_paper[:-1])
        a2 = sum(np.asarray(c, float) ** 2 for c in self.dynamics.control(st, T, NUMPY))
        guess = math.sqrt(float(np.dot(self.weights, a2) / np.sum(self.weights)))
        if math.isfinite(guess) and within_limit(guess / self.a_max):
            totals["need"] = guess / self.a_max
            return None
        rms, x, stats, dt = self.limit_bound(classes)
        totals["solves"] += 1
        totals["time"] += dt
        totals["iter"] += int(stats.get("iter_count", 0))
        totals["eval"] += int(stats.get("n_call_nlp_f", 0))
        totals["need"] = None
        if rms is None:
            return None
        need = totals["need"] = rms / self.a_max
        if need <= VERDICT_MARGIN:  # within reach, or too close to call: the solves decide
            return None
        problem, where = self, ""
        if classes is not None:  # the verdict on the class the bound's azimuth ended nearest
            k = self.boundary.n_rev + round(stats["theta_shift"] / (2.0 * math.pi))
            k = min(max(k, classes[0]), classes[1])
            if k != self.boundary.n_rev:
                problem = ShapingProblem(replace(self.transfer, n_rev=k), self.shape, self.options)
            where = f" in any revolution class from {classes[0]} to {classes[1]}"
        res = problem._result([(x, stats)], totals["time"], totals["iter"], totals["eval"], self.transfer.tof_free)
        res["status"], res["success"] = 2, False
        res["message"] = (f"{STATUS[2]}: {_NO_LIMIT}: with the limit removed, no shape{where} flies a "
                          f"root-mean-square thrust acceleration below {rms * self.units.A:.3g} m/s^2 within "
                          f"the time-of-flight bounds, and a shape within the limit flies at most a_max = "
                          f"{self.transfer.max_accel:.3g} m/s^2: the limit must be at least {need:.3g} x a_max; "
                          "raise the limit or lengthen the time of flight")
        res["limit_multiple_needed"] = need
        return res

    def relaxed(self, radius_floor: float | None = None) -> ShapingProblem:
        """The same transfer and shape with the thrust limit removed (and, optionally, r kept
        above ``radius_floor`` DU at the nodes): the relaxed problem of the limit check and of
        the refinement pipeline's relaxed route. Same revolution class; the cached graph is
        shared unless a floor is asked for."""
        transfer = replace(self.transfer, max_accel=None, n_rev=self.boundary.n_rev)
        return ShapingProblem(transfer, self.shape, replace(self.options, radius_floor=radius_floor),
                              tof_ref=self.boundary.tof_ref)

    def _score(self, x) -> tuple[bool, float]:
        ev = self.evaluate(x)
        ok = ev["physical"] and within_limit(ev["max_accel_ratio"])
        return ok, ev["delta_v"] if ok else ev["peak_accel"]

    def _result(self, runs, solve_time, nit, nfev, free) -> ShapingResult:
        if not runs:
            return ShapingResult(x=self.x_paper.copy(), success=False, status=4,
                                 message=f"{STATUS[4]}: no start produced a point", fun=math.inf, nit=nit,
                                 nfev=nfev, maxcv=math.inf, delta_v=math.inf,
                                 tof=self.x_paper[-1] * self.units.TIME, n_rev=self.boundary.n_rev,
                                 max_accel_ratio=None,
                                 max_accel_ratio_dense=None, peak_accel=math.inf, peak_accel_dense=math.inf,
                                 delta_v_dense=math.inf,
                                 solve_time=solve_time, setup_time=self.setup_time, problem=self,
                                 ipopt_status="none", radius_min=math.nan)
        # Prefer points within the limit, then converged ones, then the lowest delta-V.
        scored = []
        # a least-squares model's points that do not fly to the target rank last
        check_flight = self.dynamics.residual_objective and len(runs) > 1
        for i, (x, stats) in enumerate(runs):
            ok, val = self._score(x)
            converged = stats.get("return_status") in _CONVERGED
            grounded = check_flight and self.evaluate(x)["physical"] and not self._flies(x)
            scored.append((grounded, not ok, not converged, val, i, x, stats))
        scored.sort(key=lambda s: s[:5])
        x, stats = scored[0][5], scored[0][6]
        ev = self.evaluate(x)
        ipopt_status = str(stats.get("return_status", ""))
        ratio = ev["max_accel_ratio"]
        dense_peak, dense_dv, r_min = self.dense_check(x) if ev["physical"] else (math.inf, math.inf, math.nan)
        surface = self.units.surface_du
        below = surface > 0 and not r_min > surface
        residual = self.residual_max(x) if ev["physical"] else 0.0
        dense_ratio = None if ratio is None else dense_peak / self.transfer.max_accel
        limit_ok = within_limit(ratio)
        resolved = math.isfinite(dense_dv) and abs(dense_dv - ev["delta_v"]) <= RESOLUTION_TOL * max(dense_dv, 1.0)
        if not ev["physical"]:
            status, msg = 5, STATUS[5]
        elif below:
            status = 5
            msg = (f"{STATUS[5]}: the trajectory goes below the central body's surface (lowest altitude "
                   f"{(r_min - surface) * self.units.L / 1e3:.1f} km)")
        elif not resolved:
            status = 6
            msg = (f"{STATUS[6]}: the nodes do not resolve the shape: delta-V is {ev['delta_v'] / 1e3:.4f} km/s "
                   f"on the nodes but {dense_dv / 1e3:.4f} km/s on a dense grid; use more nodes or lower orders")
        elif ipopt_status == "User_Requested_Stop":
            status = Status.TIME_LIMIT
            msg = (f"{STATUS[Status.TIME_LIMIT]}: {budget.expiry_text()}; the last point, unconverged, needs "
                   f"{'n/a' if ratio is None else format(ratio, '.3f')} x a_max")
        elif not limit_ok:
            status = 2
            msg = (f"{STATUS[2]}: {_NO_LIMIT}: the best point found still needs {ratio:.3f} x a_max "
                   f"({ev['peak_accel']:.3e} m/s^2 against {self.transfer.max_accel:.3e}); "
                   "raise the limit, lengthen the time of flight or change N_rev")
        elif ipopt_status in ("Solve_Succeeded",):
            status, msg = 0, f"{STATUS[0]}: {_LIMIT_MET}"
        elif ipopt_status in ("Solved_To_Acceptable_Level",):
            status, msg = 1, f"{STATUS[1]}: {_LIMIT_MET}"
        elif ipopt_status == "Maximum_Iterations_Exceeded":
            status, msg = 3, f"{STATUS[3]} ({self.options.max_iter} iterations); the point meets the limit"
        else:
            status, msg = 4, f"{STATUS[4]}: IPOPT says {ipopt_status}"
        T = float(x[-1])
        n_used = self.n_rev_flown(x)
        if n_used != self.boundary.n_rev and not self.transfer.free_theta_f:
            msg += f" (note: {n_used} revolutions flown at this T; {self.boundary.n_rev} were set)"
        maxcv = 0.0 if ratio is None else max(0.0, ev["peak_accel"] - self.transfer.max_accel)
        res = ShapingResult(
            x=x, success=status in (0, 1), status=status, message=msg, fun=ev["delta_v"] / self.units.V,
            nit=nit, nfev=nfev, maxcv=maxcv, delta_v=ev["delta_v"], tof=T * self.units.TIME, n_rev=n_used,
            max_accel_ratio=ratio, max_accel_ratio_dense=dense_ratio, peak_accel=ev["peak_accel"],
            delta_v_dense=dense_dv,
            peak_accel_dense=dense_peak, solve_time=solve_time, setup_time=self.setup_time,
            problem=self, ipopt_status=ipopt_status, radius_min=r_min * self.units.L, residual_max=residual,
        )
        if self.dynamics.residual_objective and status in (0, 1, 2, 3):
            self._fly(res)
        return res

    def _fly(self, res: ShapingResult) -> None:
        """Fly a least-squares shape as its model says (:func:`shaping.solvers.verify.verify`), with the
        flown correction of :mod:`shaping.solvers.trim` where the shape converged within the limit (the
        trim's thrust then is the result's); one that still misses the target by more than
        ``VERIFY_TOL_DU`` becomes status 7 (the result keeps the verification)."""
        from .verify import VERIFY_TOL_DU

        v = self._flight(res.x)
        if res.status in (0, 1):
            from .trim import trim

            t = trim(res)
            res["trim"] = {"applied": t["applied"], "miss_before_km": t["miss_before_km"], "flights": t["flights"],
                           "peak_ratio": t["peak_ratio"], "shift": t.get("shift"), "reason": t["reason"],
                           "delta_v_flown_km_s": t["delta_v_flown"] / 1e3 if "delta_v_flown" in t else None,
                           "coefficients": [float(c) for c in t["coefficients"]]}
            if t["applied"]:
                res["thrust_trim"] = t["coefficients"]
                v = t["verification"]
        res["verification"] = v
        tol_km = VERIFY_TOL_DU * self.units.L / 1e3
        if v.position_error_km > tol_km:
            note = "" if res.status in (0, 1) else f" (and: {res.message})"
            res["success"], res["status"] = False, 7
            res["message"] = (f"{STATUS[7]}: the {self.dynamics.name} equations hold only in least squares (largest "
                              f"residual {res.residual_max:.2e} at the nodes); flown as the model says the shape "
                              f"misses the target by {v.position_error_km:.4g} km (tolerance {tol_km:.4g} km); use "
                              f"more Fourier terms and points{note}")


_GRAPHS: dict = {}


def refresh_compiled() -> int:
    """Load the compiled libraries that have appeared for this process's graphs since they were
    built (a sweep compiles its graphs in the background while its tasks run); returns how many
    graphs switched."""
    return sum(g.refresh() for g in _GRAPHS.values())


_NO_LIMIT = "the thrust-acceleration limit cannot be met"
_LIMIT_MET = "thrust limit met at the nodes"


class _Graph:
    """The CasADi graph and IPOPT solver of one shape model and arrival kind, built once per
    process and shared by every problem of that shape (the problem enters as parameters).

    NLP variables ``[xs, y, sigma]``: scaled decision vector, the arrival cylindrical state as
    auxiliary variables (tied to the ephemeris by six equalities, so the Kepler solve in T stays
    out of the per-node expressions and the Hessian stays small) and the slacks.

    With ``options.graph == "mx"`` the NLP is an MX graph: the per-node states are matrix
    products (basis matrices times coefficients) and the inverse dynamics elementwise vector
    operations, so the graph has a few hundred nodes whatever the node count and ``nlpsol``
    builds it in about 0.05 s; in SX (the default) the Hessian of the Lagrangian alone has
    472,000 scalar nodes for Earth-Mars and takes 0.5 s to build (docs/conventions.md, "The
    shaping NLP"). :attr:`eval_fn`, called per evaluation by the problems and the
    environments, is an SX function either way (CasADi's scalar virtual machine evaluates it
    fastest), so evaluations do not depend on the choice.
    """

    def __init__(self, shape: ShapeModel, kind: str, weights: np.ndarray, options: SolverOptions,
                 dynamics) -> None:
        self.kind = kind
        self._shape, self._weights, self._dynamics = shape, weights, dynamics
        n_q = 12 if kind == "orbit" else 6
        eval_ex = _expressions(ca.SX, shape, kind, weights, n_q, dynamics)
        xs, P = eval_ex["xs"], eval_ex["P"]
        self.eval_fn = ca.Function("shaping_eval", [xs, P], [*eval_ex["accel"], eval_ex["r"], eval_ex["delta_v"]])

        ex = eval_ex if options.graph == "sx" else _expressions(ca.MX, shape, kind, weights, n_q, dynamics)
        xs, y, sig, P = ex["xs"], ex["y"], ex["sig"], ex["P"]
        a_ref, a_max = P[-2], P[-1]
        a2 = _squares(ex["accel_y"])
        s = sig * a_ref
        # r >= R_MIN at the nodes keeps IPOPT's trial points out of the singular r <= 0 region of
        # the inverse dynamics; the rows are linear in (xs, y), so nothing enters the Hessian.
        # A Bezier radius stays within the range of its control points, which IPOPT keeps far
        # from zero in every case we have, and the rows (or bounds) perturb its barrier path at a
        # cost of 30-200 % more iterations (docs/conventions.md), so hull-bounded families skip it;
        # a non-physical end point is still caught (status 5) and triggers the fallback starts.
        g = [y - ca.vertcat(*ex["arrival"]) / ex["y_scale"], (a2 - s * s) / a_ref**2]
        self.guard_rows = not shape.families[0].hull_bounded or options.radius_floor is not None
        if self.guard_rows:
            g.append(ex["r_y"])
        # a model whose control direction is constrained (tangential thrust) has residuals at the
        # nodes: equality rows, or (``residual_objective``: Taheri's over-determined system, fewer
        # free coefficients than nodes) the objective, their sum of squares
        res = ca.vertcat(*ex["residual_y"]) if ex["residual_y"] else None
        least_squares = res is not None and dynamics.residual_objective
        self.residual_rows = res is not None and not least_squares
        if self.residual_rows:
            g.append(res)
        if options.limit_nodes:
            dense = ShapeModel(shape.families, lgl_nodes(options.limit_nodes)[0], shape.coordinates)
            _, acc_dense = ex["accel_at"](dense)
            g.append(_squares(acc_dense) / a_max**2 - 1.0)
        self.sizes = [int(gi.shape[0]) for gi in g]
        self.dense_rows = bool(options.limit_nodes)
        objective = ca.sumsqr(res) if least_squares else ex["T"] * ca.dot(ca.DM(weights), s)
        nlp = {"x": ca.vertcat(xs, y, sig), "p": P, "f": objective, "g": ca.vertcat(*g)}
        self.nlp = nlp
        self._solver_options = ipopt_options(options.tol, options.max_iter, options.ipopt)
        self.solver, self._key, self.compiled = graph_cache.solver("shaping", nlp, self._solver_options)

    @functools.cached_property
    def bound_solver(self) -> ca.Function:
        """IPOPT on the limit check's problem (:meth:`ShapingProblem.limit_bound`): minimise the
        mean square of |a| / a_ref over the nodes, variables ``[xs, y]``, rows: the arrival tie,
        the radius guard and the model's residual equalities as in the NLP (a least-squares
        model's residuals are left out: fewer conditions only lower the minimum, so the bound
        stays valid). An MX graph (a few dozen iterations: its build, 0.2 s, is what counts),
        built on first use."""
        ex = self._bound_ex
        nlp = {"x": ca.vertcat(ex["xs"], ex["y"]), "p": ex["P"], "f": ex["f"], "g": ca.vertcat(*ex["g"])}
        return graph_cache.solver("shaping_bound", nlp, self._solver_options)[0]

    def bound_rows(self, r_floor: float) -> tuple[np.ndarray, np.ndarray]:
        """Row bounds of :attr:`bound_solver`'s problem (copies)."""
        sizes = [int(g.shape[0]) for g in self._bound_ex["g"]]
        lbg, ubg = np.zeros(sum(sizes)), np.zeros(sum(sizes))
        if self.guard_rows:
            lbg[6:6 + sizes[1]], ubg[6:6 + sizes[1]] = r_floor, np.inf
        return lbg, ubg

    @functools.cached_property
    def _bound_ex(self) -> dict:
        ex = _expressions(ca.MX, self._shape, self.kind, self._weights, 12 if self.kind == "orbit" else 6,
                          self._dynamics)
        a_ref = ex["P"][-2]
        f = ca.dot(ca.DM(self._weights), _squares(ex["accel_y"])) / (float(np.sum(self._weights)) * a_ref**2)
        g = [ex["y"] - ca.vertcat(*ex["arrival"]) / ex["y_scale"]]
        if self.guard_rows:
            g.append(ex["r_y"])
        if self.residual_rows:
            g.append(ca.vertcat(*ex["residual_y"]))
        return {**ex, "f": f, "g": g}

    @property
    def library(self) -> Path:
        """Where this graph's compiled solver is kept in the current cache folder (the key is
        computed once, on the first call when the graph was built with the cache off)."""
        if self._key is None:
            self._key = graph_cache.graph_key(self.nlp)
        return graph_cache.library("shaping", self._key)

    def refresh(self) -> bool:
        """Switch to the compiled library of this graph if one has appeared since the build
        (the same operations in the same order: results do not change); True if it did."""
        if self.compiled or graph_cache.mode() == "off":
            return False
        loaded = graph_cache.load("shaping", self.library, self._solver_options)
        if loaded is None:
            return False
        self.solver, self.compiled = loaded, True
        return True

    def constraint_bounds(self, limited: bool, r_floor: float = R_MIN) -> tuple[np.ndarray, np.ndarray]:
        n = sum(self.sizes)
        lbg = np.full(n, -np.inf)
        ubg = np.zeros(n)
        lbg[:6] = 0.0
        m = self.sizes[1]
        start = 6 + m
        if self.guard_rows:
            lbg[start:start + m] = r_floor
            ubg[start:start + m] = np.inf
            start += m
        if self.residual_rows:
            k = self.sizes[2 + int(self.guard_rows)]
            lbg[start:start + k] = 0.0
        if self.dense_rows and not limited:
            ubg[-self.sizes[-1]:] = np.inf
        return lbg, ubg


def _squares(components):
    """``c_1 * c_1 + c_2 * c_2 + ...`` left to right (the order the graphs were built with)."""
    return reduce(lambda s, c: s + c * c, components[1:], components[0] * components[0])


def _expressions(sym, shape: ShapeModel, kind: str, weights: np.ndarray, n_q: int, dynamics) -> dict:
    """The shaping NLP's symbols and expressions in ``sym`` (``ca.SX`` or ``ca.MX``): one
    definition for the evaluation function and the solver's graph."""
    n_x, m = shape.n_free + 1, shape.nodes.size
    xs = sym.sym("xs", n_x)
    y = sym.sym("y", 6)
    sig = sym.sym("sigma", m)
    P = sym.sym("p", 6 + n_q + 1 + n_x + 6 + 2)
    dep, q = P[:6], P[6:6 + n_q]
    turns = P[6 + n_q]
    scale = P[7 + n_q:7 + n_q + n_x]
    y_scale = P[7 + n_q + n_x:13 + n_q + n_x]
    x = xs * scale
    y_phys = y * y_scale
    T = x[-1]
    arrival = arrival_cylindrical(kind, q, turns, T, CASADI)

    def accel(arr, model):
        st = model.states(conditions(dynamics, dep, arr, T), x[:-1], ops=CASADI)
        return st, dynamics.control(st, T, CASADI)

    st, acc = accel(arrival, shape)
    sty, acc_y = accel([y_phys[k] for k in range(6)], shape)
    return {"xs": xs, "y": y, "sig": sig, "P": P, "T": T, "y_scale": y_scale, "arrival": arrival,
            "accel": acc, "r": dynamics.radius(st), "delta_v": T * ca.dot(ca.DM(weights), ca.sqrt(_squares(acc))),
            "accel_y": acc_y, "r_y": dynamics.radius(sty),
            "residual_y": tuple(dynamics.residuals(sty, T, CASADI)),
            "accel_at": lambda model: accel([y_phys[k] for k in range(6)], model)}
