"""The inverse-polynomial shape of Wall and Conway (2009), the planar peer of Taheri's (2014)
chapter 2: ``1 / r = a + b theta + c theta^2 + ...``, thrust along the velocity.

With the thrust tangential the angular rate follows from the shape alone (Wall and Conway,
eq. (7); Petropoulos and Longuski's tangential-thrust relation)::

    theta_dot^2 = (mu / r^4) / (1 / r + d^2(1/r)/d theta^2),

so a shape that meets the boundary values of ``1/r``, of its slope (the flight-path angle,
``tan gamma = -r d(1/r)/d theta``) and of its curvature (the angular rate) at both ends is a
trajectory of the tangential-thrust equations *exactly*, not at points. Two versions, named
as the dissertation names them (chapter 2, section 2.4.2):

* ``degree=6``, time free (six coefficients ``a .. f``, a fifth-degree polynomial): the six
  boundary conditions fix every coefficient; the time of flight is an output.
* ``degree=7``, time fixed (seven coefficients ``a .. g``, Wall and Conway's "sixth-order"
  polynomial of eq. (2.2)): ``d`` is free, ``e, f, g`` follow from the final conditions for
  each ``d``, and ``d`` is the root of ``TOF(d) = T`` (the dissertation starts it at 0).

The dissertation's "6th" and "7th degree" count coefficients (its eq. (2.2) has seven, a to g,
and it calls that polynomial the seven-parameter one); docs/conventions.md records the reading
and the numbers that decide it (the 206,331.4 s of the time-free LEO-GEO solution).

The thrust acceleration is eq. (2.11)'s T_a of the shape; delta-V is its integral in time,
``int |T_a| / theta_dot d theta``. The result samples like a shaping result (``state``,
``thrust`` in SI), so :func:`shaping.solvers.verify.verify` integrates it forward.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..core.frames import cylindrical_to_cartesian, cylindrical_vector_to_cartesian
from ..shapes.boundary import Transfer
from .status import Result, Status

#: Quadrature points over the transfer angle (Simpson; the sampling interpolates on them).
GRID = 20001


@dataclass(frozen=True)
class IPBoundary:
    """Planar boundary values (canonical units): radii, flight-path angles, angular rates and
    the transfer angle ``psi = theta_f - theta_i`` (revolutions included)."""

    r1: float
    r2: float
    gamma1: float
    gamma2: float
    thd1: float
    thd2: float
    psi: float

    @classmethod
    def of(cls, dep, arr, psi: float) -> IPBoundary:
        """From cylindrical ``(r, theta, z, r_dot, theta_dot, z_dot)`` states."""
        g1 = math.atan2(dep[3], dep[0] * dep[4])
        g2 = math.atan2(arr[3], arr[0] * arr[4])
        return cls(float(dep[0]), float(arr[0]), g1, g2, float(dep[4]), float(arr[4]), float(psi))


def _powers(theta, n, deriv=0):
    """Columns d^deriv/dtheta^deriv theta^k, k = 0 .. n-1."""
    theta = np.atleast_1d(np.asarray(theta, float))
    out = np.zeros((theta.size, n))
    for k in range(deriv, n):
        out[:, k] = math.factorial(k) / math.factorial(k - deriv) * theta ** (k - deriv)
    return out


def coefficients(bc: IPBoundary, degree: int, d: float = 0.0, mu: float = 1.0) -> np.ndarray:
    """The polynomial coefficients of ``1/r`` (lowest first): ``a, b, c`` from the departure,
    the last three from the arrival; for ``degree=7``, ``d`` (the theta^3 coefficient) given."""
    if degree not in (6, 7):
        raise ValueError(f"degree: the inverse polynomial has 6 (time free) or 7 (time fixed) coefficients, got "
                         f"{degree!r}")
    n = degree
    c = np.zeros(n)
    c[0] = 1.0 / bc.r1
    c[1] = -math.tan(bc.gamma1) / bc.r1
    c[2] = 0.5 * (mu / (bc.r1**4 * bc.thd1**2) - 1.0 / bc.r1)
    if n == 7:
        c[3] = d
    known = [0, 1, 2] + ([3] if n == 7 else [])
    unknown = [k for k in range(n) if k not in known]
    rhs = np.array([1.0 / bc.r2, -math.tan(bc.gamma2) / bc.r2, mu / (bc.r2**4 * bc.thd2**2) - 1.0 / bc.r2])
    rows = np.vstack([_powers(bc.psi, n, k) for k in range(3)])
    c[unknown] = np.linalg.solve(rows[:, unknown], rhs - rows[:, known] @ c[known])
    return c


def _profile(c: np.ndarray, theta: np.ndarray, mu: float = 1.0) -> dict:
    """r, theta_dot, flight-path angle and T_a along theta for coefficients ``c``."""
    n = c.size
    u, u1, u2, u3 = (_powers(theta, n, k) @ c for k in range(4))
    with np.errstate(invalid="ignore", divide="ignore"):
        r = 1.0 / u
        den = u + u2
        thd = np.sqrt(mu / (r**4 * den))
        tan_g = -r * u1
        # Wall and Conway (2009), eq. (9)
        ta = -mu / (2.0 * r**3 * np.cos(np.arctan(tan_g))) * (u3 - tan_g / r) / den**2
    return {"r": r, "thd": thd, "tan_gamma": tan_g, "ta": ta, "den": den}


def _simpson_cumulative(y: np.ndarray, x: np.ndarray) -> np.ndarray:
    from scipy.integrate import cumulative_simpson

    return cumulative_simpson(y, x=x, initial=0.0)


def time_of_flight(c: np.ndarray, psi: float, mu: float = 1.0, points: int = GRID) -> float:
    """``int_0^psi d theta / theta_dot`` (nan when the shape is not flyable: 1/r + (1/r)'' <= 0
    or r <= 0 somewhere)."""
    th = np.linspace(0.0, psi, points)
    p = _profile(c, th, mu)
    if not (np.all(p["r"] > 0) and np.all(p["den"] > 0)):
        return math.nan
    from scipy.integrate import simpson

    return float(simpson(1.0 / p["thd"], x=th))


class IPResult(Result):
    """An inverse-polynomial trajectory: its numbers and its sampling in SI (the interface
    :func:`shaping.solvers.verify.verify` and the plots read)."""

    FIELDS = {
        "transfer": "the transfer solved", "degree": "6 (time free) or 7 (time of flight met)",
        "coef": "the polynomial's coefficients of 1/r in theta", "bc": "the boundary conditions (IPBoundary)",
        "theta_i": "the departure azimuth (rad)", "iterations": "the time-of-flight root search's evaluations",
        "solve_time": "wall-clock seconds", "flyable": "whether r > 0 and 1/r + (1/r)'' > 0 on the way",
        "delta_v": "m/s", "peak_accel": "largest |a| (m/s^2)", "radius_min": "smallest radius (m)",
        "T": "canonical time of flight", "tof": "time of flight (s)", "departure_jd": "departure (JD, TDB)",
        "max_accel_ratio": "peak |a| over the limit (None without one)",
        "below_surface": "whether the path dips below the central body's surface",
        "verification": "the forward flight (shaping.solvers.verify), when flown",
    }

    problem = None

    def __init__(self, transfer: Transfer, degree: int, coef: np.ndarray, bc: IPBoundary, theta_i: float,
                 success: bool, message: str, iterations: int, solve_time: float) -> None:
        super().__init__(status=Status.CONVERGED if success else Status.SOLVER_FAILED)
        self.transfer, self.degree, self.coef, self.bc = transfer, degree, coef, bc
        self.theta_i = theta_i
        self.success, self.message, self.iterations, self.solve_time = success, message, iterations, solve_time
        u = transfer.units
        th = np.linspace(0.0, bc.psi, GRID)
        p = _profile(coef, th)
        self.flyable = bool(np.all(p["r"] > 0) and np.all(p["den"] > 0))
        self._theta = th
        if self.flyable:
            self._t = _simpson_cumulative(1.0 / p["thd"], th)
            T = float(self._t[-1])
            self.delta_v = float(_simpson_cumulative(np.abs(p["ta"]) / p["thd"], th)[-1]) * u.V
            self.peak_accel = float(np.max(np.abs(p["ta"]))) * u.A
            self.radius_min = float(np.min(p["r"])) * u.L
        else:
            T = math.nan
            self.delta_v = self.peak_accel = math.inf
            self.radius_min = float(np.nanmin(np.where(p["r"] > 0, p["r"], np.nan), initial=np.inf)) * u.L
        self.T = T
        self.tof = T * u.TIME
        self.departure_jd = transfer.departure_jd
        lim = transfer.max_accel
        self.max_accel_ratio = None if lim is None else self.peak_accel / lim
        surface = u.surface
        self.below_surface = bool(surface > 0 and not self.radius_min > surface)

    def _theta_at(self, t):
        from scipy.interpolate import CubicSpline

        if not hasattr(self, "_spline"):
            self._spline = CubicSpline(self._t, self._theta)
        tc = np.clip(np.atleast_1d(np.asarray(t, float)) / self.transfer.units.TIME, 0.0, self.T)
        return self._spline(tc)

    def state(self, t) -> np.ndarray:
        """Cartesian ``[x, y, z, vx, vy, vz]`` (m, m/s) at times ``t`` (s from departure)."""
        u = self.transfer.units
        th = self._theta_at(t)
        p = _profile(self.coef, th)
        rd = p["tan_gamma"] * p["r"] * p["thd"]
        pos, vel = cylindrical_to_cartesian(p["r"], th + self.theta_i, 0.0 * th, rd, p["thd"], 0.0 * th)
        return np.column_stack([*(q * u.L for q in pos), *(v * u.V for v in vel)])

    def thrust(self, t) -> np.ndarray:
        """Cartesian thrust acceleration (m/s^2): T_a along the velocity."""
        th = self._theta_at(t)
        p = _profile(self.coef, th)
        cg = 1.0 / np.sqrt(1.0 + p["tan_gamma"] ** 2)
        a_r, a_th = p["ta"] * p["tan_gamma"] * cg, p["ta"] * cg
        out = cylindrical_vector_to_cartesian(th + self.theta_i, a_r, a_th, 0.0 * th)
        return np.column_stack(out) * self.transfer.units.A

    def target_si(self) -> np.ndarray:
        """The end the shape was built to meet (m, m/s): the arrival radius, flight-path angle and
        angular rate at theta_i + psi (for the time-free version, wherever the body is then)."""
        u, bc = self.transfer.units, self.bc
        rd = math.tan(bc.gamma2) * bc.r2 * bc.thd2
        pos, vel = cylindrical_to_cartesian(bc.r2, self.theta_i + bc.psi, 0.0, rd, bc.thd2, 0.0)
        return np.array([*(q * u.L for q in pos), *(v * u.V for v in vel)], dtype=float)

    def summary(self) -> dict:
        return {"method": f"inverse-polynomial-{self.degree}", "success": self.success, "status": int(self.status),
                "message": self.message,
                "delta_v_km_s": self.delta_v / 1e3, "tof_s": self.tof, "tof_days": self.tof / 86400.0,
                "peak_accel_m_s2": self.peak_accel, "max_accel_ratio": self.max_accel_ratio,
                "radius_min_km": self.radius_min / 1e3, "below_surface": self.below_surface,
                "iterations": self.iterations, "solve_time_s": self.solve_time,
                "coefficients": [float(v) for v in self.coef]}


def solve(transfer: Transfer, degree: int = 7, psi: float | None = None, d0: float = 0.0,
          max_iter: int = 100) -> IPResult:
    """The inverse-polynomial trajectory of a planar transfer.

    ``psi`` is the transfer angle (rad, revolutions included); default: the arrival body's
    azimuth at the fixed time of flight unwrapped by ``transfer.n_rev`` whole turns (the
    shape NLP's reading). ``degree=7`` needs a fixed time of flight and solves ``TOF(d) = T``
    by the secant method from ``d0`` (then bracketing, when the secant leaves the flyable
    range); ``degree=6`` ignores the time of flight, which it returns.
    """
    import time

    from ..shapes.boundary import BoundaryModel

    t0 = time.perf_counter()
    if transfer.max_accel is not None and transfer.max_accel <= 0:
        raise ValueError("max_accel_m_s2: must be > 0")
    if degree == 7 and transfer.tof_free:
        raise ValueError("tof_days: the 7-coefficient inverse polynomial needs a fixed time of flight")
    bm = BoundaryModel(transfer)
    T = bm.tof_ref
    dep = bm.departure
    arr = [float(v) for v in bm.arrival_state(T)]
    if psi is None:
        psi = arr[1] - dep[1]
    if not (math.isfinite(psi) and psi > 0):
        raise ValueError(f"psi: the transfer angle must be finite and > 0, got {psi!r}")
    bc = IPBoundary.of(dep, arr, psi)
    if degree == 6:
        c = coefficients(bc, 6)
        res = IPResult(transfer, 6, c, bc, dep[1], True, "time free: the six conditions fix the shape", 0,
                       time.perf_counter() - t0)
        return _verdict(res)
    coefficients(bc, 7, d0)  # validates the degree

    def g(d):
        return time_of_flight(coefficients(bc, 7, d), psi) - T

    it, d_a, d_b = 0, d0, d0 + (1e-4 if d0 == 0 else 1e-3 * abs(d0))
    g_a, g_b = g(d_a), g(d_b)
    ok = False
    while it < max_iter:
        it += 1
        if not (math.isfinite(g_a) and math.isfinite(g_b)) or g_b == g_a:
            break
        d_new = d_b - g_b * (d_b - d_a) / (g_b - g_a)
        d_a, g_a, d_b, g_b = d_b, g_b, d_new, g(d_new)
        if math.isfinite(g_b) and abs(g_b) < 1e-10 * T:
            ok = True
            break
    d = d_b
    if not ok:
        d, it2, ok = _bracket(g, T, d0)
        it += it2
    res = IPResult(transfer, 7, coefficients(bc, 7, d), bc, dep[1], ok,
                   "time of flight met" if ok else "no d meets the time of flight with a flyable shape", it,
                   time.perf_counter() - t0)
    return _verdict(res)


def _bracket(g, T: float, d0: float) -> tuple[float, int, bool]:
    """A flyable sign change of ``g`` on a widening grid around ``d0``, then Brent's method."""
    from scipy.optimize import brentq

    it = 0
    for span in (1e-4, 1e-3, 1e-2, 1e-1, 1.0):
        ds = d0 + np.linspace(-span, span, 41)
        vals = []
        for d in ds:
            it += 1
            vals.append(g(d))
        for da, ga, db, gb in zip(ds[:-1], vals[:-1], ds[1:], vals[1:], strict=True):
            if math.isfinite(ga) and math.isfinite(gb) and ga * gb <= 0:
                d = brentq(g, da, db, xtol=1e-16, rtol=1e-14)
                return float(d), it + 50, True
    return d0, it, False


def _verdict(res: IPResult) -> IPResult:
    """Unsuccessful with the reason when the shape cannot be flown, dips below the surface or
    breaks the limit."""
    if not res.flyable:
        res.success, res.status = False, Status.INVALID_SHAPE
        res.message = "the shape is not flyable (1/r + (1/r)'' <= 0 or r <= 0 on the way)"
    elif res.below_surface:
        res.success, res.status = False, Status.INVALID_SHAPE
        res.message = (f"the trajectory goes below the central body's surface (lowest altitude "
                       f"{(res.radius_min - res.transfer.units.surface) / 1e3:.1f} km)")
    elif res.max_accel_ratio is not None and res.max_accel_ratio > 1.0 + 1e-6:
        res.success, res.status = False, Status.INFEASIBLE
        res.message = f"the limit is not met: the shape peaks at {res.max_accel_ratio:.3f} x a_max"
    return res


__all__ = ["IPBoundary", "IPResult", "coefficients", "solve", "time_of_flight"]
