"""scipy's DOP853 with each step's stages evaluated by one compiled function.

A forward flight of a shaped thrust (:func:`shaping.solvers.verify.fly`) spends its time in
Python: scipy's Runge-Kutta driver calls the right-hand side once per stage (twelve per step,
three more for the dense output), and each call reads the fitted thrust and applies the
model's steering to one state. Its thrust depends on time only, so the thrusts of a whole step
are known before the step: :class:`CompiledDOP853` samples them at the step's stage times in
one array expression and hands them, with the state, to one CasADi function of the model's own
equations (:meth:`shaping.models.Dynamics.rhs` and ``steer`` on the CasADi backend) that
returns the step's stages, its new state and its error norm. CasADi's function buffer calls it
without Python's argument conversion.

The method is scipy's: its Butcher tableau, error estimator, dense output and step-size
controller (``SAFETY``, ``MIN_FACTOR``, ``MAX_FACTOR`` of ``scipy.integrate._ivp.rk``), so a
flight takes the steps scipy's DOP853 takes on the same right-hand side, to rounding (where the
error estimate itself is at rounding level, as in the first steps, the step factor follows the
rounding, and the step counts differ by a few per cent).
:func:`scipy.integrate.solve_ivp` drives it (``method=CompiledDOP853``, with the ``kernel``
and the ``thrust`` as options): events, dense output and the solution object are its own.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.integrate import DOP853
from scipy.integrate._ivp import rk as _rk

from ..core.backend import CASADI

_STAGES = DOP853.n_stages  # 12: stage 0 is the step's start, stage 12 the end state's derivative
_EXTRA = len(DOP853.C_EXTRA)  # 3 more for the dense output
_N = 6  # Cartesian position and velocity


def _combine(coefficients, columns):
    """``sum_j c_j columns[j]`` over the nonzero coefficients (a CasADi column of 6)."""
    import casadi as ca

    return sum((c * columns[j] for j, c in enumerate(coefficients) if c != 0.0), ca.SX.zeros(_N))


@lru_cache(maxsize=32)
def kernel(dynamics, mu: float) -> tuple:
    """The compiled step and dense-output functions of ``dynamics`` (SI, gravitational
    parameter ``mu``): ``(step, dense)``.

    ``step(y, f, h, a, atol, rtol) -> (y_new, K, error_norm)``: ``a`` the thrust at the stage
    times ``t + C[1:] h`` and ``t + h`` (3 x 12), ``K`` the 13 stages (6 x 13, the last one
    ``f(t + h, y_new)``), the error norm as scipy's ``DOP853._estimate_error_norm``.
    ``dense(K, y_old, y, f, h, a) -> F``: the interpolant's coefficients (6 x 7) from the
    three extra stages (thrust ``a``, 3 x 3)."""
    import casadi as ca

    def g(y, a):
        vel = [y[3], y[4], y[5]]
        acc = dynamics.steer(vel, [a[0], a[1], a[2]], CASADI)
        rd, vd = dynamics.rhs([y[0], y[1], y[2]], vel, acc, CASADI, mu=mu)
        return ca.vertcat(*rd, *vd)

    A, B, E3, E5 = DOP853.A, DOP853.B, DOP853.E3, DOP853.E5
    y, f, h = ca.SX.sym("y", _N), ca.SX.sym("f", _N), ca.SX.sym("h")
    a = ca.SX.sym("a", 3, _STAGES)
    atol, rtol = ca.SX.sym("atol", _N), ca.SX.sym("rtol")
    K = [f]
    for s in range(1, _STAGES):
        dy = _combine(A[s, :s], K) * h
        K.append(g(y + dy, a[:, s - 1]))
    y_new = y + h * _combine(B, K)
    K.append(g(y_new, a[:, _STAGES - 1]))
    scale = atol + ca.fmax(ca.fabs(y), ca.fabs(y_new)) * rtol
    err5 = _combine(E5, K) / scale
    err3 = _combine(E3, K) / scale
    e5, e3 = ca.sumsqr(err5), ca.sumsqr(err3)
    norm = ca.if_else(e5 + e3 == 0.0, 0.0, ca.fabs(h) * e5 / ca.sqrt((e5 + 0.01 * e3) * _N))
    step = ca.Function("dop853_step", [y, f, h, a, atol, rtol], [y_new, ca.horzcat(*K), norm])

    Ks = ca.SX.sym("K", _N, _STAGES + 1)
    y_old, y1, f1 = ca.SX.sym("y_old", _N), ca.SX.sym("y1", _N), ca.SX.sym("f1", _N)
    ax = ca.SX.sym("a", 3, _EXTRA)
    cols = [Ks[:, j] for j in range(_STAGES + 1)]
    for i, row in enumerate(DOP853.A_EXTRA):
        s = _STAGES + 1 + i
        dy = _combine(row[:s], cols) * h
        cols.append(g(y_old + dy, ax[:, i]))
    dy_ = y1 - y_old
    F = [dy_, h * cols[0] - dy_, 2.0 * dy_ - h * (f1 + cols[0])]
    for d in DOP853.D:
        F.append(h * _combine(d, cols))
    dense = ca.Function("dop853_dense", [Ks, y_old, y1, f1, h, ax], [ca.horzcat(*F)])
    return step, dense


class _Buffer:
    """A CasADi function bound to numpy arrays through its buffer: ``call()`` evaluates it on
    the arrays' current contents (column-major: a C-ordered (m, n) array is an n x m matrix)."""

    def __init__(self, function, args, results) -> None:
        self.args, self.results = args, results
        self._buffer, self.call = function.buffer()
        for i, arr in enumerate(args):
            self._buffer.set_arg(i, memoryview(arr))
        for i, arr in enumerate(results):
            self._buffer.set_res(i, memoryview(arr))


class CompiledDOP853(DOP853):
    """scipy's :class:`~scipy.integrate.DOP853` whose stages come from ``kernel`` (the pair
    :func:`kernel` returns) with the thrust ``thrust`` (a callable of an array of times giving
    rows of 3 components; :meth:`shaping.solvers.verify.PiecewiseThrust.many`). ``fun`` stays
    the whole right-hand side, for the first step's selection. Real states of 6 components."""

    def __init__(self, fun, t0, y0, t_bound, *, kernel, thrust, **options) -> None:
        super().__init__(fun, t0, y0, t_bound, **options)
        step, dense = kernel
        self._thrust = thrust
        self._y = np.empty(_N)
        self._f = np.empty(_N)
        self._h = np.empty(1)
        self._a = np.empty((_STAGES, 3))
        self._atol = np.broadcast_to(np.asarray(self.atol, dtype=float), (_N,)).copy()
        self._rtol = np.array([float(self.rtol)])
        self._y_new = np.empty(_N)
        self._norm = np.empty(1)
        self._step = _Buffer(step, (self._y, self._f, self._h, self._a, self._atol, self._rtol),
                             (self._y_new, self.K, self._norm))
        self._y_old = np.empty(_N)
        self._y1 = np.empty(_N)
        self._f1 = np.empty(_N)
        self._hd = np.empty(1)
        self._ax = np.empty((_EXTRA, 3))
        self._F = np.empty((_rk.dop853_coefficients.INTERPOLATOR_POWER, _N))
        self._dense = _Buffer(dense, (self.K, self._y_old, self._y1, self._f1, self._hd, self._ax), (self._F,))
        self._c = DOP853.C[1:_STAGES]
        self._times = np.empty(_STAGES)

    def _step_impl(self):
        t, y = self.t, self.y
        min_step = 10.0 * abs(np.nextafter(t, self.direction * np.inf) - t)
        h_abs = min(max(self.h_abs, min_step), self.max_step)
        self._y[:] = y
        self._f[:] = self.f
        rejected = False
        while True:
            if h_abs < min_step:
                return False, self.TOO_SMALL_STEP
            t_new = t + h_abs * self.direction
            if self.direction * (t_new - self.t_bound) > 0:
                t_new = self.t_bound
            h = t_new - t
            h_abs = abs(h)
            self._h[0] = h
            self._times[:-1] = t + self._c * h
            self._times[-1] = t + h
            self._a[:] = self._thrust(self._times)
            self._step.call()
            self.nfev += _STAGES
            err = float(self._norm[0])
            if err < 1.0:
                factor = _rk.MAX_FACTOR if err == 0.0 else min(_rk.MAX_FACTOR, _rk.SAFETY * err ** self.error_exponent)
                if rejected:
                    factor = min(1.0, factor)
                h_abs *= factor
                break
            h_abs *= max(_rk.MIN_FACTOR, _rk.SAFETY * err ** self.error_exponent)
            rejected = True
        self.h_previous = h
        self.y_old = y
        self.t = t_new
        self.y = self._y_new.copy()
        self.h_abs = h_abs
        self.f = self.K[-1].copy()
        return True, None

    def _dense_output_impl(self):
        h = self.h_previous
        self._y_old[:] = self.y_old
        self._y1[:] = self.y
        self._f1[:] = self.f
        self._hd[0] = h
        self._ax[:] = self._thrust(self.t_old + DOP853.C_EXTRA * h)
        self._dense.call()
        self.nfev += _EXTRA
        return _rk.Dop853DenseOutput(self.t_old, self.t, self.y_old, self._F.copy())
