"""DE421 behind the Body interface (shaping.ephem.de421): the kernel's states, the window fit the NLP
uses, the solve beside the approximate elements, and refusals."""

from __future__ import annotations

import numpy as np
import pytest

from shaping import get_body, load_scenario
from shaping.config import ConfigError, with_ephemeris
from shaping.ephem.de421 import DE421Body, heliocentric_state_si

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


@pytest.fixture(scope="module")
def de421_result():
    sc = load_scenario("earth-mars")
    tr = with_ephemeris(sc.transfer, "de421")
    assert isinstance(tr.arrival, DE421Body) and isinstance(tr.departure, DE421Body)
    return sc.with_transfer(departure=tr.departure, arrival=tr.arrival).problem("bezier").solve()


def test_earth_mars_with_de421_within_one_percent_of_the_approximate_case(earth_mars_result, de421_result):
    assert de421_result.success
    # measured 5.7049 vs 5.7056 km/s (873.94 vs 874.0 d)
    assert de421_result.delta_v == pytest.approx(earth_mars_result.delta_v, rel=0.01)


def test_de421_endpoints_are_on_the_kernel_states(de421_result):
    """Issue 15: the ends on DE421 to < 1 km (measured 2e-8 km at departure, 0.0076 km at
    arrival after one re-solve on the local model about the arrival epoch)."""
    from shaping.ephem.de421 import RECENTRE_TOL_DAYS, endpoints_km

    arr = de421_result.transfer.arrival
    assert arr.centre is not None  # solved on the local model
    jd_arr = de421_result.transfer.departure_jd + de421_result.tof / 86400.0
    assert abs(jd_arr - arr.centre) <= RECENTRE_TOL_DAYS
    ends = endpoints_km(de421_result)
    assert ends["departure_km"] < 1e-3 and ends["arrival_km"] < 1.0
    assert ends["arrival_velocity_m_s"] < 1e-3
    assert de421_result.n_solves >= 2  # the window fit's solve and the re-solve, both counted


def test_de421_nlp_derivatives_are_exact(de421_result):
    """The NLP's gradient and constraint Jacobian against central differences, and the arrival
    rows' derivative in T against DE421's own rate (the local model's derivative is the kernel's)."""
    import casadi as ca

    from shaping.core.frames import cartesian_to_cylindrical

    pb = de421_result.problem
    nlp = pb.graph.nlp
    x = nlp["x"]
    F = ca.Function("F", [x, nlp["p"]], [nlp["f"], nlp["g"]])
    J = ca.Function("J", [x, nlp["p"]], [ca.gradient(nlp["f"], x), ca.jacobian(nlp["g"], x)])
    T = de421_result.x[-1]
    y = np.array([float(v) for v in pb.boundary.arrival_state(T)]) / pb.y_scale
    w = np.concatenate([de421_result.x / pb.scale, y, np.full(x.shape[0] - pb.n_x - 6, 0.5)])
    grad, jac = (np.array(v) for v in J(w, pb.params))
    fd_f, fd_g = np.zeros(w.size), np.zeros(jac.shape)
    for k in range(w.size):
        h = 1e-6 * max(1.0, abs(w[k]))
        up, dn = w.copy(), w.copy()
        up[k] += h
        dn[k] -= h
        (fu, gu), (fd, gd) = ([np.array(v).ravel() for v in F(z, pb.params)] for z in (up, dn))
        fd_f[k], fd_g[:, k] = (fu[0] - fd[0]) / (2 * h), (gu - gd) / (2 * h)
    assert np.max(np.abs(grad.ravel() - fd_f)) <= 1e-7 * np.max(np.abs(fd_f))  # measured 9e-11
    assert np.max(np.abs(jac - fd_g)) <= 1e-7 * np.max(np.abs(fd_g))  # measured 6e-10
    u = pb.units
    jd = pb.transfer.departure_jd + T * u.TIME / 86400.0

    def cyl(day):
        s = heliocentric_state_si("mars", day) / np.array([u.L] * 3 + [u.V] * 3)
        return np.array([float(v) for v in cartesian_to_cylindrical(s[:3], s[3:])])

    rate = (cyl(jd + 0.01) - cyl(jd - 0.01)) / (2 * 0.01 * 86400.0 / u.TIME)
    model_rate = -jac[:6, pb.n_x - 1] * pb.y_scale / pb.scale[-1]
    np.testing.assert_allclose(model_rate, rate, rtol=1e-5)  # measured 1e-6 at most


def test_local_model_is_exact_at_its_centre():
    mars = DE421Body("mars", (JD_EM + 500, JD_EM + 1500), centre=JD_EM + 870.0)
    assert mars.model_error_km(JD_EM + 870.0) < 1e-3
    assert mars.fit_error_km < 0.1  # at +-0.25 d; measured 0.047 km
    assert mars.recentred(JD_EM + 870.1) is None
    assert mars.recentred(JD_EM + 871.0).centre == JD_EM + 871.0
    with pytest.raises(ValueError, match="centre"):
        DE421Body("mars", (JD_EM, JD_EM), centre=float("nan"))


def test_bad_ephemeris_is_named():
    with pytest.raises(ConfigError, match="ephemeris"):
        with_ephemeris(load_scenario("earth-mars").transfer, "de430")


def test_outer_planet_with_approximate_elements_warns():
    sc = load_scenario("earth-mars")
    tr = sc.with_transfer(arrival=get_body("jupiter")).transfer
    with pytest.warns(UserWarning, match="beyond Mars"):
        with_ephemeris(tr, "approx")


def test_approximate_results_report_their_distance_from_de421(earth_mars_result):
    from shaping.ephem.de421 import offsets_km

    off = offsets_km(earth_mars_result.transfer, earth_mars_result.tof)
    # the Earth-Moon barycentre and Mars of JPL's approximate elements against DE421 (measured
    # 11,626 km at departure, 59,429 km at arrival; issue 15 quotes 9,644 / 61,019 km against
    # the Earth itself and its own arrival date)
    assert 5_000 < off["departure_km"] < 20_000
    assert 40_000 < off["arrival_km"] < 80_000


def test_refined_ends_are_on_de421_too():
    """The GPM re-solves on the local models as the shape NLP does (measured: 5.6746 km/s,
    ends 0.006 km from DE421's Mars, forward flight 3.5 km, as with approximate elements)."""
    from shaping.ephem.de421 import endpoints_km
    from shaping.strategies.pipeline import refine

    sc = load_scenario("earth-mars")
    tr = with_ephemeris(sc.transfer, "de421")
    res = refine(sc.with_transfer(departure=tr.departure, arrival=tr.arrival))
    assert res.success
    ends = endpoints_km(res)
    assert ends["departure_km"] < 1.0 and ends["arrival_km"] < 1.0
    assert res.verification.position_error_km < 10.0
