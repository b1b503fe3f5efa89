"""Hyperbolic excess at the ends and a power-limited (solar-electric) thruster: configuration
errors name the field, the shape NLP and the GPM pose them, the flights verify them.

Reference values are this project's own runs (``python benchmarks/vinf.py``, the ``vinf``
section of docs/benchmarks.md); the thruster's numbers are the NEXT polynomials of
:mod:`shaping.core.power` evaluated by hand.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import replace

import casadi as ca
import numpy as np
import pytest

from shaping import ConfigError, load_scenario, parse_scenario
from shaping.core.backend import CASADI
from shaping.core.constants import AU, G0
from shaping.core.power import (
    GMAT_ARRAY,
    NEXT_MASS_FLOW,
    NEXT_THROTTLE_KW,
    NEXT_THRUST,
    SMOOTH_KW,
    PowerLimit,
    SolarArray,
    Thruster,
)
from shaping.shapes.boundary import Excess
from shaping.solvers.verify import power_check, verify

BASE = """
[transfer]
departure = "earth"
arrival = "mars"
departure_jd = 2461102.0
tof_days = [700, 1100]
n_rev = 1
{transfer}
[shape]
method = "bezier"
order = {{r = 12, theta = 12, z = 8}}
nodes = 90
[spacecraft]
mass_kg = 1000.0
{spacecraft}
"""


def parse(transfer: str = "max_accel_m_s2 = 1.5e-4", spacecraft: str = "isp_s = 3000.0"):
    return parse_scenario(tomllib.loads(BASE.format(transfer=transfer, spacecraft=spacecraft)))


@pytest.mark.parametrize(("transfer", "spacecraft", "field"), [
    ("max_accel_m_s2 = 1.5e-4\ndeparture_c3_max_km2_s2 = -1.0", "isp_s = 3000.0", "transfer.departure_c3_max_km2_s2"),
    ("max_accel_m_s2 = 1.5e-4\ndeparture_c3_max_km2_s2 = nan", "isp_s = 3000.0", "transfer.departure_c3_max_km2_s2"),
    ("max_accel_m_s2 = 1.5e-4\ndeparture_c3_max_km2_s2 = 4.0\ndeparture_vinf_km_s = [1, 0, 0]", "isp_s = 3000.0",
     "transfer.departure_c3_max_km2_s2"),
    ("max_accel_m_s2 = 1.5e-4\narrival_vinf_km_s = [1, 0]", "isp_s = 3000.0", "transfer.arrival_vinf_km_s"),
    ("max_accel_m_s2 = 1.5e-4\narrival_vinf_max_km_s = -0.5", "isp_s = 3000.0", "transfer.arrival_vinf_max_km_s"),
    ("", "power_law = \"solar-array\"\nthruster = \"next\"", "spacecraft.power_law"),
    ("", "power_1au_kw = 10.0", "spacecraft.thruster"),
    ("", "power_1au_kw = 10.0\nthruster = \"ion\"", "spacecraft.thruster"),
    ("", "power_1au_kw = 10.0\nthruster = \"next\"\nthrottle_kw = [5.0, 1.0]", "spacecraft.throttle_kw"),
    ("", "power_1au_kw = -1.0\nthruster = \"next\"", "spacecraft.power_1au_kw"),
    ("", "power_1au_kw = 10.0\nthruster = \"constant\"\nthrottle_kw = [0.5, 5.0]\nisp_s = 3000.0",
     "spacecraft.efficiency"),
    ("", "power_1au_kw = 10.0\nthruster = \"constant\"\nthrottle_kw = [0.5, 5.0]\nisp_s = 3000.0\nefficiency = 1.5",
     "spacecraft.efficiency"),
    ("", "power_1au_kw = 10.0\npower_law = \"solar-array\"\narray_coefficients = [1, 0, 0]\nthruster = \"next\"",
     "spacecraft.array_coefficients"),
    ("max_accel_m_s2 = 1.5e-4", "power_1au_kw = 10.0\nthruster = \"next\"", "transfer.max_accel_m_s2"),
    ("", "power_1au_kw = 10.0\nthruster = \"polynomial\"\nthrottle_kw = [0.5, 5.0]\nthrust_coefficients_n = [0.1]",
     "spacecraft.mass_flow_coefficients_kg_s"),
])
def test_bad_excess_and_power_name_the_field(transfer, spacecraft, field):
    with pytest.raises(ConfigError, match=field.replace(".", r"\.")):
        parse(transfer, spacecraft)


def test_excess_values():
    assert Excess(max_speed=2000.0).c3 == pytest.approx(4.0)
    zero = Excess(max_speed=0.0)  # no excess allowed: the fixed zero vector
    assert not zero.free and zero.vector == (0.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="vinf"):
        Excess(vector=(1.0, 2.0, 3.0), max_speed=1.0)
    with pytest.raises(ValueError, match="vinf"):
        Excess(vector=(1.0, math.nan, 3.0))


def test_power_law_at_three_distances():
    """The NEXT fit and the five-coefficient array at 1.0 (capped), 1.3 and 1.6 AU, by hand."""
    array = SolarArray(10.0, "solar-array", GMAT_ARRAY, power_max_kw=7.36)
    limit = PowerLimit(array, Thruster(NEXT_THROTTLE_KW, "polynomial", thrust_coefficients=NEXT_THRUST,
                                       mass_flow_coefficients=NEXT_MASS_FLOW), 1000.0)
    c = GMAT_ARRAY
    thrusts = []
    for R in (1.0, 1.3, 1.6):
        p = min(10.0 / R**2 * (c[0] + c[1] / R + c[2] / R**2) / (1 + c[3] * R + c[4] * R**2), 7.36)
        F = sum(k * p**i for i, k in enumerate(NEXT_THRUST))
        mdot = sum(k * p**i for i, k in enumerate(NEXT_MASS_FLOW))
        assert float(limit.thrust(R)) == pytest.approx(F, rel=1e-12)
        assert float(limit.exhaust_velocity(R)) == pytest.approx(F / mdot, rel=1e-12)
        assert float(limit.accel(R)) == pytest.approx(F / 1000.0, rel=1e-12)
        thrusts.append(F)
    assert thrusts[0] > thrusts[1] > thrusts[2]
    assert thrusts[0] == pytest.approx(0.2343, abs=1e-4)  # 234 mN at the fit's top, 7.36 kW
    # the same law as CasADi expressions (the NLPs' rows): the caps are a smooth minimum at most
    # SMOOTH_KW / 2 below the exact one each, so the NLPs' thrust is never above the law's
    R = ca.SX.sym("R")
    f = ca.Function("f", [R], [limit.thrust(R, CASADI), limit.exhaust_velocity(R, CASADI)])
    slope = max(abs(sum(i * k * p ** (i - 1) for i, k in enumerate(NEXT_THRUST) if i))
                for p in np.linspace(0.64, 7.36, 50))  # dF/dP, N per kW
    for r in (0.7, 1.3, 4.0):
        F, v = (float(o) for o in f(r))
        exact = float(limit.thrust(r))
        assert exact - slope * SMOOTH_KW <= F <= exact
        assert v == pytest.approx(float(limit.exhaust_velocity(r)), rel=1e-3)
    assert float(f(1.3)[0]) == pytest.approx(float(limit.thrust(1.3)), rel=1e-5)  # far from a cap
    assert float(limit.thrust(6.0)) == 0.0  # below the throttle range: it cannot run


def test_constant_efficiency_thruster():
    th = Thruster((0.5, 5.0), "constant", efficiency=0.6, isp_s=3000.0)
    assert float(th.thrust(2.0)) == pytest.approx(2 * 0.6 * 2000.0 / (G0 * 3000.0))
    assert float(th.thrust(9.0)) == pytest.approx(float(th.thrust(5.0)))  # above the range: at p_max
    assert float(th.thrust(0.4)) == 0.0
    assert float(th.isp(2.0)) == pytest.approx(3000.0)


def test_zero_fixed_excess_is_the_rendezvous():
    """Fixed zero excess at both ends (three variables each, equal bounds) gives the rendezvous'
    optimum: Fan et al. 2020 Table 1 Bezier, 5.7056 km/s in this project (reproduce_tables)."""
    sc = load_scenario("earth-mars")
    zero = Excess(vector=(0.0, 0.0, 0.0))
    res = replace(sc, transfer=replace(sc.transfer, departure_vinf=zero, arrival_vinf=zero)).problem().solve()
    assert res.success
    assert res.delta_v == pytest.approx(sc.problem().solve().delta_v, rel=1e-7)
    assert res.problem.n_v == 6 and np.all(res.vinf["departure"] == 0.0)


def test_launch_c3_sits_on_its_bound_and_flies():
    """earth-mars-c3: the shape uses the whole 2 km/s of the launch (4.2441 km/s in
    benchmarks/vinf.py, against 5.7056 at C3 = 0) and its flight from the launch state meets Mars."""
    res = load_scenario("earth-mars-c3").problem().solve()
    assert res.success, res.message
    s = res.summary()
    assert s["vinf_departure"]["at_bound"]
    assert s["vinf_departure"]["speed_km_s"] == pytest.approx(2.0, rel=1e-6)
    assert s["c3_km2_s2"] == pytest.approx(4.0, rel=1e-6)
    assert s["vinf_arrival"]["speed_km_s"] == 0.0
    assert res.delta_v / 1e3 == pytest.approx(4.2441, abs=2e-3)
    assert verify(res).position_error_km < 1.0


def test_fixed_departure_vector_is_flown():
    sc = load_scenario("earth-mars")
    v = (500.0, -1500.0, 100.0)
    res = replace(sc, transfer=replace(sc.transfer, departure_vinf=Excess(vector=v))).problem().solve()
    assert res.success, res.message
    assert np.allclose(res.vinf["departure"], v, atol=1e-6)
    # the shape leaves with the planet's velocity plus the vector
    st = res.state(0.0)[0]
    planet = sc.transfer.departure.state_si(sc.transfer.departure_jd)
    assert np.allclose(st[3:] - planet[3:], v, atol=1e-6)
    assert verify(res).position_error_km < 1.0


def test_the_batch_leaves_excess_and_power_to_ipopt():
    from shaping.solvers import batch_nlp

    for name, why in (("earth-mars-c3", "excess"), ("earth-mars-sep", "excess")):
        sc = load_scenario(name)
        fixed = replace(sc, transfer=replace(sc.transfer, tof_days=(850.0, 850.0)))
        assert why in batch_nlp.supported(fixed.problem())
    sc = load_scenario("earth-mars-sep")
    bare = replace(sc, transfer=replace(sc.transfer, tof_days=(850.0, 850.0), departure_vinf=None, arrival_vinf=None))
    assert "power" in batch_nlp.supported(bare.problem())


def test_power_limited_shape_follows_the_law():
    """earth-mars-sep's shape: its limit along the trajectory is what the array and NEXT give at
    each node's distance at the initial mass (falling with distance), and it stays within it."""
    sc = load_scenario("earth-mars-sep")
    res = sc.problem().solve()
    assert res.success, res.message
    p = res.problem
    st = p.shape.states(p.conditions(res.x), p.coefficients(res.x))
    a = p.evaluate(res.x)["accel"]
    lim = p.limit_at(st)
    R = np.hypot(st.r, st.z) * p.units.L / AU
    picks = [int(np.argmin(np.abs(R - r))) for r in (1.0, 1.3, 1.45)]  # 1 AU: at the 7.36 kW cap
    for k in picks:
        assert lim[k] * 1000.0 == pytest.approx(float(sc.transfer.power.thrust(R[k])), rel=1e-12)
    assert lim[picks[0]] > lim[picks[1]] > lim[picks[2]]
    assert np.all(a <= lim * (1 + 1e-6))
    assert res.max_accel_ratio == pytest.approx(float(np.max(a / lim)), rel=1e-12)
    assert res.max_accel_ratio_dense <= 1 + 1e-6
    pc = power_check(res)
    assert pc["position_error_km"] < 1.0
    assert pc["thrust_law_ratio_max"] <= 1 + 1e-6  # at the flown mass, below m0's limit
    assert 0.0 < pc["propellant_flown_kg"] < 200.0


@pytest.mark.slow
def test_power_limited_min_fuel_refines_and_verifies():
    """earth-mars-sep refined (min-fuel, the thrust and exhaust velocity at each point's distance):
    the flight meets Mars under 10 km, the propellant matches the rocket equation integrated
    along it within 0.1 %, and the thrust stays within the law on a dense grid."""
    from shaping.strategies.pipeline import refine

    sc = load_scenario("earth-mars-sep")
    res = refine(sc, sc.method, None)
    assert res.success, res.message
    assert res.verification.position_error_km < 10.0
    pc = res.power_check
    assert pc["propellant_rel_error"] < 1e-3
    assert pc["thrust_law_ratio_max"] < 1 + 1e-3
    assert res.summary()["vinf_departure"]["at_bound"]
    t = np.linspace(0.0, res.tof, 4001)
    R = np.linalg.norm(res.state(t)[:, :3], axis=1) / AU
    F = np.linalg.norm(res.thrust(t), axis=1) * res.mass(t)
    law = sc.transfer.power.thrust(R)
    assert np.all(F <= law * (1 + 1e-3))
    # on its thrust arcs it flies the law: full thrust at three distances, falling with distance
    full = np.flatnonzero(F > (1 - 1e-3) * law)
    order = full[np.argsort(R[full])]
    picks = order[[0, order.size // 2, -1]]  # the nearest, a middle and the farthest full-thrust point
    assert R[picks[-1]] - R[picks[0]] > 0.1
    assert F[picks[0]] > F[picks[1]] > F[picks[2]]
    for k in picks:
        assert F[k] == pytest.approx(float(sc.transfer.power.thrust(R[k])), rel=1e-3)


@pytest.mark.slow
def test_launch_c3_refines_below_the_shape():
    from shaping.strategies.pipeline import refine

    sc = load_scenario("earth-mars-c3")
    res = refine(sc, sc.method, None)
    assert res.success, res.message
    assert res.verification.position_error_km < 10.0
    assert res.delta_v < res.shaped.delta_v
    assert res.summary()["vinf_departure"]["at_bound"]
