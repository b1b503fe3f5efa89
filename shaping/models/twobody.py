"""Two-body motion about the Sun in cylindrical coordinates, 3D and planar."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core.backend import NUMPY, Ops
from ..core.frames import cylindrical_vector_to_cartesian
from .base import HELIOCENTRIC, Units


def _distance_above(centre: np.ndarray, radius: float):
    """The flight's height above the sphere of ``radius`` at ``centre`` (m)."""
    return lambda y: float(np.linalg.norm(y[:3] - centre)) - radius


@dataclass(frozen=True)
class TwoBody:
    """Heliocentric two-body motion in (r, theta, z), the thrust free in direction."""

    units: Units = HELIOCENTRIC
    name: str = "two-body"
    coordinates: tuple[str, ...] = ("r", "theta", "z")
    state_index: tuple[int, ...] = (0, 1, 2)
    controls: tuple[str, ...] = ("a_r", "a_theta", "a_z")
    residual_objective: bool = False  # residuals (none here) as equality rows
    #: Whether a transfer may turn clockwise (a negative ``n_rev``): heliocentric transfers
    #: never do; a retrograde lunar orbit in the rotating frame does.
    clockwise: bool = False

    def bodies(self) -> tuple:
        """``((centre, radius), ...)`` in m of the solid bodies a flight must not enter, in the
        model's frame (the verification stops a flight that does)."""
        return (((0.0, 0.0, 0.0), self.units.surface),) if self.units.surface > 0 else ()

    def flight_limits(self) -> list:
        """Functions of the integrated SI state ``[x, y, z, vx, vy, vz]`` that stay positive on
        a valid flight: the distance to each of :meth:`bodies` above its surface (the
        verification stops a flight where one crosses zero)."""
        return [_distance_above(np.asarray(c, float), rad) for c, rad in self.bodies()]

    def control(self, st, T, ops: Ops = NUMPY, mu: float = 1.0):
        """Radial, transverse and axial thrust acceleration ``(a_r, a_theta, a_z)``.

        The states carry tau-derivatives; with ``d/dt = (1/T) d/dtau``:

            a_r     = (r'' - r theta'^2) / T^2 + mu r / s^3
            a_theta = (r theta'' + 2 r' theta') / T^2
            a_z     = z'' / T^2 + mu z / s^3,          s = sqrt(r^2 + z^2).
        """
        inv_t2 = 1.0 / (T * T)
        s2 = st.r * st.r + st.z * st.z
        grav = mu / (s2 * ops.sqrt(s2))
        a_r = (st.r2 - st.r * st.th1 * st.th1) * inv_t2 + grav * st.r
        a_th = (st.r * st.th2 + 2.0 * st.r1 * st.th1) * inv_t2
        a_z = st.z2 * inv_t2 + grav * st.z
        return a_r, a_th, a_z

    def control_cartesian(self, st, controls, ops: Ops = NUMPY):
        return cylindrical_vector_to_cartesian(st.th, *controls, ops)

    def steer(self, vel, accel, ops: Ops | None = None):
        """The thrust as it is: its direction is free (on any backend)."""
        return accel

    def rhs(self, pos, vel, accel, ops: Ops = NUMPY, mu: float = 1.0):
        """Cartesian two-body equations with an applied acceleration: ``(r_dot, v_dot)``."""
        x, y, z = pos
        r2 = x * x + y * y + z * z
        k = -mu / (r2 * ops.sqrt(r2))
        return tuple(vel), (k * x + accel[0], k * y + accel[1], k * z + accel[2])

    def radius(self, st):
        return st.r

    def residuals(self, st, T, ops: Ops = NUMPY) -> tuple:
        """No equality rows: the thrust is free in direction."""
        return ()

    def project(self, state):
        return state


@dataclass(frozen=True)
class TwoBodyPlanar(TwoBody):
    """Heliocentric two-body motion in the ecliptic plane: (r, theta) shaped, z removed.

    The boundary states are the bodies' in-plane components (their z and z-dot are dropped);
    the verification integrates the same Cartesian equations with zero out-of-plane thrust from
    the projected departure state.
    """

    name: str = "two-body-planar"
    coordinates: tuple[str, ...] = ("r", "theta")
    state_index: tuple[int, ...] = (0, 1)
    controls: tuple[str, ...] = ("a_r", "a_theta")

    def control(self, st, T, ops: Ops = NUMPY, mu: float = 1.0):
        """``(a_r, a_theta)``: the planar equations (z removed, s = r)."""
        inv_t2 = 1.0 / (T * T)
        grav = mu / (st.r * st.r)
        a_r = (st.r2 - st.r * st.th1 * st.th1) * inv_t2 + grav
        a_th = (st.r * st.th2 + 2.0 * st.r1 * st.th1) * inv_t2
        return a_r, a_th

    def control_cartesian(self, st, controls, ops: Ops = NUMPY):
        a_r, a_th = controls
        return cylindrical_vector_to_cartesian(st.th, a_r, a_th, 0.0 * a_r, ops)

    def project(self, state):
        """The in-plane part: z and v_z dropped (set to 0)."""
        out = np.array(state, dtype=float)
        out[[2, 5]] = 0.0
        return out


TWO_BODY = TwoBody()
TWO_BODY_PLANAR = TwoBodyPlanar()
