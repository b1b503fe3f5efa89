"""Ephemerides and the Kepler kernel."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from shaping import FixedState, KeplerianBody, get_body
from shaping.core.backend import CASADI
from shaping.core.constants import AU, DAY, MU_SUN
from shaping.core.kepler import eccentric_anomaly, elements_to_state, state_to_elements
from shaping.ephem.ephemeris import JPL_TABLE1, TAHERI_TABLE_4_1, builtin_bodies
from shaping.ephem.epochs import iso_to_jd, j2000_days_to_jd, jd_to_iso, jd_to_j2000_days, jd_to_mjd2000, mjd2000_to_jd
from shaping.models import HELIOCENTRIC as _U

rng = np.random.default_rng(7)


@pytest.mark.parametrize("e", [0.0, 0.1, 0.5, 0.8, 0.95, 0.99])
def test_kepler_equation_residual(e):
    M = np.linspace(-20.0, 20.0, 2001)
    E = eccentric_anomaly(M, e)
    assert np.max(np.abs(E - e * np.sin(E) - M)) < 1e-12


@pytest.mark.parametrize("e", [0.0, 0.3, 0.6, 0.9])
def test_symbolic_kepler_matches_numeric(e):
    Ms = ca.SX.sym("M")
    f = ca.Function("E", [Ms], [eccentric_anomaly(Ms, e, CASADI)])
    M = np.linspace(-10.0, 10.0, 301)
    Es = np.array([float(f(m)) for m in M])
    assert np.max(np.abs(Es - eccentric_anomaly(M, e))) < 1e-12


def test_elements_round_trip():
    for _ in range(200):
        el = (rng.uniform(0.3, 5.0), rng.uniform(0.0, 0.95), rng.uniform(0.01, 3.1),
              rng.uniform(0, 2 * math.pi), rng.uniform(0, 2 * math.pi), rng.uniform(0, 2 * math.pi))
        pos, vel = elements_to_state(*el)
        back = state_to_elements(np.array(pos), np.array(vel))
        assert back[0] == pytest.approx(el[0], rel=1e-10)
        assert back[1] == pytest.approx(el[1], abs=1e-10)
        assert back[2] == pytest.approx(el[2], abs=1e-10)
        pos2, vel2 = elements_to_state(*back)
        np.testing.assert_allclose(pos2, pos, atol=1e-10)
        np.testing.assert_allclose(vel2, vel, atol=1e-10)


@pytest.mark.parametrize("name", list(TAHERI_TABLE_4_1))
def test_two_body_propagation_conserves_energy_and_momentum(name):
    body = get_body(name)
    jd = body.epoch_jd + np.linspace(0.0, 4000.0, 400)
    s = body.state_si(jd)
    r = np.linalg.norm(s[:, :3], axis=1)
    energy = 0.5 * np.sum(s[:, 3:] ** 2, axis=1) - MU_SUN / r
    h = np.cross(s[:, :3], s[:, 3:])
    assert np.ptp(energy) / abs(energy[0]) < 1e-12
    assert np.max(np.abs(h - h[0])) / np.linalg.norm(h[0]) < 1e-12


def test_small_body_elements_at_epoch_are_table_4_1():
    # Taheri 2014, Table 4.1
    body = get_body("dionysus")
    a, e, i, raan, argp, M = state_to_elements(*(np.array(v) for v in body.state(body.epoch_jd)))
    assert a == pytest.approx(2.2, rel=1e-12)
    assert e == pytest.approx(0.542, abs=1e-12)
    assert math.degrees(i) == pytest.approx(13.6, abs=1e-9)
    assert math.degrees(raan) == pytest.approx(82.2, abs=1e-9)
    assert math.degrees(argp) == pytest.approx(204.2, abs=1e-9)
    assert math.degrees(M) == pytest.approx(114.4232, abs=1e-9)


def _jpl_recipe_position(name: str, jd: float) -> np.ndarray:
    """Position from JPL's own recipe (Standish, "Keplerian Elements for Approximate Positions
    of the Major Planets", section 8.10): an independent reading of the table."""
    (a0, e0, I0, L0, w0, O0), (a1, e1, I1, L1, w1, O1) = JPL_TABLE1[name]
    T = (jd - 2451545.0) / 36525.0
    a, e, I, L, wbar, Om = a0 + a1 * T, e0 + e1 * T, I0 + I1 * T, L0 + L1 * T, w0 + w1 * T, O0 + O1 * T
    w = wbar - Om
    M = (L - wbar + 180.0) % 360.0 - 180.0
    estar = math.degrees(e)
    E = M + estar * math.sin(math.radians(M))
    for _ in range(50):
        dM = M - (E - estar * math.sin(math.radians(E)))
        dE = dM / (1 - e * math.cos(math.radians(E)))
        E += dE
        if abs(dE) < 1e-12:
            break
    xp = a * (math.cos(math.radians(E)) - e)
    yp = a * math.sqrt(1 - e * e) * math.sin(math.radians(E))
    cw, sw = math.cos(math.radians(w)), math.sin(math.radians(w))
    cO, sO = math.cos(math.radians(Om)), math.sin(math.radians(Om))
    cI, sI = math.cos(math.radians(I)), math.sin(math.radians(I))
    x = (cw * cO - sw * sO * cI) * xp + (-sw * cO - cw * sO * cI) * yp
    y = (cw * sO + sw * cO * cI) * xp + (-sw * sO + cw * cO * cI) * yp
    z = (sw * sI) * xp + (cw * sI) * yp
    return np.array([x, y, z])


@pytest.mark.parametrize("name", list(JPL_TABLE1))
@pytest.mark.parametrize("jd", [2451545.0, 2461102.0, 2458925.5])
def test_planets_follow_jpl_recipe(name, jd):
    got = get_body(name).state_si(jd)[:3] / AU
    np.testing.assert_allclose(got, _jpl_recipe_position(name, jd), atol=1e-12)


def test_earth_at_j2000():
    # EM barycentre at J2000 from the JPL table's own J2000 elements (independent recipe above)
    # and, coarser, from JPL Horizons (x = -0.1771, y = 0.9672 AU).
    pos = get_body("earth").state_si(2451545.0)[:3] / AU
    np.testing.assert_allclose(pos, _jpl_recipe_position("earth", 2451545.0), atol=1e-13)
    np.testing.assert_allclose(pos[:2], [-0.1771, 0.9672], atol=2e-3)
    speed = np.linalg.norm(get_body("earth").state_si(2451545.0)[3:])
    assert speed == pytest.approx(30287.0, rel=2e-3)  # perihelion-season orbital speed


def test_ephemeris_derivative_in_time_matches_finite_differences():
    body = get_body("dionysus")
    T = ca.SX.sym("T")
    pos, vel = body.state(2458925.5 + T * _U.TIME / DAY, CASADI)
    f = ca.Function("f", [T], [ca.vertcat(*pos, *vel)])
    J = ca.Function("J", [T], [ca.jacobian(ca.vertcat(*pos, *vel), T)])
    for t in (3.0, 20.0, 55.0):
        h = 1e-6
        fd = (np.array(f(t + h)) - np.array(f(t - h))) / (2 * h)
        np.testing.assert_allclose(np.array(J(t)), fd, rtol=1e-6, atol=1e-9)
        # and the analytic velocity is the derivative of position
        np.testing.assert_allclose(np.array(J(t))[:3], np.array(f(t))[3:], rtol=1e-9, atol=1e-12)


def test_epoch_conversions():
    # TDB calendar strings are the JD itself (no time scale conversion)
    assert iso_to_jd("2000-01-01T12:00:00 TDB") == 2451545.0
    assert iso_to_jd("2020-03-21 TDB") == pytest.approx(2458929.5, abs=1e-9)
    # ESA / pykep MJD2000: days from 2000-01-01 00:00 (pykep.epoch(0) is that midnight)
    assert mjd2000_to_jd(0.0) == 2451544.5 == iso_to_jd("2000-01-01T00:00:00 TDB")
    assert jd_to_mjd2000(2461102.0) == pytest.approx(9557.5)
    # the old meaning, days from J2000.0 (noon), under its own name
    assert j2000_days_to_jd(0.0) == 2451545.0
    assert jd_to_j2000_days(2461102.0) == pytest.approx(9557.0)
    assert jd_to_iso(2451545.0) == "2000-01-01T12:00:00 TDB"
    for text, label in (("2026-03-01T06:30:15 TDB", "2026-03-01T06:30:15 TDB"),
                        ("1999-12-31T23:59:59 TDB", "1999-12-31T23:59:59 TDB"),
                        ("2040-02-29 TDB", "2040-02-29T00:00:00 TDB")):
        assert jd_to_iso(iso_to_jd(text)) == label
    with pytest.raises(ValueError, match="ISO"):
        iso_to_jd("yesterday")
    with pytest.raises(ValueError, match="contradict"):
        iso_to_jd("2000-01-01T12:00:00Z TDB")


def test_utc_strings_are_converted_to_tdb():
    """TDB - UTC = 32.184 s + TAI - UTC (+ TDB - TT, under 2 ms): 64.184 s at J2000.0 (TAI - UTC
    = 32 s from 1999 to 2005; IERS Bulletin C), 69.184 s since 2017-01-01 (37 s)."""
    from shaping.ephem.epochs import jd_to_iso_utc, tdb_minus_utc

    j2000_utc = iso_to_jd("2000-01-01T12:00:00")  # a bare string is UTC
    assert (j2000_utc - 2451545.0) * 86400.0 == pytest.approx(64.184, abs=2e-3)
    assert tdb_minus_utc(2451545.0) == pytest.approx(64.184, abs=2e-3)
    assert iso_to_jd("2000-01-01T12:00:00Z") == iso_to_jd("2000-01-01T13:00:00+01:00") == j2000_utc
    assert iso_to_jd("2000-01-01T12:00:00 UTC") == j2000_utc
    assert (iso_to_jd("2000-01-01T12:00:00 TT") - 2451545.0) * 86400.0 == pytest.approx(0.0, abs=2e-3)
    assert tdb_minus_utc(iso_to_jd("2026-03-01")) == pytest.approx(69.184, abs=2e-3)
    assert jd_to_iso_utc(iso_to_jd("2026-03-01")) == "2026-03-01T00:00:00Z"
    assert jd_to_iso_utc(2451545.0) == "2000-01-01T11:58:56Z"


def test_unknown_body_names_the_field():
    with pytest.raises(ValueError, match="body: unknown body 'pluto'"):
        get_body("pluto")
    assert "dionysus" in builtin_bodies()
    assert get_body("EMB").name == "earth"
    assert get_body("Tempel 1").name == "tempel-1"


def test_fixed_state_and_state_orbit():
    s = get_body("mars").state_si(2461102.0)
    fixed = FixedState.from_si("p", s)
    np.testing.assert_allclose(fixed.state_si(2461500.0), s, rtol=1e-14)
    orbit = KeplerianBody.from_state("m", s, 2461102.0)
    np.testing.assert_allclose(orbit.state_si(2461102.0), s, rtol=1e-10)
    with pytest.raises(ValueError, match="elements.e"):
        KeplerianBody.from_elements("x", 1.0, 1.2, 0, 0, 0, 0, 2451545.0)
    with pytest.raises(ValueError, match="state"):
        FixedState.from_si("x", [1.0, float("nan"), 0, 0, 0, 0])
