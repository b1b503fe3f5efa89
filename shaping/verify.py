"""Verification: integrate the Cartesian two-body equations with the shaped thrust applied at
arbitrary times and compare the arrival with the target's state."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from .constants import MU_SUN
from .dynamics import two_body_rhs


@dataclass(frozen=True)
class Verification:
    """Arrival errors of the integrated trajectory against the target."""

    position_error_km: float
    velocity_error_m_s: float
    final_state: np.ndarray
    target_state: np.ndarray
    nfev: int

    def as_dict(self) -> dict:
        return {"position_error_km": self.position_error_km, "velocity_error_m_s": self.velocity_error_m_s}


def verify(result, rtol: float = 1e-12, atol_km: float = 1e-6) -> Verification:
    """Propagate from the departure body's state with DOP853 and the thrust acceleration of
    ``result`` evaluated at each integrator time (not only at the nodes).

    ``result`` is a :class:`shaping.result.ShapingResult` or a
    :class:`shaping.refine.RefineResult`: anything with ``transfer``, ``departure_jd``, ``tof``
    and ``thrust(t)`` (Cartesian acceleration, m/s^2). A shape satisfies the equations of motion
    identically (inverse dynamics), so its errors measure the boundary conditions and the
    integration; a refined trajectory's errors also measure its collocation.
    """
    tr = result.transfer
    jd0 = result.departure_jd
    y0 = tr.departure.state_si(jd0)
    tof = float(result.tof)

    def rhs(t, y):
        rd, vd = two_body_rhs(y[:3], y[3:], result.thrust(t)[0], mu=MU_SUN)
        return np.concatenate([rd, vd])

    sol = solve_ivp(rhs, (0.0, tof), y0, method="DOP853", rtol=rtol,
                    atol=np.array([atol_km * 1e3] * 3 + [atol_km * 1e-3] * 3))
    final = sol.y[:, -1]
    target = tr.arrival.state_si(jd0 + tof / 86400.0)
    return Verification(float(np.linalg.norm(final[:3] - target[:3]) / 1e3),
                        float(np.linalg.norm(final[3:] - target[3:])), final, target, int(sol.nfev))


def segment_errors(result, rtol: float = 1e-10) -> np.ndarray:
    """Per mesh segment of a :class:`shaping.refine.RefineResult`, the position error (km) of
    integrating the segment alone, from its collocated start state with the interpolated
    control, against its collocated end (the next segment's start; for the last, the target):
    where the mesh fails to resolve the trajectory (the error estimate of the adaptive mesh)."""
    from .boundary import cylindrical_to_cartesian
    from .constants import AU, TU, VU

    problem = result.problem
    T = float(result.T)
    edges = problem.breaks * T * TU
    starts = []
    for X in result.X:
        pos, vel = cylindrical_to_cartesian(*X[0, :6])
        starts.append(np.array([*(p * AU for p in pos), *(v * VU for v in vel)], dtype=float))
    ends = starts[1:] + [result.transfer.arrival.state_si(result.departure_jd + T * TU / 86400.0)]

    def rhs(t, y):
        rd, vd = two_body_rhs(y[:3], y[3:], result.thrust(t)[0], mu=MU_SUN)
        return np.concatenate([rd, vd])

    errors = np.empty(problem.K)
    for k in range(problem.K):
        sol = solve_ivp(rhs, (edges[k], edges[k + 1]), starts[k], method="DOP853", rtol=rtol,
                        atol=np.array([1e-3] * 3 + [1e-9] * 3))
        errors[k] = np.linalg.norm(sol.y[:3, -1] - ends[k][:3]) / 1e3
    return errors
