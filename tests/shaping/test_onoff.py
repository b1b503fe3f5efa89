"""On/off thrust (shaping.solvers.onoff; Taheri 2014, chapter 3): the relaxation's rounding, the
switch-time solve on the 90-degree phasing case, and refusals."""

from __future__ import annotations

import copy
from dataclasses import replace

import numpy as np
import pytest

from shaping import ShapingProblem, load_scenario
from shaping.solvers.onoff import OnOffOptions, pulse_width, round_controls, solve_onoff

# The continuous optimum of the 90-degree phasing (GPM, free direction, 12 x 10 LG, the case's
# limit): 0.5007 km/s (`python benchmarks/planar.py`, docs/benchmarks.md "planar"). An on/off
# tangential trajectory cannot do better and should not be far above it.
GPM_PHASING_90_KM_S = 0.5007


@pytest.fixture(scope="module")
def phasing():
    sc = load_scenario("leo-phasing-90")
    cont = sc.problem().solve()
    return cont, solve_onoff(cont)


def test_phasing_on_off_is_exactly_on_off_and_flies(phasing):
    cont, res = phasing
    assert res.success, res.message
    assert set(res.signs) <= {-1, 0, 1} and len(res.signs) >= 3
    t = np.linspace(0.0, res.tof, 5001)
    a = res.thrust_magnitude(t) / cont.problem.transfer.max_accel
    assert set(np.unique(np.round(a, 12))) <= {-1.0, 0.0, 1.0}  # every interval: +T_a,max, coast or -T_a,max
    # flown with DOP853 (restarted at every switch) it meets the target
    assert res.verification.position_error_km < 1.0
    assert res.verification.velocity_error_m_s < 1.0
    assert res.radius_min > cont.problem.units.surface
    assert GPM_PHASING_90_KM_S * 1e3 <= res.delta_v <= 1.02 * GPM_PHASING_90_KM_S * 1e3
    assert res.delta_v < cont.delta_v  # below the continuous CFF's 0.7109 km/s


def test_fractional_interval_inside_a_burn_becomes_a_coast():
    edges = np.linspace(0.0, 5.0, 6)
    signs, e = round_controls(np.array([1.0, 0.6, 1.0, 0.0, -1.0]), edges, OnOffOptions(min_arc=0.0))
    assert signs == [1, 0, 1, 0, -1]
    d = np.diff(e)
    # the impulse is kept: 1 + 0.6 + 1 of thrust forward, 0.4 + 1 of coast
    assert d[0] + d[2] == pytest.approx(2.6)
    assert d[1] + d[3] == pytest.approx(1.4)
    assert e[-1] == 5.0


def test_pulse_width_keeps_each_cells_impulse():
    u = np.array([0.0, 0.25, 1.0, -0.5, 0.0])
    edges = np.array([0.0, 1.0, 3.0, 4.0, 7.0, 8.0])
    signs, e = pulse_width(u, edges, 0.5)
    assert set(signs) <= {-1, 0, 1} and e[0] == 0.0 and e[-1] == 8.0 and np.all(np.diff(e) > 0)
    d = np.diff(e)
    forward = sum(dk for v, dk in zip(signs, d, strict=True) if v == 1)
    reverse = sum(dk for v, dk in zip(signs, d, strict=True) if v == -1)
    assert forward == pytest.approx(0.25 * 2.0 + 1.0) and reverse == pytest.approx(0.5 * 3.0)
    # the 3-unit interval at -0.5 is cut into six cells of 0.5, their pulses back to back in
    # pairs: reverse pulses of 0.25, 0.5, 0.5, 0.25
    assert np.diff(e)[np.array(signs) == -1] == pytest.approx([0.25, 0.5, 0.5, 0.25])


def test_fractional_interval_at_a_burn_end_joins_the_burn():
    edges = np.linspace(0.0, 4.0, 5)
    signs, e = round_controls(np.array([0.0, 0.3, 1.0, 0.0]), edges, OnOffOptions(min_arc=0.0))
    assert signs == [0, 1, 0]
    assert np.diff(e) == pytest.approx([1.7, 1.3, 1.0])


def test_refusals_are_named(phasing):
    cont, _ = phasing
    with pytest.raises(ValueError, match="threshold"):
        OnOffOptions(threshold=1.5)
    with pytest.raises(ValueError, match="structure"):
        OnOffOptions(structure="guess")
    sc = load_scenario("earth-mars")
    res3d = sc.problem("bezier").solve()
    with pytest.raises(ValueError, match="no tangential thrust"):
        solve_onoff(res3d)
    unlimited = copy.copy(cont)
    unlimited["problem"] = ShapingProblem(replace(cont.problem.transfer, max_accel=None), cont.problem.shape,
                                          cont.problem.options)
    with pytest.raises(ValueError, match="no thrust-acceleration limit"):
        solve_onoff(unlimited)


@pytest.mark.slow
def test_leo_geo_on_off_flies_by_the_pulse_width_fallback():
    """Table 3.2's LEO-GEO: the rounded relaxation's switch times fail, the pulse-width
    modulated relaxation put on the arrival flies (measured: 105 intervals, 4.2037 km/s against
    the GPM's 4.1607, DOP853 miss 0.21 km; about 2 minutes)."""
    from shaping import build_shape

    sc = load_scenario("leo-geo")
    cont = ShapingProblem(sc.transfer, build_shape("fourier", (8, 10), 100), sc.shape_config().options()).solve()
    res = solve_onoff(cont)
    assert res.success, res.message
    assert "pulse-width" in res.message
    assert res.verification.position_error_km < 6.378
    assert 4160.7 <= res.delta_v <= 1.02 * 4160.7
    assert res.radius_min > cont.problem.units.surface


def _file_residuals(path, mu: float):
    """From an exported CSV alone: the central-difference velocity against the written velocity
    (m/s) and the acceleration left over by the equations of motion (m/s^2), away from the
    samples next to a thrust switch (where a difference straddles the jump)."""
    data = np.loadtxt(path, delimiter=",", comments="#", skiprows=2)
    t, r, v, a = data[:, 0], data[:, 2:5], data[:, 5:8], data[:, 8:11]
    h = np.diff(t)
    assert np.allclose(h, h[0], rtol=1e-9)
    v_fd = (r[2:] - r[:-2]) / (2.0 * h[0])
    a_fd = (v[2:] - v[:-2]) / (2.0 * h[0])
    rm = r[1:-1]
    gravity = -mu * rm / np.linalg.norm(rm, axis=1)[:, None] ** 3
    mag = np.linalg.norm(a, axis=1)
    smooth = np.abs(mag[2:] - mag[:-2]) < 1e-2 * mag.max()  # a switch jumps by the whole limit
    vel_err = np.linalg.norm(v_fd - v[1:-1], axis=1)[smooth]
    acc_err = np.linalg.norm(a_fd - gravity - a[1:-1], axis=1)[smooth]
    return vel_err, acc_err, int(smooth.sum())


def test_exported_on_off_file_satisfies_its_own_equations_of_motion(phasing, tmp_path):
    """The file is the flown trajectory (DOP853 dense output, restarted at the switches), not a
    linear interpolation between the switch-time solve's Runge-Kutta steps (5 km off mid-arc,
    velocity differences off by 120 m/s)."""
    from shaping.core.constants import MU_EARTH
    from shaping.export import write_csv

    cont, res = phasing
    path = write_csv(res, tmp_path / "onoff.csv")
    vel_err, acc_err, n = _file_residuals(path, MU_EARTH)
    limit = cont.problem.transfer.max_accel
    assert n > 1950  # of 1999 interior samples: all but those beside a switch
    assert np.max(vel_err) < 1.0  # m/s
    assert np.max(acc_err) < 1e-3 * limit
    # the written thrust is the on/off law itself: T_a,max or a coast
    a = np.loadtxt(path, delimiter=",", comments="#", skiprows=2)[:, 8:11]
    mags = np.round(np.linalg.norm(a, axis=1) / limit, 9)
    assert set(np.unique(mags)) <= {0.0, 1.0}


def test_exported_tangential_shape_is_its_flight(phasing, tmp_path):
    """A least-squares (tangential-thrust) shape meets its equations only at its points in least
    squares; its file is the flight with T_a along the flown velocity, which does satisfy them."""
    from shaping.core.constants import MU_EARTH
    from shaping.export import write_csv

    cont, _ = phasing
    vel_err, acc_err, n = _file_residuals(write_csv(cont, tmp_path / "cff.csv"), MU_EARTH)
    assert n > 1950
    assert np.max(vel_err) < 1.0
    assert np.max(acc_err) < 1e-3 * cont.problem.transfer.max_accel
