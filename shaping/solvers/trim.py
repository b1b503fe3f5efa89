"""The flown correction of a least-squares shape: a small trim of its thrust magnitude that
makes its forward flight meet the target.

A model whose shapes meet the equations of motion only in least squares (the tangential-thrust
model of Taheri 2014, chapter 2: eq. (2.10) at the points) flies another path than its shape:
the thrust T_a(t) applied along the flown velocity accumulates the residuals into an arrival
miss (Earth-Mars, 7/9 terms at 60 points: 9.9 km; LEO-GEO, 6/8 at 80: 0.75 km). The trim adds
to T_a a Chebyshev series in time with as many coefficients as the arrival has conditions
(planar: x, y, vx, vy), weighted by the thrust's headroom under the limit,
``delta(t) = (a_max - |T_a(t)|) sum_j c_j T_j(2 t / T - 1)`` (so it leaves alone the arcs
that fly at the limit; without a limit the weight is the shape's peak |T_a|), and solves
``flight(c) = target`` by Newton's method on the forward flight itself (DOP853 as
:func:`shaping.solvers.verify.fly`; the Jacobian by finite differences once, at ``c = 0``, then reused).
The trimmed thrust must stay within the limit on a dense grid and move the shape's thrust by at
most ``TRIM_MAX_SHIFT`` of the limit; a trim that would need more, or whose iteration does not
close the miss, is not applied and the result says so.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.polynomial import chebyshev

#: Newton steps on the flight (the Jacobian from the untrimmed shape).
TRIM_STEPS = 6
#: Finite-difference step of the Jacobian (of the headroom).
FD_STEP = 1e-6
#: The trim stops when the flight misses by less than this (km).
TRIM_TOL_KM = 1e-4
#: Samples of the dense limit check of the trimmed thrust.
CHECK_POINTS = 4001
#: Largest change of the thrust a trim may make, as a fraction of the limit (without a limit, of
#: the shape's peak): a correction, not another trajectory; a shape that needs more does not fly.
TRIM_MAX_SHIFT = 0.05


class Trimmed:
    """A result whose thrust magnitude carries the trim ``coefficients`` (one per Chebyshev
    term, of the headroom): ``thrust(t)`` is the result's plus ``delta(t)`` along the shaped
    velocity; every other attribute is the result's. ``memo``: :func:`trimmed_thrust`'s
    samples of the shape, shared by the trims of one result."""

    def __init__(self, result, coefficients, memo: dict | None = None) -> None:
        self._result = result
        self.coefficients = np.asarray(coefficients, dtype=float)
        self._memo = memo

    def __getattr__(self, name):
        return getattr(self._result, name)

    def thrust(self, t) -> np.ndarray:
        return trimmed_thrust(self._result, self.coefficients, t, self._memo)


def _shape_samples(result, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The shape's thrust, its velocity's direction and the trim's weight at times ``t``."""
    base = np.asarray(result.shape_thrust(t), dtype=float)
    v = np.asarray(result.state(t), dtype=float)[:, 3:]
    return base, v / np.linalg.norm(v, axis=1)[:, None], headroom(result, base)


def trimmed_thrust(result, coefficients, t, memo: dict | None = None) -> np.ndarray:
    """The result's Cartesian thrust (m/s^2) with the trim ``coefficients`` added to its
    magnitude along the shaped velocity (the direction a tangential thrust takes). ``memo``: a
    dict that keeps the shape's samples by their times, for the flights of one result's trims
    (every flight fits its thrust at the same Chebyshev points: the same numbers, computed once)."""
    t = np.atleast_1d(np.asarray(t, dtype=float))
    if memo is None:
        base, vhat, room = _shape_samples(result, t)
    else:
        key = t.tobytes()
        if key not in memo:
            memo[key] = _shape_samples(result, t)
        base, vhat, room = memo[key]
    series = chebyshev.chebval(2.0 * t / float(result.tof) - 1.0, np.asarray(coefficients, dtype=float))
    return base + (room * series)[:, None] * vhat


def headroom(result, base) -> np.ndarray:
    """The weight of the trim where the shape's thrust is ``base`` (rows, m/s^2): the room under
    the limit, or (no limit) the shape's peak |a|."""
    a_max = result.transfer.max_accel
    if a_max is None:
        return np.full(len(base), float(result.peak_accel))
    return np.maximum(a_max - np.linalg.norm(base, axis=1), 0.0)


def _miss(result, coefficients, index, memo: dict | None = None) -> tuple[np.ndarray, object]:
    from .verify import fly

    v = fly(Trimmed(result, coefficients, memo), dense=False).verification
    return (v.final_state - v.target_state)[index], v


def trim(result, untrimmed=None) -> dict:
    """Solve the trim of ``result`` (a least-squares model's shape, planar): returns
    ``{"coefficients", "verification", "peak_ratio", "applied", "reason", "flights"}``, the
    coefficients zero when the trim is not applied (``reason`` says why). ``untrimmed``: the
    result's own verification when the caller has flown it (the flight with no trim is that
    one: the zero trim adds exactly nothing to the thrust)."""
    tr = result.transfer
    units = tr.units
    index = np.array([0, 1, 3, 4])  # the planar arrival: x, y, vx, vy
    scale = np.array([units.L, units.L, units.V, units.V])
    m = index.size
    zero = np.zeros(m)
    memo: dict = {}  # the shape's samples at the flights' fitting points, shared by every flight here
    if untrimmed is None:
        f0, v0 = _miss(result, zero, index, memo)
    else:
        f0, v0 = (untrimmed.final_state - untrimmed.target_state)[index], untrimmed
    flights = 1
    out = {"coefficients": zero, "verification": v0, "peak_ratio": None, "applied": False, "flights": flights,
           "miss_before_km": v0.position_error_km}
    if v0.impact_s is not None:
        out["reason"] = "the untrimmed flight stops early (it enters a body or its velocity vanishes)"
        return out
    if v0.position_error_km <= TRIM_TOL_KM:
        out["reason"] = "the flight meets the target untrimmed"
        return out
    J = np.empty((m, m))
    h = FD_STEP
    for j in range(m):
        c = zero.copy()
        c[j] = h
        fj, _ = _miss(result, c, index, memo)
        J[:, j] = (fj - f0) / h / scale
    flights += m
    c, f, v = zero.copy(), f0, v0
    for _ in range(TRIM_STEPS):
        try:
            c = c - np.linalg.solve(J, f / scale)
        except np.linalg.LinAlgError:
            break
        f, v = _miss(result, c, index, memo)
        flights += 1
        if v.impact_s is not None or not np.all(np.isfinite(f)):
            break
        if v.position_error_km <= TRIM_TOL_KM:
            break
    out["flights"] = flights
    if v.impact_s is not None or not math.isfinite(v.position_error_km) or v.position_error_km >= v0.position_error_km:
        out["reason"] = f"the trim does not close the miss ({v0.position_error_km:.4g} km untrimmed)"
        return out
    from scipy.integrate import simpson

    from .status import LIMIT_TOL

    t = np.linspace(0.0, float(result.tof), CHECK_POINTS)
    trimmed = np.linalg.norm(trimmed_thrust(result, c, t), axis=1)
    peak = float(np.max(trimmed))
    out["peak_ratio"] = peak / tr.max_accel if tr.max_accel is not None else None
    scale = float(tr.max_accel) if tr.max_accel is not None else float(result.peak_accel)
    shift = float(np.max(np.abs(trimmed - np.linalg.norm(result.shape_thrust(t), axis=1)))) / scale
    out["shift"] = shift
    if tr.max_accel is not None and peak > tr.max_accel * (1.0 + LIMIT_TOL):
        out["reason"] = (f"the trim that meets the target needs {peak / tr.max_accel:.4g} x a_max "
                         f"({v0.position_error_km:.4g} km untrimmed)")
        return out
    if shift > TRIM_MAX_SHIFT:
        out["reason"] = (f"the trim that meets the target moves the thrust by {shift:.3g} of "
                         f"{'the limit' if tr.max_accel is not None else 'its peak'} (more than {TRIM_MAX_SHIFT:g}; "
                         f"{v0.position_error_km:.4g} km untrimmed)")
        return out
    out.update(coefficients=c, verification=v, applied=True, reason="",
               delta_v_flown=float(simpson(trimmed, x=t)))
    return out
