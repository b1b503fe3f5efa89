"""The phasing screen for low limits: the spirals' CR3BP flights paired by the linearised
minimum-energy steering of the coasting arc between them (``arc_need``), candidates ruled out
phase by phase before their full solve, and the Jacobi-constant test that sends a case to it
(``jacobi_time``)."""

from __future__ import annotations

import math

import numpy as np

from ...core.constants import DAY
from ...models.cr3bp import (
    CR3BP_EARTH,
    CR3BP_EARTH_FREE,
    EARTH_MOON,
    circular_orbit_state,
)
from ...solvers.status import Status
from .case import TWO_PI, EarthMoonCase, Outer, phase_keys, wrap_angle
from .phases import phase_problem, solve_phase, solved_phase
from .settings import SETTINGS
from .spirals import Legs, capture_flight, escape_thrust, flown_spiral, legs, polar_to_cartesian


def _near_miss(case: EarthMoonCase, outer: Outer, res, lg: Legs, options=None):
    """The free arc ``res`` solved again from its own point at ``SETTINGS.arc_limit`` x the limit when
    IPOPT left it infeasible within ``SETTINGS.arc_near`` x the limit; ``res`` itself otherwise, or when
    that solve does not fly either."""
    ratio = res.get("max_accel_ratio")
    if (res.success or res.status != Status.INFEASIBLE or ratio is None or not 1.0 < ratio <= SETTINGS.arc_near
            or res.get("x") is None):
        return res
    tight, _ = phase_problem(case, outer, "intermediate", case.intermediate, lg, options,
                             case.max_accel * SETTINGS.arc_limit)
    again = solved_phase(case, tight, res.x)
    if not again.success:
        return res
    again["shape"], again["rung"], again["shapes_tried"] = case.intermediate, 0, 1
    again["message"] += f" (solved again at {again['limit_factor']:.4f} x the limit after ending at {ratio:.4f} x)"
    return again


def ruled_out(case: EarthMoonCase, outer: Outer, options, cache: dict) -> tuple[str | None, Legs | None]:
    """The first phase of ``outer`` that does not fly, solved one at a time, cheapest first
    (the intermediate arc: its legs and its NLP, some 30-60 s on case 4, and again from a near
    miss, :func:`_near_miss`; then the capture and the escape, minutes each; the screen's
    regime: spirals' windows first), each kept in ``cache`` for the point's full solve; None
    when all three fly. Also the point's :func:`legs` when they were computed (None when every
    phase came from the cache), so that its full solve does not fly them again."""
    keys, lg = phase_keys(outer, case), None
    for name in SETTINGS.rule_out_order:
        if keys[name] not in cache:
            lg = lg or legs(case, outer)
            res = solve_phase(case, outer, name, lg, options, windows_first=True)
            cache[keys[name]] = _near_miss(case, outer, res, lg, options) if name == "intermediate" else res
        if not cache[keys[name]].success:
            return name, lg
    return None, lg


def coast_stm(model, state, times):
    """A coasting arc of ``model`` (planar, canonical rotating Cartesian ``x, y, vx, vy`` about
    its primary) from ``state`` with its state-transition matrix, at ``times`` (canonical,
    increasing from 0): ``(X, Phi)`` of shapes ``(n, 4)`` and ``(n, 4, 4)``, or None where the
    flight fails (it meets a primary)."""
    from scipy.integrate import solve_ivp

    u = model.units
    A = np.zeros((4, 4))
    A[0, 2] = A[1, 3] = 1.0
    A[2, 3], A[3, 2] = 2.0, -2.0  # Coriolis (the model's clockwise rotating frame)

    def rhs(t, z):
        _, acc = model.rhs((z[0] * u.L, z[1] * u.L, 0.0), (z[2] * u.V, z[3] * u.V, 0.0), (0.0, 0.0, 0.0))
        A[2:, :2] = model.gravity_jacobian(z[0], z[1])
        return np.concatenate([[z[2], z[3], acc[0] / u.A, acc[1] / u.A], (A @ z[4:].reshape(4, 4)).ravel()])

    sol = solve_ivp(rhs, (0.0, float(times[-1])), np.concatenate([np.asarray(state, float), np.eye(4).ravel()]),
                    t_eval=times, method="DOP853", rtol=1e-9, atol=1e-11)
    if sol.status != 0 or sol.y.shape[1] != len(times):
        return None
    return sol.y[:4].T, sol.y[4:].T.reshape(-1, 4, 4)


def arc_need(start, targets, times, limit: float, model=CR3BP_EARTH_FREE) -> np.ndarray:
    """The thrust an intermediate arc needs, linearised: for each of ``times`` (canonical) and
    each row of ``targets`` (planar canonical states ``x, y, vx, vy``, Earth-centred), the
    peak of the minimum-energy steering that takes the coasting arc from ``start`` there, over
    ``limit`` (canonical acceleration). Shape ``(len(times), len(targets))``; inf where the
    coast fails.

    The steering ``u(t) = B^T Phi(T, t)^T W^-1 d`` with ``d`` the target less the coast's state
    at ``T`` and ``W`` the controllability Gramian (trapezoidal rule on ``SETTINGS.need_samples``
    samples per time unit). It ranks the outer points by how nearly the escape's end and the
    capture's start lie on one natural arc (:func:`screen`); it is a linearisation, not a
    bound: at the top of case 4's ranking the full solve's arcs needed 0.6-1.0 of it (2.23 ->
    1.33, 2.89 -> 2.18, 7.6 -> 7.8; docs/conventions.md, "Earth-Moon CR3BP"), and where the
    thrust bends the arc far from its coast (case 1) it is far off."""
    times = np.asarray(times, float)
    targets = np.atleast_2d(np.asarray(targets, float))
    grid = np.union1d(np.linspace(0.0, times.max(), max(2, int(SETTINGS.need_samples * times.max()) + 1)), times)
    out = np.full((times.size, targets.shape[0]), np.inf)
    flight = coast_stm(model, start, grid)
    if flight is None:
        return out
    X, Phi = flight
    inv = np.linalg.inv(Phi)
    for i, T in enumerate(times):
        k = int(np.searchsorted(grid, T))
        M = np.einsum("ij,kjl->kil", Phi[k], inv[:k + 1])[:, :, 2:]  # Phi(T, t) B at the samples
        h = np.diff(grid[:k + 1])
        w = np.zeros(k + 1)
        w[:-1] += h / 2
        w[1:] += h / 2
        W = np.einsum("k,kij,klj->il", w, M, M)
        lam = np.linalg.solve(W, (targets - X[k]).T)
        u = np.einsum("kij,in->knj", M, lam)
        out[i] = np.max(np.hypot(u[..., 0], u[..., 1]), axis=0) / limit
    return out


def _planar(polar, i: int, shift: float = 0.0) -> np.ndarray:
    """Sample ``i`` of a flight's polar samples (SI) as a planar canonical state ``x, y, vx, vy``
    (``shift``: added to x, the Moon-centred state moved to the Earth-centred frame)."""
    _, r, rd, _, th, thd, _ = polar
    x = polar_to_cartesian(r[i], th[i], rd[i], thd[i], EARTH_MOON)[[0, 1, 3, 4]]
    x[0] += shift
    return x


def screen(case: EarthMoonCase, angles: int = SETTINGS.screen_angles, fractions=SETTINGS.screen_fractions, tm_days=None,
           need: float = SETTINGS.screen_need) -> list[tuple[float, Outer]]:
    """Outer points whose escape end and capture start lie nearly on one natural arc: the
    escape flown in the CR3BP from ``angles`` start angles and the capture backwards from
    ``angles`` final angles (each once, to its longest fraction: the thrust does not depend on
    the phase's time), their states at ``fractions`` of the escape times paired, and each pair
    and intermediate time (``SETTINGS.grid_tm_days`` within ``case.tm_days``, or ``tm_days``) ranked by
    :func:`arc_need`. Returns ``(need, Outer)`` with a need of at most ``need``, smallest first;
    theta_f,e is the flight's own end angle (the inner level's secant finds its start again).

    At a low limit the spirals must end near escape (the arc cannot make up their energy,
    :func:`jacobi_time`) and the outer level's question becomes one of phasing: the
    dissertation's case 4 spends 0.998 and 1.06 of its escape times in the spirals, and the
    30-deg grid with theta_f,c fixed found no arc within 23 x the limit there."""
    if isinstance(angles, bool) or not isinstance(angles, int) or angles < 1:
        raise ValueError(f"angles: expected a number of angles >= 1, got {angles!r}")
    fr = sorted({float(f) for f in fractions})
    if not fr or not all(0.0 < f <= 1.0 for f in fr):
        raise ValueError(f"fractions: expected fractions of the escape times in (0, 1], got {fractions!r}")
    lo_m, hi_m = case.tm_days
    days = [t for t in (tm_days or SETTINGS.grid_tm_days) if lo_m <= t <= hi_m] or [lo_m]
    te, tc = case.escape_times()
    acc = case.margin * case.max_accel
    n = max(2000, int(SETTINGS.samples_per_rev * sum(case.n_rev_max())))
    _, magnitude = escape_thrust(case.r_initial, acc)
    escapes = []  # (fraction, start angle, end angle, state)
    for k in range(angles):
        th0 = TWO_PI * k / angles
        try:
            _, polar = flown_spiral(CR3BP_EARTH, circular_orbit_state(case.r_initial, th0, "earth"),
                                     (0.0, fr[-1] * te), magnitude, 1.0, n, times=[f * te for f in fr])
        except ValueError:  # the flight meets the Moon (or its velocity vanishes): no candidates from it
            continue
        escapes += [(f, th0, float(polar[4][i]), _planar(polar, i)) for i, f in enumerate(fr) if i < len(polar[0])]
    captures = []  # (fraction, theta_fc, state)
    for k in range(angles):
        thc = TWO_PI * k / angles
        try:
            _, _, polar = capture_flight(case.r_final, acc, fr[-1] * tc, thc, bool(case.prograde), n)
        except ValueError:
            continue
        # the capture at fraction f starts (1 - f / f_max) of the longest one's time into its flight
        idx = [int(round((1.0 - f / fr[-1]) * (len(polar[0]) - 1))) for f in fr]
        captures += [(f, thc, _planar(polar, i, shift=1.0)) for f, i in zip(fr, idx, strict=True)]
    if not escapes or not captures:
        return []
    targets = np.array([c[2] for c in captures])
    limit = case.max_accel / EARTH_MOON.A
    times = np.array(days) * DAY / EARTH_MOON.TIME
    found = []
    for f_e, _, th_end, x_e in escapes:
        needs = arc_need(x_e, targets, times, limit)
        for i, j in zip(*np.nonzero(needs <= need), strict=True):
            f_c, thc, _ = captures[j]
            found.append((float(needs[i, j]), Outer(f_e * te, f_c * tc, wrap_angle(th_end), days[i] * DAY, thc)))
    found.sort(key=lambda c: (c[0], c[1].T_e + c[1].T_c + c[1].T_m))
    return found


def jacobi_time(case: EarthMoonCase, fraction: float, theta_fe: float = math.pi) -> float:
    """The intermediate arc's time (s) that the change of the Jacobi constant between the
    escape's end and the capture's start takes at the limit, the spirals at ``fraction`` of
    their escape times: ``|C_c - C_e| / (2 a_max v)`` with ``v`` the mean of the two states'
    rotating-frame speeds (the thrust changes C at ``-2 v . a``). An estimate of the
    shortest arc, not a bound; the outer level's test of whether the grid's spirals end near
    enough to escape (:func:`solve`)."""
    from ...models.cr3bp import jacobi

    te, tc = case.escape_times()
    lg = legs(case, Outer(fraction * te, fraction * tc, theta_fe))
    (xe, xm) = lg.intermediate
    c_e, c_c = jacobi(xe, "earth"), jacobi(xm, "earth")
    v = 0.5 * (math.hypot(xe[3], xe[4]) + math.hypot(xm[3], xm[4]))
    return abs(float(c_c - c_e)) / (2.0 * case.max_accel / EARTH_MOON.A * v) * EARTH_MOON.TIME
