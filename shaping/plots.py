"""Plots of a shaping result: the trajectory (3D and ecliptic plane) and the thrust profile."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .constants import AU, DAY
from .result import ShapingResult


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> None:
    """Write atomically: a failed save leaves no half-written file."""
    from .io import atomic_path

    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120)


def _finish(plt, fig, path) -> Path:
    fig.tight_layout()
    path = Path(path)
    _save(fig, path)
    plt.close(fig)
    return path


def _orbit(body, jd0: float, days: float, n: int = 600) -> np.ndarray:
    period = 365.25 * (body.semi_major_axis or 1.0) ** 1.5
    span = max(days, period)
    return body.state_si(jd0 + np.linspace(0.0, span, n))[:, :3] / AU


def plot_trajectory(result: ShapingResult, path: str | Path, title: str = "") -> Path:
    """3D view and ecliptic-plane view of the transfer with both bodies' orbits."""
    plt = _pyplot()
    tr = result.problem.transfer
    t = np.linspace(0.0, result.tof, 1500)
    xyz = result.position(t) / AU
    jd0, jd1 = tr.departure_jd, tr.departure_jd + result.tof / DAY
    dep, arr = _orbit(tr.departure, jd0, result.tof / DAY), _orbit(tr.arrival, jd0, result.tof / DAY)
    fig = plt.figure(figsize=(12, 5.5))
    ax3 = fig.add_subplot(1, 2, 1, projection="3d")
    ax2 = fig.add_subplot(1, 2, 2)
    for ax, dims in ((ax3, 3), (ax2, 2)):
        args = (lambda a: a[:, 0], lambda a: a[:, 1], lambda a: a[:, 2])[:dims]
        ax.plot(*(f(dep) for f in args), color="tab:blue", lw=0.8, label=f"{tr.departure.name} orbit")
        ax.plot(*(f(arr) for f in args), color="tab:red", lw=0.8, label=f"{tr.arrival.name} orbit")
        ax.plot(*(f(xyz) for f in args), color="k", lw=1.4, label="shaped transfer")
        p0 = tr.departure.state_si(jd0)[:3] / AU
        p1 = tr.arrival.state_si(jd1)[:3] / AU
        ax.scatter(*p0[:dims], color="tab:blue", s=25)
        ax.scatter(*p1[:dims], color="tab:red", s=25)
        ax.scatter(*([0.0] * dims), color="orange", s=60)
        ax.set_xlabel("x [AU]")
        ax.set_ylabel("y [AU]")
    ax3.set_zlabel("z [AU]")
    ax2.set_aspect("equal")
    ax2.grid(alpha=0.3)
    ax2.legend(loc="upper right", fontsize=8)
    ax2.set_title("ecliptic plane")
    fig.suptitle(title or f"{tr.name}: {result.problem.shape.method}, dV = {result.delta_v / 1e3:.3f} km/s, "
                 f"TOF = {result.tof_days:.1f} d, N_rev = {result.n_rev}")
    return _finish(plt, fig, path)


def plot_thrust(result: ShapingResult, path: str | Path, title: str = "") -> Path:
    """Thrust-acceleration components (r, theta, z) and magnitude against time, a_max drawn."""
    plt = _pyplot()
    t = np.linspace(0.0, result.tof, 2001)
    a = result.thrust_cylindrical(t) * 1e4
    fig, ax = plt.subplots(figsize=(9, 4.8))
    days = t / DAY
    for k, lab in enumerate(("a_r", "a_theta", "a_z")):
        ax.plot(days, a[:, k], lw=1.0, label=lab)
    ax.plot(days, np.linalg.norm(a, axis=1), color="k", lw=1.6, label="|a|")
    nodes_t = result.problem.shape.nodes * result.tof
    ax.plot(nodes_t / DAY, np.linalg.norm(result.thrust_cylindrical(nodes_t), axis=1) * 1e4, "k.", ms=3,
            label="nodes")
    amax = result.problem.transfer.max_accel
    if amax is not None:
        ax.axhline(amax * 1e4, color="tab:red", ls="--", lw=1.0, label="a_max")
    ax.set_xlabel("time from departure [days]")
    ax.set_ylabel("thrust acceleration [1e-4 m/s^2]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, ncol=3)
    ax.set_title(title or f"{result.problem.transfer.name}: {result.problem.shape.method} thrust profile")
    return _finish(plt, fig, path)


def plot_refined(refined, shaped, path: str | Path, title: str = "") -> Path:
    """Overlay of the shaped and the refined (GPM) trajectories and thrust-acceleration
    magnitudes (like Figures 2-4 and 10-12 of Fan et al. 2020). ``shaped`` may be None."""
    plt = _pyplot()
    tr = refined.transfer
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(13, 5.2))
    arr = _orbit(tr.arrival, refined.departure_jd, refined.tof / DAY)
    dep = _orbit(tr.departure, refined.departure_jd, refined.tof / DAY)
    ax1.plot(dep[:, 0], dep[:, 1], color="tab:blue", lw=0.8, label=f"{tr.departure.name} orbit")
    ax1.plot(arr[:, 0], arr[:, 1], color="tab:red", lw=0.8, label=f"{tr.arrival.name} orbit")
    series = [("GPM", refined, "tab:red", 1.6)] + ([("shaped", shaped, "k", 1.0)] if shaped is not None else [])
    for label, res, color, lw in series:
        t = np.linspace(0.0, res.tof, 1500)
        xyz = res.state(t)[:, :3] / AU
        ax1.plot(xyz[:, 0], xyz[:, 1], color=color, lw=lw, ls="-" if label == "GPM" else "--", label=label)
        a = np.linalg.norm(res.thrust(t), axis=1) * 1e4
        ax2.plot(t / DAY, a, color=color, lw=lw, ls="-" if label == "GPM" else "--", label=label)
    tn = refined.control_times()
    ax2.plot(tn / DAY, np.linalg.norm(refined.thrust(tn), axis=1) * 1e4, ".", color="tab:red", ms=3,
             label="GPM nodes (between them: Lagrange interpolant)")
    if tr.max_accel is not None and refined.problem.options.problem == "min-dv":
        ax2.axhline(tr.max_accel * 1e4, color="tab:gray", ls=":", lw=1.0, label="a_max")
    ax1.set_aspect("equal")
    ax1.set_xlabel("x [AU]")
    ax1.set_ylabel("y [AU]")
    ax1.grid(alpha=0.3)
    ax1.legend(fontsize=8)
    ax2.set_xlabel("time from departure [days]")
    ax2.set_ylabel("|thrust acceleration| [1e-4 m/s^2]")
    ax2.grid(alpha=0.3)
    ax2.legend(fontsize=8)
    fig.suptitle(title or f"{tr.name}: GPM ({refined.problem.options.problem}) dV = {refined.delta_v / 1e3:.3f} km/s, "
                 f"TOF = {refined.tof_days:.1f} d")
    return _finish(plt, fig, path)
