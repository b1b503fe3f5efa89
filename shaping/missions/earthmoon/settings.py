"""The Earth-Moon solver's settings: one frozen dataclass, :class:`EarthMoonSettings`, holding
every number the outer search, the phases' shapes, the spirals' windows, the phasing screen
and the continuous flight are run with, and :data:`SETTINGS`, the instance they read.

Each field says what it sets and why it has its value; docs/conventions.md, "Earth-Moon
CR3BP", gives the measurements behind them. A study that varies one builds its own with
:func:`dataclasses.replace` and patches :data:`SETTINGS` of this module.
"""

from __future__ import annotations

from dataclasses import dataclass

from ...core.constants import DAY


@dataclass(frozen=True)
class EarthMoonSettings:
    """The Earth-Moon solver's numbers (section 5.6 of Taheri 2014 leaves them open)."""

    # -- the phases' shapes ---------------------------------------------------------------
    #: The fewest nodes a phase takes per free Fourier coefficient (``PhaseShape.nodes``): the
    #: least squares at the nodes needs more equations than unknowns.
    nodes_per_free: int = 2
    #: A spiral whose shape fails (its NLP, its flight in the CR3BP, or the limit on the dense
    #: grid) is solved again on richer shapes in this order: (Fourier terms added per
    #: coordinate, nodes as a multiple of the table's). Case 3's shapes fly only so.
    ladder: tuple[tuple[int, float], ...] = ((0, 2.5), (2, 2.5), (4, 2.5), (6, 6.25))
    #: A phase over the limit between its nodes is solved again from its solution with the
    #: NLP's limit lowered by twice the excess plus ``dense_margin`` (the excess moves with the
    #: shape), at most ``dense_passes`` times.
    dense_passes: int = 4
    dense_margin: float = 1e-4
    #: Where a lowered limit does not solve, the passes again with the limit also at this
    #: multiple of the phase's nodes of Lobatto points (``SolverOptions.limit_nodes``; 0: not
    #: tried). Case 3's capture (10/12 terms, 88 nodes, 1.0231 x the limit on the dense grid):
    #: at 0.9552 x it misses by 5,798 km; with 176 extra points at the limit it converges at
    #: 1.0037 x, then at 0.9925 x it meets the limit on the dense grid (0.9981 x).
    dense_extra: float = 2.0

    #: The intermediate arc's IPOPT runs stop at iteration ``arc_screen[0]`` where their
    #: iterate still needs more than ``arc_screen[1]`` x the limit at a node
    #: (``SolverOptions.screen``; None: every run to its 1,000 iterations). The arcs that fly
    #: converge before it or are within the limit there; most outer points' arcs do not fly,
    #: and each such run to the cap costs seconds (docs/conventions.md, "Earth-Moon CR3BP").
    arc_screen: tuple[int, float] | None = (300, 2.0)

    # -- the spirals' windows (the ladder's last rung) ------------------------------------
    #: Turns per window: each window is one shape of ``window_shape`` (n_r, n_theta, points)
    #: between two states of the spiral's CR3BP flight, short enough for a 10-term series.
    window_turns: float = 1.0
    window_shape: tuple[int, int, int] = (10, 10, 60)
    #: Windows come after the ladder for spirals whose Moon tide (``tide_ratio``) is at least
    #: this fraction of the limit (case 4's capture, 0.52, flies only in windows; case 3's,
    #: 0.16-0.28, flies on the ladder's top rung).
    window_tide: float = 0.25
    #: A capture whose Earth tide is at least this fraction of the limit is solved in windows
    #: only, as an escape under the Moon's tide: the ladder's shapes on the whole spiral are
    #: not tried (case 4's captures, 0.52-0.57, have flown only in windows; its rungs on the
    #: whole spiral ran IPOPT's 1,000 iterations for 48, 62 and 249 s without flying).
    windows_only_tide: float = 0.4
    #: A window that fails is solved first at this multiple of the limit, then at the limit
    #: from there (a continuation in the limit).
    window_loose: float = 100.0
    #: The flight's samples per turn a window's first guess needs (its fit has some 30
    #: coefficients); a spiral flown with fewer is flown again for its windows.
    window_samples: int = 40
    #: The escape's turns where the Moon's tide stays below this fraction of the limit are one
    #: piece (the head) of its windowed flight, flown as the tangential law (``FlownHead``): the
    #: two-body spiral holds there.
    head_tide: float = 0.05

    # -- the spirals' flights -------------------------------------------------------------
    #: DOP853's relative tolerance for the spirals flown in the CR3BP.
    spiral_rtol: float = 1e-10
    #: The escape spiral's end angle is met within ``angle_tol`` rad (4 m at the Moon's
    #: distance) in at most ``angle_iterations`` flights, or within ``angle_noise`` of the
    #: spiral's turning (the flights' rounding over hundreds of turns: 10 x ``spiral_rtol``).
    angle_tol: float = 1e-8
    angle_iterations: int = 8
    angle_noise: float = 10 * 1e-10
    #: Samples per revolution of a flown spiral handed to the shape's fit.
    samples_per_rev: int = 8

    # -- the outer level: grid and local descent ------------------------------------------
    #: The grid (``method="grid"``): the escape's final polar angle (deg; section 5.6.2's
    #: range), the spirals' times as fractions of their escape times (eq. (5.26)'s lower bound
    #: 0.8 first, the merit being the total time; below the range only when nothing flies in
    #: it) and the intermediate arc's times (days) within the case's range, shortest first.
    grid_theta_fe: tuple[int, ...] = tuple(range(180, 361, 30))
    grid_fractions: tuple[float, ...] = (0.8, 0.9, 0.7, 0.6)
    grid_tm_days: tuple[float, ...] = (3.0, 4.0, 5.0, 7.0, 10.0)
    #: The local descent after the grid: each time in turn (name, first step, last step) is
    #: shortened by its step and the shorter point tried at the offsets ``polish_angles``
    #: (deg of theta_f,e and theta_f,c); a time none of them flies has its step halved down to
    #: its last. It spends as many outer points as the global stage, at least ``polish_min``
    #: and at most ``polish_trials`` (``solve``'s ``polish``), so the descent costs about what
    #: the search did.
    polish_steps: tuple[tuple[str, float, float], ...] = (("T_m", 1.0 * DAY, 0.25 * DAY), ("f_e", 0.1, 0.025),
                                                          ("f_c", 0.1, 0.025))
    polish_angles: tuple[tuple[float, float], ...] = ((0.0, 0.0), (0.0, 90.0), (0.0, -90.0), (30.0, 0.0),
                                                      (-30.0, 0.0))
    polish_trials: int = 30
    polish_min: int = 4

    # -- the outer level: the phasing screen ----------------------------------------------
    #: The order in which a point's phases are solved to rule it out: cheapest first.
    rule_out_order: tuple[str, ...] = ("intermediate", "capture", "escape")
    #: An intermediate arc IPOPT leaves within ``arc_near`` x the limit is solved again from
    #: that point at ``arc_limit`` x the limit (a margin that lets it end inside).
    arc_near: float = 1.01
    arc_limit: float = 0.99
    #: Samples per canonical time unit of the linearised need's Gramian quadrature.
    need_samples: int = 100
    #: The screen: start angles of the escape and final angles of the capture (every
    #: 360 / ``screen_angles`` deg), the spirals' fractions of their escape times, and the
    #: largest linearised need a candidate may have.
    screen_angles: int = 24
    screen_fractions: tuple[float, ...] = (0.86, 0.88, 0.9, 0.92, 0.95, 1.0)
    screen_need: float = 1.5
    #: Candidates solved in full, best need first, and candidates whose intermediate arc is
    #: solved first to choose them (the arc costs 30-60 s, a spiral minutes).
    screen_tries: int = 6
    screen_arcs: int = 24

    # -- the continuous flight ------------------------------------------------------------
    #: Intervals per turn about the nearer primary, the fewest per phase, and the largest mesh
    #: optimised whole (cases 1-2: 300-700).
    flight_per_turn: int = 40
    flight_min_intervals: int = 30
    flight_max_intervals: int = 5000
    #: Optimised intervals of a flight whose mesh has more than that (cases 3-4: 12,325 and
    #: 33,625): the spirals' inner turns are then fixed laws, flown (``outer.law_bodies``).
    flight_collocated: int = 400
    #: Those laws' tangential thrust (share of the limit: the dissertation's).
    flight_law_thrust: float = 1.0
    #: The tangential law's continuation (the dissertation's problem): the free flight within
    #: the problem's bounds with its thrust across the velocity bounded to these shares of the
    #: limit in turn, then the law itself, each from the last.
    flight_sides: tuple[float, ...] = (0.0,)
    #: IPOPT iterations per attempt of that continuation straight from the phases' thrust (its
    #: first ladder); where it does not converge within them, the free flight first. The direct
    #: stages that converge take far fewer (cases 1, 3 and 4: 155, 33 and 67 iterations over all
    #: their stages); case 2's ran its attempts' 7,000 iterations (631 s) without converging, and
    #: from the free flight the same tangential flight converges (14.375061 d either way).
    flight_direct_iterations: int = 600
    #: Wall seconds per attempt of that first ladder too: a wandering stage's iterations can take
    #: 15-30 s each (case 2's direct stage from phases that differ in their last bits: 407
    #: iterations in 320 s at a constraint violation of 4.4e2), where one that converges takes
    #: seconds (case 1's: about 10 s).
    flight_direct_seconds: float = 60.0

    def __post_init__(self) -> None:
        for name, value in vars(self).items():
            if name == "polish_angles":  # offsets of either sign
                continue
            items = value if isinstance(value, tuple) else (value,)
            flat = [v for item in items for v in (item if isinstance(item, tuple) else (item,))]
            if any(isinstance(v, (int, float)) and not isinstance(v, bool) and not v >= 0 for v in flat):
                raise ValueError(f"earth-moon settings {name}: expected numbers >= 0, got {value!r}")


#: The settings the Earth-Moon solver reads.
SETTINGS = EarthMoonSettings()
