"""Perkins' mean path (Taheri 2014, section 5.8), derived by integrating the non-dimensional
spiral once: escape time and conditions against the dissertation's, the dimensional scaling."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from shaping.core.constants import MU_EARTH
from shaping.missions.perkins import DISSERTATION_ESCAPE, escape_time, mean_path, nondimensional_acceleration


def test_escape_conditions_match_section_5_8():
    mp = mean_path()
    esc = mp.escape
    assert esc["X"] == pytest.approx(DISSERTATION_ESCAPE["X"], abs=1e-3)  # 0.879
    assert esc["gamma_deg"] == pytest.approx(DISSERTATION_ESCAPE["gamma_deg"], abs=0.05)  # 39.2 deg
    assert esc["TE_offset"] == pytest.approx(DISSERTATION_ESCAPE["TE_offset"], abs=2e-3)  # eq. (5.35)
    # the printed Y = 0.509 has lost its leading 1: zero energy is Y = sqrt(2 / X)
    assert esc["Y"] == pytest.approx(math.sqrt(2.0 / esc["X"]), rel=1e-6)
    assert esc["Y"] == pytest.approx(1.509, abs=1e-3)
    assert escape_time(1e-4) == pytest.approx(1e-4**-0.25 - 0.809)
    with pytest.raises(ValueError, match="a: the mean path needs"):
        escape_time(0.5)


def test_mean_path_scales_to_a_direct_integration():
    """A spiral at another acceleration (a = 1e-3), integrated directly, meets the scaled mean
    path near escape, and the angle to escape is 1 / (4 a) + 0.726."""
    mp = mean_path()
    a = 1e-3

    def rhs(t, y):
        r = math.hypot(y[0], y[1])
        v = math.hypot(y[2], y[3])
        return [y[2], y[3], -y[0] / r**3 + a * y[2] / v, -y[1] / r**3 + a * y[3] / v]

    def escape(t, y):
        return 0.5 * (y[2] ** 2 + y[3] ** 2) - 1.0 / math.hypot(y[0], y[1])

    escape.terminal = True
    sol = solve_ivp(rhs, (0, 1e5), [1, 0, 0, 1], method="DOP853", rtol=1e-11, atol=1e-12, events=escape,
                    dense_output=True)
    te = sol.t_events[0][0]
    assert te * a**0.75 == pytest.approx(mp.T_escape_of(a), abs=1e-3)
    T = te * a**0.75 - 1.0  # sigma = -1
    y = sol.sol(T / a**0.75)
    p = mp.at(-1.0)
    assert a**0.5 * math.hypot(y[0], y[1]) == pytest.approx(p["X"][0], rel=2e-3)
    assert a**-0.25 * math.hypot(y[2], y[3]) == pytest.approx(p["Y"][0], rel=2e-3)
    assert mp.angle_to_escape(a) == pytest.approx(0.25 / a + 0.726, abs=1e-3)
    ths = np.unwrap(np.arctan2(*sol.sol(np.linspace(0, te, 20001))[1::-1]))
    assert ths[-1] == pytest.approx(mp.angle_to_escape(a), abs=2e-3)


def test_dimensional_states_start_on_the_circular_orbit():
    mp = mean_path()
    r0 = 6378e3 + 315e3  # Table 5.6, case 1: 315 km, 0.03237 m/s^2
    a = nondimensional_acceleration(0.03237, MU_EARTH, r0)
    st = mp.states(r0, MU_EARTH, 0.03237, [0.0])
    assert st["a"] == pytest.approx(a)
    assert st["r"][0] == pytest.approx(r0, rel=1e-3)
    assert st["v_theta"][0] == pytest.approx(math.sqrt(MU_EARTH / r0), rel=2e-3)
    with pytest.raises(ValueError, match="t: the spiral escapes after"):
        mp.states(r0, MU_EARTH, 0.03237, [1e7])
    with pytest.raises(ValueError, match="max_accel_m_s2: must be a finite number > 0"):
        nondimensional_acceleration(-1.0, MU_EARTH, r0)
