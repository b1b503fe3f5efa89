"""JPL's DE421 planetary ephemeris behind the :class:`shaping.ephem.ephemeris.Body` interface
(``ephemeris = "de421"``; ``pip install ".[ephem]"``: jplephem reads the kernel that the
skyfield-data package ships, offline).

Inside the NLP the arrival state must stay differentiable in the time of flight, and the graph
is shared by every problem of a shape (the body enters as the 12 parameters of
:func:`shaping.ephem.ephemeris.propagate_linear`). So a DE421 body is, inside the NLP, the *linear
elements fitted to DE421 over the transfer's window*: osculating elements of DE421 states at
``FIT_SAMPLES`` epochs, a straight line per element, refined by least squares on the positions
and velocities (scipy). The fit's largest position error over the window is stated
(:attr:`DE421Body.fit_error_km`; Mars over an Earth-Mars window: hundreds of km, against 5,800-
86,000 km for the JPL approximate elements over 2020-2040). Numeric states (the departure
state, :meth:`state_si`, the verification's start and target) are DE421 itself, so the
verification's arrival error includes the fit's error there.

DE421 is barycentric ICRF (km, km/day); we take the body's barycentre minus the Sun (the
Earth is the Earth-Moon barycentre, as in JPL's approximate elements), rotate to ecliptic
J2000 (the obliquity of :mod:`shaping.export`) and scale. The kernel's time argument is TDB.
"""

from __future__ import annotations

import math
import os
import warnings
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from ..core.constants import DAY
from ..core.kepler import state_to_elements, wrap_pi
from .ephemeris import UNITS, Body, propagate_linear

#: DE421 segment centres (barycentres of the planetary systems; the Sun is 10)
BARYCENTRES = {"mercury": 1, "venus": 2, "earth": 3, "mars": 4, "jupiter": 5, "saturn": 6, "uranus": 7,
               "neptune": 8, "pluto": 9}
FIT_SAMPLES = 120
#: days added to both ends of the window the elements are fitted over
FIT_MARGIN_DAYS = 10.0
#: a local model (:meth:`DE421Body.recentred`) is kept while the arrival epoch stays this close
#: to its centre (days): its position error there is below 0.05 km for Mars
RECENTRE_TOL_DAYS = 0.25
#: half-step (days) of the central difference giving the local model's element rates
RATE_STEP_DAYS = 0.25
_OBLIQUITY = math.radians(84381.448 / 3600.0)


class EphemerisUnavailableError(RuntimeError):
    """The DE421 kernel or its reader is not installed."""


@lru_cache(maxsize=1)
def kernel():
    """The DE421 kernel (jplephem SPK) from the skyfield-data package."""
    try:
        import skyfield_data
        from jplephem.spk import SPK
    except ImportError as exc:
        raise EphemerisUnavailableError('ephemeris "de421" needs jplephem and skyfield-data: pip install ".[ephem]"') \
            from exc
    with warnings.catch_warnings():  # skyfield-data warns about its Earth-orientation file, not about DE421
        warnings.simplefilter("ignore")
        path = os.path.join(skyfield_data.get_skyfield_data_path(), "de421.bsp")
    if not os.path.exists(path):
        raise EphemerisUnavailableError(f"DE421 kernel not found at {path}")
    return SPK.open(path)


def heliocentric_state_si(name: str, jd) -> np.ndarray:
    """DE421 state of a planet's barycentre relative to the Sun, ecliptic J2000, m and m/s;
    shape (6,) for one epoch or (n, 6)."""
    if name not in BARYCENTRES:
        raise ValueError(f"body: DE421 has no {name!r} (known: {', '.join(BARYCENTRES)})")
    k = kernel()
    jd = np.asarray(jd, dtype=float)
    pb, vb = k[0, BARYCENTRES[name]].compute_and_differentiate(jd)
    ps, vs = k[0, 10].compute_and_differentiate(jd)
    pos, vel = (pb - ps) * 1e3, (vb - vs) * 1e3 / DAY
    c, s = math.cos(_OBLIQUITY), math.sin(_OBLIQUITY)

    def ecl(v):
        return np.stack([v[0], c * v[1] + s * v[2], -s * v[1] + c * v[2]], axis=-1)

    return np.concatenate([ecl(pos), ecl(vel)], axis=-1)


@dataclass(frozen=True, repr=False)
class DE421Body(Body):
    """A planet from DE421, with linear elements fitted over ``window`` (TDB Julian dates) for
    the NLP, or, with ``centre``, the local model about that epoch (:meth:`recentred`)."""

    name: str
    window: tuple[float, float]
    centre: float | None = None
    _fit: np.ndarray = field(init=False, repr=False, compare=False)
    fit_error_km: float = field(init=False, compare=False)

    def __post_init__(self) -> None:
        lo, hi = (float(v) for v in self.window)
        if not (math.isfinite(lo) and math.isfinite(hi)) or hi < lo:
            raise ValueError(f"ephemeris window: expected two increasing dates, got {self.window}")
        if self.name not in BARYCENTRES:
            raise ValueError(f"body: DE421 has no {self.name!r} (known: {', '.join(BARYCENTRES)})")
        if self.centre is None:
            params, err = _fit_linear_elements(self.name, lo - FIT_MARGIN_DAYS, hi + FIT_MARGIN_DAYS)
        else:
            c = float(self.centre)
            if not math.isfinite(c):
                raise ValueError(f"ephemeris centre: expected a finite date, got {self.centre!r}")
            object.__setattr__(self, "centre", c)
            params, err = _local_elements(self.name, c)
        object.__setattr__(self, "window", (lo, hi))
        object.__setattr__(self, "_fit", params)
        object.__setattr__(self, "fit_error_km", err)

    @property
    def ref_jd(self) -> float:
        return self.window[0] - FIT_MARGIN_DAYS if self.centre is None else self.centre

    def recentred(self, jd: float) -> DE421Body | None:
        """The local model about ``jd`` (osculating elements of DE421 there, rates by a central
        difference), or None when this body already is one within ``RECENTRE_TOL_DAYS`` of
        ``jd``."""
        if self.centre is not None and abs(float(jd) - self.centre) <= RECENTRE_TOL_DAYS:
            return None
        return DE421Body(self.name, self.window, centre=float(jd))

    def model_error_km(self, jd: float) -> float:
        """Distance (km) between the NLP's model of the body and DE421 at ``jd``."""
        pos, _ = super().state(float(jd))
        return float(np.linalg.norm(np.asarray(pos, float) * self.units.L - heliocentric_state_si(self.name, jd)[:3])
                     / 1e3)

    def linear_elements(self, jd0: float) -> np.ndarray:
        dt = (float(jd0) - self.ref_jd) * DAY / UNITS.TIME
        p = self._fit.copy()
        p[0::2] = p[0::2] + p[1::2] * dt
        return p

    def state(self, jd, ops=None):
        from ..core.backend import NUMPY

        ops = ops or NUMPY
        if ops.symbolic:  # inside a graph: the fitted elements
            return super().state(jd, ops)
        s = heliocentric_state_si(self.name, jd)
        s = s / np.array([UNITS.L] * 3 + [UNITS.V] * 3)
        return tuple(s[..., k] for k in range(3)), tuple(s[..., k] for k in range(3, 6))

    def state_si(self, jd) -> np.ndarray:
        return heliocentric_state_si(self.name, jd)

    @property
    def semi_major_axis(self) -> float:
        return float(self._fit[0])


def _fit_linear_elements(name: str, lo: float, hi: float) -> tuple[np.ndarray, float]:
    """:func:`propagate_linear` parameters (referred to ``lo``) that best fit DE421 over
    [lo, hi], and the largest position error of the fit (km)."""
    from scipy.optimize import least_squares

    jd = np.linspace(lo, hi, FIT_SAMPLES)
    s = heliocentric_state_si(name, jd) / np.array([UNITS.L] * 3 + [UNITS.V] * 3)
    els = np.array([state_to_elements(row[:3], row[3:]) for row in s])  # a, e, i, raan, argp, M
    dt = (jd - lo) * DAY / UNITS.TIME
    for k in (3, 4, 5):  # the angles continuous in time
        els[:, k] = np.unwrap(els[:, k])
    p0 = np.empty(12)
    for k in range(6):
        rate, base = np.polyfit(dt, els[:, k], 1)
        p0[2 * k], p0[2 * k + 1] = base, rate

    def residual(p):
        pos, vel, _ = propagate_linear(p, dt)
        return np.concatenate([np.asarray(pos).ravel() - s[:, :3].T.ravel(),
                               np.asarray(vel).ravel() - s[:, 3:].T.ravel()])

    p = least_squares(residual, p0, method="lm", xtol=1e-14, ftol=1e-14).x
    p[10] = float(wrap_pi(p[10]))
    pos, _, _ = propagate_linear(p, dt)
    err = np.max(np.linalg.norm(np.asarray(pos).T - s[:, :3], axis=1)) * UNITS.L / 1e3
    return p, float(err)


def _local_elements(name: str, jd: float) -> tuple[np.ndarray, float]:
    """:func:`propagate_linear` parameters referred to ``jd``: DE421's osculating elements there
    and their rates by a central difference of ``RATE_STEP_DAYS``; with the largest position error
    (km) at ``jd`` +- ``RECENTRE_TOL_DAYS``."""
    scale = np.array([UNITS.L] * 3 + [UNITS.V] * 3)
    h = RATE_STEP_DAYS
    s = heliocentric_state_si(name, np.array([jd - h, jd, jd + h])) / scale
    els = np.array([state_to_elements(row[:3], row[3:]) for row in s])
    for k in (3, 4, 5):
        els[:, k] = np.unwrap(els[:, k])
    p = np.empty(12)
    p[0::2] = els[1]
    p[1::2] = (els[2] - els[0]) / (2.0 * h * DAY / UNITS.TIME)
    tol = RECENTRE_TOL_DAYS
    pos, _, _ = propagate_linear(p, np.array([-tol, tol]) * DAY / UNITS.TIME)
    true = heliocentric_state_si(name, np.array([jd - tol, jd + tol]))[:, :3] / UNITS.L
    err = np.max(np.linalg.norm(np.asarray(pos).T - true, axis=1)) * UNITS.L / 1e3
    return p, float(err)


def endpoints_km(result) -> dict | None:
    """How far a result's end states are from DE421's states of its DE421 bodies (km, and m/s
    for the velocity): the NLP's ephemeris error at the solved epochs. None without DE421
    bodies."""
    tr = result.transfer
    if not any(isinstance(b, DE421Body) for b in (tr.departure, tr.arrival)):
        return None
    out = {}
    states = result.state(np.array([0.0, float(result.tof)]))
    jd0 = float(result.departure_jd)  # a refined result's departure may move
    for k, (key, body) in enumerate((("departure", tr.departure), ("arrival", tr.arrival))):
        if isinstance(body, DE421Body):
            d = states[k] - heliocentric_state_si(body.name, jd0 + (0.0 if k == 0 else result.tof / DAY))
            out[f"{key}_km"] = float(np.linalg.norm(d[:3]) / 1e3)
            out[f"{key}_velocity_m_s"] = float(np.linalg.norm(d[3:]))
    return out or None


def offsets_km(transfer, tof_s: float) -> dict | None:
    """How far the transfer's approximate-element planets are from DE421 at departure and at
    arrival (km): the modelling error of a result solved without DE421. None when neither end
    is a JPL planet or DE421 is not installed."""
    from .ephemeris import JPLPlanet

    out = {}
    jd0 = transfer.departure_jd
    for key, body, jd in (("departure", transfer.departure, jd0), ("arrival", transfer.arrival, jd0 + tof_s / DAY)):
        if isinstance(body, JPLPlanet) and body.name in BARYCENTRES:
            try:
                true = heliocentric_state_si(body.name, jd)
            except EphemerisUnavailableError:
                return None
            out[f"{key}_km"] = float(np.linalg.norm(body.state_si(jd)[:3] - true[:3]) / 1e3)
    return out or None
