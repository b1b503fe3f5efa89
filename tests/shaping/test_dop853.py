"""The compiled DOP853 (shaping.solvers.dop853): scipy's method, each step's stages in one
CasADi call, against scipy's own DOP853 on the same right-hand side."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from shaping.core.backend import CASADI
from shaping.core.constants import AU, MU_SUN
from shaping.models import TANGENTIAL_PLANAR, TWO_BODY
from shaping.models.cr3bp import CR3BP_EARTH, CR3BP_EARTH_FREE, EARTH_MOON
from shaping.solvers import verify
from shaping.solvers.dop853 import CompiledDOP853, kernel


def _thrust(t):
    """A smooth Cartesian thrust (m/s^2) over a year: near the velocity of the circular orbit at
    1 AU (so a tangential steering never turns it round), with parts across it."""
    t = np.atleast_1d(np.asarray(t, dtype=float))
    w = 2.0 * math.pi * t / 3.15e7
    return 3e-5 * np.column_stack([-np.sin(w) + 0.3 * np.cos(2.1 * w), np.cos(w) + 0.2, 0.1 * np.cos(0.7 * w)])


def _both(dynamics, mu, y0, span, edges, **options):
    accel = verify.PiecewiseThrust(_thrust, edges)
    ref = solve_ivp(verify._rhs(dynamics, accel, mu), span, y0, method="DOP853", **options)
    new = solve_ivp(verify._rhs(dynamics, accel, mu), span, y0, method=CompiledDOP853,
                    kernel=kernel(dynamics, float(mu)), thrust=accel.many, **options)
    return ref, new


@pytest.mark.parametrize("dynamics", [TWO_BODY, TANGENTIAL_PLANAR], ids=["free", "tangential"])
def test_a_flight_agrees_with_scipys_dop853(dynamics):
    """A year of thrust from 1 AU: as many steps as scipy's DOP853 on the same right-hand side
    (within 3 %: where the error estimate is at rounding level, as in the first steps, the
    step factor follows the rounding), the same arrival to 1e-10 relative, and a dense output
    that agrees to a metre between the steps."""
    r = AU
    v = math.sqrt(MU_SUN / r)
    y0 = np.array([r, 0.0, 0.0, 0.0, v, 0.0])
    opts = {"rtol": 1e-12, "atol": np.array([1e-3] * 3 + [1e-9] * 3), "dense_output": True}
    ref, new = _both(dynamics, MU_SUN, y0, (0.0, 3.15e7), [0.0, 3.15e7], **opts)
    assert ref.status == new.status == 0
    assert abs(new.nfev - ref.nfev) <= 0.03 * ref.nfev
    assert np.allclose(new.y[:, -1], ref.y[:, -1], rtol=1e-10, atol=1e-3)
    t = np.linspace(0.0, 3.15e7, 777)
    assert np.max(np.abs(new.sol(t)[:3] - ref.sol(t)[:3])) < 1.0  # m


def test_the_stages_apply_the_models_steering():
    """The kernel's equations are the model's: ``steer`` on CasADi gives the numeric steering
    (tangential: the thrust's magnitude along or against the velocity; free: the thrust) and the
    stage derivative is ``rhs`` of it, for the CR3BP's both steerings."""
    rng = np.random.default_rng(3)
    for model in (CR3BP_EARTH, CR3BP_EARTH_FREE, TANGENTIAL_PLANAR, TWO_BODY):
        for _ in range(20):
            vel, acc = rng.normal(size=3), rng.normal(size=3)
            num = np.asarray(model.steer(vel, acc), dtype=float)
            sym = np.array([float(x) for x in model.steer(list(vel), list(acc), CASADI)])
            assert np.allclose(sym, num, rtol=1e-14, atol=1e-15)


def test_an_impact_stops_where_scipys_does():
    """The terminal events are solve_ivp's own: a CR3BP flight that falls into the Earth stops
    at the same time as with scipy's DOP853 (its dense output locates the crossing)."""
    u = EARTH_MOON
    model = CR3BP_EARTH_FREE
    y0 = np.array([20000e3, 0.0, 0.0, 0.0, 500.0, 0.0])  # far too slow for an orbit: it falls in
    events = [verify._terminal(f) for f in model.flight_limits()]
    ref, new = _both(model, u.mu, y0, (0.0, 2e5), [0.0, 2e5], rtol=1e-12, atol=1e-6, events=events)
    assert ref.status == new.status == 1
    assert new.t[-1] == pytest.approx(ref.t[-1], rel=1e-9)


def test_the_thrust_at_many_times_is_the_interpolants():
    """``PiecewiseThrust.many`` (the stage times of a step) gives ``__call__``'s values, on
    nodes, on knots and across pieces."""
    accel = verify.PiecewiseThrust(_thrust, [0.0, 1e7, 3.15e7])
    a, b = accel.knots[0], accel.knots[1]
    nodes = a + (accel.pieces[0][0] + 1.0) * (b - a) / 2.0
    t = np.concatenate([np.linspace(0.0, 3.15e7, 50), nodes[:5], accel.knots])
    t = np.clip(t, 0.0, 3.15e7)
    expect = np.array([accel(x) for x in t])
    assert np.allclose(accel.many(t), expect, rtol=1e-13, atol=1e-20)
    inside = np.linspace(2e6, 3e6, 12)
    assert np.allclose(accel.many(inside), [accel(x) for x in inside], rtol=1e-13, atol=1e-20)
