"""The three phases as shaping problems of the CR3BP models: their problems, the ladder of richer
shapes, a spiral under a strong tide solved in windows of about one turn (``WindowedPhase``),
the escape's quiet head as the spiral's own flight (``FlownHead``), each phase verified by its
own flight, the limit on the dense grid."""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass, replace

import numpy as np

from ...core.constants import DAY, MU_EARTH, MU_MOON
from ...ephem.ephemeris import FixedState
from ...models.cr3bp import (
    CR3BP_EARTH,
    CR3BP_EARTH_FREE,
    CR3BP_MOON,
    EARTH_MOON,
    EARTH_MOON_LUNAR,
)
from ...solvers.result import ShapingResult
from ...solvers.status import ENDED, Result, Status
from .case import EPOCH, PHASES, TWO_PI, EarthMoonCase, Outer, PhaseShape, logger
from .settings import SETTINGS
from .spirals import Legs, SpiralFlight, escape_thrust, legs, polar_fit, polar_to_cartesian, revolutions_of


def phase_problem(case: EarthMoonCase, outer: Outer, name: str, ps: PhaseShape, lg: Legs, options=None,
           max_accel: float | None = None, window: tuple[int, int] | None = None, limit_nodes: int | None = None):
    """One phase as a shape NLP of its CR3BP model on the shape ``ps`` (the limit
    ``max_accel``, default the case's) and its first guess ``x0`` (None: the papers' cubic);
    ``window``: only the spiral's flight between those two samples (:func:`solve_windows`);
    ``limit_nodes``: the limit also at that many Lobatto points (``SolverOptions.limit_nodes``)."""
    from ...shapes.boundary import Transfer
    from ...solvers.nlp import ShapingProblem, SolverOptions, build_shape

    opts = options or SolverOptions(max_iter=1000, limit_check=False)
    if name == "intermediate" and options is None:
        opts = replace(opts, screen=SETTINGS.arc_screen)
    if limit_nodes is not None:
        opts = replace(opts, limit_nodes=limit_nodes)
    if name == "escape":
        ends, dyn, units, tof, n_rev, nmax, samples = (lg.escape, CR3BP_EARTH, EARTH_MOON, (outer.T_e / DAY,) * 2,
                                                       revolutions_of(lg.turns_e), case.n_rev_max()[0], lg.samples_e)
    elif name == "capture":
        ends, dyn, units, tof, n_rev, nmax, samples = (lg.capture, CR3BP_MOON, EARTH_MOON_LUNAR,
                                                       (outer.T_c / DAY,) * 2, revolutions_of(lg.turns_c),
                                                       case.n_rev_max()[1], lg.samples_c)
    else:
        ends, units, n_rev, nmax, samples = lg.intermediate, EARTH_MOON, 0, 0, None
        dyn = CR3BP_EARTH_FREE if case.intermediate_steering == "free" else CR3BP_EARTH
        tof = case.tm_days if outer.T_m is None else (outer.T_m / DAY,) * 2
    if window is not None:
        ends, tof, n_rev, nmax, samples = _window(lg, name, units, window)
    a, b = ends
    tr = Transfer(FixedState(f"{name} start", tuple(a[:3]), tuple(a[3:]), units),
                  FixedState(f"{name} end", tuple(b[:3]), tuple(b[3:]), units), EPOCH, tof, n_rev,
                  case.max_accel if max_accel is None else max_accel, name=f"{case.name} {name}", dynamics=dyn)
    nodes = ps.nodes(nmax)
    prob = ShapingProblem(tr, build_shape("fourier", (ps.n_r, ps.n_theta), nodes),
                          replace(opts, n_app=max(opts.n_app, 2 * nodes)))
    x0 = None
    if samples is not None:  # the boundary-forced fit of the spiral (section 5.7.1)
        tau, (r_s, th_s, weights) = samples
        T = tof[0] * DAY / units.TIME
        cond = prob.boundary.tau_conditions(T)
        th_s = (th_s[0] - th_s[0][0] + float(cond[1][0]),) + th_s[1:]
        x0 = np.concatenate([prob.shape.fit(tau, [r_s, th_s], cond, weights), [T]])
    return prob, x0


def _window(lg: Legs, name: str, units, window: tuple[int, int]):
    """A spiral's flight between samples ``window``: its end states (the phase's own at the
    phase's ends), time (days, fixed), turns, nodes' turns and first-guess samples."""
    polar = _flown(name, lg)
    if polar is None:
        raise ValueError("window: the spirals' windows need their CR3BP flights (spirals_in = 'cr3bp')")
    t, r, rd, rdd, th, thd, thdd = polar
    i, j = window
    phase = lg.escape if name == "escape" else lg.capture
    a = phase[0] if i == 0 else polar_to_cartesian(r[i], th[i], rd[i], thd[i], units)
    b = phase[1] if j == len(t) - 1 else polar_to_cartesian(r[j], th[j], rd[j], thd[j], units)
    span = slice(i, j + 1)
    T_s = float(t[j] - t[i])
    samples = polar_fit(tuple(v[span] for v in polar), T_s, units)
    n_rev = revolutions_of(float(th[j] - th[i]))
    return (a, b), (T_s / DAY,) * 2, n_rev, abs(n_rev), samples


def phase_problems(case: EarthMoonCase, outer: Outer, options=None) -> dict:
    """The three phases as shape NLPs of the CR3BP models on the case's shapes, each with its
    first guess: ``{phase: (problem, x0)}`` (``x0`` None: the papers' cubic, section 5.7.2)."""
    lg = legs(case, outer)
    return {name: phase_problem(case, outer, name, getattr(case, name), lg, options) for name in PHASES}


def shape_ladder(ps: PhaseShape) -> list[PhaseShape]:
    """The shapes a spiral phase tries, the case's own first (:data:`SETTINGS.ladder`)."""
    out = [ps]
    for k, f in SETTINGS.ladder:
        nodes = {"ppr": ps.ppr * f} if ps.ppr is not None else {"points": int(math.ceil(ps.points * f))}
        out.append(replace(ps, n_r=ps.n_r + k, n_theta=ps.n_theta + k, **nodes))
    return out


class PhaseResult(ShapingResult):
    """One phase's shaping result, with the Earth-Moon solver's fields."""

    FIELDS = {
        "shape": "the PhaseShape solved", "rung": "its rung of shape_ladder",
        "window": "the flight's sample range (i, j) a window or head spans (None: the whole phase)",
        "shapes_tried": "shapes solved before this one flew", "limit_factor": "the NLP's limit over the case's",
    }


def _true_ratios(res, limit: float):
    """``res``'s peak ratios against ``limit`` (m/s^2), the case's, whatever limit its NLP had."""
    res["limit_factor"] = res.problem.transfer.max_accel / limit
    if res.get("peak_accel") is not None and math.isfinite(res.peak_accel):
        res["max_accel_ratio"] = res.peak_accel / limit
    if res.get("peak_accel_dense") is not None and math.isfinite(res.peak_accel_dense):
        res["max_accel_ratio_dense"] = res.peak_accel_dense / limit
    return res


def solved_phase(case: EarthMoonCase, prob, x0):
    """``prob`` solved from ``x0``, flown (:func:`verified_phase`) and its peaks against the case's limit."""
    return _true_ratios(verified_phase(PhaseResult(prob.solve(x0)), case.verify_tol_km), case.max_accel)


def solve_phase(case: EarthMoonCase, outer: Outer, name: str, lg: Legs, options=None, start: int = 0,
                 dense: bool = False, windows_first: bool = False):
    """A phase's shape solved and flown (:func:`verified_phase`; and within the limit on the dense
    grid when ``dense``: :func:`within_dense`) on :func:`shape_ladder`'s shapes from rung
    ``start`` for the spirals until one succeeds (the free intermediate arc flies exactly: its
    own shape only). The result keeps ``shape``, ``rung`` and ``shapes_tried``.

    A spiral that flies on none of them and whose far end feels the other primary's tide at
    ``SETTINGS.window_tide`` x the limit or more (:func:`tide_ratio`) is then solved in windows
    (:func:`solve_windows`, rung ``len(shape_ladder(...))``): no single series follows the
    swings the tide drives there. An escape under such a tide goes to its windows only (its
    quiet head is solved on the ladder's shapes there, :func:`escape_head`): the ladder on the
    whole spiral fails there, and costs more than the windows; so does a capture under at least
    ``SETTINGS.windows_only_tide`` x the limit (case 4's). ``windows_first``: a capture
    under such a tide tries its windows before the ladder too (the screen's regime,
    :func:`solve`, where the spirals end near escape)."""
    shapes = [getattr(case, name)]
    spiral = name != "intermediate"
    if spiral or case.intermediate_steering == "tangential":
        shapes = shape_ladder(shapes[0])
    tide = tide_ratio(case, name, lg)[1] if spiral and case.spirals_in == "cr3bp" and start <= len(shapes) else 0.0
    tidal = tide >= SETTINGS.window_tide
    # an escape under the Moon's tide, or a capture under a tide the whole spiral has not
    # followed on any rung: windows only
    windows_only = tidal and (name == "escape" or tide >= SETTINGS.windows_only_tide)
    windows = None
    if tidal and start == 0 and (windows_only or windows_first):
        # an escape under the Moon's tide: its quiet head on the ladder's shapes and the tidal
        # turns in windows (case 4 at 0.9 TE: the whole spiral fails on every rung, 31 min)
        windows = solve_windows(case, outer, name, lg, options)
        windows["rung"], windows["shapes_tried"] = len(shapes), 1
        if windows.success:
            return windows
        if windows_only:
            windows = copy.copy(windows)
            windows["message"] += _tide_note(case, name, lg, "in windows (the ladder's shapes on the whole spiral "
                                                             "are not tried under such a tide)")
            return windows
    first = None
    for k in range(start, len(shapes)):
        ps = shapes[k]
        prob, x0 = phase_problem(case, outer, name, ps, lg, options)
        res = solved_phase(case, prob, x0)
        res["shape"], res["rung"] = ps, k
        logger.debug("%s %s: %s", name, ps, res.message)
        if dense:
            res = within_dense(case, outer, name, res, lg, options)
        if res.success:
            res["shapes_tried"] = k + 1 + (windows is not None)
            return res
        first = first or res
    if tidal and not (windows_only and start == 0):
        res = windows or solve_windows(case, outer, name, lg, options)
        res["rung"], res["shapes_tried"] = len(shapes), len(shapes) - start + 1
        if res.success:
            return res
        first = copy.copy(first or res)
        first["message"] += _tide_note(case, name, lg, "on the ladder's shapes nor in windows")
        return first
    if first is None:
        return None
    first["shapes_tried"] = len(shapes)
    if spiral:
        first = copy.copy(first)
        first["message"] += _tide_note(case, name, lg, f"on any of the ladder's {len(shapes)} shapes")
    return first


def _tide_note(case: EarthMoonCase, name: str, lg: Legs, how: str) -> str:
    other, ratio = tide_ratio(case, name, lg)
    return (f"; the spiral does not fly {how}: the {other}'s tide at its far end is {ratio:.2f} x the limit over "
            f"{abs(_turns(name, lg)) / TWO_PI:.0f} turns (docs/conventions.md, \"Earth-Moon CR3BP\")")


def window_shape() -> PhaseShape:
    """The shape of one spiral window (:attr:`EarthMoonSettings.window_shape`)."""
    n_r, n_theta, points = SETTINGS.window_shape
    return PhaseShape(n_r, n_theta, points=points)


@dataclass
class WindowFlight:
    """The worst of a windowed spiral's flights (each window flown from its own start)."""

    position_error_km: float
    velocity_error_m_s: float
    window: int


class WindowedPhase(Result):
    """A spiral phase as consecutive windows (:func:`solve_windows`): each a
    :class:`shaping.solvers.result.ShapingResult`; read as one phase (its time, delta-V and turns the
    windows' sums, its peaks and flight errors their worst) by the summary, the plots and the
    benchmark."""

    FIELDS = {
        "windows": "the pieces (PhaseResult), in time order", "tof": "time of flight (s, their sum)",
        "n_rev": "whole revolutions of the spiral", "delta_v": "m/s (their sum)",
        "max_accel_ratio": "the worst on the nodes", "max_accel_ratio_dense": "the worst on the dense grid",
        "peak_accel": "the worst peak |a| (m/s^2)", "residual_max": "the worst residual",
        "verification": "the worst window's flight (WindowFlight)",
        "problem": "the first shaped window's problem",
        "shape": "the windows' PhaseShape", "limit_factor": "1: each window at the case's limit",
        "head_turns": "turns of the escape's head, flown (FlownHead; 0: none)",
        "rung": "its rung (past shape_ladder's)",
        "shapes_tried": "shapes solved before this one flew",
    }

    def __init__(self, windows: list, turns: float, n_windows: int, head_turns: float = 0.0) -> None:
        bad = next((w for w in windows if not w.success), None)
        # the worst flight of the shaped windows (a failed window without one first; a flown head has none)
        worst = max(range(len(windows)), key=lambda k: windows[k]["verification"].position_error_km
                    if windows[k].get("verification") is not None
                    else (-math.inf if isinstance(windows[k], FlownHead) else math.inf))
        v = windows[worst].get("verification")
        shaped = next((w for w in windows if not isinstance(w, FlownHead)), windows[0])
        super().__init__(
            windows=windows, success=bad is None and len(windows) == n_windows,
            status=Status.CONVERGED if bad is None else bad.status,
            message=((f"a head of {head_turns:.0f} turns and " if head_turns else "")
                     + (f"{n_windows - bool(head_turns)} windows of about {SETTINGS.window_turns:g} turn fly "
                        "within the limit"
                        if bad is None else f"piece {len(windows)} of {n_windows}: {bad.message}")),
            tof=sum(w.tof for w in windows), n_rev=revolutions_of(turns), delta_v=sum(w.delta_v for w in windows),
            max_accel_ratio=_worst(w.get("max_accel_ratio") for w in windows),
            max_accel_ratio_dense=_worst(w.get("max_accel_ratio_dense") for w in windows),
            peak_accel=_worst(w.get("peak_accel") for w in windows),
            residual_max=_worst(w.get("residual_max") for w in windows),
            verification=None if v is None else WindowFlight(
                max(w["verification"].position_error_km for w in windows if w.get("verification") is not None),
                max(w["verification"].velocity_error_m_s for w in windows if w.get("verification") is not None),
                worst),
            problem=shaped.problem, shape=window_shape(), limit_factor=1.0, head_turns=head_turns)

    def pieces(self) -> list:
        """The windows, in time order (what the plots draw)."""
        return self["windows"]


def _worst(values) -> float | None:
    """The largest of the values that are numbers (None when there is none: a window that
    failed before it had a peak)."""
    nums = [float(v) for v in values if v is not None and math.isfinite(v)]
    return max(nums) if nums else None


def window_cuts(polar, turns_per_window: float) -> list[int]:
    """Sample indices that cut a flight into windows of about ``turns_per_window`` turns."""
    th = polar[4]
    turns = np.abs(th - th[0]) / TWO_PI
    k = max(1, int(math.ceil(turns[-1] / turns_per_window)))
    cuts = sorted({0, len(th) - 1, *(int(np.searchsorted(turns, j * turns[-1] / k)) for j in range(1, k))})
    return cuts


def solve_windows(case: EarthMoonCase, outer: Outer, name: str, lg: Legs, options=None):
    """A spiral phase solved window by window (:data:`SETTINGS.window_turns`), each within the limit on
    its dense grid; stops at the first window that fails. None without the CR3BP flights."""
    polar = _flown(name, lg)
    if polar is None:
        return None
    turns = abs(_turns(name, lg)) / TWO_PI
    if len(polar[0]) < SETTINGS.window_samples * turns:  # too few samples for a window's fit: fly it again, denser
        lg = legs(case, outer, samples=int(math.ceil(SETTINGS.window_samples * turns)) + 1)
        polar = _flown(name, lg)
    cuts = window_cuts(polar, SETTINGS.window_turns)
    out = []
    head = escape_head(case, polar, cuts) if name == "escape" else 0
    if head:  # the escape's quiet turns as the spiral's own flight, the windows after it
        out.append(FlownHead(case, lg, cuts[head]))
        cuts = cuts[head:]
    for i, j in zip(cuts[:-1], cuts[1:], strict=True):
        prob, x0 = phase_problem(case, outer, name, window_shape(), lg, options, window=(i, j))
        res = solved_phase(case, prob, x0)
        if not res.success:  # IPOPT lost from the fit near a body: from the loose limit's solution
            loose, _ = phase_problem(case, outer, name, window_shape(), lg, options,
                                     case.max_accel * SETTINGS.window_loose,
                                     (i, j))
            first = solved_phase(case, loose, x0)
            if first.status in ENDED:
                again = solved_phase(case, prob, first.x)
                res = again if again.success else res
        res["shape"], res["window"] = window_shape(), (i, j)
        res = within_dense(case, outer, name, res, lg, options)
        out.append(res)
        if not res.success:
            break
    head_turns = abs(float(polar[4][cuts[0]] - polar[4][0])) / TWO_PI  # 0 without a head
    return WindowedPhase(out, _turns(name, lg), len(cuts) - 1 + (head_turns > 0), head_turns)


class FlownHead(Result):
    """An escape's quiet turns (:func:`escape_head`) as the spiral's own CR3BP flight: the
    tangential thrust of :func:`legs` (``case.margin`` x the limit, switched on smoothly, eq.
    (5.5)) flown from the circular orbit to the state the first window starts from. The turns
    where the Moon's tide is below ``SETTINGS.head_tide`` of the limit are the two-body spiral
    that a Fourier shape only approximates (case 4: 702 turns, which took up to 14 IPOPT solves
    on the ladder's shapes and their trims' flights, three quarters of the case's time, to fit
    one); the flight is the law itself, exact to DOP853's tolerance, and the continuous flight flies these turns as
    its escape law (``outer.law_bodies``). A piece of :class:`WindowedPhase`, read as the
    windows are: its time, delta-V, turns, peak."""

    FIELDS = {
        "tof": "time of flight (s): the spiral's flight to the first window's start",
        "n_rev": "whole revolutions flown", "delta_v": "m/s (the thrust's integral)",
        "max_accel_ratio": "the thrust's largest share of the limit",
        "max_accel_ratio_dense": "the same (it is the flight's)",
        "peak_accel": "the largest |a| (m/s^2)", "residual_max": "0: the equations of motion are integrated",
        "verification": "None: the flight is the phase (the windows start where it ends)",
        "problem": "None: no shape",
        "shape": "None", "window": "(0, the flight's sample where it ends)", "limit_factor": "1",
    }

    def __init__(self, case: EarthMoonCase, lg: Legs, end: int) -> None:
        polar = lg.flown_e
        T = float(polar[0][end] - polar[0][0])
        acc = case.margin * case.max_accel
        _, magnitude = escape_thrust(case.r_initial, acc)
        t = np.linspace(0.0, T, 20001)
        a = magnitude(t)
        turns = abs(float(polar[4][end] - polar[4][0]))
        peak = float(np.max(a))
        super().__init__(success=True, status=Status.CONVERGED,
                         message=f"the escape's first {turns / TWO_PI:.0f} turns flown as the tangential law",
                         tof=T, n_rev=revolutions_of(turns), delta_v=float(np.trapezoid(a, t)),
                         max_accel_ratio=peak / case.max_accel, max_accel_ratio_dense=peak / case.max_accel,
                         peak_accel=peak, residual_max=0.0, verification=None, problem=None, shape=None,
                         window=(0, end), limit_factor=1.0)
        self._start, self._magnitude, self._flight = lg.escape[0], magnitude, None

    def flight(self) -> SpiralFlight:
        """The head flown again with its dense output (once; Earth-centred rotating, SI)."""
        if self._flight is None:
            self._flight = SpiralFlight(CR3BP_EARTH, self._start, self.tof, self._magnitude)
        return self._flight

    def position(self, t) -> np.ndarray:
        return self.flight().state(t)[:, :3]

    def signed_thrust(self, t) -> np.ndarray:
        """The thrust along the velocity (m/s^2, the escape's positive) at times ``t``."""
        return self._magnitude(np.atleast_1d(np.asarray(t, float)))


def escape_head(case: EarthMoonCase, polar, cuts: list[int]) -> int:
    """How many of the escape's windows (``cuts``) to merge into its head: those whose far
    end feels the Moon's tide below ``SETTINGS.head_tide`` x the limit (the Moon's pull at the
    sample's distance on the primaries' line less its pull at the Earth, as :func:`tide_ratio`).
    A window there is a turn near the Earth, where the thrust is some 1e-4 of gravity or less:
    a one-turn shape's error exceeds the limit (case 4's second window: 416 x), while the quiet
    spiral flies on the ladder's shapes. 0: no head (fewer than two windows quiet)."""
    tide = _tide(MU_MOON, np.asarray(polar[1], float)) / case.max_accel
    quiet = int(np.argmax(tide >= SETTINGS.head_tide)) if np.any(tide >= SETTINGS.head_tide) else len(tide) - 1
    k = int(np.searchsorted(cuts, quiet, side="right")) - 1  # the last cut within the quiet turns
    return k if k >= 2 else 0


def _turns(name: str, lg: Legs) -> float:
    return lg.turns_e if name == "escape" else lg.turns_c


def _flown(name: str, lg: Legs):
    """A spiral's CR3BP flight samples (None for two-body spirals)."""
    return lg.flown_e if name == "escape" else lg.flown_c


def tide_ratio(case: EarthMoonCase, name: str, lg: Legs) -> tuple[str, float]:
    """The other primary's tidal acceleration at a spiral's far end (the escape's end, the
    capture's start) over the case's limit: the difference of its pull at the far end's
    distance ``r`` on the primaries' line towards it and at the central body,
    ``mu_other / (d - r)^2 - mu_other / d^2`` (about ``2 mu_other r / d^3`` for ``r << d``,
    which understates it 5x for case 4's escape at 0.9 TE, r = 0.62 d);
    the perturbation a tangential spiral's shape must follow (the captures at 0.8 TE: case 3
    0.17, case 4 0.57). Infinite where the far end is as far as the other primary."""
    state, other, mu = (lg.escape[1], "Moon", MU_MOON) if name == "escape" else (lg.capture[0], "Earth", MU_EARTH)
    return other, float(_tide(mu, math.hypot(float(state[0]), float(state[1])) * EARTH_MOON.L)) / case.max_accel


def _tide(mu: float, r):
    """The pull (m/s^2) of a primary of ``mu`` at distance ``d - r`` on the primaries' line less
    its pull at ``d`` (``r`` in m from the other primary; infinite from ``d`` on)."""
    d = EARTH_MOON.L
    r = np.asarray(r, float)
    with np.errstate(divide="ignore"):
        return np.where(r < d, mu / np.maximum(d - r, 0.0) ** 2 - mu / d**2, np.inf)


def within_dense(case: EarthMoonCase, outer: Outer, name: str, res, lg: Legs, options=None):
    """``res`` solved again from its own solution with the NLP's limit lowered by its excess
    on the dense grid until it meets the limit there (at most :data:`SETTINGS.dense_passes` times).
    Where a lowered limit does not solve, the same again with the limit also at
    ``SETTINGS.dense_extra`` x the phase's nodes of extra Lobatto points, from ``res`` at the
    case's limit first (a converged least-squares spiral lowered by a few per cent can leave
    for a shape that does not fly: case 3's capture). A phase that still exceeds it is
    unsuccessful and says so."""
    from ...solvers.status import within_limit

    if not res.success or within_limit(res.get("max_accel_ratio_dense")):
        return res
    out, solved = _lowered(case, outer, name, res, lg, options, None)
    if out.success or solved or not SETTINGS.dense_extra:
        return out
    extra = int(math.ceil(SETTINGS.dense_extra * res.problem.shape.nodes.size))
    again, _ = _lowered(case, outer, name, res, lg, options, extra)
    if again.success:
        again["message"] += (f" (the limit also at {extra} points: at a lower limit alone the phase does not "
                             "solve)")
        return again
    out = copy.copy(out)
    out["message"] += f"; nor with the limit also at {extra} points ({again.message})"
    return out


def _lowered(case: EarthMoonCase, outer: Outer, name: str, res, lg: Legs, options, extra: int | None):
    """:func:`within_dense`'s passes from ``res``: each solved again from the last at the limit
    lowered by the last pass's excess on the dense grid (with ``extra`` limit points, the first
    pass at the case's limit): ``(result, whether every pass solved)``, the result unsuccessful
    when a pass does not solve or the passes run out."""
    from ...solvers.status import within_limit

    for k in range(SETTINGS.dense_passes):
        ratio = res["max_accel_ratio_dense"]
        lower = extra is None or k > 0
        a_nlp = res.problem.transfer.max_accel / ratio**2 * (1.0 - SETTINGS.dense_margin) if lower else None
        tight, _ = phase_problem(case, outer, name, res["shape"], lg, options, a_nlp, res.get("window"), extra)
        new = solved_phase(case, tight, res.x)
        new["shape"], new["rung"], new["shapes_tried"] = res["shape"], res.get("rung", 0), res.get("shapes_tried", 1)
        new["window"] = res.get("window")
        logger.debug("%s %s at %.6g x the limit: %s", name, res["shape"], new["limit_factor"], new.message)
        if not new.success:
            at = f"{new['limit_factor']:.4f} x" + (f", the limit also at {extra} points" if extra else "")
            out = _unsuccessful(res, f"the thrust exceeds the limit between the nodes ({ratio:.4f} x a_max on "
                                     f"the dense grid) and the phase does not solve with a lower limit "
                                     f"({at}: {new.message})")
            return out, False
        res = new
        if within_limit(res["max_accel_ratio_dense"]):
            return res, True
    out = _unsuccessful(res, f"the thrust exceeds the limit between the nodes ({res['max_accel_ratio_dense']:.4f} "
                             f"x a_max on the dense grid after {SETTINGS.dense_passes} passes with a lower limit)")
    return out, True


def _unsuccessful(res, message: str):
    """A copy of ``res`` marked unsuccessful (``Status.INFEASIBLE``: the limit not met) with ``message``."""
    out = copy.copy(res)
    out["success"], out["status"], out["message"] = False, Status.INFEASIBLE, message
    return out


def verified_phase(res, tol_km: float):
    """``res`` with its CR3BP flight (:func:`shaping.solvers.verify.verify`; a least-squares phase
    already has it) and unsuccessful when the flight misses the phase's end (the next phase's
    start, or the lunar orbit) by more than ``tol_km``."""
    from ...solvers.verify import verify

    if res.get("verification") is None and res.status in ENDED:
        res["verification"] = verify(res)
    v = res.get("verification")
    free = getattr(res.problem.dynamics, "steering", "") == "free"
    if free and res.status == Status.ITERATION_LIMIT and v is not None and v.position_error_km <= tol_km:
        # the intermediate arc at the iteration limit within the limit and flying to its end:
        # a trajectory within every constraint, its delta-V not converged (the case's merit
        # is the time of flight; docs/conventions.md, "Earth-Moon CR3BP")
        res["success"] = True
        res["message"] += "; it flies within the limit: kept, its delta-V not converged"
    if v is not None and v.position_error_km > tol_km and res.success:
        res["success"], res["status"] = False, Status.DYNAMICS_NOT_MET
        res["message"] = (f"the flight misses the phase's end by {v.position_error_km:.4g} km "
                          f"(tolerance {tol_km:.4g} km)")
    return res
