"""Guesses of the GPM: a shaping result or any trajectory sampled at the mesh's points
(``guess_from_shaping``, ``guess_from_cartesian``) and the naive guess (``naive_guess``).
"""

from __future__ import annotations

import numpy as np

from ..core.frames import cartesian_to_cylindrical, cylindrical_vector_to_cartesian
from ..core.kepler import TWO_PI
from .gpm_options import Guess
from .gpm_result import cylindrical_si


def guess_from_shaping(problem, result, kind: str = "shaping") -> Guess:
    """States, controls and T of a trajectory at this mesh's points: a shaping result, or a
    refinement (another mesh, problem or limit; anything with ``tof``, ``cylindrical(t)``
    and ``thrust_cylindrical(t)``). The mass (min-fuel) is the result's own where it has
    one, otherwise from integrating m' = -m |a| / (Isp g0) along its acceleration."""
    T = float(result.tof) / problem.units.TIME
    times = problem.node_times(T)
    X = [result.cylindrical(tk * problem.units.TIME) / cylindrical_si(problem.units) for tk in times]
    A = [result.thrust_cylindrical(tk * problem.units.TIME) / problem.units.A for tk in times[:, 1:]]
    # a planar source (a_r, a_theta) seeds the 3D transcription with zero out-of-plane thrust
    A = [a if a.shape[1] == 3 else np.pad(a, ((0, 0), (0, 3 - a.shape[1]))) for a in A]
    X, U = problem.objective.with_mass(problem, X, A, times, T, result)
    if problem.transfer.power is not None:  # within the law at its points (another mesh's interpolant rings)
        from ..core.backend import NUMPY
        from .gpm_objectives import sun_distance

        lim = [problem.objective.power_limit(problem, sun_distance(problem, x[1:]), NUMPY) for x in X]
        U = [u * np.minimum(1.0, lk / np.maximum(np.linalg.norm(u, axis=1), 1e-300))[:, None]
             for u, lk in zip(U, lim, strict=True)]
    return Guess(T, tuple(X), tuple(U), kind)


def guess_from_cartesian(problem, T: float, state, control=None, kind: str = "user") -> Guess:
    """A guess from functions of time: ``state(t)`` gives Cartesian ``[x, y, z, vx, vy, vz]``
    (m, m/s) at times t (s) as rows; ``control(t)`` (optional, zero by default) the Cartesian
    control (m/s^2 for min-dv, N for min-fuel). The azimuth is unwrapped from the departure's.
    The mass guess (min-fuel) is constant."""
    times = problem.node_times(T)
    flat = times.ravel() * problem.units.TIME
    y = np.asarray(state(flat), dtype=float)
    u = problem.units
    r, th, z, rd, thd, zd = cartesian_to_cylindrical((y[:, 0] / u.L, y[:, 1] / u.L, y[:, 2] / u.L),
                                                      (y[:, 3] / u.V, y[:, 4] / u.V, y[:, 5] / u.V))
    th = np.unwrap(th)
    th = th + TWO_PI * np.round((problem.boundary.departure[1] - th[0]) / TWO_PI)
    cyl = np.column_stack([r, th, z, rd, thd, zd, np.ones((len(flat), problem.ns - 6))])  # mass 1 (min-fuel)
    X = list(cyl.reshape(problem.K, problem.options.nodes + 1, problem.ns))
    ctrl = times[:, 1:].ravel()
    if control is None:
        U = [np.zeros((problem.options.nodes, 3)) for _ in range(problem.K)]
    else:
        c = np.asarray(control(ctrl * problem.units.TIME), dtype=float)
        unit = problem.objective.control_unit(problem)
        ang = th.reshape(times.shape)[:, 1:].ravel()
        loc = np.column_stack(cylindrical_vector_to_cartesian(-ang, *c.T)) / unit  # rotation by -theta
        U = list(loc.reshape(problem.K, problem.options.nodes, 3))
    return Guess(float(T), tuple(X), tuple(U), kind)


def naive_guess(problem) -> Guess:
    """Straight interpolation of the boundary states in cylindrical coordinates (r, theta with
    the revolutions of the transfer, z and their rates), zero control, T at its reference."""
    T = problem.T_ref
    dep = np.array(problem.boundary.departure)
    arr = np.array([float(v) for v in problem.boundary.arrival_state(T)])
    X = []
    for tk in problem.node_times(T):
        f = (tk / T)[:, None]
        x = dep[None, :] * (1 - f) + arr[None, :] * f
        X.append(np.column_stack([x, np.ones((len(tk), problem.ns - 6))]))  # mass 1 (min-fuel)
    U = [np.zeros((problem.options.nodes, 3)) for _ in range(problem.K)]
    return Guess(T, tuple(X), tuple(U), "naive")
