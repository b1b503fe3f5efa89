"""Verification: integrate the Cartesian two-body equations with the shaped thrust applied at
arbitrary times and compare the arrival with the target's state.

The right-hand side does not sample the result per call (a shape evaluation or a Lagrange
interpolation per integrator stage cost 0.7-2.7 s per verification): :class:`PiecewiseThrust`
fits the result's Cartesian thrust acceleration once, on each piece where it is smooth (the
whole flight for a shape, each mesh segment for a GPM result), by a Chebyshev series whose
degree doubles until its tail is at rounding level, and the integrator evaluates that series.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass

import numpy as np
from numpy.polynomial import chebyshev

from ..core.backend import MATH
from ..core.constants import AU
from ..core.power import law_ratio

#: Interpolation degrees tried per piece (Chebyshev points of the second kind nest, so each
#: doubling reuses the previous samples), and the relative error at the next level's new points
#: below which a piece counts as resolved.
CHEB_DEGREES = (16, 32, 64, 128, 256, 512)
CHEB_TOL = 1e-12
#: A piece whose highest degree leaves a relative error above ``SPLIT_TOL`` is halved, at most
#: ``MAX_SPLITS`` times (2^8 sub-pieces); between ``CHEB_TOL`` and it the series is kept (a
#: thrust's own rounding can hold the error above CHEB_TOL at any degree).
SPLIT_TOL = 1e-8
MAX_SPLITS = 8


class PiecewiseThrust:
    """A result's Cartesian thrust acceleration (m/s^2) as polynomial interpolants on pieces.

    On each piece the thrust is sampled at Chebyshev points of the second kind, the degree
    doubling until the interpolant reproduces the samples of the next level to ``CHEB_TOL``
    (relative to the piece's largest value); a piece the highest degree leaves above
    ``SPLIT_TOL`` is halved (up to ``MAX_SPLITS`` times: a spiral of hundreds of revolutions turns its
    Cartesian thrust hundreds of times, more than one series of degree 512 follows). A call
    evaluates the barycentric formula (one vectorised numpy expression, no Python loop over
    the degree).

    Parameters
    ----------
    thrust
        ``thrust(t)`` for an array of times (s), rows of 3 components.
    edges
        Piece boundaries in s, increasing from 0 to the time of flight; a time on an edge belongs
        to the piece that starts there (as the GPM's segment lookup). They stay :attr:`edges`
        (where the thrust may jump, the integrator restarts); :attr:`knots` adds the halvings.
    """

    def __init__(self, thrust, edges) -> None:
        self.edges = [float(e) for e in edges]
        self.knots: list[float] = [self.edges[0]]
        self.pieces = []
        self.max_error = 0.0
        for a, b in zip(self.edges[:-1], self.edges[1:], strict=True):
            self._fit(thrust, a, b, 0)

    def _fit(self, thrust, a: float, b: float, depth: int) -> None:
        def f(x):
            # the ends a hair inside: on an edge the result's own lookup answers with the next piece
            x = np.clip(x, -1.0 + 1e-13, 1.0 - 1e-13)
            return np.asarray(thrust(a + (x + 1.0) * (b - a) / 2.0), dtype=float)

        x = chebyshev.chebpts2(CHEB_DEGREES[0] + 1)
        y = f(x)
        for deg in CHEB_DEGREES[1:]:
            x2 = chebyshev.chebpts2(deg + 1)
            new = x2[1::2]  # the points the finer level adds
            y2 = np.empty((deg + 1, y.shape[1]))
            y2[0::2], y2[1::2] = y, f(new)
            err = float(np.max(np.abs(_barycentric(x, y, new) - y2[1::2]))) / max(float(np.max(np.abs(y2))), 1e-300)
            x, y = x2, y2
            if err < CHEB_TOL:
                break
        if err > SPLIT_TOL and depth < MAX_SPLITS:
            m = 0.5 * (a + b)
            self._fit(thrust, a, m, depth + 1)
            self._fit(thrust, m, b, depth + 1)
            return
        self.max_error = max(self.max_error, err)
        self.pieces.append((x, y, _weights(x.size)))
        self.knots.append(b)

    def __call__(self, t: float) -> np.ndarray:
        k = min(max(bisect.bisect_right(self.knots, t) - 1, 0), len(self.pieces) - 1)
        a, b = self.knots[k], self.knots[k + 1]
        x, y, w = self.pieces[k]
        d = (2.0 * (t - a) / (b - a) - 1.0) - x
        if not d.all():
            return y[np.flatnonzero(d == 0.0)[0]]
        q = w / d
        return (q @ y) / q.sum()

    def many(self, t: np.ndarray) -> np.ndarray:
        """The thrust at an array of times (rows of 3 components): the compiled flight's stage
        times (:class:`shaping.solvers.dop853.CompiledDOP853`)."""
        t = np.asarray(t, dtype=float)
        last = len(self.pieces) - 1
        lo = min(max(bisect.bisect_right(self.knots, float(t.min())) - 1, 0), last)
        if lo == min(max(bisect.bisect_right(self.knots, float(t.max())) - 1, 0), last):
            return self._on_piece(lo, t)  # a step within one piece: the usual case
        k = np.clip(np.searchsorted(self.knots, t, side="right") - 1, 0, last)
        out = np.empty((t.size, 3))
        for j in np.unique(k):
            out[k == j] = self._on_piece(int(j), t[k == j])
        return out

    def _on_piece(self, k: int, t: np.ndarray) -> np.ndarray:
        a, b = self.knots[k], self.knots[k + 1]
        x, y, w = self.pieces[k]
        d = (2.0 * (t - a) / (b - a) - 1.0)[:, None] - x[None, :]
        exact = d == 0.0
        if exact.any():  # a time on a node: the node's value (the formula divides by zero there)
            out = np.empty((t.size, y.shape[1]))
            on = exact.any(axis=1)
            out[on] = y[np.argmax(exact[on], axis=1)]
            if not on.all():
                out[~on] = self._on_piece(k, t[~on])
            return out
        return _barycentric(x, y, None, w, d)


def _weights(n: int) -> np.ndarray:
    """Barycentric weights of ``n`` Chebyshev points of the second kind: (-1)^j, halved at the ends."""
    w = np.ones(n)
    w[1::2] = -1.0
    w[[0, -1]] *= 0.5
    return w


def _barycentric(x: np.ndarray, y: np.ndarray, at: np.ndarray | None, w: np.ndarray | None = None,
                 d: np.ndarray | None = None) -> np.ndarray:
    """The interpolant through ``(x, y)`` (Chebyshev points of the second kind) at ``at`` (none
    of them a node); ``w`` the weights and ``d`` the differences ``at - x`` (rows) where the
    caller has them."""
    w = _weights(x.size) if w is None else w
    q = w[None, :] / (at[:, None] - x[None, :] if d is None else d)
    return (q @ y) / q.sum(axis=1)[:, None]


def _integrate(dynamics, accel: PiecewiseThrust, mu: float, span, y0, **options):
    """``solve_ivp`` of the model's forward equations in SI with the fitted thrust over
    ``span`` from ``y0``: DOP853 with each step's stages in one compiled call
    (:class:`shaping.solvers.dop853.CompiledDOP853`, the same method as scipy's)."""
    from scipy.integrate import solve_ivp

    from .dop853 import CompiledDOP853, kernel

    return solve_ivp(_rhs(dynamics, accel, mu), span, y0, method=CompiledDOP853,
                     kernel=kernel(dynamics, float(mu)), thrust=accel.many, **options)


def _rhs(dynamics, accel, mu: float):
    """The integrator's right-hand side: the model's forward equations in SI with the fitted
    thrust ``accel(t)`` (the compiled flight's first step, the tests' reference)."""
    def rhs(t, y):
        s = y.tolist()  # Python floats through ``math``: a fraction of numpy's cost on one state
        vel = s[3:]
        rd, vd = dynamics.rhs(s[:3], vel, dynamics.steer(vel, accel(t).tolist()), MATH, mu=mu)
        return np.array([*rd, *vd])

    return rhs


def _terminal(limit):
    """A terminal event where ``limit(y)`` falls through zero (a flight into a body, where the
    integrator would crawl near its centre, or a tangential thrust whose velocity vanishes)."""
    def event(t, y):
        return limit(y)

    event.terminal, event.direction = True, -1.0
    return event


def thrust_pieces(result) -> list[float]:
    """Where a result's thrust is smooth: [0, tof] for a shape, the segment edges (s) of a GPM
    result."""
    problem = result.problem
    if hasattr(result, "switch_edges"):  # an on/off trajectory: its switches
        return [float(e) * result.transfer.units.TIME for e in result.switch_edges()]
    if hasattr(problem, "edges"):
        return [float(e) * result.transfer.units.TIME for e in result.edges()]
    return [0.0, float(result.tof)]


#: Largest arrival miss (in the problem's length unit) of a trajectory that counts as reaching
#: its target: the GPM's check and the least-squares shapes' (1e-3 AU = 149,598 km; 1e-3 Earth
#: radius = 6.4 km).
VERIFY_TOL_DU = 1e-3


@dataclass(frozen=True)
class Verification:
    """Arrival errors of the integrated trajectory against the target."""

    position_error_km: float
    velocity_error_m_s: float
    final_state: np.ndarray
    target_state: np.ndarray
    nfev: int
    impact_s: float | None = None
    """When the flight stopped early (s after departure: it entered a body, or a tangential
    thrust's velocity vanished; :meth:`shaping.models.TwoBody.flight_limits`), else None; the
    errors are then from that state."""

    def as_dict(self) -> dict:
        return {"position_error_km": self.position_error_km, "velocity_error_m_s": self.velocity_error_m_s}


def verify(result, rtol: float = 1e-12, atol_km: float = 1e-6) -> Verification:
    """Propagate from the departure body's state with DOP853 and the thrust acceleration of
    ``result`` evaluated at each integrator time (not only at the nodes), restarting the
    integrator at each edge of :func:`thrust_pieces` (where a GPM control may jump).

    ``result`` is a :class:`shaping.solvers.result.ShapingResult` or a
    :class:`shaping.solvers.refine.RefineResult`: anything with ``transfer``, ``departure_jd``, ``tof``
    and ``thrust(t)`` (Cartesian acceleration, m/s^2). A shape satisfies the equations of motion
    identically (inverse dynamics), so its errors measure the boundary conditions and the
    integration; a refined trajectory's errors also measure its collocation.
    """
    return fly(result, rtol, atol_km, dense=False).verification


@dataclass(frozen=True)
class Flight:
    """One continuous forward flight of a result: DOP853 from the departure state, restarted
    (never reset) at each edge of :func:`thrust_pieces`, with the integrator's dense output.

    :meth:`state` and :meth:`thrust` sample the flight itself (the thrust as the model applies
    it to the flown state, :meth:`shaping.models.Dynamics.steer`), so samples of it satisfy the
    equations of motion to the integrator's tolerance wherever they are taken."""

    verification: Verification
    pieces: tuple  # (start s, end s, scipy OdeSolution) per integrated piece
    accel: PiecewiseThrust
    dynamics: object

    @property
    def end_s(self) -> float:
        """Where the flight ends (s after departure): the arrival, or an impact."""
        return float(self.pieces[-1][1])

    def state(self, t) -> np.ndarray:
        """Cartesian ``[x, y, z, vx, vy, vz]`` (m, m/s) of the flight at times ``t`` (s)."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        if self.pieces[0][2] is None:
            raise ValueError("Flight.state: this flight kept no dense output (fly(..., dense=False))")
        starts = np.array([p[0] for p in self.pieces])
        k = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(self.pieces) - 1)
        out = np.empty((t.size, 6))
        for j in np.unique(k):
            out[k == j] = self.pieces[j][2](t[k == j]).T
        return out

    def thrust(self, t) -> np.ndarray:
        """The thrust acceleration (m/s^2) applied at times ``t`` (s) to the flown state."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        y = self.state(t)
        return np.array([self.dynamics.steer(yi[3:], self.accel(ti)) for ti, yi in zip(t, y, strict=True)])


def excess_of(result) -> dict:
    """A result's hyperbolic excess at each end (m/s, Cartesian; zeros for a rendezvous)."""
    vinf = getattr(result, "vinf", None) if result.transfer.excess_ends else None
    return vinf or {"departure": np.zeros(3), "arrival": np.zeros(3)}


def fly(result, rtol: float = 1e-12, atol_km: float = 1e-6, dense: bool = True) -> Flight:
    """The forward flight behind :func:`verify` (see there), with the integrator's dense output
    unless ``dense`` is False (then :attr:`Flight.pieces` hold no solutions)."""
    tr = result.transfer
    dyn = tr.dynamics
    jd0 = result.departure_jd
    vinf = excess_of(result)
    y0 = dyn.project(tr.departure.state_si(jd0) + np.concatenate([np.zeros(3), vinf["departure"]]))
    tof = float(result.tof)
    accel = PiecewiseThrust(result.thrust, thrust_pieces(result))

    # piece by piece: the thrust of a GPM result jumps at segment edges, and an adaptive
    # integrator stepping across a jump measures its own step placement (Earth-Mars, components
    # bound, naive start: 7.2 km restarted at the edges, 7-20 km in one pass depending on
    # rounding in the thrust)
    final, nfev = np.asarray(y0, dtype=float), 0
    atol = np.array([atol_km * 1e3] * 3 + [atol_km * 1e-3] * 3)
    events = [_terminal(f) for f in dyn.flight_limits()] or None
    impact_s = None
    pieces = []
    for a, b in zip(accel.edges[:-1], accel.edges[1:], strict=True):
        sol = _integrate(dyn, accel, tr.units.mu, (a, b), final, rtol=rtol, atol=atol, events=events,
                         dense_output=dense)
        final, nfev = sol.y[:, -1], nfev + int(sol.nfev)
        pieces.append((float(a), float(sol.t[-1]), sol.sol))
        if events is not None and any(e.size for e in sol.t_events):
            impact_s = float(sol.t[-1])
            break
    if hasattr(result, "target_si"):  # a result that defines its own end (the inverse polynomial)
        target = dyn.project(result.target_si())
    elif tr.free_theta_f:  # on the arrival orbit where the shape ends (its r, r_dot, theta_dot are the orbit's)
        target = dyn.project(np.asarray(result.state(tof)).ravel())
    else:
        target = dyn.project(tr.arrival.state_si(jd0 + tof / 86400.0)
                             + np.concatenate([np.zeros(3), vinf["arrival"]]))
    v = Verification(float(np.linalg.norm(final[:3] - target[:3]) / 1e3),
                     float(np.linalg.norm(final[3:] - target[3:])), final, target, nfev, impact_s)
    return Flight(v, tuple(pieces), accel, dyn)


def segment_errors(result, rtol: float = 1e-10) -> np.ndarray:
    """Per mesh segment of a :class:`shaping.solvers.refine.RefineResult`, the position error (km) of
    integrating the segment alone, from its collocated start state with the interpolated
    control, against its collocated end (the next segment's start; for the last, the target):
    where the mesh fails to resolve the trajectory (the error estimate of the adaptive mesh)."""
    from ..core.frames import cylindrical_to_cartesian

    problem = result.problem
    u = result.transfer.units
    T = float(result.T)
    edges = np.asarray(result.edges()) * u.TIME
    starts = []
    for X in result.X:
        pos, vel = cylindrical_to_cartesian(*X[0, :6])
        starts.append(np.array([*(p * u.L for p in pos), *(v * u.V for v in vel)], dtype=float))
    ends = starts[1:] + [result.transfer.arrival.state_si(result.departure_jd + T * u.TIME / 86400.0)
                         + np.concatenate([np.zeros(3), excess_of(result)["arrival"]])]

    accel = PiecewiseThrust(result.thrust, edges)

    errors = np.empty(problem.K)
    for k in range(problem.K):
        sol = _integrate(result.transfer.dynamics, accel, u.mu, (edges[k], edges[k + 1]), starts[k], rtol=rtol,
                         atol=np.array([1e-3] * 3 + [1e-9] * 3))
        errors[k] = np.linalg.norm(sol.y[:3, -1] - ends[k][:3]) / 1e3
    return errors


#: Relative difference between a result's propellant and the mass flow integrated along its
#: flight within which the two agree (the physics check of a power-limited thruster).
PROPELLANT_RTOL = 1e-3
#: Relative excess of a flown thrust over what the power law gives within which it counts as
#: within the law.
LAW_RTOL = 1e-3


def power_check(result, rtol: float = 1e-12, atol_km: float = 1e-6, points: int = 2001) -> dict:
    """One forward flight of a result with a power-limited thruster (``transfer.power``) with
    the mass a state: position, velocity and mass by DOP853 from the departure state (its
    excess included), restarted at the thrust's pieces, never reset.

    The flight applies the result's thrust acceleration ``a(t)`` and integrates the rocket
    equation along it, ``m' = -|a| m / c(R)``, with the exhaust velocity of the thruster at the
    power the array gives at the flown distance R from the Sun. The report: the flight's miss
    of the target (km, m/s), the propellant it burns against the result's own (GPM min-fuel,
    its collocated final mass; a shape has none), and the largest ratio of the thrust
    ``|a| m(t)`` to what the law gives at R, on ``points`` times per piece (within
    ``1 + LAW_RTOL`` the law holds)."""
    from scipy.integrate import solve_ivp

    tr = result.transfer
    power, dyn, mu = tr.power, tr.dynamics, tr.units.mu
    m0 = power.mass_kg
    vinf = excess_of(result)
    jd0 = result.departure_jd
    accel = PiecewiseThrust(result.thrust, thrust_pieces(result))

    def rhs(t, y):
        a = accel(t)
        R = float(np.linalg.norm(y[:3])) / AU
        rd, vd = dyn.rhs(y[:3], y[3:6], a, mu=mu)
        return np.concatenate([rd, vd, [-float(np.linalg.norm(a)) * y[6] / float(power.exhaust_velocity(R))]])

    y = np.concatenate([tr.departure.state_si(jd0) + np.concatenate([np.zeros(3), vinf["departure"]]), [m0]])
    atol = np.array([atol_km * 1e3] * 3 + [atol_km * 1e-3] * 3 + [1e-9])
    ratio, nfev = 0.0, 0
    for a, b in zip(accel.edges[:-1], accel.edges[1:], strict=True):
        sol = solve_ivp(rhs, (a, b), y, method="DOP853", rtol=rtol, atol=atol, dense_output=True)
        nfev += int(sol.nfev)
        t = np.linspace(a, b, max(3, points))
        ys = sol.sol(t)
        F = np.array([np.linalg.norm(accel(ti)) for ti in t]) * ys[6]
        avail = power.thrust(np.linalg.norm(ys[:3], axis=0) / AU)
        ratio = max(ratio, law_ratio(F, avail, 1e-12))
        y = sol.y[:, -1]
    target = tr.arrival.state_si(jd0 + float(result.tof) / 86400.0) + np.concatenate([np.zeros(3), vinf["arrival"]])
    out = {"position_error_km": float(np.linalg.norm(y[:3] - target[:3])) / 1e3,
           "velocity_error_m_s": float(np.linalg.norm(y[3:6] - target[3:])),
           "propellant_flown_kg": m0 - float(y[6]), "final_mass_flown_kg": float(y[6]),
           "thrust_law_ratio_max": ratio, "nfev": nfev}
    own = result.get("final_mass")
    if own is not None:
        out["propellant_kg"] = m0 - float(own)
        out["propellant_rel_error"] = abs((m0 - float(own)) - (m0 - float(y[6]))) / max(m0 - float(y[6]), 1e-300)
    return out
