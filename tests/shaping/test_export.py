"""Trajectory export (shaping.export): CSV and CCSDS OEM 2.0 read back by independent readers
and compared with the result's own states; bad requests named; nothing half written."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from shaping.export import (
    ExportError,
    ecliptic_to_eme2000,
    export,
    jd_to_iso_tdb,
)


def test_csv_round_trips(earth_mars_result, tmp_path):
    path = export(earth_mars_result, tmp_path / "t.csv", "csv", step=86400.0)
    head = path.read_text().splitlines()[:2]
    assert "ECLIPJ2000" in head[0] and "TDB" in head[0]
    data = np.loadtxt(path, delimiter=",", skiprows=2)
    t = data[:, 0]
    assert t[0] == 0.0 and t[-1] == pytest.approx(earth_mars_result.tof)
    np.testing.assert_allclose(np.diff(t[:-1]), 86400.0)
    np.testing.assert_allclose(data[:, 2:8], earth_mars_result.state(t), rtol=1e-15, atol=1e-6)
    np.testing.assert_allclose(data[:, 8:11], earth_mars_result.thrust(t), rtol=1e-15, atol=1e-20)
    assert data[:, 1] == pytest.approx(earth_mars_result.departure_jd + t / 86400.0, abs=1e-9)


def test_oem_kvn_and_xml_round_trip_with_the_oem_package(earth_mars_result, tmp_path):
    from oem import OrbitEphemerisMessage

    kvn = export(earth_mars_result, tmp_path / "t.oem", "oem", step=5 * 86400.0)
    xml = export(earth_mars_result, tmp_path / "t.oem.xml", "oem-xml", step=5 * 86400.0)
    text = kvn.read_text()
    assert "REF_FRAME = EME2000" in text and "TIME_SYSTEM = TDB" in text and "CENTER_NAME = SUN" in text
    t = np.append(np.arange(0.0, earth_mars_result.tof, 5 * 86400.0), earth_mars_result.tof)
    want = earth_mars_result.state(t)
    want_pos, want_vel = ecliptic_to_eme2000(want[:, :3]) / 1e3, ecliptic_to_eme2000(want[:, 3:]) / 1e3
    for f in (kvn, xml):
        states = list(OrbitEphemerisMessage.open(str(f)).states)
        assert len(states) == t.size
        got_pos = np.array([s.position for s in states])
        got_vel = np.array([s.velocity for s in states])
        np.testing.assert_allclose(got_pos, want_pos, rtol=1e-12, atol=1e-6)  # km: below a metre
        np.testing.assert_allclose(got_vel, want_vel, rtol=1e-12, atol=1e-12)
    # our own reading of the KVN data lines (independent of the package)
    rows = [ln.split() for ln in text.splitlines() if ln[:2] == "20" and "T" in ln.split()[0]]
    assert rows[0][0] == jd_to_iso_tdb(earth_mars_result.departure_jd)
    np.testing.assert_allclose(np.array(rows[-1][1:4], float), want_pos[-1], rtol=1e-15)


def test_ecliptic_to_eme2000_is_the_obliquity_rotation():
    v = np.array([[0.0, 0.0, 1.0], [1.0, 2.0, 3.0]])
    out = ecliptic_to_eme2000(v)
    eps = math.radians(23.4392911)  # 84381.448 arcsec
    assert out[0] == pytest.approx([0.0, -math.sin(eps), math.cos(eps)], abs=1e-9)  # the ecliptic pole
    assert np.linalg.norm(out[1]) == pytest.approx(np.linalg.norm(v[1]))


def test_bad_requests_are_named(earth_mars_result, tmp_path):
    with pytest.raises(ExportError, match="format"):
        export(earth_mars_result, tmp_path / "x", "pdf")
    with pytest.raises(ExportError, match="step"):
        export(earth_mars_result, tmp_path / "x.csv", "csv", step=-1.0)
    with pytest.raises(ExportError, match="step"):
        export(earth_mars_result, tmp_path / "x.csv", "csv", step=float("nan"))
    assert not any(tmp_path.iterdir())  # nothing half written


def test_shaping_export_rebuilds_a_result_json(tmp_path, capsys):
    from shaping.cli import main

    out = tmp_path / "run"
    assert main(["solve", "earth-mars", "--json", "--out", str(out), "--no-graph-cache"]) == 0
    payload = json.loads((out / "result.json").read_text())
    capsys.readouterr()
    assert main(["export", str(out / "result.json"), "--format", "csv", "--step", "864000"]) == 0
    data = np.loadtxt(out / "result.csv", delimiter=",", skiprows=2)
    assert data[-1, 0] == pytest.approx(payload["tof_days"] * 86400.0)
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    assert main(["export", str(bad)]) == 2
    assert "not a `shaping solve` result.json" in capsys.readouterr().err


def test_spk_reads_back_with_spiceypy(earth_mars_result, tmp_path):
    import spiceypy as sp

    from shaping.export import SPK_OBJECT_ID

    path = export(earth_mars_result, tmp_path / "t.bsp", "spk", step=86400.0)
    et0 = (earth_mars_result.departure_jd - 2451545.0) * 86400.0
    t = np.array([0.0, 1.2345678e7, 3.3e7, earth_mars_result.tof])
    sp.furnsh(str(path))
    try:
        got = np.array([sp.spkgeo(SPK_OBJECT_ID, et0 + ti, "ECLIPJ2000", 10)[0] for ti in t])
    finally:
        sp.unload(str(path))
    want = earth_mars_result.state(t)
    assert np.max(np.linalg.norm(got[:, :3] * 1e3 - want[:, :3], axis=1)) < 1.0  # m, between the samples too
    assert np.max(np.linalg.norm(got[:, 3:] * 1e3 - want[:, 3:], axis=1)) < 1e-3  # m/s


def test_unwritable_path_is_named(earth_mars_result, tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    with pytest.raises(ExportError, match="cannot write .*a-file"):
        export(earth_mars_result, blocker / "t.csv", "csv")
