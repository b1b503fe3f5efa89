"""The shaping NLP: minimum delta-V subject to a thrust-acceleration limit (eq. (16) of Fan et
al. 2020), over the free shape coefficients and the time of flight, solved by IPOPT via CasADi
with exact first and second derivatives.
"""

from __future__ import annotations

import contextlib
import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from ..core import budget
from ..core.backend import NUMPY
from ..core.constants import AU, R_MIN
from ..core.nodes import lgl_nodes
from ..core.power import law_ratio
from ..core.resources import check_memory
from ..shapes.boundary import BoundaryModel, Transfer
from ..shapes.families import ShapeSpec
from ..shapes.shape import ShapeModel
from .limit_check import limit_bound, limit_verdict
from .nlp_graph import graph_for
from .nlp_outcome import DENSE_POINTS
from .nlp_starts import DEFAULT_STARTS, Starts, cubic_guess
from .result import ShapingResult
from .status import check_setup

#: CasADi expression kinds the NLP graph can be built in (:class:`SolverOptions`).
GRAPH_KINDS = ("sx", "mx")




#: A model that constrains the thrust direction (tangential thrust, eq. (2.10) of Taheri 2014)
#: holds only in least squares at the nodes, so its shapes are flown forward
#: (:func:`shaping.solvers.verify.verify`, the thrust realigned with the velocity) before they count:
#: one missing the target by more than ``VERIFY_TOL_DU`` (the GPM's tolerance) is status 7.
#: Earth-Mars (Table 2.1): at the dissertation's n_r = 2, n_theta = 5 the CFF shape misses Mars
#: by 17 million km, at 8 / 10 terms by 22 km (docs/conventions.md).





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
    screen
        ``(iteration, ratio)``: an IPOPT run still going at ``iteration`` (its iteration
        callback's count, :class:`shaping.core.budget.Screen`) stops there when its iterate needs
        more than ``ratio`` x a_max at a node or is not physical (the run up to then is the one
        it takes without the screen; the result is judged at that iterate and its message says
        so). None (default): every run goes to ``max_iter``. Only a problem with a limit is
        screened.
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
    screen: tuple[int, float] | None = None

    #: Fields added after sweeps began storing option fingerprints: :meth:`fingerprint` names
    #: them only when they differ from their defaults, so stored sweeps stay resumable.
    _LATER = ("guess", "guess_width", "guess_join", "guess_extreme", "screen")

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
        sc = self.screen
        if sc is not None and not (isinstance(sc, tuple) and len(sc) == 2 and isinstance(sc[0], int)
                                   and not isinstance(sc[0], bool) and sc[0] >= 1
                                   and isinstance(sc[1], int | float) and not isinstance(sc[1], bool)
                                   and math.isfinite(sc[1]) and sc[1] >= 1.0):
            raise ValueError(f"screen: expected (iteration >= 1, ratio >= 1) or None, got {sc!r}")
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


def nlp_memory(spec: ShapeSpec, limit_nodes: int | None = None) -> float:
    """The memory (bytes) that building the shaping NLP of shape ``spec`` would take, from its
    sizes alone (nothing is built): the nodes and the extra limit points, times the shape's
    coefficients."""
    n_coef = spec.n_coef
    points = int(spec.nodes) + int(limit_nodes or 0)
    return points * (NLP_BYTES_PER_NODE_COEF * n_coef + NLP_BYTES_PER_NODE_COEF2 * n_coef**2)


def build_shape(method: str, orders, nodes: int, free_ends: tuple[str, ...] = ()) -> ShapeModel:
    """A :class:`ShapeModel` of ``method`` with ``orders = (n_r, n_theta, n_z)`` at ``nodes``
    Lobatto points (two orders: the planar model's r and theta); ``free_ends`` names the
    coordinates whose final value is free (``("theta",)`` for an orbit-raising transfer).
    The same as ``ShapeSpec(method, orders, nodes, free_ends).build()``."""
    return ShapeSpec(method, orders, nodes, free_ends).build()


class ShapingProblem:
    """A shaped rendezvous transfer as an NLP.

    Decision vector (canonical units: DU, rad, TU)::

        x = [X_r, X_theta, X_z, v_inf, T]

    with ``X_q`` the free coefficients of coordinate q (see :class:`shaping.shapes.shape.ShapeModel`),
    ``v_inf`` the Cartesian hyperbolic excess of each end with one (:attr:`Transfer.excess_ends`,
    three entries each; none for a rendezvous; a fixed vector has equal bounds, a bounded one
    the row ``|v_inf|^2 <= v_max^2``) and ``T`` the time of flight. IPOPT sees ``w = [x / scale, sigma]``: ``scale`` is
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
        check_memory("shape.nodes", nlp_memory(ShapeSpec.of(shape), self.options.limit_nodes),
                     f"the shaping NLP on {m} nodes")
        tau, w = lgl_nodes(m)
        if not shape.__dict__.get("_on_lobatto_nodes"):
            if not np.allclose(tau, shape.nodes):
                raise ValueError("shape: the NLP needs a shape model built on Lobatto nodes (build_shape)")
            shape.__dict__["_on_lobatto_nodes"] = True
        if self.options.n_app <= m:
            raise ValueError(f"n_app: must exceed the number of nodes ({m}), got {self.options.n_app}")
        self.weights = w
        self.boundary = BoundaryModel(transfer, tof_ref)
        #: hyperbolic-excess variables (3 per end with one)
        self.n_v = 3 * len(transfer.excess_ends)
        self.n_x = shape.n_free + self.n_v + 1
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
        """:func:`shaping.solvers.nlp_starts.cubic_guess` of this problem: the papers' cubic at
        time of flight T."""
        return cubic_guess(self, T)

    def _scales(self) -> tuple[np.ndarray, np.ndarray]:
        """Variable scales of the decision vector and of the auxiliary arrival state."""
        d = self.boundary.departure
        a = self.boundary.arrival_state(self.boundary.tof_ref)
        s_th = max(1.0, abs(d[1]), abs(float(a[1])))
        s_z = max(0.01, abs(d[2]), abs(float(a[2])))
        by_name = {"r": 1.0, "theta": s_th, "z": s_z}
        parts = [np.full(n, by_name.get(q, 1.0)) for n, q in zip(self.shape.sizes, self.shape.coordinates, strict=True)]
        for end in self.transfer.excess_ends:  # the excess in units of its bound (at least 0.1 km/s)
            parts.append(np.full(3, max(self.transfer.excess(end).speed_bound, 100.0) / self.units.V))
        floors = np.array([1.0, 1.0, 0.01, 0.01, 0.1, 0.01])
        y_scale = np.maximum(np.abs(np.array([float(v) for v in a])), floors)
        return np.concatenate([*parts, [self.boundary.tof_ref]]), y_scale

    # ------------------------------------------------------------------ the decision vector
    def coefficients(self, x) -> np.ndarray:
        """The free shape coefficients ``[X_r, X_theta, X_z]`` of decision vector ``x``."""
        return np.asarray(x)[: self.shape.n_free]

    def excess(self, x) -> np.ndarray:
        """The hyperbolic-excess variables of ``x`` (canonical, 3 per end with one; empty)."""
        return np.asarray(x)[self.shape.n_free: self.shape.n_free + self.n_v]

    def conditions(self, x):
        """The boundary conditions of decision vector ``x`` (:meth:`BoundaryModel.tau_conditions`
        at its T, with its excess)."""
        return self.boundary.tau_conditions(float(x[-1]), excess=self.excess(x) if self.n_v else None)

    def excess_si(self, x) -> dict:
        """``{"departure": v, "arrival": v}``: each end's hyperbolic excess of ``x`` (m/s,
        Cartesian; zeros at an end without one)."""
        out = {"departure": np.zeros(3), "arrival": np.zeros(3)}
        v = self.excess(x) * self.units.V
        for k, end in enumerate(self.transfer.excess_ends):
            out[end] = np.array(v[3 * k:3 * k + 3], dtype=float)
        return out

    def excess_start(self) -> np.ndarray:
        """The excess of the first start (canonical): a fixed vector as given, a bounded one at
        zero."""
        parts = [np.zeros(3) if self.transfer.excess(e).free else np.asarray(self.transfer.excess(e).vector)
                 / self.units.V for e in self.transfer.excess_ends]
        return np.concatenate(parts) if parts else np.zeros(0)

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
               self.dynamics, *self.excess_key(), *((self.transfer.power,) if self.transfer.power else ()))
        self.graph = graph_for(key, self.shape, self.boundary.kind, self.weights, self.options, self.dynamics,
                               self.excess_key(), self.transfer.power)
        # Slack scale: a_max, or (unconstrained) the initial guess's peak |a| on the nodes.
        if self.a_max is not None:
            self.a_ref = self.a_max
        else:
            T = float(self.x_paper[-1])
            st = self.shape.states(self.conditions(self.x_paper), self.coefficients(self.x_paper))
            a0 = np.sqrt(sum(c**2 for c in self.dynamics.control(st, T, NUMPY)))
            self.a_ref = max(float(np.max(a0)), 1e-6)
        self.params = self.parameters()
        # the guard: the central body's surface where the units have one (R_MIN is heliocentric,
        # 0.1 AU: in the Earth-Moon units' 384,400 km it would forbid every low orbit)
        guard = self.units.surface_du if self.units.surface > 0 else R_MIN
        self.r_floor = max(guard, self.options.radius_floor or 0.0)
        self._lbg, self._ubg = self.graph.constraint_bounds(self.a_max is not None, self.r_floor,
                                                            self.excess_rows())

    def excess_key(self) -> tuple:
        """What the graph needs of the ends' excess: which ends have one, and which of them
        are bounded (a row each); empty for a rendezvous, so its graph is the one without."""
        ends = self.transfer.excess_ends
        return (ends, tuple(self.transfer.excess(e).free for e in ends)) if ends else ()

    def excess_rows(self) -> list[float]:
        """Upper bounds of the bounded ends' rows ``sum (v / scale)^2`` (in order)."""
        out = []
        for k, end in enumerate(self.transfer.excess_ends):
            ex = self.transfer.excess(end)
            if ex.free:
                s = self.scale[self.shape.n_free + 3 * k]
                out.append((ex.max_speed / self.units.V / s) ** 2)
        return out

    def _accel_norm(self, x) -> np.ndarray:
        n = len(self.dynamics.controls)
        return np.sqrt(sum(np.asarray(v).ravel() ** 2 for v in self.graph.eval_fn(x / self.scale, self.params)[:n]))

    # ------------------------------------------------------------------ evaluation
    def evaluate(self, x) -> dict:
        """Evaluate a decision vector with the NLP's own graph: thrust acceleration at the nodes
        (m/s^2), delta-V (m/s), time of flight (days), peak ratio to the limit, whether the
        shape is physical (r > 0 and finite everywhere on the nodes) and the radii at the nodes
        (``r``, DU)."""
        x = np.asarray(x, dtype=float)
        if x.shape != (self.n_x,):
            raise ValueError(f"x: expected {self.n_x} entries [X_r, X_theta, X_z, v_inf, T], got shape {x.shape}")
        if not np.all(np.isfinite(x)):
            raise ValueError("x: contains NaN or infinite entries")
        *acc, r, dv = (np.asarray(v).ravel() for v in self.graph.eval_fn(x / self.scale, self.params))
        u = self.units
        a = np.sqrt(sum(c**2 for c in acc)) * u.A
        physical = bool(np.all(r > 0.0) and np.all(np.isfinite(a)) and x[-1] > 0)
        peak = float(np.max(a)) if physical else math.inf
        if self.transfer.power is not None and physical:
            ratio = self.limit_ratio(a, self.shape.states(self.conditions(x), self.coefficients(x)))
        else:
            ratio = None if self.transfer.max_accel is None else peak / self.transfer.max_accel
        return {"accel": a, "delta_v": float(dv[0]) * u.V if physical else math.inf,
                "tof_days": x[-1] * u.TIME / 86400.0, "peak_accel": peak, "max_accel_ratio": ratio,
                "physical": physical, "r": r}

    def limit_ratio(self, a, st) -> float:
        """The largest ratio of |a| (m/s^2, at shaped points ``st``) to the limit there: a_max,
        or a power-limited thruster's acceleration at each point's distance from the Sun."""
        if self.transfer.power is None:
            return float(np.max(a)) / self.transfer.max_accel
        return law_ratio(a, self.limit_at(st))

    def limit_at(self, st) -> np.ndarray:
        """The thrust-acceleration limit (m/s^2) at shaped points ``st``."""
        if self.transfer.power is None:
            return np.full(np.shape(st.r), self.transfer.max_accel)
        z = st.z if hasattr(st, "z") else 0.0 * st.r
        return self.transfer.power.accel(np.hypot(st.r, z) * self.units.L / AU)

    def dense_check(self, x, points: int = DENSE_POINTS) -> tuple[float, float, float, float | None]:
        """Peak |a| (m/s^2), delta-V (m/s, Simpson's rule), the smallest radius (DU) and the
        peak ratio to the limit (None without one) on ``points`` evenly spaced scaled times:
        what the nodes do not see."""
        from scipy.integrate import simpson

        tau = np.linspace(0.0, 1.0, points)
        T = float(x[-1])
        st = self.shape.states(self.conditions(x), self.coefficients(x), tau)
        a = np.sqrt(sum(c**2 for c in self.dynamics.control(st, T, NUMPY)))
        r_min = float(np.min(self.dynamics.radius(st)))
        ratio = None if self.transfer.max_accel is None else self.limit_ratio(a * self.units.A, st)
        return float(np.max(a)) * self.units.A, float(simpson(a, x=tau)) * T * self.units.V, r_min, ratio

    # ------------------------------------------------------------------ solving
    def bounds(self, T_fixed: float | None):
        lo, hi = self.transfer.tof_bounds
        if T_fixed is not None:
            lo = hi = T_fixed
        n, m = self.n_x, self.shape.nodes.size
        lbx = np.full(n + 6 + m, -np.inf)
        ubx = np.full_like(lbx, np.inf)
        lbx[n - 1], ubx[n - 1] = lo / self.scale[-1], hi / self.scale[-1]
        i = self.shape.n_free
        for end in self.transfer.excess_ends:  # a fixed vector: equal bounds; a bounded one: its box
            ex = self.transfer.excess(end)
            s = self.scale[i:i + 3]
            if ex.free:
                lbx[i:i + 3], ubx[i:i + 3] = -ex.max_speed / self.units.V / s, ex.max_speed / self.units.V / s
            else:
                lbx[i:i + 3] = ubx[i:i + 3] = np.asarray(ex.vector) / self.units.V / s
            i += 3
        lbx[n + 6:] = 0.0
        if self.a_max is not None:
            ubx[n + 6:] = 1.0
        return lbx, ubx

    def run(self, x0: np.ndarray, T_fixed: float | None):
        lbx, ubx = self.bounds(T_fixed)
        lbg, ubg = self._lbg, self._ubg
        xs0 = np.clip(x0 / self.scale, lbx[: self.n_x], ubx[: self.n_x])
        x0 = xs0 * self.scale
        sig0 = self._accel_norm(x0) / self.a_ref
        if self.a_max is not None:
            sig0 = np.clip(sig0, 0.0, 1.0)
        arr0 = np.array([float(v) for v in self.boundary.arrival_state(x0[-1])]) / self.y_scale
        w0 = np.concatenate([xs0, arr0, sig0])
        t0 = time.perf_counter()
        screen = self._screen()
        try:
            with budget.screening(screen) if screen is not None else contextlib.nullcontext():
                sol = self.graph.solver(x0=w0, p=self.params, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
            stats = self.graph.solver.stats()
            check_setup(stats, self.options.ipopt)
        except RuntimeError as exc:  # CasADi raises on NaN in evaluation, among others
            first = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            return None, {"return_status": f"evaluation error: {first}", "iter_count": 0}, time.perf_counter() - t0
        if screen is not None and screen.stopped:
            stats = {**stats, "screened": self.options.screen}
        x = np.asarray(sol["x"]).ravel()[: self.n_x] * self.scale
        return x, stats, time.perf_counter() - t0

    def _screen(self) -> budget.Screen | None:
        """The active screen of a run (``SolverOptions.screen``): the iterate's peak over the
        limit at the nodes, or a shape that is not physical, at the screen's iteration."""
        if self.options.screen is None or self.a_max is None or self.options.screen[0] >= self.options.max_iter:
            return None
        iteration, ratio = self.options.screen

        def stop(w: np.ndarray) -> bool:
            ev = self.evaluate(w[: self.n_x] * self.scale)
            return not ev["physical"] or not ev["max_accel_ratio"] <= ratio

        return budget.Screen(iteration, stop)

    def solve(self, x0=None, starts: Starts | None = None) -> ShapingResult:
        """Solve from ``x0`` (decision vector, canonical units) or from the papers' guess, with
        the steps of ``starts`` (:class:`shaping.solvers.nlp_starts.Starts`; default
        :data:`~shaping.solvers.nlp_starts.DEFAULT_STARTS`):

        the first start is ``x0`` or the papers' guess, with T free when the transfer allows it.
        With a limit, a solve without it first shows whether the limit can be met at all (the
        integral of |a| is at most a_max T_max): before the first start when the papers' guess
        needs more than ``LimitPrecheck.ratio`` x a_max, otherwise when the first start fails; an
        unreachable limit returns at once, unsuccessful, with the multiple of a_max needed.
        When that start does not converge to a point within the limit, or (time free) ends with T
        on a bound, the cubic guess is redone at the times of ``SolverOptions.fallback_starts``
        (fractions of the time-of-flight range) and each is solved with T free; the best
        converged feasible point wins. ``SolverOptions.tof_starts`` adds such starts always.
        Everything is deterministic: the same problem gives the same answer run after run.
        An arrival body with a local model (DE421) is then put on its true state at the solved
        epoch (:func:`shaping.solvers.nlp_starts.recentre`).
        """
        return (starts or DEFAULT_STARTS).solve(self, x0)

    # ------------------------------------------------------------------ the limit check
    def limit_bound(self, classes: tuple[int, int] | None = None):
        """:func:`shaping.solvers.limit_check.limit_bound` of this problem."""
        return limit_bound(self, classes)

    def limit_verdict(self, totals: dict | None = None, classes: tuple[int, int] | None = None):
        """:func:`shaping.solvers.limit_check.limit_verdict` of this problem."""
        return limit_verdict(self, totals, classes)

    def residual_max(self, x) -> float:
        """Largest |residual| of the model's equality conditions at the nodes (0 for a model
        without them: the thrust free in direction)."""
        if not (self.graph.residual_rows or self.dynamics.residual_objective):
            return 0.0
        T = float(x[-1])
        res = self.dynamics.residuals(self.shape.states(self.conditions(x), self.coefficients(x)), T)
        return float(max((np.max(np.abs(r)) for r in res), default=0.0))

    def theta_f(self, x) -> float:
        """The final polar angle of decision vector ``x`` (rad; the target's unless it is free)."""
        return float(self.shape.states(self.conditions(x), self.coefficients(x), [1.0]).th[0])

    def n_rev_flown(self, x) -> int:
        """Whole revolutions flown by decision vector ``x``."""
        if not self.transfer.free_theta_f:
            return self.boundary.n_rev_at(float(x[-1]))
        return int(math.floor((self.theta_f(x) - self.boundary.departure[1]) / (2.0 * math.pi)))

    def on_tof_bound(self, x) -> bool:
        """Whether a free time of flight ended on (within 0.1 % of the range of) a bound: the
        case in which :meth:`solve` tries its fallback starts."""
        if not self.transfer.tof_free:
            return False
        lo, hi = self.transfer.tof_bounds
        return min(x[-1] - lo, hi - x[-1]) < 1e-3 * (hi - lo)

    def relaxed(self, radius_floor: float | None = None) -> ShapingProblem:
        """The same transfer and shape with the thrust limit removed (and, optionally, r kept
        above ``radius_floor`` DU at the nodes): the relaxed problem of the limit check and of
        the refinement pipeline's relaxed route. Same revolution class; the cached graph is
        shared unless a floor is asked for."""
        transfer = replace(self.transfer, max_accel=None, power=None, n_rev=self.boundary.n_rev)
        return ShapingProblem(transfer, self.shape, replace(self.options, radius_floor=radius_floor),
                              tof_ref=self.boundary.tof_ref)















