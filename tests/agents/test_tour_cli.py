"""``shaping-rl tour``: evaluate a baseline with a settings file, refine the best tour's legs by
the GPM and fly them, and bad input named."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from agents.cli import main
from agents.tour import load_settings
from envs.tour import settings_of

ROOT = Path(__file__).resolve().parents[2]

SMALL = """candidates: 3
tof_days: [500, 700]
stay_days: [30]
mission_days: 1600
"""


def test_shipped_settings_file_is_the_defaults():
    assert load_settings(str(ROOT / "configs" / "rl" / "tour.yaml")) == settings_of(None)


def test_evaluate_then_refine(tmp_path, capsys):
    cfg = tmp_path / "small.yaml"
    cfg.write_text(SMALL)
    out, png = tmp_path / "tours.json", tmp_path / "best.png"
    assert main(["tour", "evaluate", "greedy", "--n", "2", "--settings", str(cfg), "--out", str(out),
                 "--plot", str(png), "--json", "--no-progress"]) == 0
    got = json.loads(capsys.readouterr().out)
    assert got["summary"]["n"] == 2 and got["best"]["bodies"] >= 1
    assert png.stat().st_size > 0 and json.loads(out.read_text())["tours"]
    # every leg of the best tour refined by the GPM and flown (the must-show's 10 km), and the
    # propellant from the legs' delta-V equal to the tour's accounting
    assert main(["tour", "refine", str(out), "--out", str(tmp_path / "legs"), "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["all_fly"] and rep["propellant_agrees"]
    for leg in rep["legs"]:
        assert leg["gpm_success"] and leg["flight_miss_km"] < 10.0
        # the GPM refines the shape: never above it (Fan et al. 2020, Table 1: GPM below Bezier)
        assert leg["gpm_delta_v_km_s"] <= leg["shape_delta_v_km_s"] * (1 + 1e-6)
        assert leg["refine_shape_delta_v_km_s"] == pytest.approx(leg["shape_delta_v_km_s"], rel=1e-3)


@pytest.mark.parametrize("text, field", [("candidates: 0\n", "candidates"), ("speed: 3\n", "tour.speed"),
                                         ("spacecraft: {isp_s: -1}\n", "spacecraft.isp_s"), ("[1, 2]\n", "table")])
def test_bad_settings_file(tmp_path, capsys, text, field):
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(text)
    assert main(["tour", "evaluate", "random", "--n", "1", "--settings", str(cfg), "--no-progress"]) == 2
    assert field in capsys.readouterr().err


def test_bad_policy_and_files(tmp_path, capsys):
    assert main(["tour", "evaluate", "clever", "--n", "1", "--no-progress"]) == 2
    assert "policy" in capsys.readouterr().err
    assert main(["tour", "evaluate", "random", "--n", "0", "--no-progress"]) == 2
    assert "n:" in capsys.readouterr().err
    assert main(["tour", "refine", str(tmp_path / "none.json")]) == 2
    assert "TOURS" in capsys.readouterr().err
