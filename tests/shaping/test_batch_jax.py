"""The batch's interior-point iterations compiled whole by JAX (shaping.solvers.batch_jax) against
numpy's arrays (shaping.solvers.batch_nlp), the reference: the same method, so the same points,
iterations and statuses up to rounding."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

pytest.importorskip("jax")

from shaping import ShapingProblem, build_shape, load_scenario  # noqa: E402
from shaping.core.backend import NUMPY  # noqa: E402
from shaping.shapes.boundary import arrival_cylindrical  # noqa: E402
from shaping.shapes.shape import ShapedStates  # noqa: E402
from shaping.solvers import batch_jax  # noqa: E402
from shaping.solvers.batch_nlp import solve_batch  # noqa: E402
from shaping.solvers.nlp import SolverOptions  # noqa: E402

#: The sweep's settings (shaping.sweep.grid.point_options), as tests/shaping/test_batch_nlp.py.
OPTS = SolverOptions(n_app=300, max_iter=300, limit_check=False, graph="mx", fallback_starts=(), tof_starts=())


def test_the_jax_backend_evaluates_the_models_own_equations():
    """:func:`batch_jax.jax_ops` runs the same formulas as numpy: the two-body thrust at random
    shaped states, and the arrival state of a body on a linear-element orbit (the Kepler solve's
    fixed Newton steps against numpy's iteration to 1e-14), each to 1e-12."""
    import jax.numpy as jnp

    ops = batch_jax.jax_ops()  # first: it turns on JAX's double precision
    p = load_scenario("earth-mars").problem()
    rng = np.random.default_rng(3)
    u = 1.0 + 0.2 * rng.standard_normal((9, 50))
    coords = tuple(p.shape.coordinates)
    ref = p.dynamics.control(ShapedStates(coords, list(u)), 12.0, NUMPY)
    got = p.dynamics.control(ShapedStates(coords, [jnp.asarray(v) for v in u]), 12.0, ops)
    for a, b in zip(ref, got, strict=True):
        np.testing.assert_allclose(np.asarray(b), a, rtol=1e-12, atol=1e-12)
    P = p.parameters()
    for T in (5.0, 14.9, 30.0):
        ref = arrival_cylindrical("orbit", P[6:18], P[18], T, NUMPY)
        got = arrival_cylindrical("orbit", jnp.asarray(P[6:18]), P[18], jnp.asarray(T), ops)
        np.testing.assert_allclose([float(v) for v in got], [float(v) for v in ref], rtol=1e-12, atol=1e-12)


def test_the_compiled_solve_is_numpys_on_fans_table_1_point():
    """Earth-Mars with T free (the earth-mars scenario: Fan et al. 2020, Table 1, Bezier 12/12/8
    on 90 nodes, 1.5e-4 m/s^2), a batch of one from the papers' guess: the same 51 iterations as
    numpy's arrays and the same point, 5705.638 m/s at 873.84 d (this project's Table 1 row, as
    tests/shaping/test_batch_nlp.py), delta-V and T to 1e-9."""
    p = load_scenario("earth-mars").problem()
    ref = solve_batch([p])[0]
    got = solve_batch([p], backend="jax")[0]
    assert got.success and got.ipopt_status == "Solve_Succeeded", got.message
    assert got.nit == ref.nit
    assert got.delta_v == pytest.approx(5705.638, abs=0.01)
    assert got.delta_v == pytest.approx(ref.delta_v, rel=1e-9)
    assert got.tof == pytest.approx(ref.tof, rel=1e-9)
    assert got.max_accel_ratio_dense == pytest.approx(ref.max_accel_ratio_dense, rel=1e-9)


def test_fixed_times_a_bad_start_and_a_batch_solve_as_numpys_do():
    """Earth-Mars at fixed times of flight (the earth-mars-ffs scenario's transfer, Bezier 12/12/8
    on 40 nodes) with one start that is not a number: that problem is refused alone, its message
    naming it, and the others end as numpy's arrays end them, delta-V to 1e-7 where they succeed."""
    shape = build_shape("bezier", (12, 12, 8), 40)
    sc = load_scenario("earth-mars-ffs")
    probs = [ShapingProblem(replace(sc.transfer, tof_days=(tof, tof), n_rev=1), shape, OPTS)
             for tof in (700.0, 950.0, 1200.0)]
    bad = probs[0].x_paper.copy()
    bad[2] = math.nan
    starts = [None, bad, None]
    ref = solve_batch(probs, starts)
    got = solve_batch(probs, starts, backend="jax")
    assert not got[1].success and "problem 1" in got[1].message
    assert sum(r.success for r in ref) >= 1
    for r, g in zip(ref, got, strict=True):
        assert (g.success, g.ipopt_status) == (r.success, r.ipopt_status)
        if r.success:
            assert g.delta_v == pytest.approx(r.delta_v, rel=1e-7)


def test_an_unknown_backend_is_named():
    p = load_scenario("earth-mars").problem()
    with pytest.raises(ValueError, match="backend"):
        solve_batch([p], backend="torch")
