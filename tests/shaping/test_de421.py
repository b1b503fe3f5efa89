"""DE421 behind the Body interface (shaping.de421): the kernel's states, the window fit the NLP
uses, the solve beside the approximate elements, and refusals."""

from __future__ import annotations

import numpy as np
import pytest

from shaping import get_body, load_scenario
from shaping.config import ConfigError, with_ephemeris
from shaping.de421 import DE421Body, heliocentric_state_si

JD_EM = 2461102.0  # earth-mars scenario's departure (Fan et al. 2020)


def test_de421_states_are_heliocentric_ecliptic():
    s = heliocentric_state_si("earth", 2451545.0)  # J2000: the Earth-Moon barycentre ~1 AU, in the ecliptic
    assert np.linalg.norm(s[:3]) / 1.495978707e11 == pytest.approx(0.983, abs=0.002)  # near perihelion
    assert abs(s[2]) < 1e7  # within 10,000 km of the ecliptic plane
    assert np.linalg.norm(s[3:]) == pytest.approx(30290.0, rel=0.005)
    # the approximate elements agree to their documented accuracy (JPL: Mars within ~1e5 km)
    jd = np.linspace(JD_EM, JD_EM + 1500, 7)
    diff = np.linalg.norm(heliocentric_state_si("mars", jd)[:, :3] - get_body("mars").state_si(jd)[:, :3], axis=1)
    assert np.all(diff < 1.5e8)  # m


def test_window_fit_is_stated_and_bounded():
    mars = DE421Body("mars", (JD_EM + 500, JD_EM + 1500))
    assert 100.0 < mars.fit_error_km < 30_000.0  # measured 15,907 km over 1,020 days
    jd = JD_EM + 874.0
    p_fit, _ = (np.array(v, float) for v in super(DE421Body, mars).state(jd))
    p_true = heliocentric_state_si("mars", jd)[:3] / mars.units.L
    assert np.linalg.norm(p_fit - p_true) * mars.units.L / 1e3 <= mars.fit_error_km * 1.01
    with pytest.raises(ValueError, match="window"):
        DE421Body("mars", (JD_EM + 10, JD_EM))
    with pytest.raises(ValueError, match="no 'vulcan'"):
        DE421Body("vulcan", (JD_EM, JD_EM))


def test_earth_mars_with_de421_within_one_percent_of_the_approximate_case(earth_mars_result):
    sc = load_scenario("earth-mars")
    tr = with_ephemeris(sc.transfer, "de421")
    assert isinstance(tr.arrival, DE421Body) and isinstance(tr.departure, DE421Body)
    res = sc.with_transfer(departure=tr.departure, arrival=tr.arrival).problem("bezier").solve()
    assert res.success
    assert res.delta_v == pytest.approx(earth_mars_result.delta_v, rel=0.01)  # measured: 5.7055 vs 5.7056 km/s


def test_bad_ephemeris_is_named():
    with pytest.raises(ConfigError, match="ephemeris"):
        with_ephemeris(load_scenario("earth-mars").transfer, "de430")


def test_outer_planet_with_approximate_elements_warns():
    sc = load_scenario("earth-mars")
    tr = sc.with_transfer(arrival=get_body("jupiter")).transfer
    with pytest.warns(UserWarning, match="beyond Mars"):
        with_ephemeris(tr, "approx")


def test_approximate_results_report_their_distance_from_de421(earth_mars_result):
    from shaping.de421 import offsets_km

    off = offsets_km(earth_mars_result.transfer, earth_mars_result.tof)
    # the Earth-Moon barycentre and Mars of JPL's approximate elements against DE421 (measured
    # 11,626 km at departure, 59,429 km at arrival; issue 15 quotes 9,644 / 61,019 km against
    # the Earth itself and its own arrival date)
    assert 5_000 < off["departure_km"] < 20_000
    assert 40_000 < off["arrival_km"] < 80_000
