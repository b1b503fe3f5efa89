"""The GPM's objectives as strategies of one transcription: minimum delta-V (``MinDV``, the control
bounded by a_max) and minimum fuel (``MinFuel``, the mass a state, the thrust bounded by F_max).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

from ..core.backend import CASADI
from ..core.constants import AU


def sun_distance(gpm, X):
    """Distance from the Sun (AU) of cylindrical states ``X`` (rows; CasADi or numpy)."""
    return (X[:, 0] * X[:, 0] + X[:, 2] * X[:, 2]) ** 0.5 * (gpm.units.L / AU)


class Objective:
    """What an objective owns in the transcription: the state size (the mass is a seventh state
    in min-fuel), how the control becomes an acceleration, its extra rows, the cost, the control
    bound and the outcome reported. Min-dV and min-fuel are the two; min-time would be a third."""

    name: str
    ns: int

    def control_unit(self, gpm) -> float:
        """SI per canonical control unit."""
        return gpm.units.A

    def acceleration(self, U, X):
        """The thrust acceleration at the LG points of a segment (CasADi) from its controls."""
        return U

    def initial_rows(self, X0) -> list:
        return []

    def thrust_of(self, u: np.ndarray, x: np.ndarray) -> np.ndarray:
        """Thrust acceleration (canonical) from interpolated controls and states (numpy)."""
        return u

    def segment_rows(self, DX, S, h, gpm, X=None) -> list:
        return []

    def power_limit(self, gpm, R_au, ops=CASADI):
        """The control bound (canonical) a power-limited thruster gives at ``R_au``."""
        return gpm.transfer.power.accel(R_au, ops) / gpm.units.A

    def cost(self, integral, end):
        return integral

    def lower_bounds(self, lbx, start: int, N: int) -> None:
        """Bounds of the extra states of one segment block starting at ``start``."""

    def limit(self, gpm, guess) -> float:
        if gpm.transfer.max_accel is None:
            return math.inf
        return gpm.transfer.max_accel_canonical

    def with_mass(self, gpm, X, A, times, T: float, result=None):
        """``(X, U)`` of a guess from cylindrical states and accelerations per segment (at the
        mesh's ``times``, TOF ``T``) and the trajectory they came from."""
        return X, A


class MinDV(Objective):
    name, ns = "min-dv", 6


class MinFuel(Objective):
    name, ns = "min-fuel", 7

    def control_unit(self, gpm) -> float:
        return gpm.thrust_unit

    def acceleration(self, U, X):
        return U / ca.repmat(X[1:, 6], 1, 3)

    def initial_rows(self, X0) -> list:
        return [X0[0, 6] - 1.0]

    def thrust_of(self, u: np.ndarray, x: np.ndarray) -> np.ndarray:
        return u / x[:, 6:7]

    def segment_rows(self, DX, S, h, gpm, X=None) -> list:
        """m' = -s / c: c the exhaust velocity, constant or (a power-limited thruster) the one
        at each point's distance from the Sun (the thruster duty-cycled at its operating power)."""
        if gpm.transfer.power is None:
            return [DX[:, 6] + h / 2 * S / gpm.c]
        c = gpm.transfer.power.exhaust_velocity(sun_distance(gpm, X[1:, :]), CASADI) / gpm.units.V
        return [DX[:, 6] + h / 2 * S / c]

    def power_limit(self, gpm, R_au, ops=CASADI):
        return gpm.transfer.power.thrust(R_au, ops) / gpm.thrust_unit

    def cost(self, integral, end):
        return -end[6]

    def lower_bounds(self, lbx, start: int, N: int) -> None:
        lbx[start + 6 * (N + 1):start + 7 * (N + 1)] = 1e-3

    def limit(self, gpm, guess) -> float:
        if gpm.transfer.power is not None:
            return gpm.transfer.power.max_thrust_n / gpm.thrust_unit
        if gpm.spacecraft.max_thrust_n is not None:
            return gpm.spacecraft.max_thrust_n / gpm.thrust_unit
        if guess.kind == "naive":
            raise ValueError("spacecraft.max_thrust_n: needed when the min-fuel refinement starts from the naive "
                             "guess (otherwise F_max = max a(t) m(t) of the shaped trajectory)")
        return gpm.peak_control(guess)

    def with_mass(self, gpm, X, A, times, T: float, result=None):
        """The mass: the result's own where it has one, otherwise from integrating
        m' = -m |a| / (Isp g0) along its acceleration (constant 1 without a result)."""
        if result is None:
            mass = [np.ones(len(tk)) for tk in times]
        else:
            own = getattr(result, "mass", None)
            if callable(own) and own(0.0) is not None:
                mass = [own(tk * gpm.units.TIME) / gpm.spacecraft.mass_kg for tk in times]
            else:
                from scipy.integrate import cumulative_trapezoid

                fine = np.linspace(0.0, T, 4001)
                amag = np.linalg.norm(result.thrust_cylindrical(fine * gpm.units.TIME), axis=1) / gpm.units.A
                m = np.exp(-cumulative_trapezoid(amag, fine, initial=0.0) / gpm.c)
                mass = [np.interp(tk, fine, m) for tk in times]
        X = [np.column_stack([x, mk]) for x, mk in zip(X, mass, strict=True)]
        return X, [a * mk[1:, None] for a, mk in zip(A, mass, strict=True)]


#: The objectives by ``RefineOptions.problem``.
OBJECTIVES = {o.name: o for o in (MinDV(), MinFuel())}
