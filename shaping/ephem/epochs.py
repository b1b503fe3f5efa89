"""Epoch conversions: ISO date/time strings, Julian date (JD) and MJD2000, with time scales.

**Every JD this project carries is Barycentric Dynamical Time (TDB)**, the ephemerides' time
argument (DE421's and the JPL approximate elements'). Numbers given as ``*_jd``,
``*_mjd2000`` or ``*_j2000_days`` are TDB. An ISO string is UTC unless it ends with a scale
(``" TDB"``, ``" TT"``, ``" UTC"``) or carries an offset (``Z``, ``+01:00``: UTC); UTC and TT
are converted once, here, with astropy (ERFA's leap-second table): TDB - UTC is 64.184 s at
J2000.0 and 69.184 s since 2017. Output labels (:func:`jd_to_iso`) are TDB calendar dates and
need no astropy.
"""

from __future__ import annotations

import re
import warnings
from datetime import UTC, datetime, timedelta

from ..core.constants import JD_J2000

_JD_UNIX_EPOCH = 2440587.5
_SCALE_SUFFIX = re.compile(r"\s+(UTC|TT|TDB)\s*$", re.IGNORECASE)


def _parse(text: str) -> tuple[datetime, str]:
    """Naive datetime and scale of an ISO string (an offset is converted to UTC)."""
    if not isinstance(text, str):
        raise ValueError(f"not an ISO 8601 date or date-time: {text!r}")
    body, scale = text.strip(), None
    m = _SCALE_SUFFIX.search(body)
    if m:
        body, scale = body[:m.start()], m.group(1).upper()
    try:
        dt = datetime.fromisoformat(body.replace("Z", "+00:00"))
    except ValueError as exc:
        raise ValueError(f"not an ISO 8601 date or date-time: {text!r}") from exc
    if dt.tzinfo is not None:
        if scale not in (None, "UTC"):
            raise ValueError(f"{text!r}: a UTC offset and the scale {scale} contradict each other")
        dt, scale = dt.astimezone(UTC).replace(tzinfo=None), "UTC"
    return dt, scale or "UTC"


def _calendar_jd(dt: datetime) -> float:
    """JD of a naive calendar date-time, in whatever scale it is written in."""
    return _JD_UNIX_EPOCH + (dt - datetime(1970, 1, 1)) / timedelta(days=1)


def iso_to_jd(text: str) -> float:
    """TDB Julian date of an ISO 8601 date or date-time: UTC unless it ends in ``TT`` or
    ``TDB`` (``"2026-03-01"``, ``"2026-03-01T12:00:00Z"``, ``"2026-03-01 TDB"``)."""
    dt, scale = _parse(text)
    if scale == "TDB":
        return _calendar_jd(dt)
    from astropy.time import Time

    with warnings.catch_warnings():  # UTC before 1960 is not defined; ERFA says "dubious year"
        warnings.simplefilter("ignore")
        t = Time(dt, scale=scale.lower()).tdb
    return float(t.jd1) + float(t.jd2)


def tdb_minus_utc(jd_tdb: float) -> float:
    """TDB - UTC in seconds at a TDB Julian date (astropy)."""
    from astropy.time import Time

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t = Time(float(jd_tdb), format="jd", scale="tdb")
        u = t.utc
    return float(((t.jd1 - u.jd1) + (t.jd2 - u.jd2)) * 86400.0)


def jd_to_iso(jd: float) -> str:
    """ISO 8601 label of a TDB Julian date, seconds rounded, ending in `` TDB``."""
    dt = datetime(2000, 1, 1, 12) + timedelta(seconds=round((float(jd) - JD_J2000) * 86400.0))
    return dt.strftime("%Y-%m-%dT%H:%M:%S") + " TDB"


def jd_to_iso_utc(jd: float) -> str:
    """ISO 8601 UTC date-time (seconds rounded, ``Z``) of a TDB Julian date (astropy)."""
    from astropy.time import Time

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        u = Time(float(jd), format="jd", scale="tdb").utc
    dt = datetime(2000, 1, 1, 12) + timedelta(seconds=round(((u.jd1 - JD_J2000) + u.jd2) * 86400.0))
    return dt.strftime("%Y-%m-%dT%H:%M:%SZ")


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

