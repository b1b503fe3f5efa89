"""Epoch conversions: ISO date/time strings (UTC), Julian date (JD) and MJD2000.

The ephemerides take the JD directly as their time argument; the 69 s between UTC and TT is
ignored (it moves the Earth by about 2000 km, far below what approximate elements resolve).
"""

from __future__ import annotations

import math
from datetime import UTC, datetime

from .constants import JD_J2000

_JD_UNIX_EPOCH = 2440587.5


def iso_to_jd(text: str) -> float:
    """Julian date of an ISO 8601 date or date-time (UTC unless an offset is given)."""
    try:
        dt = datetime.fromisoformat(text.strip().replace("Z", "+00:00"))
    except (AttributeError, ValueError) as exc:
        raise ValueError(f"not an ISO 8601 date or date-time: {text!r}") from exc
    if dt.tzinfo is None:
        dt = dt.replace(tzinfo=UTC)
    return _JD_UNIX_EPOCH + dt.timestamp() / 86400.0


def jd_to_iso(jd: float) -> str:
    """ISO 8601 UTC date-time string (seconds rounded) of a Julian date."""
    ts = (jd - _JD_UNIX_EPOCH) * 86400.0
    return datetime.fromtimestamp(round(ts), tz=UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


#: JD of MJD2000 = 0: 2000-01-01 00:00 (ESA's and pykep's MJD2000, JD - 2451544.5)
JD_MJD2000_ZERO = 2451544.5


def mjd2000_to_jd(mjd2000: float) -> float:
    """JD of an MJD2000 as ESA and pykep define it: days from 2000-01-01 00:00 (JD - 2451544.5).
    Before issue 15 this project used days from J2000.0 (noon) under this name; that reading is
    :func:`j2000_days_to_jd` (``departure_j2000_days`` in configs)."""
    return float(mjd2000) + JD_MJD2000_ZERO


def jd_to_mjd2000(jd: float) -> float:
    """MJD2000 (ESA, pykep) of a JD."""
    return float(jd) - JD_MJD2000_ZERO


def j2000_days_to_jd(days: float) -> float:
    """JD of days from J2000.0 (2000-01-01 12:00, JD 2451545.0)."""
    return float(days) + JD_J2000


def jd_to_j2000_days(jd: float) -> float:
    return float(jd) - JD_J2000


def check_jd(jd: float, field: str = "epoch") -> float:
    """Return ``jd`` as float, or raise ``ValueError`` naming ``field`` if it is not finite."""
    try:
        value = float(jd)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{field}: expected a number, got {jd!r}") from exc
    if not math.isfinite(value):
        raise ValueError(f"{field}: must be finite, got {jd!r}")
    return value
