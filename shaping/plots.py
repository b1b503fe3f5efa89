"""Plots of a shaping result: the trajectory (3D and ecliptic plane) and the thrust profile."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .core.constants import AU, DAY
from .solvers.result import ShapingResult


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> None:
    """Write atomically: a failed save leaves no half-written file."""
    from .core.io import atomic_path

    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120)


def _finish(plt, fig, path) -> Path:
    fig.tight_layout()
    path = Path(path)
    _save(fig, path)
    plt.close(fig)
    return path


def _length(transfer) -> tuple[float, str]:
    """Plot length unit (m) and its name: AU about the Sun, km about a body with a surface."""
    return (1e3, "km") if transfer.units.surface > 0 else (AU, "AU")


def _time(tof_s: float) -> tuple[float, str]:
    """Plot time unit (s) and its name: days, or hours for flights shorter than five days."""
    return (3600.0, "hours") if tof_s < 5 * DAY else (DAY, "days")


def _orbit(body, jd0: float, days: float, units, scale: float, n: int = 600) -> np.ndarray:
    period = 2.0 * np.pi * (body.semi_major_axis or 1.0) ** 1.5 * units.TIME / DAY
    span = max(days, period)
    return body.state_si(jd0 + np.linspace(0.0, span, n))[:, :3] / scale


def plot_trajectory(result: ShapingResult, path: str | Path, title: str = "") -> Path:
    """3D view and ecliptic-plane view of the transfer with both bodies' orbits (a planar model:
    the plane only; about a body with a surface, the body drawn to scale)."""
    plt = _pyplot()
    tr = result.problem.transfer
    scale, unit = _length(tr)
    planar = "z" not in tr.dynamics.coordinates
    t = np.linspace(0.0, result.tof, 1500)
    xyz = result.position(t) / scale
    jd0, jd1 = tr.departure_jd, tr.departure_jd + result.tof / DAY
    dep = _orbit(tr.departure, jd0, result.tof / DAY, tr.units, scale)
    arr = _orbit(tr.arrival, jd0, result.tof / DAY, tr.units, scale)
    fig = plt.figure(figsize=(7, 6.5) if planar else (12, 5.5))
    ax2 = fig.add_subplot(1, 1, 1) if planar else fig.add_subplot(1, 2, 2)
    views = [(ax2, 2)] if planar else [(fig.add_subplot(1, 2, 1, projection="3d"), 3), (ax2, 2)]
    p0 = tr.departure.state_si(jd0)[:3] / scale
    p1 = (result.position(result.tof)[0] if tr.free_theta_f else tr.arrival.state_si(jd1)[:3]) / scale
    for ax, dims in views:
        args = (lambda a: a[:, 0], lambda a: a[:, 1], lambda a: a[:, 2])[:dims]
        ax.plot(*(f(dep) for f in args), color="tab:blue", lw=0.8, label=f"{tr.departure.name} orbit")
        ax.plot(*(f(arr) for f in args), color="tab:red", lw=0.8, label=f"{tr.arrival.name} orbit")
        ax.plot(*(f(xyz) for f in args), color="k", lw=1.0 if planar else 1.4, label="shaped transfer")
        ax.scatter(*p0[:dims], color="tab:blue", s=25)
        ax.scatter(*p1[:dims], color="tab:red", s=25)
        if tr.units.surface > 0 and dims == 2:
            ax.add_patch(plt.Circle((0.0, 0.0), tr.units.surface / scale, color="tab:green", alpha=0.5,
                                    label="central body (to scale)"))
        else:
            ax.scatter(*([0.0] * dims), color="orange", s=60)
        ax.set_xlabel(f"x [{unit}]")
        ax.set_ylabel(f"y [{unit}]")
        if dims == 3:
            ax.set_zlabel(f"z [{unit}]")
    ax2.set_aspect("equal")
    ax2.grid(alpha=0.3)
    ax2.legend(loc="upper right", fontsize=8)
    ax2.set_title("orbit plane" if planar else "ecliptic plane")
    tu, tname = _time(result.tof)
    fig.suptitle(title or f"{tr.name}: {result.problem.shape.method}, dV = {result.delta_v / 1e3:.3f} km/s, "
                 f"TOF = {result.tof / tu:.1f} {tname[0] if tname == 'hours' else 'd'}, N_rev = {result.n_rev}")
    return _finish(plt, fig, path)


def plot_onoff(result, path: str | Path, title: str = "") -> Path:
    """An on/off trajectory's interval structure (signed T_a: +T_a,max, 0, -T_a,max) beside the
    continuous solution it was found from (:mod:`shaping.solvers.onoff`)."""
    from .core.backend import NUMPY

    plt = _pyplot()
    cont = result.continuous
    problem = cont.problem
    amax = problem.transfer.max_accel
    t = np.linspace(0.0, result.tof, 4001)
    tu, tname = _time(result.tof)
    fig, ax = plt.subplots(figsize=(9, 4.8))
    st, T = cont.states_at(t)
    ax.plot(t / tu, problem.dynamics.thrust_magnitude(st, T, NUMPY) * problem.units.A / amax, color="tab:purple",
            lw=1.0, ls="--", label="continuous CFF T_a / T_a,max")
    ax.step(t / tu, result.thrust_magnitude(t) / amax, where="post", color="k", lw=1.6, label="on/off")
    for e in result.edges[1:-1] * problem.units.TIME / tu:
        ax.axvline(e, color="0.8", lw=0.6, zorder=0)
    ax.set_ylim(-1.2, 1.2)
    ax.set_yticks([-1, 0, 1])
    ax.set_yticklabels(["-T_a,max", "coast", "+T_a,max"])
    ax.set_xlabel(f"time from departure [{tname}]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title or f"{problem.transfer.name}: on/off thrust, {len(result.signs)} intervals, "
                          f"delta-V {result.delta_v / 1e3:.4f} km/s")
    return _finish(plt, fig, path)


def plot_thrust(result: ShapingResult, path: str | Path, title: str = "") -> Path:
    """Thrust-acceleration components of the model (r, theta, z) and magnitude against time,
    a_max drawn; for tangential thrust the signed T_a of eq. (2.11) (negative: against the
    velocity) as well."""
    from .core.backend import NUMPY

    plt = _pyplot()
    problem = result.problem
    dyn = problem.dynamics
    t = np.linspace(0.0, result.tof, 2001)
    a_si = result.thrust_cylindrical(t)
    amax = problem.transfer.max_accel
    top = max(float(np.max(np.abs(a_si))), amax or 0.0, 1e-300)
    k10 = int(np.floor(np.log10(top)))
    fac = 10.0 ** -k10
    a = a_si * fac
    fig, ax = plt.subplots(figsize=(9, 4.8))
    tu, tname = _time(result.tof)
    x = t / tu
    for k, lab in enumerate(dyn.controls):
        ax.plot(x, a[:, k], lw=1.0, label=lab)
    ax.plot(x, np.linalg.norm(a, axis=1), color="k", lw=1.6, label="|a|")
    if hasattr(dyn, "thrust_magnitude"):
        st, T = result.states_at(t)
        ax.plot(x, dyn.thrust_magnitude(st, T, NUMPY) * problem.units.A * fac, color="tab:purple", lw=1.4, ls="--",
                label="T_a (signed, eq. 2.11)")
    nodes_t = problem.shape.nodes * result.tof
    ax.plot(nodes_t / tu, np.linalg.norm(result.thrust_cylindrical(nodes_t), axis=1) * fac, "k.", ms=3,
            label="nodes")
    power = problem.transfer.power
    if power is not None:  # the limit falls with distance from the Sun; the array's power beside it
        st, _ = result.states_at(t)
        ax.plot(x, problem.limit_at(st) * fac, color="tab:red", ls="--", lw=1.0, label="limit (thruster at m0)")
        _power_axis(ax, x, power, np.linalg.norm(result.state(t)[:, :3], axis=1) / AU)
    elif amax is not None:
        ax.axhline(amax * fac, color="tab:red", ls="--", lw=1.0, label="a_max")
        if hasattr(dyn, "thrust_magnitude"):
            ax.axhline(-amax * fac, color="tab:red", ls="--", lw=1.0)
    ax.set_xlabel(f"time from departure [{tname}]")
    ax.set_ylabel(f"thrust acceleration [1e{k10} m/s^2]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, ncol=3)
    ax.set_title(title or f"{problem.transfer.name}: {problem.shape.method} thrust profile")
    return _finish(plt, fig, path)


def _power_axis(ax, x, power, R_au) -> None:
    """The array's power for the thruster (kW) against ``x`` on a right-hand axis."""
    ax2 = ax.twinx()
    ax2.plot(x, power.array.power(R_au), color="tab:orange", lw=1.0, ls=":", label="array power")
    ax2.set_ylabel("power for the thruster [kW]")
    ax2.set_ylim(bottom=0.0)
    ax2.legend(fontsize=8, loc="lower right")


def plot_refined(refined, shaped, path: str | Path, title: str = "") -> Path:
    """Overlay of the shaped and the refined (GPM) trajectories and thrust-acceleration
    magnitudes (like Figures 2-4 and 10-12 of Fan et al. 2020). ``shaped`` may be None."""
    plt = _pyplot()
    tr = refined.transfer
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(13, 5.2))
    arr = _orbit(tr.arrival, refined.departure_jd, refined.tof / DAY, tr.units, AU)
    dep = _orbit(tr.departure, refined.departure_jd, refined.tof / DAY, tr.units, AU)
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
    if tr.power is not None:  # the thrust the array gives at the flown distance over the mass then
        t = np.linspace(0.0, refined.tof, 1500)
        R = np.linalg.norm(refined.state(t)[:, :3], axis=1) / AU
        m = refined.mass(t)
        ax2.plot(t / DAY, tr.power.thrust(R) / (tr.power.mass_kg if m is None else m) * 1e4, color="tab:gray",
                 ls=":", lw=1.0, label="limit (array and thruster)")
        _power_axis(ax2, t / DAY, tr.power, R)
    elif tr.max_accel is not None and refined.problem.options.problem == "min-dv":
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


def _pieces(res) -> list:
    """A phase's consecutive shapes: its windows (:class:`shaping.missions.earthmoon.WindowedPhase`) or itself."""
    return res.pieces() if callable(getattr(res, "pieces", None)) else [res]


def plot_earth_moon(result, out: str | Path) -> list[Path]:
    """An Earth-Moon transfer (:class:`shaping.missions.earthmoon.EarthMoonResult`): the whole trajectory
    in the Earth-centred rotating frame with both primaries and the lunar orbit
    (``trajectory.png``), and each phase's thrust acceleration, signed along the rotating-frame
    velocity (``thrust.png``)."""
    from .core.backend import NUMPY
    from .core.constants import EARTH_MOON_DISTANCE, R_EARTH, R_MOON

    plt = _pyplot()
    out = Path(out)
    km = 1e3
    colours = {"escape": "tab:blue", "intermediate": "tab:green", "capture": "tab:orange"}
    fig, ax = plt.subplots(figsize=(7.5, 7.0))
    ring = np.linspace(0.0, 2.0 * np.pi, 400)
    ax.plot(EARTH_MOON_DISTANCE / km * np.cos(ring), EARTH_MOON_DISTANCE / km * np.sin(ring), color="0.7", lw=0.8,
            ls=":", label="lunar orbit (inertial radius)")
    for name, res in result.phases.items():
        pieces = _pieces(res)
        xy = np.vstack([p.position(np.linspace(0.0, p.tof, max(50, 4000 // len(pieces))))[:, :2] for p in pieces])
        if res.problem.dynamics.primary == "moon":
            xy = xy + np.array([EARTH_MOON_DISTANCE, 0.0])
        ax.plot(xy[:, 0] / km, xy[:, 1] / km, lw=0.9, color=colours.get(name), label=name)
    ax.add_patch(plt.Circle((0.0, 0.0), R_EARTH / km, color="tab:blue", alpha=0.6))
    ax.add_patch(plt.Circle((EARTH_MOON_DISTANCE / km, 0.0), R_MOON / km, color="0.4", alpha=0.8))
    ax.set_aspect("equal")
    ax.set_xlabel("x, Earth-centred rotating frame [km]")
    ax.set_ylabel("y [km]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="upper left")
    ax.set_title(f"{result.case.name}: {result.tof_days:.3f} days, the Earth-Moon line along +x")
    files = [_finish(plt, fig, out / "trajectory.png")]

    fig, axes = plt.subplots(1, 3, figsize=(13, 4.0))
    amax = result.case.max_accel
    for ax, (name, res) in zip(axes, result.phases.items(), strict=True):
        dyn = res.problem.dynamics
        label = "T_a (signed)" if dyn.residual_objective else "|a| (free direction)"
        ts, accs, offset = [], [], 0.0
        pieces = _pieces(res)
        for p in pieces:
            tp = np.linspace(0.0, p.tof, max(50, 3000 // len(pieces)))
            if callable(getattr(p, "signed_thrust", None)):  # a flown piece (the escape's head): its law
                accs.append(p.signed_thrust(tp))
            elif dyn.residual_objective:  # tangential: the signed T_a of eq. (5.10) / (5.12)
                st, T = p.states_at(tp)
                accs.append(dyn.thrust_magnitude(st, T, NUMPY) * p.problem.units.A)
            else:
                accs.append(np.linalg.norm(p.thrust(tp), axis=1))
            ts.append(tp + offset)
            offset += p.tof
        t, a = np.concatenate(ts), np.concatenate(accs)
        ax.plot(t / DAY, a, color=colours.get(name), lw=1.0, label=label)
        ax.axhline(amax, color="tab:red", ls="--", lw=0.8)
        ax.axhline(-amax, color="tab:red", ls="--", lw=0.8)
        ax.set_title(f"{name}: {res.tof / DAY:.3f} d")
        ax.set_xlabel("time in phase [days]")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    axes[0].set_ylabel("thrust acceleration [m/s^2]")
    files.append(_finish(plt, fig, out / "thrust.png"))
    return files


def tour_axes(orbits: dict, legs: list, marks: list, title: str = ""):
    """A figure of a tour in the ecliptic plane (AU): ``orbits`` name -> (n, 3) positions (Earth's
    in blue, the others grey), ``legs`` (label, (n, 3) positions) in flight order (from the
    second colour of the cycle on), ``marks`` (label, (3,) position) for the
    visits. Returns the figure (closed by the caller)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 7.5))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for name, xyz in orbits.items():
        ax.plot(xyz[:, 0], xyz[:, 1], lw=0.6, color="0.7" if name != "earth" else "tab:blue", zorder=1)
    for i, (label, xyz) in enumerate(legs):
        ax.plot(xyz[:, 0], xyz[:, 1], lw=1.4, color=colors[(i + 1) % len(colors)], label=label, zorder=2)
    for label, p in marks:
        ax.scatter(p[0], p[1], s=22, color="k", zorder=3)
        ax.annotate(label, (p[0], p[1]), fontsize=7, xytext=(4, 4), textcoords="offset points")
    ax.scatter(0.0, 0.0, color="orange", s=60, zorder=3)
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
    ax.set_xlabel("x [AU]")
    ax.set_ylabel("y [AU]")
    if legs:
        ax.legend(loc="upper right", fontsize=7)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    return fig


def plot_tour(orbits: dict, legs: list, marks: list, path: str | Path, title: str = "") -> Path:
    """:func:`tour_axes` written to ``path`` (PNG, atomically)."""
    fig = tour_axes(orbits, legs, marks, title)
    path = Path(path)
    _save(fig, path)
    _pyplot().close(fig)
    return path


def figure_rgb(fig) -> np.ndarray:
    """The figure as an (h, w, 3) uint8 image (closed afterwards)."""
    fig.canvas.draw()
    img = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    _pyplot().close(fig)
    return img
