"""The `shaping` command."""

from __future__ import annotations

import json

from shaping.cli import main

REQUIRED = {"method", "success", "message", "delta_v_km_s", "tof_days", "n_rev", "accel_limit_m_s2",
            "peak_accel_m_s2", "max_accel_ratio", "max_accel_ratio_dense", "iterations", "solve_time_s",
            "departure_jd", "verify"}


def test_solve_json_default_scenario(tmp_path, capsys):
    code = main(["solve", "--json", "--plots", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    payload = json.loads(out)
    assert code == 0
    assert REQUIRED <= set(payload)
    assert payload["scenario"] == "earth-mars" and payload["method"] == "bezier"
    assert set(payload["verify"]) == {"position_error_km", "velocity_error_m_s", "approx_vs_de421"}
    assert set(payload["verify"]["approx_vs_de421"]) == {"departure_km", "arrival_km"}
    assert payload["verify"]["position_error_km"] < 10.0
    assert json.loads((tmp_path / "result.json").read_text())["delta_v_km_s"] == payload["delta_v_km_s"]
    for png in ("trajectory.png", "thrust.png"):
        data = (tmp_path / png).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000


def test_solve_table_fourier(tmp_path, capsys):
    code = main(["solve", "earth-mars", "--method", "fourier", "--no-plots", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert code == 0
    assert "fourier (orders 6/6/4, 90 nodes)" in out and "delta-V" in out
    assert not (tmp_path / "thrust.png").exists()


def test_bad_scenario_is_a_clear_error(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text('[transfer]\ndeparture = "earth"\narrival = "vulcan"\ntof_days = 900\ndeparture_jd = 2461102.0\n')
    assert main(["solve", str(bad), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "transfer.arrival: body: unknown body 'vulcan'" in err
    assert not (tmp_path / "o").exists()


REFINED = {"success", "message", "delta_v_km_s", "tof_days", "final_mass_kg", "iterations", "solve_time_s",
           "verify", "n_rev", "bound"}


def test_refine_json_has_guess_and_refined_keys(tmp_path, capsys):
    code = main(["refine", "earth-mars", "--bound", "components", "--json", "--plots", "--out", str(tmp_path)])
    payload = json.loads(capsys.readouterr().out)
    assert code == 0
    assert REFINED <= set(payload) and REQUIRED <= set(payload["guess"])
    assert payload["final_mass_kg"] is None and payload["bound"] == "components"
    assert payload["delta_v_km_s"] < payload["guess"]["delta_v_km_s"]  # Fan et al. Table 1: 5.674 < 5.705
    assert payload["verify"]["position_error_km"] < 1e3
    assert (tmp_path / "refined.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_n_rev_option_replaces_the_scenarios(tmp_path, capsys):
    from shaping import load_scenario

    # n_rev = 2 against the scenario's 1 (n_rev = 0 from the papers' guess is rounding-sensitive:
    # it fails after 64 s on some machines' floating-point rounding, tests/rounding.py)
    assert main(["solve", "earth-mars", "--n-rev", "2", "--json", "--no-plots", "--out", str(tmp_path)]) in (0, 1)
    got = json.loads(capsys.readouterr().out)["delta_v_km_s"]
    want = load_scenario("earth-mars").with_transfer(n_rev=2).problem().solve().delta_v / 1e3
    assert got == want and got != load_scenario("earth-mars").problem().solve().delta_v / 1e3
    assert main(["refine", "earth-mars", "--n-rev", "-1", "--out", str(tmp_path / "o")]) == 2
    assert "n-rev" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_json_mode_writes_no_plots_unless_asked(tmp_path, capsys):
    assert main(["solve", "--json", "--out", str(tmp_path)]) == 0
    assert json.loads(capsys.readouterr().out)["success"]
    assert (tmp_path / "result.json").exists()
    assert not list(tmp_path.glob("*.png"))


def test_solve_geocentric_planar_scenario_with_plots(tmp_path, capsys):
    """A chapter-2 case (Taheri 2014, section 2.4.4) as a user runs it: table, JSON with the
    lowest altitude and the flown check, plots of the Earth-centred trajectory and signed T_a."""
    code = main(["solve", "leo-phasing-90", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert code == 0 and "lowest altitude" in out and "(7,200 s)" in out  # 8.924 TU
    data = json.loads((tmp_path / "result.json").read_text())
    assert data["model"] == "tangential-planar" and data["success"]
    assert data["radius_min_km"] - data["central_body_radius_km"] > 150.0
    assert data["verify"]["position_error_km"] < 6.4
    assert (tmp_path / "trajectory.png").stat().st_size > 0 and (tmp_path / "thrust.png").stat().st_size > 0
    assert main(["solve", "leo-geo-raising", "--json", "--no-plots", "--out", str(tmp_path / "r")]) == 0
    raising = json.loads(capsys.readouterr().out)
    assert raising["theta_f_rad"] > 14 * 3.14159  # seven whole turns, the final angle free


def test_refine_table_names_the_revolutions_flown():
    from shaping.tables import refine_table

    # a time-free refinement that started in class 1 and flies 2 revolutions (seen on a user's
    # Earth-Vesta transfer): the table says both, and that the class values are the starts'
    ver = {"position_error_km": 3.0, "velocity_error_m_s": 6e-5}
    guess = {"method": "bezier", "success": True, "delta_v_km_s": 11.11, "tof_days": 1272.6, "iterations": 60,
             "solve_time_s": 0.2, "verify": ver, "n_rev": 1}
    payload = {"guess": guess, "problem": "min-dv", "success": True, "message": "converged", "delta_v_km_s": 10.67,
               "tof_days": 1480.1, "final_mass_kg": None, "iterations": 49, "solve_time_s": 0.3, "verify": ver,
               "route": "shape", "segments": 14, "nodes": 10, "n_rev": 2,
               "refine_candidates": [{"n_rev": 1, "delta_v_km_s": 10.81}, {"n_rev": 2, "delta_v_km_s": 12.07}]}
    lines = refine_table(payload).splitlines()
    (flown,) = [ln for ln in lines if ln.startswith("N_rev (flown)")]
    assert flown.split()[-2:] == ["1", "2"]
    assert any(ln.startswith("classes refined (start)") and "1: 10.8100 km/s" in ln for ln in lines)


def test_list_shows_every_built_in_with_the_slow_ones_timed(capsys):
    """`shaping list` names the Earth-Moon cases too; those over a minute say how long."""
    from shaping.cli import SLOW_S, main

    assert main(["list", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)
    names = {r["name"] for r in rows}
    assert {"earth-mars", "earth-moon-1", "earth-moon-4"} <= names
    assert "leo-phasing-180" not in names  # a reproduction row of benchmarks/planar.py, no built-in
    slow = {r["name"] for r in rows if r["expected_time_s"] and r["expected_time_s"] > SLOW_S}
    assert {"earth-moon-2", "earth-moon-3", "earth-moon-4"} <= slow
    assert main(["list"]) == 0
    text = capsys.readouterr().out
    assert "earth-moon-4" in text and "slow: about" in text


def test_solve_goes_on_to_the_refinement_only_where_it_can_help():
    """`shaping solve` refines a failed shape when the GPM can pose the problem and the shaping
    did not show the limit out of reach (shaping.strategies.pipeline.refinable)."""
    from shaping.config import load_scenario
    from shaping.solvers.result import ShapingResult
    from shaping.solvers.status import Status
    from shaping.strategies.pipeline import UNREACHABLE, refinable

    jiang = load_scenario("jiang-earth-venus-2rev")
    failed = ShapingResult(success=False, status=Status.INVALID_SHAPE)
    assert refinable(jiang, failed)
    assert not refinable(jiang, ShapingResult(success=False, status=Status.INFEASIBLE,
                                              limit_multiple_needed=2 * UNREACHABLE))
    assert not refinable(load_scenario("leo-phasing-90"), failed)  # planar tangential: no GPM of that model
