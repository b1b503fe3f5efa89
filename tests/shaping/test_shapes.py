"""Shape families and the reduced shape model, parametrized over every family."""

from __future__ import annotations

import math

import numpy as np
import pytest

from shaping.core.nodes import lgl_nodes
from shaping.shapes.bezier import Bezier
from shaping.shapes.families import make_family
from shaping.shapes.fourier import Fourier
from shaping.shapes.shape import ShapeModel

FAMILIES = [Bezier(n) for n in (3, 4, 8, 12, 18)] + [Fourier(n) for n in (2, 3, 6, 9)]
rng = np.random.default_rng(11)


@pytest.mark.parametrize("fam", FAMILIES, ids=repr)
@pytest.mark.parametrize("deriv", [1, 2])
def test_basis_derivatives_match_finite_differences(fam, deriv):
    tau = np.linspace(0.02, 0.98, 37)
    h = 1e-5
    lower = fam.basis(tau, deriv - 1)
    fd = (fam.basis(tau + h, deriv - 1) - fam.basis(tau - h, deriv - 1)) / (2 * h)
    scale = max(1.0, np.max(np.abs(lower)))
    np.testing.assert_allclose(fam.basis(tau, deriv), fd, atol=1e-5 * scale * (10 if deriv == 2 else 1))


@pytest.mark.parametrize("fam", FAMILIES, ids=repr)
def test_boundary_conditions_met_for_random_free_coefficients(fam):
    for _ in range(20):
        b = rng.normal(size=4) * [1.0, 1.0, 3.0, 3.0]
        X = rng.normal(size=fam.n_free) * 5.0
        G0, H0 = fam.reduced([0.0, 1.0], 0)
        G1, H1 = fam.reduced([0.0, 1.0], 1)
        np.testing.assert_allclose(G0 @ b + H0 @ X, b[:2], atol=1e-10)
        np.testing.assert_allclose(G1 @ b + H1 @ X, b[2:], atol=1e-10)
        c = fam.coefficients(b, X)
        np.testing.assert_allclose(fam.basis([0.0, 1.0]) @ c, b[:2], atol=1e-10)


@pytest.mark.parametrize("n", [3, 5, 12])
def test_bezier_fixed_points_are_eq_11(n):
    # Fan et al. 2020, eq. (11) with the time of flight in it: P1 = q_i + q'_i / n, where
    # q' = T q_dot is the scaled-time derivative (the paper's eq. (11) omits T, eq. (19) has it).
    qi, qf, dqi, dqf = 1.0, 1.5, 0.3, -0.2
    c = Bezier(n).coefficients([qi, qf, dqi, dqf], np.zeros(n - 3))
    assert c[0] == pytest.approx(qi)
    assert c[1] == pytest.approx(qi + dqi / n)
    assert c[-2] == pytest.approx(qf - dqf / n)
    assert c[-1] == pytest.approx(qf)


def test_fourier_reduction_reproduces_eq_4_12():
    # Taheri 2014, eq. (4.12): F_r and the coefficients of a_0, a_n, b_n of the reduced series.
    n_r = 6
    fam = Fourier(n_r)
    tau = np.linspace(0.0, 1.0, 23)
    pi = math.pi
    ri, rf, dri, drf = 1.0, 1.52, 0.4, -0.1
    G, H = fam.reduced(tau, 0)
    F = (0.5 * (ri - rf) * np.cos(pi * tau) + (dri - drf) / (2 * pi) * np.sin(pi * tau)
         + 0.5 * (ri + rf) * np.cos(2 * pi * tau) + (dri + drf) / (4 * pi) * np.sin(2 * pi * tau))
    np.testing.assert_allclose(G @ [ri, rf, dri, drf], F, atol=1e-13)
    cols = [0.5 * (1 - np.cos(2 * pi * tau))]
    for k in range(3, n_r + 1):
        if k % 2:
            cols += [np.cos(k * pi * tau) - np.cos(pi * tau), np.sin(k * pi * tau) - k * np.sin(pi * tau)]
        else:
            cols += [np.cos(k * pi * tau) - np.cos(2 * pi * tau), np.sin(k * pi * tau) - k / 2 * np.sin(2 * pi * tau)]
    np.testing.assert_allclose(H, np.column_stack(cols), atol=1e-13)
    assert fam.n_free == 2 * n_r - 3


def test_cubic_bezier_is_the_hermite_cubic():
    # Order 3 is the analytic case (Fan et al. 2020): no free coefficient, the curve is the
    # cubic of eq. (18)-(19), identical to Taheri's cubic polynomial of eq. (C.15)-(C.16).
    fam = Bezier(3)
    assert fam.n_free == 0
    qi, qf, dqi, dqf = 2.0, 3.0, 0.5, -1.0
    tau = np.linspace(0, 1, 11)
    G, _ = fam.reduced(tau, 0)
    a, b, c, d = dqf + dqi + 2 * (qi - qf), 3 * (qf - qi) - 2 * dqi - dqf, dqi, qi
    np.testing.assert_allclose(G @ [qi, qf, dqi, dqf], a * tau**3 + b * tau**2 + c * tau + d, atol=1e-13)


def test_shape_model_fit_reproduces_a_shape_in_its_span():
    fams = (Bezier(7), Bezier(6), Bezier(5))
    tau = lgl_nodes(40)[0]
    model = ShapeModel(fams, tau)
    cond = tuple(tuple(rng.normal(size=4)) for _ in range(3))
    X = rng.normal(size=model.n_free)
    st = model.states(cond, X)
    X_fit = model.fit(tau, (st.r, st.th, st.z), cond)
    np.testing.assert_allclose(X_fit, X, atol=1e-9)


@pytest.mark.parametrize("m", [3, 5, 20, 90, 120])
def test_lobatto_rule(m):
    tau, w = lgl_nodes(m)
    assert tau[0] == 0.0 and tau[-1] == 1.0
    assert np.all(np.diff(tau) > 0)
    for k in range(2 * m - 2):  # exact for degree <= 2m - 3
        assert w @ tau**k == pytest.approx(1.0 / (k + 1), rel=1e-12)


def test_bad_orders_name_the_field():
    with pytest.raises(ValueError, match="order: bezier needs an integer order >= 3"):
        Bezier(2)
    with pytest.raises(ValueError, match="order: fourier"):
        Fourier(1)
    with pytest.raises(ValueError, match="method: unknown shape method"):
        make_family("spline", 4)
    with pytest.raises(ValueError, match="nodes"):
        lgl_nodes(2)
