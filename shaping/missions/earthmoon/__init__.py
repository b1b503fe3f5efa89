"""Earth-Moon low-thrust transfers in the planar CR3BP as three shaped phases: an Earth escape
spiral, an intermediate arc and a lunar capture spiral (Taheri 2014, chapter 5).

Each phase is one :class:`shaping.solvers.nlp.ShapingProblem` of the tangential-thrust CR3BP model
(:mod:`shaping.models.cr3bp`): a finite Fourier series in r and theta of scaled time with the
phase's eight boundary conditions eliminated (eqs. (5.13)-(5.18), the shape module's Fourier
family), the equation of motion met in least squares at the nodes and the limit at the nodes
(eqs. (5.24)-(5.25)), then flown in the CR3BP before it counts. The phases meet by
construction (section 5.6.2): the escape phase ends where the intermediate begins, the capture
begins where the intermediate ends (the Moon-centred state moved to the Earth-centred frame).

**End conditions** (section 5.6.2, Table 5.1). The outer variables are the phase times
``T_e, T_m, T_c`` and the escape's final polar angle ``theta_f,e`` (``theta_f,c`` fixed at 270
deg, as the dissertation). The escape's end state is a tangential-thrust two-body spiral's at
``T_e`` from the initial circular orbit; the capture's start is the same construction about the
Moon flown backwards from the final orbit. The dissertation reads them from Perkins' mean path;
we integrate the spiral itself (:func:`shaping.missions.perkins.spiral`, exact in two-body for every
acceleration, where the mean path holds only for a <= 0.01: three of Table 5.6's spirals have a
above that). The spiral is flown at ``margin`` x the limit (default 0.95): at the full limit the
end state at ``T_e`` is reachable only by thrusting at the limit all the way, the edge of the
feasible set, where the least squares cannot move without leaving it (docs/conventions.md,
"Earth-Moon CR3BP").

**Times** (eq. (5.26)): ``0.8 TE <= T <= TE`` for the spirals, TE the spiral's escape time,
and 3 to 10 days for the intermediate arc. The intermediate's time is folded into its own NLP
(a free time of flight within those bounds: the CR3BP is autonomous, so the phases' ends do not
depend on when it starts); the outer level chooses the rest (:func:`solve`).
"""

from .case import (
    EPOCH,
    PHASES,
    PROBLEMS,
    EarthMoonCase,
    Outer,
    PhaseShape,
    builtin_cases,
    is_case,
    load_case,
    phase_keys,
)
from .inner import EarthMoonResult, densify, solve_inner
from .outer import continuous, flight_guess, polish_point, solve
from .phases import (
    FlownHead,
    WindowedPhase,
    escape_head,
    phase_problems,
    shape_ladder,
    solve_windows,
    tide_ratio,
    verified_phase,
    window_cuts,
)
from .phasing import arc_need, coast_stm, jacobi_time, screen
from .settings import SETTINGS, EarthMoonSettings
from .spirals import Legs, legs

__all__ = [
    "phase_keys",
    "EPOCH", "SETTINGS", "EarthMoonSettings", "PHASES", "PROBLEMS", "EarthMoonCase",
    "Outer", "PhaseShape", "builtin_cases", "is_case", "load_case", "EarthMoonResult", "densify",
    "solve_inner", "continuous", "flight_guess", "solve",
    "FlownHead", "WindowedPhase", "phase_problems", "shape_ladder", "tide_ratio", "arc_need", "jacobi_time", "screen",
    "Legs", "legs", "coast_stm", "escape_head", "polish_point", "solve_windows", "verified_phase",
    "window_cuts",
]
