"""Trajectories a mission tool can read: CSV of states and controls, CCSDS OEM 2.0 (KVN and XML).

Any result with ``state(t)``, ``thrust(t)``, ``tof``, ``departure_jd`` and ``transfer`` exports
(a shape, a GPM refinement, an inverse polynomial, an on/off trajectory), sampled every
``step`` seconds from departure to arrival (the arrival always included).

- **What is written.** A file satisfies its own equations of motion. The states of a shape of
  an exact model (inverse dynamics) and of a GPM solution do, and are written as they are. A
  model whose shapes meet the equations only in least squares (``residual_objective``: thrust
  along the velocity) flies another path than its shape, and an on/off result's own states are
  its fixed-step flow between steps: for those the file holds the forward flight
  (:func:`shaping.solvers.verify.fly`, DOP853 dense output restarted at the switches), states and the
  thrust as applied to the flown velocity; its last row is where the flight arrives, which
  misses the target by the result's verification error.

- **Time.** The epochs are the ephemerides' time argument, Barycentric Dynamical Time (TDB):
  ``departure_jd`` is a TDB Julian date (the JPL approximate elements and DE421 take TDB), so
  the files say ``TIME_SYSTEM = TDB`` and the CSV's column is ``jd_tdb``.
- **Frames.** The project's states are heliocentric (or geocentric) ecliptic J2000. The CSV keeps
  them (``frame = ECLIPJ2000`` in its header); the OEM is written in ``EME2000`` (mean equator
  and equinox of J2000, which the CCSDS registry names; within 0.02 arcsec of ICRF), rotated by
  the J2000 obliquity 84381.448 arcsec (IAU 1976, the value JPL's ecliptic frame uses).
  Planar geocentric problems are the Earth's equatorial plane in canonical reading, written as
  ``EME2000`` about the Earth as well. Rotating-frame (CR3BP) results are refused.
- **OEM.** The KVN is written here (keywords of CCSDS 502.0-B-2, units km and km/s, no
  covariance) and read back with the ``oem`` package (MIT; ``pip install ".[export]"``), which
  also writes the XML form; a test compares both with the result's own states.
- **SPK.** SPICE type 13 (Hermite) with spiceypy, object -999 about the Sun (10) or the Earth
  (399), frame ``ECLIPJ2000``, read back with spiceypy's ``spkgeo`` in the tests.
- **Atomic files.** Every file is written to a temporary name beside it and renamed: nothing
  writes half a file.
"""

from __future__ import annotations

import math
import os
import tempfile
from datetime import UTC, datetime, timedelta
from pathlib import Path

import numpy as np

from .ephem.epochs import JD_J2000

FORMATS = ("csv", "oem", "oem-xml", "spk")
#: file name endings of the formats
SUFFIXES = {"csv": ".csv", "oem": ".oem", "oem-xml": ".oem.xml", "spk": ".bsp"}
#: SPICE ids of the exported object (a spacecraft id) and of the centres
SPK_OBJECT_ID = -999
_SPK_CENTERS = {"SUN": 10, "EARTH": 399}
#: J2000 obliquity of the ecliptic, IAU 1976 (rad)
OBLIQUITY_J2000 = math.radians(84381.448 / 3600.0)
_CENTERS = {"heliocentric": "SUN", "geocentric": "EARTH"}


class ExportError(ValueError):
    """A result or a request that cannot be exported (named)."""


def sample(result, step: float | None = None, points: int = 2001) -> dict:
    """The result's states and thrust at ``step`` seconds (or ``points`` even samples) from
    departure through arrival: ``t`` (s), ``jd_tdb``, ``state`` (n x 6, m and m/s, ecliptic
    J2000), ``thrust`` (n x 3, m/s^2) and ``mass`` (kg, or None)."""
    tof = float(result.tof)
    if not math.isfinite(tof) or tof <= 0.0:
        raise ExportError(f"export: the result has no finite time of flight ({tof}); nothing to sample")
    if step is not None:
        if not math.isfinite(step) or step <= 0.0:
            raise ExportError(f"step: expected a positive number of seconds, got {step}")
        if tof / step > 1e6:
            raise ExportError(f"step: {step} s gives {tof / step:.3g} samples (at most 1e6)")
        t = np.arange(0.0, tof, step)
        t = np.append(t, tof) if t[-1] < tof else t
    else:
        t = np.linspace(0.0, tof, points)
    traj = flown(result)
    if traj.end_s < tof:
        raise ExportError(f"export: the flown trajectory stops {traj.end_s:.6g} s after departure (it enters a body "
                          f"or its velocity vanishes), before the arrival at {tof:.6g} s; nothing exported")
    state = np.asarray(traj.state(t), dtype=float)
    thrust = np.asarray(traj.thrust(t), dtype=float)
    mass = result.mass(t) if hasattr(result, "mass") else None
    return {"t": t, "jd_tdb": float(result.departure_jd) + t / 86400.0, "state": state, "thrust": thrust,
            "mass": None if mass is None else np.asarray(mass, dtype=float)}


class _Exact:
    """A result whose own states satisfy its equations of motion, sampled as it is."""

    def __init__(self, result) -> None:
        self.state, self.thrust, self.end_s = result.state, result.thrust, float(result.tof)


def flown(result):
    """What a file of ``result`` holds (see the module docstring): an object with ``state(t)``,
    ``thrust(t)`` and ``end_s``, the result itself or its forward flight."""
    if not getattr(result.transfer.dynamics, "residual_objective", False):
        return _Exact(result)
    from .solvers.verify import fly

    return fly(result)


def ecliptic_to_eme2000(v: np.ndarray) -> np.ndarray:
    """Rotate rows of 3-vectors from ecliptic J2000 to EME2000 (about x by the obliquity)."""
    c, s = math.cos(OBLIQUITY_J2000), math.sin(OBLIQUITY_J2000)
    v = np.asarray(v, dtype=float)
    return np.column_stack([v[:, 0], c * v[:, 1] - s * v[:, 2], s * v[:, 1] + c * v[:, 2]])


def jd_to_iso_tdb(jd: float) -> str:
    """ISO 8601 calendar label of a TDB Julian date, to the microsecond (no zone: the scale is
    the file's TIME_SYSTEM)."""
    dt = datetime(2000, 1, 1, 12, tzinfo=UTC) + timedelta(microseconds=round((jd - JD_J2000) * 86400e6))
    return dt.strftime("%Y-%m-%dT%H:%M:%S.%f")


def _center(result) -> str:
    units = result.transfer.units
    name = getattr(result.transfer.dynamics, "name", "")
    if name.startswith("cr3bp"):
        raise ExportError(f"export: {name} results are in the rotating frame of the Earth-Moon system; OEM and CSV "
                          "export take inertial results")
    center = _CENTERS.get(units.name.split()[0])
    if center is None:
        raise ExportError(f"export: no OEM center for the {units.name!r} unit system")
    return center


def _atomic_write(path: Path, text: str) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def write_csv(result, path, step: float | None = None) -> Path:
    """CSV: ``t_s, jd_tdb, x_m .. vz_m_s, ax_m_s2 .. az_m_s2[, mass_kg]`` (ecliptic J2000)."""
    center = _center(result)
    s = sample(result, step)
    cols = ["t_s", "jd_tdb", "x_m", "y_m", "z_m", "vx_m_s", "vy_m_s", "vz_m_s", "ax_m_s2", "ay_m_s2", "az_m_s2"]
    data = [s["t"], s["jd_tdb"], *s["state"].T, *s["thrust"].T]
    if s["mass"] is not None:
        cols.append("mass_kg")
        data.append(s["mass"])
    rows = np.column_stack(data)
    head = (f"# lowthrust-shaping trajectory: {result.transfer.name}; center {center}; frame ECLIPJ2000; "
            "time TDB; thrust acceleration in the same frame\n" + ",".join(cols) + "\n")
    body = "\n".join(",".join(f"{v:.17g}" for v in row) for row in rows)
    return _atomic_write(path, head + body + "\n")


def oem_kvn(result, step: float | None = None) -> str:
    """The CCSDS OEM 2.0 KVN text of a result (EME2000, TDB, km and km/s)."""
    center = _center(result)
    s = sample(result, step)
    pos = ecliptic_to_eme2000(s["state"][:, :3]) / 1e3
    vel = ecliptic_to_eme2000(s["state"][:, 3:]) / 1e3
    epochs = [jd_to_iso_tdb(j) for j in s["jd_tdb"]]
    name = result.transfer.name or "spacecraft"
    meta = [
        "CCSDS_OEM_VERS = 2.0",
        f"CREATION_DATE = {datetime.now(UTC).strftime('%Y-%m-%dT%H:%M:%S')}",
        "ORIGINATOR = lowthrust-shaping",
        "",
        "META_START",
        f"OBJECT_NAME = {name}",
        f"OBJECT_ID = {name}",
        f"CENTER_NAME = {center}",
        "REF_FRAME = EME2000",
        "TIME_SYSTEM = TDB",
        f"START_TIME = {epochs[0]}",
        f"USEABLE_START_TIME = {epochs[0]}",
        f"USEABLE_STOP_TIME = {epochs[-1]}",
        f"STOP_TIME = {epochs[-1]}",
        "INTERPOLATION = HERMITE",
        "INTERPOLATION_DEGREE = 5",
        "META_STOP",
        "",
        "COMMENT low-thrust trajectory from lowthrust-shaping (shape or refined solution), no covariance",
    ]
    rows = [f"{e} " + " ".join(f"{v: .16e}" for v in (*p, *v)) for e, p, v in zip(epochs, pos, vel, strict=True)]
    return "\n".join(meta + rows) + "\n"


def write_oem(result, path, step: float | None = None, fmt: str = "kvn") -> Path:
    """CCSDS OEM 2.0 as KVN (``fmt="kvn"``) or XML (``"xml"``, converted by the ``oem``
    package from the KVN, which it parses and checks first)."""
    path = Path(path)
    text = oem_kvn(result, step)
    if fmt == "kvn":
        _check_oem_text(text)
        return _atomic_write(path, text)
    if fmt != "xml":
        raise ExportError(f"OEM format: expected 'kvn' or 'xml', got {fmt!r}")
    OEM = _oem_class()
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=path.parent) as tmp:
        kvn = Path(tmp) / "in.oem"
        kvn.write_text(text)
        xml = Path(tmp) / "out.xml"
        OEM.open(str(kvn)).save_as(str(xml), file_format="xml")
        os.replace(xml, path)
    return path


def _oem_class():
    try:
        from oem import OrbitEphemerisMessage
    except ImportError as exc:  # pragma: no cover (the test extra installs it)
        raise ExportError('OEM export needs the oem package: pip install ".[export]"') from exc
    return OrbitEphemerisMessage


def _check_oem_text(text: str) -> None:
    """Parse the KVN with the ``oem`` package when it is installed (its constraint checks)."""
    try:
        from oem import OrbitEphemerisMessage
    except ImportError:
        return
    with tempfile.NamedTemporaryFile("w", suffix=".oem", delete=False) as fh:
        fh.write(text)
    try:
        OrbitEphemerisMessage.open(fh.name)
    finally:
        os.unlink(fh.name)


def write_spk(result, path, step: float | None = None, degree: int = 7) -> Path:
    """SPICE SPK type 13 (Hermite, unequal steps) with spiceypy: object ``SPK_OBJECT_ID``
    about the Sun (10) or the Earth (399) in ``ECLIPJ2000`` (SPICE's own ecliptic J2000, so no
    rotation), epochs in TDB seconds past J2000 (SPICE's ET)."""
    try:
        import spiceypy as sp
    except ImportError as exc:  # pragma: no cover
        raise ExportError('SPK export needs spiceypy: pip install ".[export]"') from exc
    center = _SPK_CENTERS[_center(result)]
    s = sample(result, step)
    if s["t"].size < degree + 1:
        raise ExportError(f"step: {s['t'].size} samples are too few for a degree-{degree} SPK (give a smaller step)")
    et = (float(result.departure_jd) - JD_J2000) * 86400.0 + s["t"]
    states = s["state"] / 1e3  # km, km/s
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.unlink(missing_ok=True)
    handle = sp.spkopn(str(tmp), "lowthrust-shaping", 0)
    try:
        sp.spkw13(handle, SPK_OBJECT_ID, center, "ECLIPJ2000", float(et[0]), float(et[-1]),
                  (result.transfer.name or "trajectory")[:40], degree, int(et.size), states.tolist(), et.tolist())
    finally:
        sp.spkcls(handle)
    os.replace(tmp, path)
    return path


def export(result, path, fmt: str, step: float | None = None) -> Path:
    """Write ``result`` to ``path`` as ``fmt`` (one of :data:`FORMATS`); a path that cannot be
    written is an :class:`ExportError` naming it."""
    if fmt not in FORMATS:
        raise ExportError(f"format: expected one of {', '.join(FORMATS)}, got {fmt!r}")
    try:
        return _export(result, Path(path), fmt, step)
    except OSError as exc:
        raise ExportError(f"out: cannot write {path}: {exc.strerror or exc}") from exc


def _export(result, path: Path, fmt: str, step: float | None) -> Path:
    if fmt == "csv":
        return write_csv(result, path, step)
    if fmt == "spk":
        return write_spk(result, path, step)
    return write_oem(result, path, step, "xml" if fmt == "oem-xml" else "kvn")


def earth_moon_samples(flight, jd_tdb: float, step: float | None = None) -> dict:
    """:func:`shaping.solvers.cr3bp_flight.sample` of a continuous Earth-Moon flight (duck-typed: the
    flight module sits beside this one), its errors as :class:`ExportError`."""
    if not flight.success:
        raise ExportError(f"export: the continuous Earth-Moon flight does not fly ({flight.message}); nothing exported")
    try:
        return flight.sample(jd_tdb, step)
    except ValueError as exc:
        raise ExportError(str(exc)) from None


def write_earth_moon_csv(flight, path, jd_tdb: float, step: float | None = None) -> Path:
    """CSV of a continuous Earth-Moon flight: ``t_s, jd_tdb, x_m .. vz_m_s, ax_m_s2 .. az_m_s2,
    phase`` (Earth-centred, ICRF axes, TDB); a phase's first sample is its boundary epoch."""
    s = earth_moon_samples(flight, jd_tdb, step)
    cols = ["t_s", "jd_tdb", "x_m", "y_m", "z_m", "vx_m_s", "vy_m_s", "vz_m_s", "ax_m_s2", "ay_m_s2", "az_m_s2",
            "phase"]
    names = flight.names
    lines = []
    for i in range(len(s["t"])):
        vals = [s["t"][i], s["jd_tdb"][i], *s["state"][i], *s["thrust"][i]]
        lines.append(",".join(f"{v:.17g}" for v in vals) + f",{names[int(s['phase'][i])]}")
    head = (f"# lowthrust-shaping Earth-Moon CR3BP continuous flight ({flight.steering} thrust); center EARTH; "
            "frame ICRF; time TDB; thrust acceleration in the same frame; phase boundaries where the phase column "
            "changes\n" + ",".join(cols) + "\n")
    return _atomic_write(path, head + "\n".join(lines) + "\n")


def write_earth_moon_oem(flight, path, jd_tdb: float, name: str, step: float | None = None) -> Path:
    """CCSDS OEM 2.0 KVN of a continuous Earth-Moon flight: one segment per phase (its name in a
    COMMENT), Earth-centred, EME2000 (ICRF axes), TDB, km and km/s."""
    s = earth_moon_samples(flight, jd_tdb, step)
    epochs = [jd_to_iso_tdb(j) for j in s["jd_tdb"]]
    out = ["CCSDS_OEM_VERS = 2.0", f"CREATION_DATE = {datetime.now(UTC).strftime('%Y-%m-%dT%H:%M:%S')}",
           "ORIGINATOR = lowthrust-shaping"]
    ph = s["phase"]
    for p in range(int(ph.max()) + 1):
        idx = np.flatnonzero(ph == p)
        if idx.size == 0:
            continue
        if idx[-1] + 1 < len(ph):  # the segment runs to the next phase's first epoch
            idx = np.append(idx, idx[-1] + 1)
        out += ["", "META_START", f"OBJECT_NAME = {name}", f"OBJECT_ID = {name}", "CENTER_NAME = EARTH",
                "REF_FRAME = EME2000", "TIME_SYSTEM = TDB", f"START_TIME = {epochs[idx[0]]}",
                f"STOP_TIME = {epochs[idx[-1]]}", "INTERPOLATION = HERMITE", "INTERPOLATION_DEGREE = 5", "META_STOP",
                "", f"COMMENT phase {flight.names[p]} of one continuous low-thrust flight (CR3BP, {flight.steering} "
                "thrust)"]
        out += [f"{epochs[i]} " + " ".join(f"{v: .16e}" for v in s["state"][i] / 1e3) for i in idx]
    text = "\n".join(out) + "\n"
    _check_oem_text(text)
    return _atomic_write(path, text)
