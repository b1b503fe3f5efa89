"""One continuous flight in the Earth-Moon CR3BP (shaping.solvers.cr3bp_flight): its pieces on small
problems; case 1 end to end in the slow suite."""

from __future__ import annotations

import math

import numpy as np
import pytest

from shaping.core.constants import R_MOON
from shaping.models.cr3bp import CR3BP_EARTH_FREE, EARTH_MOON, circular_orbit_state, jacobi
from shaping.solvers import cr3bp_flight as cf
from shaping.solvers.status import Status


def test_the_canonical_equations_are_the_models_own():
    """The NLP's (CasADi) and the flight's (numpy) right-hand sides equal the model's SI
    equations in canonical units, for both steerings."""
    u = EARTH_MOON
    s = np.array([0.3, -0.2, 0.4, 1.1])
    c = np.array([0.05, -0.02])
    for steering in cf.STEERINGS:
        f = np.asarray(cf._rhs_canonical(steering)(s, c)).ravel()
        assert np.allclose(f, cf._rhs_numpy(steering, s, c), rtol=1e-13, atol=1e-15)
    rd, vd = CR3BP_EARTH_FREE.rhs((s[0] * u.L, s[1] * u.L, 0.0), (s[2] * u.V, s[3] * u.V, 0.0),
                                  (c[0] * u.A, c[1] * u.A, 0.0))
    assert np.allclose(cf._rhs_numpy("free", s, c), [rd[0] / u.V, rd[1] / u.V, vd[0] / u.A, vd[1] / u.A])
    # tangential: the thrust along the rotating velocity, its magnitude the signed control
    dv = cf._rhs_numpy("tangential", s, c) - cf._rhs_numpy("tangential", s, [0.0, 0.0])
    assert np.allclose(dv[2:], c[0] * s[2:] / np.hypot(*s[2:]))


def test_one_interval_is_runge_kutta_of_the_flight(tmp_path, monkeypatch):
    """The interval function (8 RK4 steps) agrees with DOP853 over a 1/40 turn of a low orbit
    to far below a metre; its compile leaves nothing in the working directory."""
    import os

    from scipy.integrate import solve_ivp

    monkeypatch.chdir(tmp_path)
    cf._step.cache_clear()

    x0 = circular_orbit_state(6693e3, 0.3)[[0, 1, 3, 4]]
    c = np.array([5.0, -3.0])  # canonical, about 1.4e-2 m/s^2
    period = 2.0 * math.pi * 0.0174**1.5
    h = period / 40.0
    rk = np.asarray(cf._step("free", 8, "-O0")(x0, c, h)).ravel()
    ref = solve_ivp(lambda _t, s: cf._rhs_numpy("free", s, c), (0.0, h), x0, method="DOP853", rtol=1e-13,
                    atol=1e-15).y[:, -1]
    assert np.linalg.norm(rk[:2] - ref[:2]) * EARTH_MOON.L < 0.01  # m
    assert os.listdir(tmp_path) == []


def test_free_thrust_is_a_bounded_magnitude_and_a_free_direction():
    """The free-steering NLP holds each interval's thrust as its magnitude over the limit,
    bounded to [0, 1] (a bound, not a constraint), and its direction, unbounded; the Cartesian
    thrusts read back from the variables, a thrust over the limit at the limit in its direction."""
    target = cf.Target(6693e3, 1838e3, 1e-2)
    a_max = target.max_accel / EARTH_MOON.A
    tr = cf._Transcription(target, "free", np.full(3, 1 / 3), np.zeros(3), [(1e4, 2e5)], 1, 10)
    controls = np.array([[0.6, -0.3], [-0.2, 0.0], [3.0, 4.0]]) * a_max
    states = np.arange(16.0).reshape(4, 4)
    w = tr.pack(states, controls, np.array([5e4]), 0.25)
    mags = slice(tr.i_c, tr.i_t, 2)
    dirs = slice(tr.i_c + 1, tr.i_t, 2)
    assert np.array_equal(tr.lbx[mags], np.zeros(3)) and np.array_equal(tr.ubx[mags], np.ones(3))
    assert np.all(np.isinf(tr.lbx[dirs])) and np.all(np.isinf(tr.ubx[dirs]))
    assert np.allclose(w[mags], [math.hypot(0.6, 0.3), 0.2, 1.0], rtol=1e-15)
    X, C, T, th0 = tr.unpack(w)
    assert np.array_equal(X, states) and T == pytest.approx([5e4], rel=1e-15) and th0 == 0.25
    assert np.allclose(C[:2], controls[:2], rtol=1e-14, atol=1e-15 * a_max)
    assert np.allclose(C[2], [0.6 * a_max, 0.8 * a_max], rtol=1e-14)
    assert tr.lbg.size == tr.ubg.size and not np.any(np.isneginf(tr.lbg) & (tr.ubg == 1.0))  # no |a|^2 <= 1 row


def test_the_lunar_orbit_reads_back_from_its_state():
    """A circular lunar orbit's rotating state (Moon-centred, moved to the Earth's frame) reads
    back as its radius, e = 0 and both altitudes equal; an Earth-centred flight without thrust
    keeps its Jacobi constant."""
    r = R_MOON + 100e3
    st = circular_orbit_state(r, 1.2, primary="moon")
    earth = np.array([st[0] + 1.0, st[1], st[3], st[4]])
    a = cf.osculating_lunar(earth)
    assert a["radius_km"] == pytest.approx(r / 1e3, abs=1e-6)
    assert a["eccentricity"] < 1e-9 and a["prograde"]
    assert a["periapsis_alt_km"] == pytest.approx(100.0, abs=1e-6) == pytest.approx(a["apoapsis_alt_km"], abs=1e-6)
    retro = circular_orbit_state(r, 1.2, primary="moon", prograde=False)
    assert not cf.osculating_lunar(np.array([retro[0] + 1.0, retro[1], retro[3], retro[4]]))["prograde"]
    x0 = circular_orbit_state(20000e3, 0.0)[[0, 1, 3, 4]]
    times = np.linspace(0.0, 0.5, 11) * EARTH_MOON.TIME
    res = cf.FlightResult(success=False, status=Status.SOLVER_FAILED, message="", steering="free",
                          target=cf.Target(6693e3, r, 1e-2), times=times, states=np.tile(x0, (11, 1)),
                          controls=np.zeros((10, 2)), phases=np.zeros(10, int), names=("arc",),
                          durations=np.array([times[-1]]), substeps=8)
    end, defects, lowest = cf.fly(res)
    full = lambda s: np.array([s[0], s[1], 0.0, s[2], s[3], 0.0])  # noqa: E731
    assert jacobi(full(end)) == pytest.approx(jacobi(full(x0)), rel=1e-10)
    assert np.all(np.isfinite(defects)) and lowest[0] > 13000.0


def test_bad_input_is_named():
    times = np.linspace(0.0, 1e5, 5)
    good = dict(times=times, states=np.ones((5, 4)), controls=np.zeros((4, 2)), phases=np.zeros(4, int),
                bounds=[(1e4, 2e5)])
    cf.FlightGuess(**good)
    with pytest.raises(ValueError, match="increase"):
        cf.FlightGuess(**{**good, "times": times[::-1]})
    with pytest.raises(ValueError, match="finite"):
        cf.FlightGuess(**{**good, "states": np.full((5, 4), np.nan)})
    with pytest.raises(ValueError, match="size"):
        cf.FlightGuess(**{**good, "controls": np.zeros((3, 2))})
    g = cf.FlightGuess(**good)
    with pytest.raises(ValueError, match="steering"):
        cf.solve(cf.Target(6693e3, 1838e3, 1e-2), g, steering="sideways")
    with pytest.raises(ValueError, match="max_accel"):
        cf.solve(cf.Target(6693e3, 1838e3, -1.0), g)
    with pytest.raises(ValueError, match="substeps"):
        cf.solve(cf.Target(6693e3, 1838e3, 1e-2), g, substeps=0)
    for side, steering in ((-0.1, "free"), (1.5, "free"), (math.nan, "free"), (0.0, "tangential")):
        with pytest.raises(ValueError, match="side"):
            cf.solve(cf.Target(6693e3, 1838e3, 1e-2), g, steering=steering, side=side)
    with pytest.raises(ValueError, match="mesh_rounds"):
        cf.solve(cf.Target(6693e3, 1838e3, 1e-2), g, mesh_rounds=0)
    for seconds in (0.0, -5.0, math.nan, True):
        with pytest.raises(ValueError, match="max_seconds"):
            cf.solve(cf.Target(6693e3, 1838e3, 1e-2), g, max_seconds=seconds)


def test_a_flight_is_the_start_of_the_next():
    """A result as the next solve's guess keeps its mesh, states and thrust: a tangential
    control becomes the vector along its interval's first velocity."""
    x0 = circular_orbit_state(20000e3, 0.0)[[0, 1, 3, 4]]
    times = np.linspace(0.0, 0.5, 5) * EARTH_MOON.TIME
    states = np.tile(x0, (5, 1))
    res = cf.FlightResult(success=False, status=Status.CONVERGED, message="", steering="tangential",
                          target=cf.Target(6693e3, 1838e3, 1e-2), times=times, states=states,
                          controls=np.column_stack([[0.5, -0.5, 0.0, 1.0], np.zeros(4)]),
                          phases=np.zeros(4, int), names=("arc",), durations=np.array([times[-1]]), substeps=8)
    assert res.converged
    g = res.as_guess()
    v = x0[2:] / np.hypot(*x0[2:])
    assert np.allclose(g.controls, np.outer([0.5, -0.5, 0.0, 1.0], v))
    assert np.array_equal(g.times, times) and np.array_equal(g.states, states)
    assert g.bounds == [(times[-1], times[-1])]
    assert cf.FlightResult(**{**res, "status": Status.SOLVER_FAILED}).converged is False


def test_laws_are_a_leading_and_a_trailing_block():
    """Law intervals stand before and after the optimised ones, never between them, and some
    interval is optimised; a result's law intervals fly the tangential law whatever its steering."""
    times = np.linspace(0.0, 1e5, 6)
    good = dict(times=times, states=np.ones((6, 4)), controls=np.zeros((5, 2)), phases=np.zeros(5, int),
                bounds=[(1e4, 2e5)])
    assert cf._law_blocks(cf.FlightGuess(**good, laws=np.array([1, 0, 0, 0, 1], bool)).laws) == (1, 4)
    assert cf._law_blocks(cf.FlightGuess(**good).laws) == (0, 5)
    for bad in ([0, 1, 0, 0, 0], [1, 1, 1, 1, 1], [1, 0, 1, 0, 1]):
        with pytest.raises(ValueError, match="laws"):
            cf.FlightGuess(**good, laws=np.array(bad, bool))
    with pytest.raises(ValueError, match="laws"):
        cf.FlightGuess(**good, laws=np.ones(3, bool))
    res = cf.FlightResult(success=False, status=Status.CONVERGED, message="", steering="free",
                          target=cf.Target(6693e3, 1838e3, 1e-2), times=times, states=np.ones((6, 4)),
                          controls=np.zeros((5, 2)), phases=np.zeros(5, int), names=("arc",),
                          durations=np.array([1e5]), substeps=8, laws=np.array([1, 0, 0, 0, 0], bool),
                          arrival={}, mesh=[])
    assert [res.steering_of(k) for k in (0, 1)] == ["tangential", "free"]
    assert cf.from_record(res.record()).laws.tolist() == [True, False, False, False, False]


def _law_guess(target: cf.Target, s: float):
    """A three-phase guess whose spirals are themselves the tangential law at ``s``: the escape
    flown from the initial orbit at 0.4 rad for two turns, the capture flown back from the lunar
    orbit at 1.1 rad for two, each on 80 intervals, and a 10-interval arc between them."""
    from scipy.integrate import solve_ivp

    u = EARTH_MOON
    r0, rf = target.r_initial / u.L, target.r_final / u.L
    y0 = np.asarray(cf.ca.DM(cf._circular(r0, 0.4, 1.0 - cf.MU_RATIO, True))).ravel()
    te, tc = 2 * 2 * math.pi * r0 ** 1.5, 2 * 2 * math.pi * (rf ** 3 / cf.MU_RATIO) ** 0.5
    c = np.array([s, 0.0])
    esc = solve_ivp(lambda _t, y: cf._rhs_numpy("tangential", y, c), (0.0, te), y0, method="DOP853", rtol=1e-12,
                    atol=1e-13, dense_output=True)
    cap = solve_ivp(lambda _t, y: cf._rhs_numpy("tangential", y, -c), (0.0, -tc),
                    cf.lunar_orbit_state(target, 1.1), method="DOP853", rtol=1e-12, atol=1e-13, dense_output=True)
    t_e, t_c = np.linspace(0.0, te, 81), np.linspace(-tc, 0.0, 81)
    arc = np.linspace(0.0, 0.2, 11)
    states = np.vstack([esc.sol(t_e).T, esc.sol(te).T + 0.0 * arc[1:, None], cap.sol(t_c).T[1:]])
    times = np.concatenate([t_e, te + arc[1:], te + 0.2 + tc + t_c[1:]]) * u.TIME
    v = states[:-1, 2:4] / np.linalg.norm(states[:-1, 2:4], axis=1)[:, None]
    sign = np.concatenate([np.ones(80), np.zeros(10), -np.ones(80)])
    phases = np.repeat([0, 1, 2], [80, 10, 80])
    return cf.FlightGuess(times, states, s * sign[:, None] * v, phases, [(0.0, 1e9)] * 3)


def test_a_spirals_inner_turns_become_laws_that_meet_the_rest():
    """Over its budget of optimised intervals a guess keeps the arc and the spirals' outer turns
    and flies the inner ones as the tangential law (outer.law_bodies): on a guess whose spirals
    are that law, the laws found start where it does (the initial orbit at 0.4 rad, the lunar
    orbit at 1.1 rad), last as long and end at its states to a metre; under the budget the guess
    is unchanged."""
    from shaping.missions.earthmoon.outer import law_bodies

    target = cf.Target(6693e3, R_MOON + 100e3, 0.05)
    s = target.max_accel / EARTH_MOON.A
    g = _law_guess(target, s)
    assert law_bodies(g, target, collocated=50, most=170) is g
    lg = law_bodies(g, target, collocated=50, most=169)
    assert lg.laws.tolist() == [True] + [False] * 50 + [True]
    assert math.atan2(lg.states[0][1], lg.states[0][0]) == pytest.approx(0.4, abs=1e-8)
    assert cf._polar(lg.states[-1], True) == pytest.approx(1.1, abs=1e-8)
    assert lg.times[1] == pytest.approx(g.times[60], rel=1e-8)
    assert lg.times[-1] - lg.times[-2] == pytest.approx(g.times[-1] - g.times[110], rel=1e-8)
    laws = cf._Laws(target, lg, s)
    m = EARTH_MOON.L
    assert np.linalg.norm(laws.start[:2] - g.states[60][:2]) * m < 1.0
    assert np.linalg.norm(laws.end[:2] - g.states[110][:2]) * m < 1.0
    assert laws.time[0] == pytest.approx(g.times[60], rel=1e-8) and laws.time[1] == 0.0


def test_the_tangential_mesh_halves_where_the_law_departs_from_the_free_flight():
    """outer.continuous's last stage starts on ``law_mesh``: a free flight whose thrust lies along
    each interval's first velocity (two turns of a low orbit on 8 intervals, a quarter turn
    each, then 40 on 1/40 turns), with the first interval a law. The intervals whose tangential
    flight misses the next state by more than the tolerance are halved, the law and the short
    intervals kept; the halved guess is still the free flight (each interval flown free meets
    the next state) over the same time, and the law's defects shrink."""
    from scipy.integrate import solve_ivp

    u = EARTH_MOON
    r0 = 6693e3 / u.L
    y = np.asarray(cf.ca.DM(cf._circular(r0, 0.4, 1.0 - cf.MU_RATIO, True))).ravel()
    turn = 2.0 * math.pi * r0**1.5
    steps = np.concatenate([np.full(8, turn / 4.0), np.full(40, turn / 40.0)])
    times, states, controls = [0.0], [y], []
    for h in steps:
        c = 5.0 * y[2:4] / np.linalg.norm(y[2:4])
        y = solve_ivp(lambda _t, s, c=c: cf._rhs_numpy("free", s, c), (0.0, h), y, method="DOP853", rtol=1e-12,
                      atol=1e-13).y[:, -1]
        times.append(times[-1] + h)
        states.append(y)
        controls.append(c)
    laws = np.zeros(48, bool)
    laws[0] = True
    g = cf.FlightGuess(np.array(times) * u.TIME, np.array(states), np.array(controls), np.zeros(48, int),
                       [(0.0, 1e9)], ("escape",), laws)
    d = cf.law_defects(g)
    assert np.all(d[:8] > 1e-3) and np.all(d[8:] < 1e-3)
    m = cf.law_mesh(g, rounds=1)
    assert len(m.controls) == 48 + 7 and m.laws.tolist() == [True] + [False] * 54
    assert m.times[-1] == pytest.approx(g.times[-1], rel=1e-14)
    t_c = m.times / u.TIME
    for k in range(len(m.controls)):
        end = solve_ivp(lambda _t, s, c=m.controls[k]: cf._rhs_numpy("free", s, c), (t_c[k], t_c[k + 1]),
                        m.states[k], method="DOP853", rtol=1e-12, atol=1e-13).y[:, -1]
        assert np.max(np.abs(end - m.states[k + 1])) < 1e-9
    assert np.max(cf.law_defects(m)[1:]) < np.max(d[1:])


@pytest.fixture(scope="module")
def case_1():
    from shaping.missions.earthmoon import load_case, solve

    return solve(load_case("earth-moon-1"))


@pytest.mark.slow
def test_case_1_flies_as_one_trajectory_to_the_lunar_orbit(case_1):
    """Case 1 (Taheri 2014, Table 5.6: 6.878 d): the phases made one trajectory reach the 100 km
    lunar orbit from the 315 km Earth orbit in one forward flight, within 1 km in radius, e below
    0.005, above 50 km, within the limit; shorter than the shaped phases alone."""
    r = case_1
    f = r.flights["free-steering"]
    assert r.success and f.success, f.message
    a = f.arrival
    assert abs(a["radius_error_km"]) < 1.0 and a["eccentricity"] < 0.005 and a["periapsis_alt_km"] > 50.0
    assert f.peak_ratio <= 1.0 + 1e-6
    assert f.tof_days <= r.tof_days + 1e-6 and f.tof_days < 6.878


@pytest.mark.slow
def test_case_1_flies_the_dissertations_problem_as_one_trajectory(case_1):
    """The dissertation's problem (Taheri 2014, eq. (5.5): the thrust along or against the
    rotating velocity in every phase; eq. (5.26): the spirals within 0.8-1.0 of their escape
    times) flies as one trajectory too, from the best outer point within those bounds; its
    time is at most Table 5.6's 6.878 d."""
    from shaping.missions.earthmoon import load_case

    f = case_1.flights["dissertation"]
    assert f.success and f.steering == "tangential", f.message
    a = f.arrival
    assert abs(a["radius_error_km"]) < 1.0 and a["eccentricity"] < 0.005 and a["periapsis_alt_km"] > 50.0
    assert f.peak_ratio <= 1.0 + 1e-6 and f.tof_days <= 6.878
    te, tc = load_case("earth-moon-1").escape_times()
    for d, t in ((f.durations[0], te), (f.durations[2], tc)):
        assert 0.8 - 1e-6 <= d / t <= 1.0 + 1e-6


@pytest.mark.slow
@pytest.mark.parametrize("problem", ["free-steering", "dissertation"])
def test_an_exported_case_1_flight_satisfies_its_own_equations_and_meets_the_lunar_orbit(case_1, tmp_path, problem):
    """The CSV of case 1's continuous flight, read alone: its velocity is the derivative of its
    positions, its thrust what the Earth-centred inertial equations of the two primaries need
    (the Moon on its circle in the file's ICRF axes), and its last row on the lunar orbit."""
    from shaping.export import write_earth_moon_csv
    from shaping.missions.earthmoon import EPOCH, load_case

    f = case_1.flights[problem]
    path = write_earth_moon_csv(f, tmp_path / "flight.csv", EPOCH, step=60.0)
    v_err, resid, (rr, e) = _file_equations(path, EPOCH)
    # central differences over +-60 s of a 91-minute orbit: O(h^2) = 1e-3 relative at most
    assert v_err < 2e-4
    assert resid < 0.02 * load_case("earth-moon-1").max_accel
    assert abs(rr - load_case("earth-moon-1").r_final) < 1e3 and e < 0.005


def _file_equations(path, epoch: float):
    """An exported Earth-Moon CSV read alone: the median relative error of its velocity against
    its positions' central differences, the median of |thrust - what the Earth-centred inertial
    equations of the two primaries need| (m/s^2; the Moon on its circle in the file's axes), and
    the last row's distance from the Moon (m) and eccentricity about it."""
    import csv

    from shaping.models.cr3bp import MU_RATIO

    rows = list(csv.reader(line for line in path.read_text().splitlines() if not line.startswith("#")))
    data = np.array([[float(v) for v in row[:11]] for row in rows[1:]])
    t, pos, vel, thr = data[:, 0], data[:, 2:5], data[:, 5:8], data[:, 8:11]
    u = EARTH_MOON
    axes = cf.moon_axes(epoch)
    ang = t / u.TIME
    moon = np.column_stack([np.cos(ang), np.sin(ang), 0.0 * ang]) @ axes.T * u.L
    mu_e, mu_m = (1.0 - MU_RATIO) * u.L**3 / u.TIME**2, MU_RATIO * u.L**3 / u.TIME**2

    def gravity(p, m):
        d = p - m
        return (-mu_e * p / np.linalg.norm(p, axis=1)[:, None] ** 3
                - mu_m * (d / np.linalg.norm(d, axis=1)[:, None] ** 3 + m / np.linalg.norm(m, axis=1)[:, None] ** 3))

    inner = np.flatnonzero((np.diff(t, prepend=-1) > 1.0) & (np.diff(t, append=np.inf) > 1.0))[1:-1]
    inner = inner[(t[inner + 1] - t[inner] > 30.0) & (t[inner] - t[inner - 1] > 30.0)]
    dt_f, dt_b = t[inner + 1] - t[inner], t[inner] - t[inner - 1]
    fd_v = (pos[inner + 1] - pos[inner - 1]) / (dt_f + dt_b)[:, None]
    fd_a = (vel[inner + 1] - vel[inner - 1]) / (dt_f + dt_b)[:, None]
    speed = np.linalg.norm(vel[inner], axis=1)
    need = fd_a - gravity(pos[inner], moon[inner])
    rel = pos[-1] - moon[-1]
    w = vel[-1] - np.cross(axes[:, 2] / u.TIME, moon[-1])  # the Moon's own velocity removed
    rr = np.linalg.norm(rel)
    e = np.linalg.norm(((w @ w) - mu_m / rr) * rel - (rel @ w) * w) / mu_m
    return (float(np.median(np.linalg.norm(fd_v - vel[inner], axis=1) / speed)),
            float(np.median(np.linalg.norm(need - thr[inner], axis=1))), (float(rr), float(e)))


def test_an_exported_law_interval_thrusts_along_the_velocity(tmp_path):
    """A flight's law interval is written as the tangential law it flies (the thrust along the
    rotating velocity, its signed magnitude the control), its free interval as its thrust: the
    CSV's thrust is what its own motion needs in both."""
    from shaping.export import write_earth_moon_csv
    from shaping.missions.earthmoon import EPOCH

    a = 0.02 / EARTH_MOON.A
    x0 = circular_orbit_state(20000e3, 0.0)[[0, 1, 3, 4]]
    times = np.array([0.0, 0.3, 0.6]) * EARTH_MOON.TIME
    res = cf.FlightResult(success=True, status=Status.CONVERGED, message="", steering="free",
                          target=cf.Target(6693e3, 1838e3, 0.02), times=times, states=np.tile(x0, (3, 1)),
                          controls=np.array([[a, 0.0], [0.0, -0.5 * a]]), phases=np.array([0, 1]),
                          names=("escape", "arc"), durations=np.diff(times), substeps=8,
                          laws=np.array([True, False]), arrival={}, mesh=[])
    path = write_earth_moon_csv(res, tmp_path / "law.csv", EPOCH, step=60.0)
    v_err, resid, _ = _file_equations(path, EPOCH)
    assert v_err < 1e-5 and resid < 1e-3 * 0.02
    rows = [line.split(",") for line in path.read_text().splitlines() if not line.startswith("#")][1:]
    data = np.array([[float(v) for v in row[:11]] for row in rows])
    law = data[:, 0] < times[1] - 1.0
    pos, vel, thr = data[law, 2:5], data[law, 5:8], data[law, 8:11]
    v_rot = vel - np.cross(cf.moon_axes(EPOCH)[:, 2] / EARTH_MOON.TIME, pos)  # the rotating frame's velocity
    sin = np.linalg.norm(np.cross(thr, v_rot), axis=1) / (np.linalg.norm(thr, axis=1) * np.linalg.norm(v_rot, axis=1))
    assert np.max(sin) < 1e-9 and np.allclose(np.linalg.norm(thr, axis=1), 0.02, rtol=1e-9)


def _coasting_record() -> dict:
    """The record of a short coast on a 20,000 km orbit, marked as a flight that flies (for the
    export path; what flies is checked by the slow case-1 tests)."""
    x0 = circular_orbit_state(20000e3, 0.0)[[0, 1, 3, 4]]
    times = np.linspace(0.0, 0.3, 7) * EARTH_MOON.TIME
    res = cf.FlightResult(success=True, status=Status.CONVERGED, message="", steering="free",
                          target=cf.Target(6693e3, R_MOON + 100e3, 1e-2), times=times, states=np.tile(x0, (7, 1)),
                          controls=np.zeros((6, 2)), phases=np.array([0, 0, 1, 1, 2, 2]),
                          names=("escape", "intermediate", "capture"),
                          durations=np.diff(times)[[0, 2, 4]] * 2, substeps=8, arrival={}, mesh=[])
    return {"kind": "earth-moon-flight", "scenario": "earth-moon-1", "problem": "free-steering",
            "epoch_jd_tdb": 2461000.5, **res.record()}


def test_shaping_export_writes_an_earth_moon_flight_from_its_file(tmp_path):
    """``shaping export flight-<problem>.json`` rebuilds the flight from its record and writes
    CSV and OEM; the CSV starts at the record's first state (Earth-centred ICRF axes)."""
    import json

    from shaping.cli import main
    from shaping.core.io import write_json

    rec = _coasting_record()
    path = write_json(tmp_path / "flight-free-steering.json", rec)
    flight = cf.from_record(json.loads(path.read_text()))
    assert np.array_equal(flight.states, np.asarray(rec["states"])) and flight.steering == "free"
    assert main(["export", str(path), "--format", "csv,oem", "--step", "600"]) == 0
    rows = [ln for ln in path.with_suffix(".csv").read_text().splitlines() if not ln.startswith("#")]
    first = np.array([float(v) for v in rows[1].split(",")[2:8]])
    assert np.linalg.norm(first[:3]) == pytest.approx(20000e3, rel=1e-12)
    assert "CCSDS_OEM_VERS = 2.0" in path.with_suffix(".oem").read_text()


@pytest.mark.parametrize(("change", "field"), [
    ({"steering": "sideways"}, "result.steering"),
    ({"target": {"r_initial_m": 6693e3, "r_final_m": 1.8e6, "max_accel_m_s2": -1.0}}, "result.target.max_accel_m_s2"),
    ({"states": [[float("nan")] * 4] * 7}, "result.states"),
    ({"times_s": [0.0, 1.0]}, "result.states"),
    ({"phases": "abc"}, "result.phases"),
    ({"substeps": 0}, "result.substeps"),
    ({"status": 99}, "result.status"),
    ({"epoch_jd_tdb": None}, "result.epoch_jd_tdb"),
    ({"success": False}, "result.success"),
])
def test_a_bad_earth_moon_flight_file_names_the_field_and_writes_nothing(tmp_path, capsys, change, field):
    import json

    from shaping.cli import main

    path = tmp_path / "flight.json"
    path.write_text(json.dumps({**_coasting_record(), **change}))
    assert main(["export", str(path), "--format", "csv"]) == 2
    assert field in capsys.readouterr().err
    assert not path.with_suffix(".csv").exists()
