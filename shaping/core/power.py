"""Solar-electric propulsion: the power a solar array gives at a distance from the Sun and the
thrust and mass flow a thruster makes of it.

The array (:class:`SolarArray`) gives ``P0 / R^2`` (inverse square) or the five-coefficient
model used by GMAT's ``SolarPowerSystem`` and EMTG (after Sauer),

    P(R) = P0 / R^2 (c1 + c2 / R + c3 / R^2) / (1 + c4 R + c5 R^2),   R in AU,

less the bus power, capped at ``power_max_kw``. The thruster (:class:`Thruster`) takes the
power within its throttle range ``[p_min, p_max]``: a constant-efficiency model,
``F = 2 eta P / (g0 Isp)`` and ``mdot = F / (g0 Isp)``, or polynomials in the power (kW) for
thrust (N) and mass flow (kg/s). Below ``p_min`` it cannot run (no thrust); above ``p_max`` it
runs at ``p_max``.

:class:`PowerLimit` joins them with the spacecraft's initial mass: the thrust available at a
distance R, the acceleration that gives at the initial mass (the shaping NLP's conservative,
distance-dependent limit) and the effective exhaust velocity ``c = F / mdot`` there. The
thruster is run at the operating power ``P_op(R)`` (the array's power within the throttle
range) and duty-cycled to a smaller thrust, so a thrust ``s <= F(R)`` costs ``s / c(R)`` of
mass flow. For a thruster whose specific impulse grows with power (the NEXT fit below, and
every constant-efficiency model) that is the least mass flow for the thrust: no lower power
setting does better.

Every function takes ``ops`` (:mod:`shaping.core.backend`): numbers, arrays or CasADi symbols.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .backend import NUMPY, Ops
from .constants import G0

#: The inverse-square law's coefficients in the five-coefficient form.
INVERSE_SQUARE = (1.0, 0.0, 0.0, 0.0, 0.0)

#: A five-coefficient array model normalised to 1 at 1 AU: the coefficients of GMAT's
#: ``SolarPowerSystem`` (SolarCoeff1-5) in its sample scripts (NASA GSFC, GMAT R2020a).
GMAT_ARRAY = (1.09351, -0.0483642, -0.145066, -0.118771, 0.0183965)

#: NASA's NEXT ion thruster as 4th-order polynomials in the input power (kW), valid on
#: 0.64-7.36 kW: thrust in N and mass flow in kg/s (GMAT's ``ElectricThruster``
#: ``ThrustMassPolynomial`` sample coefficients). It gives 26 mN at 0.64 kW and 234 mN at
#: 4,120 s at 7.36 kW.
NEXT_THRUST = (1.19388817e-02, 1.60989424e-02, 1.14181412e-02, -2.04053417e-03, 1.01855017e-04)
NEXT_MASS_FLOW = (2.75956482e-06, -1.71102132e-06, 1.21670237e-06, -2.07253445e-07, 1.10213671e-08)
NEXT_THROTTLE_KW = (0.64, 7.36)

LAWS = ("inverse-square", "solar-array")
THRUSTER_MODELS = ("constant", "polynomial")


def _positive(value, key: str, *, zero: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) \
            or value < 0 or (value == 0 and not zero):
        raise ValueError(f"{key}: must be a finite number {'>=' if zero else '>'} 0, got {value!r}")
    return float(value)


#: Width (kW) of the smooth minimum that replaces a cap in the NLPs' expressions: a kink in the
#: law (the array's cap, the throttle's top) is a jump in the derivatives IPOPT follows. The smooth
#: form ``(a + b - sqrt((a - b)^2 + w^2)) / 2`` lies below the minimum by at most w / 2, so an NLP
#: that meets it meets the law; numbers (the checks) take the exact minimum.
SMOOTH_KW = 0.01


def _min(a, b, ops: Ops):
    if ops.symbolic:
        return 0.5 * (a + b - ops.sqrt((a - b) * (a - b) + SMOOTH_KW * SMOOTH_KW))
    return ops.fmin(a, b)


def _poly(coefficients, x, ops: Ops):
    out = 0.0 * x + coefficients[-1]
    for c in reversed(coefficients[:-1]):  # Horner
        out = out * x + c
    return out


@dataclass(frozen=True)
class SolarArray:
    """A solar array: ``power_1au_kw`` at 1 AU, its ``law`` with distance, the bus's own
    ``bus_power_kw`` taken first and the rest capped at ``power_max_kw`` (None: no cap)."""

    power_1au_kw: float
    law: str = "inverse-square"
    coefficients: tuple[float, ...] = INVERSE_SQUARE
    power_max_kw: float | None = None
    bus_power_kw: float = 0.0

    def __post_init__(self) -> None:
        _positive(self.power_1au_kw, "power_1au_kw")
        if self.law not in LAWS:
            raise ValueError(f"power_law: expected one of {', '.join(LAWS)}, got {self.law!r}")
        try:
            c = tuple(float(v) for v in self.coefficients)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"array_coefficients: expected five numbers, got {self.coefficients!r}") from exc
        if len(c) != 5 or not all(math.isfinite(v) for v in c):
            raise ValueError(f"array_coefficients: expected five finite numbers, got {self.coefficients!r}")
        if self.law == "inverse-square" and c != INVERSE_SQUARE:
            raise ValueError("array_coefficients: the inverse-square law takes none; use power_law = \"solar-array\"")
        object.__setattr__(self, "coefficients", c)
        if self.power_max_kw is not None:
            _positive(self.power_max_kw, "power_max_kw")
        _positive(self.bus_power_kw, "bus_power_kw", zero=True)
        if self.bus_power_kw >= self.power_1au_kw:
            raise ValueError(f"bus_power_kw: the bus ({self.bus_power_kw} kW) takes all of the array's "
                             f"{self.power_1au_kw} kW at 1 AU")

    def power(self, R_au, ops: Ops = NUMPY):
        """Power (kW) left for the thruster at ``R_au`` from the Sun."""
        c1, c2, c3, c4, c5 = self.coefficients
        inv = 1.0 / R_au
        p = self.power_1au_kw * inv * inv * (c1 + c2 * inv + c3 * inv * inv) / (1.0 + c4 * R_au + c5 * R_au * R_au)
        p = p - self.bus_power_kw
        if self.power_max_kw is not None:
            p = _min(p, self.power_max_kw, ops)
        return ops.fmax(p, 0.0)


@dataclass(frozen=True)
class Thruster:
    """A thruster on ``throttle_kw = (p_min, p_max)`` of input power: ``model = "constant"``
    (``efficiency`` and ``isp_s``) or ``"polynomial"`` (``thrust_coefficients`` in N and
    ``mass_flow_coefficients`` in kg/s, lowest power first, P in kW)."""

    throttle_kw: tuple[float, float]
    model: str = "constant"
    efficiency: float | None = None
    isp_s: float | None = None
    thrust_coefficients: tuple[float, ...] | None = None
    mass_flow_coefficients: tuple[float, ...] | None = None
    source: str = ""

    def __post_init__(self) -> None:
        if self.model not in THRUSTER_MODELS:
            raise ValueError(f"thruster: expected one of {', '.join(THRUSTER_MODELS)}, got {self.model!r}")
        try:
            lo, hi = (float(v) for v in self.throttle_kw)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"throttle_kw: expected [p_min, p_max] in kW, got {self.throttle_kw!r}") from exc
        if not (math.isfinite(lo) and math.isfinite(hi)) or lo < 0 or hi <= 0:
            raise ValueError(f"throttle_kw: expected finite powers with p_max > 0, got {self.throttle_kw!r}")
        if lo >= hi:
            raise ValueError(f"throttle_kw: the range is inverted or empty (p_min {lo} >= p_max {hi})")
        object.__setattr__(self, "throttle_kw", (lo, hi))
        if self.model == "constant":
            if self.efficiency is None or not 0 < self.efficiency <= 1:
                raise ValueError(f"efficiency: the constant thruster needs an efficiency in (0, 1], got "
                                 f"{self.efficiency!r}")
            _positive(self.isp_s, "isp_s")
            if self.thrust_coefficients is not None or self.mass_flow_coefficients is not None:
                raise ValueError("thrust_coefficients: the constant thruster takes no polynomials")
            return
        for key in ("thrust_coefficients", "mass_flow_coefficients"):
            c = getattr(self, key)
            try:
                c = tuple(float(v) for v in c)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"{key}: expected a list of numbers, got {c!r}") from exc
            if not c or not all(math.isfinite(v) for v in c):
                raise ValueError(f"{key}: expected finite numbers, got {getattr(self, key)!r}")
            object.__setattr__(self, key, c)
        for p in (lo, hi):
            f, m = _poly(self.thrust_coefficients, p, NUMPY), _poly(self.mass_flow_coefficients, p, NUMPY)
            if not (f > 0 and m > 0):
                raise ValueError(f"thrust_coefficients: the polynomials give thrust {f:.4g} N and mass flow "
                                 f"{m:.4g} kg/s at {p} kW; both must be > 0 over the throttle range")

    def operating_power(self, p, ops: Ops = NUMPY):
        """The power (kW) the thruster runs at from ``p`` available (within the range; below
        p_min it does not run, and this is 0)."""
        lo, hi = self.throttle_kw
        return ops.where(p < lo, 0.0 * p, _min(p, hi, ops))

    def thrust(self, p, ops: Ops = NUMPY):
        """Thrust (N) at ``p`` kW available."""
        q = self.operating_power(p, ops)
        if self.model == "constant":
            return 2.0 * self.efficiency * q * 1e3 / (G0 * self.isp_s)
        lo = self.throttle_kw[0]
        return ops.where(q > 0.0, _poly(self.thrust_coefficients, ops.fmax(q, lo), ops), 0.0 * q)

    def exhaust_velocity(self, p, ops: Ops = NUMPY):
        """Effective exhaust velocity ``F / mdot`` (m/s) at ``p`` kW available (at p_min's
        setting where the thruster cannot run, so that it stays finite)."""
        if self.model == "constant":
            return 0.0 * p + G0 * self.isp_s
        lo, hi = self.throttle_kw
        q = _min(ops.fmax(p, lo), hi, ops)
        return _poly(self.thrust_coefficients, q, ops) / _poly(self.mass_flow_coefficients, q, ops)

    def mass_flow(self, p, ops: Ops = NUMPY):
        """Mass flow (kg/s) at full thrust with ``p`` kW available."""
        return self.thrust(p, ops) / self.exhaust_velocity(p, ops)

    def isp(self, p, ops: Ops = NUMPY):
        """Specific impulse (s) at ``p`` kW available."""
        return self.exhaust_velocity(p, ops) / G0


def law_ratio(value, limit, floor: float = 0.0) -> float:
    """The largest ``value / limit`` (numpy arrays): where the law gives nothing (``limit`` 0, the
    thruster cannot run) a value above ``floor`` is infinitely over it, one at or below is not."""
    value, limit = np.asarray(value, dtype=float), np.asarray(limit, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        q = np.where(limit > 0.0, value / np.where(limit > 0.0, limit, 1.0), np.where(value > floor, np.inf, 0.0))
    return float(np.max(q))


@dataclass(frozen=True)
class PowerLimit:
    """A solar-electric spacecraft: ``array``, ``thruster`` and initial ``mass_kg``."""

    array: SolarArray
    thruster: Thruster
    mass_kg: float

    def __post_init__(self) -> None:
        if not isinstance(self.array, SolarArray):
            raise ValueError(f"power_1au_kw: expected a SolarArray, got {self.array!r}")
        if not isinstance(self.thruster, Thruster):
            raise ValueError(f"thruster: expected a Thruster, got {self.thruster!r}")
        _positive(self.mass_kg, "mass_kg")

    def thrust(self, R_au, ops: Ops = NUMPY):
        """Thrust (N) available at ``R_au`` from the Sun."""
        return self.thruster.thrust(self.array.power(R_au, ops), ops)

    def accel(self, R_au, ops: Ops = NUMPY):
        """Thrust acceleration (m/s^2) available at ``R_au`` at the initial mass."""
        return self.thrust(R_au, ops) / self.mass_kg

    def exhaust_velocity(self, R_au, ops: Ops = NUMPY):
        """Effective exhaust velocity (m/s) at ``R_au``."""
        return self.thruster.exhaust_velocity(self.array.power(R_au, ops), ops)

    @property
    def max_thrust_n(self) -> float:
        """The most thrust the thruster makes (at p_max): the limit's upper bound."""
        return float(self.thruster.thrust(self.thruster.throttle_kw[1]))

    @property
    def max_accel(self) -> float:
        """The most acceleration (m/s^2) at the initial mass."""
        return self.max_thrust_n / self.mass_kg
