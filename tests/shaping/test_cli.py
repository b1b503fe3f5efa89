"""The `shaping` command."""

from __future__ import annotations

import json

from shaping.cli import main

REQUIRED = {"method", "success", "message", "delta_v_km_s", "tof_days", "n_rev", "accel_limit_m_s2",
            "peak_accel_m_s2", "max_accel_ratio", "max_accel_ratio_dense", "iterations", "solve_time_s",
            "departure_jd", "verify"}


def test_solve_json_default_scenario(tmp_path, capsys):
    code = main(["solve", "--json", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    payload = json.loads(out)
    assert code == 0
    assert REQUIRED <= set(payload)
    assert payload["scenario"] == "earth-mars" and payload["method"] == "bezier"
    assert set(payload["verify"]) == {"position_error_km", "velocity_error_m_s"}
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
