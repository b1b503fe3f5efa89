"""Issue 8: revolution search, the relaxed-limit route, adaptive mesh, fast infeasibility and
the literature benchmark set (shaping.strategies.revolutions, shaping.strategies.pipeline)."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from shaping import BoundaryModel, ConfigError, ShapingProblem, builtin_scenarios, load_scenario, parse_scenario
from shaping.cli import main
from shaping.solvers.refine import GPMProblem
from shaping.solvers.verify import segment_errors
from shaping.strategies.pipeline import _start, adapt_mesh, as_guess, refine, split_breaks
from shaping.strategies.revolutions import search

# Jiang, Baoyin & Li, JGCD 35(1), 2012 (indirect optimum; the values pykep's TOPS set records):
# final mass in kg of the fixed-time (1000 d) Earth-Venus rendezvous, 1500 kg, 0.33 N, Isp 3800 s.
JIANG_FINAL_MASS_KG = {2: 1036.32, 3: 1290.57, 4: 1259.69, 5: 1006.55}
#: issue 8: "final mass within 0.5 %"
JIANG_REL = 0.005
# Fan et al. 2020, Table 2 (GPM row): 11.254 km/s; issue 8: "<= 11.254 x 1.01 with verification < 10 km"
FAN_ED_GPM_DV_KM_S = 11.254


def test_revolution_classes_cover_eq5_and_its_neighbours():
    bm = BoundaryModel(load_scenario("earth-mars").with_transfer(n_rev="auto").transfer)
    classes = bm.revolution_classes()
    assert classes[0] == bm.n_rev  # eq. (5) first
    assert {bm.n_rev - 1, bm.n_rev, bm.n_rev + 1} <= set(classes)
    # 500-1500 days between 1 and 1.52 AU: up to 4 revolutions at the Earth's mean motion, plus one
    assert max(classes) >= 4 and min(classes) == 0


def test_search_picks_the_best_class_where_eq5_does_not():
    # Constructed: Earth-Mars with the time of flight fixed at 1400 days. Eq. (5) says 3
    # revolutions; solving each class says 2 is cheapest (about 6.03 against 7.12 km/s).
    sc = load_scenario("earth-mars")
    tr = replace(sc.transfer, tof_days=(1400.0, 1400.0), n_rev="auto")
    shape = sc.problem("bezier")
    assert BoundaryModel(tr).n_rev == 3
    fixed = {}
    for k in (1, 2, 3, 4):
        r = ShapingProblem(replace(tr, n_rev=k), shape.shape, shape.options).solve()
        fixed[k] = r.delta_v if r.success else math.inf
    best_fixed = min(fixed, key=fixed.get)
    assert best_fixed == 2
    found = search(tr, shape.shape, shape.options)
    assert found.success and found.n_rev_class == best_fixed
    assert found.delta_v == pytest.approx(fixed[best_fixed], rel=1e-9)
    rows = {c["n_rev"]: c for c in found.n_rev_candidates}
    assert {2, 3} <= set(rows) and rows[2]["success"]
    assert all(set(c) >= {"n_rev", "success", "delta_v_km_s", "message"} for c in rows.values())


def test_solve_auto_json_lists_the_candidates(tmp_path, capsys):
    code = main(["solve", "earth-mars", "--n-rev", "auto", "--json", "--no-plots", "--out", str(tmp_path)])
    payload = json.loads(capsys.readouterr().out)
    assert code == 0 and payload["success"]
    cands = payload["n_rev_candidates"]
    assert [c["n_rev"] for c in cands] == sorted(c["n_rev"] for c in cands)
    best = min(c["delta_v_km_s"] for c in cands if c["success"] and not c["screen_only"])
    assert payload["delta_v_km_s"] == pytest.approx(best)
    assert payload["n_rev"] == 1  # Fan et al. 2020, Table 1: one revolution
    assert json.loads((tmp_path / "result.json").read_text())["n_rev_candidates"] == cands


@pytest.mark.parametrize("value", [-1, 1.5, "sometimes", True])
def test_bad_n_rev_in_a_config_names_the_field(value):
    data = {"transfer": {"departure": "earth", "arrival": "mars", "departure_jd": 2461102.0, "tof_days": 900,
                         "n_rev": value}, "shape": {"order": {"r": 5, "theta": 5, "z": 4}}}
    with pytest.raises(ConfigError, match=r"transfer\.n_rev"):
        parse_scenario(data)


@pytest.mark.parametrize("value", ["-1", "1.5", "sometimes"])
def test_bad_n_rev_on_the_command_line_names_the_option(value, tmp_path, capsys):
    assert main(["solve", "earth-mars", f"--n-rev={value}", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "n-rev" in err and value in err and "Traceback" not in err
    assert not any(tmp_path.iterdir())


def test_unreachable_limit_is_reported_quickly_with_the_multiple_needed():
    # Earth-Mars at 1e-6 m/s^2 (issue 8): the limit gives at most 0.13 km/s over 1500 days.
    p = load_scenario("earth-mars").with_transfer(max_accel=1e-6).problem("bezier")
    r = p.solve()
    assert not r.success and r.status == 2
    assert "x a_max" in r.message and "at least" in r.message
    assert r.limit_multiple_needed > 10
    assert r.nit < 1000  # one solve without the limit, none of the thrust-limited starts


def test_relaxed_route_when_the_limited_shape_fails():
    # Jiang et al. 2012, 2 revolutions: the thrust-limited Bezier shape leaves the physical
    # domain; the pipeline solves it with the limit removed and a radius floor instead.
    sc = load_scenario("jiang-earth-venus-2rev")
    shaped = sc.problem("bezier").solve()
    assert not shaped.success
    gpm = sc.gpm_problem()
    guess, route, used = _start(gpm, shaped)
    assert route == ["relaxed shape"] and guess.kind == "relaxed shape"
    assert used.success and used.problem.a_max is None
    bm = used.problem.boundary
    floor = 0.5 * min(bm.departure[0], float(bm.arrival_state(bm.tof_ref)[0]))
    st = used.cylindrical(np.linspace(0.0, used.tof, 400))
    assert st[:, 0].min() / 1.495978707e11 >= floor * (1 - 1e-3)  # the floor holds (nodes; dense within 0.1 %)
    assert gpm.peak_control(guess) > gpm.limit_of(guess)  # the GPM, not the guess, enforces the limit


def test_split_breaks_halves_the_worst_segments():
    b = np.linspace(0.0, 1.0, 5)
    out = split_breaks(b, np.array([1.0, 100.0, 30.0, 2.0]))
    np.testing.assert_allclose(out, [0.0, 0.25, 0.375, 0.5, 0.625, 0.75, 1.0])


def test_adaptive_mesh_reduces_the_verification_error():
    sc = load_scenario("earth-mars")
    shaped = sc.problem("bezier").solve()
    gpm = sc.gpm_problem(segments=4)  # 4 x 10 misses Mars by about 230 km (docs/benchmarks.md)
    coarse = gpm.solve(gpm.guess_from_shaping(shaped))
    assert coarse.success
    before = coarse.verification.position_error_km
    errors = segment_errors(coarse)
    assert errors.shape == (4,) and np.all(errors >= 0)
    fine = adapt_mesh(coarse)
    after = fine.verification.position_error_km
    assert fine.success and after < before / 10 and after <= fine.problem.options.mesh_tol_km
    assert fine.problem.K > 4 and len(fine.mesh_history) >= 2
    assert fine.delta_v / 1e3 == pytest.approx(5.674, rel=0.005)  # Fan et al. 2020, Table 1 GPM row


def test_literature_problems_are_built_in():
    assert {f"jiang-earth-venus-{n}rev" for n in (2, 3, 4, 5)} <= set(builtin_scenarios())
    for n, mf in JIANG_FINAL_MASS_KG.items():
        sc = load_scenario(f"jiang-earth-venus-{n}rev")
        assert sc.reference["indirect"]["final_mass_kg"] == pytest.approx(mf, abs=0.01)
        assert sc.transfer.n_rev == n and sc.refine.problem == "min-fuel"


@pytest.mark.slow
@pytest.mark.parametrize("n", sorted(JIANG_FINAL_MASS_KG))
def test_jiang_earth_venus_default_pipeline(n):
    r = refine(load_scenario(f"jiang-earth-venus-{n}rev"))
    assert r.success, r.message
    assert r.final_mass == pytest.approx(JIANG_FINAL_MASS_KG[n], rel=JIANG_REL)
    assert r.verification.position_error_km < 10.0
    assert r.max_thrust <= 0.33 * (1 + 1e-6)


@pytest.mark.slow
def test_earth_dionysus_default_pipeline_reaches_fan_gpm():
    r = refine(load_scenario("earth-dionysus"))
    assert r.success, r.message
    assert r.delta_v / 1e3 <= FAN_ED_GPM_DV_KM_S * 1.01
    assert r.verification.position_error_km < 10.0


@pytest.mark.slow
@pytest.mark.parametrize("name", builtin_scenarios())
def test_auto_is_no_worse_than_the_best_fixed_class(name):
    sc = load_scenario(name).with_transfer(n_rev="auto")
    if sc.transfer.dynamics.residual_objective:
        pytest.skip("a least-squares model (tangential thrust) minimises its residuals, not delta-V")
    p = sc.problem()
    found = search(sc.transfer, p.shape, p.options)
    best = math.inf
    for k in BoundaryModel(sc.transfer).revolution_classes():
        r = ShapingProblem(replace(sc.transfer, n_rev=k), p.shape, p.options).solve()
        if r.success:
            best = min(best, r.delta_v)
    if math.isfinite(best):
        assert found.success and found.delta_v <= best * (1 + 1e-6)
    else:
        assert not found.success


def test_refine_json_reports_route_mesh_and_candidates(tmp_path, capsys):
    code = main(["refine", "earth-mars", "--json", "--no-plots", "--out", str(tmp_path)])
    payload = json.loads(capsys.readouterr().out)
    assert code == 0 and payload["success"]
    assert payload["route"] == "shape"
    assert payload["mesh_history"][0]["segments"] == 8  # the scenario's [refine] mesh is the start
    assert payload["segments"] == len(payload["mesh_breaks"]) - 1
    assert payload["verify"]["position_error_km"] <= 5.0
    assert payload["delta_v_km_s"] == pytest.approx(5.674, rel=0.005)  # Fan et al. 2020, Table 1 GPM row


def test_gpm_problem_rejects_bad_breaks():
    tr = load_scenario("earth-mars").transfer
    for breaks in ([0.0, 0.5], [0.0, 0.6, 0.4, 1.0], [0.1, 1.0]):
        with pytest.raises(ValueError, match="breaks"):
            GPMProblem(tr, breaks=breaks)


def test_refine_stops_at_once_when_the_shaping_shows_the_limit_out_of_reach():
    sc = load_scenario("earth-mars").with_transfer(max_accel=1e-6)
    r = refine(sc)
    assert not r.success and r.status == 2 and r.nit == 0
    assert "out of reach" in r.message and "x a_max" in r.message
    assert r.summary()["success"] is False


def test_limit_homotopy_step_loosens_the_bound_but_reports_the_real_limit():
    sc = load_scenario("earth-mars")
    shaped = sc.problem("bezier").solve()
    gpm = sc.gpm_problem()
    guess = gpm.guess_from_shaping(shaped)
    loose = gpm.solve(guess, limit_scale=1.5, check=False)
    assert loose.success
    assert 1.0 + 1e-3 < loose.max_accel_ratio <= 1.5 * (1 + 1e-6)  # ratio against the real limit
    # controls scaled into the real limit, T free at once (held at the looser optimum's shorter T, the
    # tighter problem has no solution)
    tight = gpm.solve(as_guess(loose, bound=gpm.limit_of(guess)), fix_tof_first=False)
    assert tight.success and tight.max_accel_ratio <= 1 + 1e-6
    assert tight.delta_v > loose.delta_v
    with pytest.raises(ValueError, match="limit_scale"):
        gpm.solve(guess, limit_scale=-1.0)


def test_objective_homotopy_min_dv_twin_seeds_min_fuel():
    # Taheri 2014 Table 4.2 (GPOPS): 5.7077 km/s with T_max 0.15 N on 1000 kg; the min-dV twin
    # flies a_max = F_max / m0 = 1.5e-4 m/s^2, which the min-fuel spacecraft can always meet.
    from shaping.strategies.pipeline import _min_dv_twin

    sc = load_scenario("earth-mars-ffs")
    shaped = sc.problem("fourier").solve()
    gpm = sc.gpm_problem()
    guess = gpm.guess_from_shaping(shaped)
    twin = _min_dv_twin(gpm, guess)
    assert twin.options.problem == "min-dv" and twin.transfer.max_accel == pytest.approx(0.15 / 1000.0)
    np.testing.assert_array_equal(twin.breaks, gpm.breaks)
    mdv = twin.solve(twin.guess_from_shaping(shaped), check=False)
    assert mdv.success
    r = gpm.solve(gpm.guess_from_shaping(mdv, kind="shaping"))
    assert r.success, r.message
    assert r.delta_v / 1e3 == pytest.approx(5.7077, rel=0.02)
    assert r.delta_v <= mdv.delta_v * (1 + 1e-3)  # the mass drops, so the same thrust buys more


@pytest.mark.parametrize(("key", "value"), [("mesh_tol_km", -1.0), ("mesh_tol_km", "fine"), ("max_segments", 0),
                                            ("mesh_rounds", -2), ("segments", 0)])
def test_bad_mesh_settings_name_the_field(key, value):
    data = {"transfer": {"departure": "earth", "arrival": "mars", "departure_jd": 2461102.0, "tof_days": 900},
            "shape": {"order": {"r": 5, "theta": 5, "z": 4}}, "refine": {key: value}}
    with pytest.raises(ConfigError, match=rf"refine\.{key}"):
        parse_scenario(data)
