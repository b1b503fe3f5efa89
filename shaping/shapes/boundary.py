"""Transfers and their boundary conditions in cylindrical coordinates (r, theta, z).

A :class:`Transfer` names the two bodies, the departure epoch, the time of flight (fixed, or
free within bounds; when free the arrival state is the target's at t0 + T) and the revolution
count. :class:`BoundaryModel` turns it into the twelve rendezvous conditions of eq. (4) of
Fan et al. (2020) as functions of T, with theta_f unwrapped by N_rev revolutions.

Unwrapping: the target's azimuth is made continuous in time as
``L(t) + wrap_pi(atan2(y, x) - L(t))`` with ``L`` the body's mean longitude (continuous, within
pi of the azimuth for prograde orbits), so theta_f(T) is smooth in T. A whole number of turns
``K`` is fixed once at the reference time of flight so that theta_f - theta_i lies in
[2 pi N_rev, 2 pi (N_rev + 1)) there; :meth:`BoundaryModel.n_rev_at` reports the count actually
flown at any other T.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from ..core.backend import NUMPY, Ops
from ..core.constants import DAY
from ..core.frames import cartesian_to_cylindrical
from ..core.kepler import TWO_PI, wrap_pi
from ..core.power import PowerLimit
from ..ephem.ephemeris import Body, propagate_linear
from ..models import TWO_BODY, Dynamics

#: Longest and shortest time of flight a transfer may have (days: about 2,700 years, and 0.0864 s):
#: beyond them there is no transfer, and far beyond them the NLP's time scaling over- or
#: underflows.
TOF_MAX_DAYS = 1e6
TOF_MIN_DAYS = 1e-6


@dataclass(frozen=True)
class Excess:
    """A hyperbolic excess velocity at one end of a transfer (m/s, the problem's inertial axes:
    ecliptic J2000 for heliocentric transfers): the spacecraft leaves (or meets) the body with
    the body's velocity plus this vector.

    Either ``vector`` (fixed) or ``max_speed`` (the magnitude bounded, the direction free: a
    launch C3 of ``max_speed^2``, or an arrival v-infinity a capture or flyby can take).
    """

    vector: tuple[float, float, float] | None = None
    max_speed: float | None = None

    def __post_init__(self) -> None:
        if (self.vector is None) == (self.max_speed is None):
            raise ValueError("vinf: give a fixed vector or a maximum speed, not both and not neither")
        if self.vector is not None:
            try:
                v = tuple(float(c) for c in self.vector)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"vinf: expected three numbers [vx, vy, vz], got {self.vector!r}") from exc
            if len(v) != 3 or not all(math.isfinite(c) for c in v):
                raise ValueError(f"vinf: expected three finite numbers [vx, vy, vz], got {self.vector!r}")
            object.__setattr__(self, "vector", v)
        elif isinstance(self.max_speed, bool) or not _finite(self.max_speed) or self.max_speed < 0.0:
            raise ValueError(f"vinf_max: must be a finite number >= 0 (m/s), got {self.max_speed!r}")
        elif self.max_speed == 0.0:  # no excess allowed: the fixed zero vector
            object.__setattr__(self, "vector", (0.0, 0.0, 0.0))
            object.__setattr__(self, "max_speed", None)

    @property
    def free(self) -> bool:
        """Whether the direction (and magnitude up to the bound) is an NLP variable's."""
        return self.vector is None

    @property
    def speed_bound(self) -> float:
        """The largest magnitude (m/s): the bound, or the fixed vector's length."""
        return float(self.max_speed) if self.free else float(math.hypot(*self.vector))

    @property
    def c3(self) -> float:
        """The largest C3 (km^2/s^2)."""
        return (self.speed_bound / 1e3) ** 2


#: An excess speed within this fraction of its bound is reported as on the bound.
AT_BOUND_RTOL = 1e-4


def excess_report(transfer, vinf: dict) -> dict:
    """The JSON-ready report of a solved excess (``vinf`` in m/s per end, as the results'
    ``vinf``): per end with one, the vector and speed (km/s), the bound and whether the speed
    sits on it; the departure's C3 (km^2/s^2). Empty for a rendezvous."""
    out = {}
    for end in transfer.excess_ends:
        ex = transfer.excess(end)
        v = np.asarray(vinf[end], dtype=float) / 1e3
        speed = float(np.linalg.norm(v))
        out[f"vinf_{end}"] = {"vector_km_s": [float(c) for c in v], "speed_km_s": speed,
                              "bound_km_s": ex.speed_bound / 1e3 if ex.free else None,
                              "at_bound": bool(ex.free and speed >= (1.0 - AT_BOUND_RTOL) * ex.speed_bound / 1e3)}
        if end == "departure":
            out["c3_km2_s2"] = speed * speed
    return out


def add_excess(state, v, ops: Ops = NUMPY):
    """The cylindrical state ``(r, theta, z, r_dot, theta_dot, z_dot)`` with the Cartesian
    velocity ``v = (vx, vy, vz)`` added (the same units; numbers or symbols)."""
    r, th, z, rd, thd, zd = (state[k] for k in range(6))
    c, s = ops.cos(th), ops.sin(th)
    return r, th, z, rd + v[0] * c + v[1] * s, thd + (v[1] * c - v[0] * s) / r, zd + v[2]


def hohmann_tof_estimate(r1: float, r2: float, max_accel: float) -> float:
    """T_APP of eq. (17) of Fan et al. (2020): twice the Hohmann delta-V over a_max.

    Canonical units (r in DU, a_max in DU/TU^2); returns TU.
    """
    dv = np.abs(np.sqrt(1.0 / r2) * (np.sqrt(2.0 * r1 / (r1 + r2)) * (1.0 - r2 / r1)
                                     + np.sqrt(r2 / r1) - 1.0))
    return 2.0 * dv / max_accel  # elementwise: arrays of radii and limits give arrays


def edelbaum_delta_v(r1, r2, di):
    """Edelbaum's low-thrust delta-V between circular orbits of radii ``r1`` and ``r2``
    (canonical) with a plane change ``di`` (rad), elementwise:
    ``sqrt(v1^2 + v2^2 - 2 v1 v2 cos(pi/2 di))``. Eq. (17)'s Hohmann delta-V ignores the plane
    change; this estimate keeps it (for a 15 deg change at Mars about 2.5 km/s more)."""
    v1, v2 = np.power(r1, -0.5), np.power(r2, -0.5)
    return np.sqrt(v1 * v1 + v2 * v2 - 2.0 * v1 * v2 * np.cos(0.5 * np.pi * np.asarray(di, float)))


@dataclass(frozen=True)
class Transfer:
    """A rendezvous transfer problem (physical units at this boundary).

    Parameters
    ----------
    departure, arrival
        Bodies (see :mod:`shaping.ephem.ephemeris`).
    departure_jd
        Departure epoch (JD).
    tof_days
        ``(min, max)`` time of flight in days; equal values mean a fixed time of flight.
    n_rev
        Whole revolutions around the Sun, or ``"auto"`` for eq. (5) of Fan et al. (2020);
        negative (clockwise turns, a retrograde lunar orbit) only for a model with ``clockwise``.
    max_accel
        Thrust-acceleration limit in m/s^2, or ``None`` for the unconstrained problem.
    name
        A label for reports.
    dynamics
        The model of motion (:mod:`shaping.models`; default heliocentric two-body in r, theta,
        z). Its unit system is the problem's; the bodies must give states in it.
    free_theta_f
        Leave the final polar angle free (an orbit-raising transfer onto the arrival body's
        circular, uninclined orbit: Taheri 2014, section 2.4.3 and appendix B.2). The shape's
        theta family must then have a free end (:func:`shaping.solvers.nlp.build_shape`).
    departure_vinf, arrival_vinf
        :class:`Excess` at either end (``None``: the body's velocity, a rendezvous). The shaping
        NLP carries three variables per end given (equal bounds when the vector is fixed).
    power
        A solar-electric spacecraft (:class:`shaping.core.power.PowerLimit`): the limit is then
        the acceleration its thruster gives at each point's distance from the Sun at the
        initial mass, and ``max_accel`` (set from it) the most it gives anywhere.
    """

    departure: Body
    arrival: Body
    departure_jd: float
    tof_days: tuple[float, float]
    n_rev: int | str = "auto"
    max_accel: float | None = None
    name: str = "transfer"
    dynamics: Dynamics = TWO_BODY
    free_theta_f: bool = False
    departure_vinf: Excess | None = None
    arrival_vinf: Excess | None = None
    power: PowerLimit | None = None

    def __post_init__(self) -> None:
        if not _is_dynamics(self.dynamics):
            raise ValueError(f"dynamics: expected a model of shaping.models, got {self.dynamics!r}")
        if not isinstance(self.departure, Body):
            raise ValueError(f"departure: expected a Body, got {self.departure!r}")
        if not isinstance(self.arrival, Body):
            raise ValueError(f"arrival: expected a Body, got {self.arrival!r}")
        for key in ("departure", "arrival"):
            if getattr(self, key).units != self.dynamics.units:
                raise ValueError(f"{key}: its states are in {getattr(self, key).units.name}, the model "
                                 f"{self.dynamics.name!r} works in {self.dynamics.units.name}")
        surface = self.dynamics.units.surface_du
        for key in ("departure", "arrival"):
            body = getattr(self, key)
            a, e = getattr(body, "a", None), getattr(body, "e", None)
            if surface > 0 and a is not None and e is not None and not a * (1.0 - e) > surface:
                raise ValueError(f"{key}: its orbit's periapsis ({a * (1.0 - e) * self.units.L / 1e3:.1f} km) lies "
                                 f"below the central body's surface ({self.units.surface / 1e3:.1f} km)")
        if not _finite(self.departure_jd):
            raise ValueError(f"departure_jd: must be a finite number, got {self.departure_jd!r}")
        try:
            lo, hi = (float(v) for v in self.tof_days)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"tof_days: expected (min, max) numbers, got {self.tof_days!r}") from exc
        if not (_finite(lo) and _finite(hi)):
            raise ValueError(f"tof_days: must be finite, got {self.tof_days!r}")
        if lo <= 0.0:
            raise ValueError(f"tof_days: must be > 0, got {self.tof_days!r}")
        if lo < TOF_MIN_DAYS:
            raise ValueError(f"tof_days: must be at least {TOF_MIN_DAYS:g} days ({TOF_MIN_DAYS * DAY:g} s), "
                             f"got {self.tof_days!r}")
        if lo > hi:
            raise ValueError(f"tof_days: bounds are inverted (min {lo} > max {hi})")
        if hi > TOF_MAX_DAYS:
            raise ValueError(f"tof_days: must be at most {TOF_MAX_DAYS:g} days, got {self.tof_days!r}")
        object.__setattr__(self, "tof_days", (lo, hi))
        if self.n_rev != "auto" and (isinstance(self.n_rev, bool) or not isinstance(self.n_rev, int)
                                     or (self.n_rev < 0 and not self.dynamics.clockwise)):
            raise ValueError(f"n_rev: expected a whole number >= 0 or 'auto', got {self.n_rev!r}")
        if self.power is not None:
            if not isinstance(self.power, PowerLimit):
                raise ValueError(f"power: expected a PowerLimit, got {self.power!r}")
            if self.dynamics.coordinates != ("r", "theta", "z") or self.units.surface > 0:
                raise ValueError(f"power: a solar-electric thruster needs the heliocentric 3D model, not "
                                 f"{self.dynamics.name!r} in {self.units.name}")
            peak = self.power.max_accel
            if self.max_accel is not None and not math.isclose(self.max_accel, peak, rel_tol=1e-12):
                raise ValueError(f"max_accel_m_s2: the power-limited thruster sets the limit ({peak:.6g} m/s^2 at "
                                 f"most); give no max_accel_m_s2")
            object.__setattr__(self, "max_accel", peak)
        if self.max_accel is not None:
            if not _finite(self.max_accel) or self.max_accel <= 0.0:
                raise ValueError(f"max_accel_m_s2: must be a finite number > 0, got {self.max_accel!r}")
        if not isinstance(self.free_theta_f, bool):
            raise ValueError(f"theta_f: expected free or fixed, got {self.free_theta_f!r}")
        if self.free_theta_f:
            # the final radius, radial and angular rates must not depend on where on the orbit
            # the transfer ends: a circular orbit in the plane of the shaped motion
            e, inc = getattr(self.arrival, "e", None), getattr(self.arrival, "inc", None)
            planar = "z" not in self.dynamics.coordinates
            if e is None or e > 1e-9 or (not planar and abs(inc) > 1e-9):
                raise ValueError(f"theta_f: a free final angle needs a circular{'' if planar else ', uninclined'} "
                                 f"arrival orbit given by elements, got {self.arrival!r}")

        for key in ("departure_vinf", "arrival_vinf"):
            ex = getattr(self, key)
            if ex is None:
                continue
            if not isinstance(ex, Excess):
                raise ValueError(f"{key}: expected an Excess, got {ex!r}")
            if self.dynamics.coordinates != ("r", "theta", "z") or self.units.surface > 0:
                raise ValueError(f"{key}: a hyperbolic excess needs the heliocentric 3D model, not "
                                 f"{self.dynamics.name!r} in {self.units.name}")
            if self.free_theta_f:
                raise ValueError(f"{key}: a hyperbolic excess needs a rendezvous (a fixed theta_f)")

    @property
    def excess_ends(self) -> tuple[str, ...]:
        """The ends with a hyperbolic excess, in order (``"departure"``, ``"arrival"``)."""
        return tuple(k for k in ("departure", "arrival") if getattr(self, f"{k}_vinf") is not None)

    def excess_body(self, end: str) -> Body:
        """The body at ``end`` (``"departure"`` or ``"arrival"``)."""
        return getattr(self, end)

    def excess(self, end: str) -> Excess | None:
        """The :class:`Excess` of ``end`` (``"departure"`` or ``"arrival"``), or None."""
        return getattr(self, f"{end}_vinf")

    @property
    def tof_free(self) -> bool:
        return self.tof_days[1] > self.tof_days[0]

    @property
    def units(self):
        """The problem's unit system (:class:`shaping.models.Units`, the model's)."""
        return self.dynamics.units

    @property
    def tof_bounds(self) -> tuple[float, float]:
        """Time-of-flight bounds in canonical time."""
        t = self.units.TIME
        return self.tof_days[0] * DAY / t, self.tof_days[1] * DAY / t

    @property
    def max_accel_canonical(self) -> float | None:
        return None if self.max_accel is None else self.max_accel / self.units.A

    def tof_estimate(self) -> float:
        """The reference time of flight in TU: T_APP of eq. (17) clipped to the bounds when the
        time is free and a limit is set, the midpoint of the bounds otherwise."""
        lo, hi = self.tof_bounds
        if not self.tof_free:
            return lo
        if self.max_accel is None:
            return 0.5 * (lo + hi)
        r1 = self.departure.semi_major_axis or _radius(self.departure, self.departure_jd)
        r2 = self.arrival.semi_major_axis or _radius(self.arrival, self.departure_jd)
        return float(np.clip(hohmann_tof_estimate(r1, r2, self.max_accel_canonical), lo, hi))


def _is_dynamics(model) -> bool:
    """``isinstance(model, Dynamics)``, decided once per type (a protocol's check is slow)."""
    kind = type(model)
    if kind not in _DYNAMICS_TYPES:
        if not isinstance(model, Dynamics):
            return False
        _DYNAMICS_TYPES.add(kind)
    return True


_DYNAMICS_TYPES: set[type] = set()


def _finite(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _radius(body: Body, jd: float) -> float:
    pos, _ = body.state(jd)
    return float(math.hypot(pos[0], pos[1]))


def cylindrical_state(body: Body, jd: float) -> tuple[float, ...]:
    """The cylindrical state ``(r, theta, z, r_dot, theta_dot, z_dot)`` of ``body`` at ``jd``
    (kept per body and date: a grid's column departs from one state at every time of flight)."""
    try:
        return _cylindrical_state(body, float(jd))
    except TypeError:  # a body that cannot be a key
        return tuple(float(v) for v in cartesian_to_cylindrical(*body.state(jd)))


@functools.lru_cache(maxsize=4096)
def _cylindrical_state(body: Body, jd: float) -> tuple[float, ...]:
    return tuple(float(v) for v in cartesian_to_cylindrical(*body.state(jd)))


def arrival_parameters(body: Body, jd0: float) -> tuple[str, np.ndarray]:
    """``(kind, q)``: how :func:`arrival_cylindrical` evaluates ``body`` at ``jd0 + T``.

    ``kind`` is ``"orbit"`` (``q`` = the 12 :func:`shaping.ephem.ephemeris.propagate_linear`
    parameters referred to jd0) or ``"fixed"`` (``q`` = the constant cylindrical state).
    """
    lin = body.linear_elements(jd0)
    if lin is not None:
        return "orbit", np.asarray(lin, dtype=float)
    cyl = cartesian_to_cylindrical(*body.state(jd0))
    return "fixed", np.array([float(v) for v in cyl])


def arrival_cylindrical(kind: str, q, turns, T, ops: Ops = NUMPY):
    """Cylindrical arrival state at time of flight T (TU) with theta unwrapped continuously in T
    and shifted by ``turns`` (a multiple of 2 pi). ``q`` and ``turns`` may be symbolic."""
    if kind == "orbit":
        pos, vel, L = propagate_linear(q, T, ops)
        r, th, z, r_dot, th_dot, z_dot = cartesian_to_cylindrical(pos, vel, ops)
        return r, L + wrap_pi(th - L, ops) + turns, z, r_dot, th_dot, z_dot
    r, th, z, r_dot, th_dot, z_dot = (q[k] for k in range(6))
    return r + 0.0 * T, th + turns + 0.0 * T, z + 0.0 * T, r_dot, th_dot, z_dot


def conditions(dynamics: Dynamics, departure, arrival, T) -> tuple:
    """The boundary conditions ``(q(0), q(1), T q_dot(0), T q_dot(1))`` of each coordinate the
    model shapes, from cylindrical departure and arrival states ``(r, theta, z, r_dot,
    theta_dot, z_dot)`` (numbers or symbols)."""
    return tuple((departure[k], arrival[k], T * departure[k + 3], T * arrival[k + 3]) for k in dynamics.state_index)


class BoundaryModel:
    """Boundary conditions of a transfer as functions of the time of flight T (TU).

    Parameters
    ----------
    transfer
        The transfer.
    tof_ref
        Reference time of flight (TU) at which the revolution count fixes the unwrapping;
        default :meth:`Transfer.tof_estimate`.

    Attributes
    ----------
    departure : tuple
        Cylindrical departure state (canonical units).
    kind, target : str, ndarray
        The arrival body's parameters (:func:`arrival_parameters`).
    turns : float
        The fixed 2 pi K added to the target's continuous azimuth.
    n_rev : int
        Revolutions set (given, or by eq. (5) at ``tof_ref``).
    """

    def __init__(self, transfer: Transfer, tof_ref: float | None = None) -> None:
        self.transfer = transfer
        self.tof_ref = transfer.tof_estimate() if tof_ref is None else float(tof_ref)
        jd0 = transfer.departure_jd
        self.departure = cylindrical_state(transfer.departure, jd0)
        if not self.departure[0] > 0.0:
            raise ValueError("departure: the departure point lies on the z axis (r = 0)")
        self.kind, self.target = arrival_parameters(transfer.arrival, jd0)
        self.turns = 0.0
        delta = float(self.arrival_state(self.tof_ref)[1]) - self.departure[1]
        if transfer.n_rev == "auto":
            self.n_rev = self.auto_n_rev(self.tof_ref)
        else:
            self.n_rev = int(transfer.n_rev)
        self.turns = TWO_PI * (self.n_rev - math.floor(delta / TWO_PI))

    def arrival_state(self, T, ops: Ops = NUMPY):
        """Cylindrical arrival state ``(r, theta, z, r_dot, theta_dot, z_dot)`` at T (a number's
        kept: a problem asks for the same times again, its guess, scales, solve and checks)."""
        if ops is not NUMPY or not isinstance(T, float | int):
            return arrival_cylindrical(self.kind, self.target, self.turns, T, ops)
        cache = self.__dict__.setdefault("_arrivals", {})
        got = cache.get(float(T))
        if got is None:
            if len(cache) >= 8:
                cache.pop(next(iter(cache)))
            got = cache[float(T)] = arrival_cylindrical(self.kind, self.target, 0.0, T, ops)
        return (got[0], got[1] + self.turns, *got[2:])

    def auto_n_rev(self, T: float) -> int:
        """Revolutions by eq. (5) of Fan et al. (2020), rounded, with theta_f the target's
        azimuth taken in [theta_i, theta_i + 2 pi); never below zero."""
        th_i, th_dot_i = self.departure[1], self.departure[4]
        arr = arrival_cylindrical(self.kind, self.target, 0.0, T)
        th_f = th_i + (float(arr[1]) - th_i) % TWO_PI
        n = (th_i + 0.5 * (th_dot_i + float(arr[4])) * T - th_f) / TWO_PI
        return max(0, int(round(n)))

    def revolution_classes(self) -> list[int]:
        """Plausible revolution classes, nearest to eq. (5)'s first: eq. (5)'s value at
        ``tof_ref`` and its neighbours, widened to every class the time-of-flight bounds allow
        when the azimuth advances at a rate between the two ends' (their own angular rates, their
        circular mean motions r^-1.5 and the mean motions a^-1.5 of their osculating orbits),
        and one class beyond that range each way."""
        n5 = self.auto_n_rev(self.tof_ref)
        lo, hi = self.transfer.tof_bounds
        arr = [float(v) for v in self.arrival_state(self.tof_ref)]
        rates = [abs(self.departure[4]), abs(arr[4]), self.departure[0] ** -1.5, arr[0] ** -1.5]
        for st in (self.departure, arr):  # the osculating orbits' mean motions (vis-viva)
            s = math.hypot(st[0], st[2])
            v2 = st[3] ** 2 + (st[0] * st[4]) ** 2 + st[5] ** 2
            if 2.0 / s - v2 > 0.0:
                rates.append((2.0 / s - v2) ** 1.5)
        # one class beyond the mean motions each way: a spiral may dip inside or outside both orbits
        k_lo = math.floor(min(rates) * lo / TWO_PI) - 1
        k_hi = math.floor(max(rates) * hi / TWO_PI) + 1
        classes = range(max(0, min(k_lo, n5 - 1)), max(k_hi, n5 + 1) + 1)
        return sorted(classes, key=lambda k: (abs(k - n5), -k))

    def n_rev_at(self, T: float) -> int:
        """Whole revolutions flown with the fixed unwrapping when the time of flight is T."""
        theta_f = float(self.arrival_state(T)[1])
        return int(math.floor((theta_f - self.departure[1]) / TWO_PI))

    def tau_conditions(self, T, ops: Ops = NUMPY, arrival=None, excess=None):
        """For each shaped coordinate of the model (r, theta, z for the 3D one) the four
        conditions ``[q(0), q(1), q'(0), q'(1)]`` in scaled time (eq. (4): q' = T dq/dt).
        ``arrival`` overrides the arrival state (the NLP passes its auxiliary variables here);
        ``excess`` holds the Cartesian hyperbolic excess of each end in
        :attr:`Transfer.excess_ends` (three canonical components each), added to that end's
        velocity."""
        dep = self.departure
        arr = self.arrival_state(T, ops) if arrival is None else arrival
        dep, arr = self.with_excess(dep, arr, excess, ops)
        return conditions(self.transfer.dynamics, dep, arr, T)

    def with_excess(self, dep, arr, excess, ops: Ops = NUMPY):
        """The departure and arrival cylindrical states with the ends' excess added (``excess``
        as in :meth:`tau_conditions`; None or empty: unchanged)."""
        if excess is None or not self.transfer.excess_ends:
            return dep, arr
        for k, end in enumerate(self.transfer.excess_ends):
            v = [excess[3 * k + i] for i in range(3)]
            if end == "departure":
                dep = add_excess(dep, v, ops)
            else:
                arr = add_excess(arr, v, ops)
        return dep, arr
