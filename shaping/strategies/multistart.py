"""The exhaustive multistart: a transfer solved from every start of a fixed set, the best kept.

A start is a revolution class (an offset from eq. (5) of Fan et al.) and a time of flight at
which the papers' cubic guess is built (a fraction of the window, or T_APP itself); each is
solved with the time of flight free and no fallback starts, through the sweep's iteration screen
(:func:`shaping.strategies.starts.solve_point`). :data:`ORACLE_STARTS` (the papers' start, then N_rev offsets
-1, 0, +1 x five TOF bins) is the oracle the learned prior of :mod:`agents.basin` is trained
against and compared with (docs/rl.md): the prior chooses among the same starts, so an arm that
picks start j gets exactly the result the oracle's row j holds.

>>> from shaping import load_scenario
>>> from shaping.strategies.multistart import ORACLE_STARTS
>>> len(ORACLE_STARTS), ORACLE_STARTS[0].label, ORACLE_STARTS[1].label
(16, 'paper', '-1@0.1')
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from ..shapes.boundary import BoundaryModel, Transfer
from ..shapes.shape import ShapeModel
from ..solvers.nlp import ShapingProblem, SolverOptions
from .starts import solve_point

#: Revolution offsets and TOF-window fractions (the centres of five equal bins) of the oracle.
OFFSETS = (-1, 0, 1)
TOF_BINS = (0.1, 0.3, 0.5, 0.7, 0.9)


@dataclass(frozen=True)
class Start:
    """One start: ``offset`` revolutions from eq. (5) and the cubic guess at ``lo + tof (hi -
    lo)`` of the TOF window (``tof=None``: at T_APP, the papers' start)."""

    offset: int = 0
    tof: float | None = None

    def __post_init__(self) -> None:
        if self.tof is not None and not 0.0 <= self.tof <= 1.0:
            raise ValueError(f"start.tof: a fraction of the window in [0, 1], got {self.tof!r}")

    @property
    def label(self) -> str:
        if self.tof is None:
            return "paper" if self.offset == 0 else f"{self.offset:+d}@app"
        return f"{self.offset:+d}@{self.tof:.1f}"


ORACLE_STARTS = (Start(0, None),) + tuple(Start(o, f) for o in OFFSETS for f in TOF_BINS)


def start_options(options: SolverOptions) -> SolverOptions:
    """A start's solver options: ``options`` without fallback starts, TOF starts or the limit
    check (one start is one start)."""
    return replace(options, fallback_starts=(), tof_starts=(), limit_check=False)


def eq5_n_rev(transfer: Transfer) -> int:
    """The revolution count of eq. (5) of Fan et al. for ``transfer`` (its ``n_rev`` ignored)."""
    return BoundaryModel(replace(transfer, n_rev="auto")).n_rev


def start_problem(transfer: Transfer, shape: ShapeModel, options: SolverOptions, start: Start,
                  problems: dict | None = None):
    """The problem and first decision vector of ``start`` on ``transfer``: ``(problem, x0,
    n_rev)``. A class below zero revolutions is clipped to 0 (the start then repeats offset 0
    at its TOF). ``problems``: the problems already posed, by revolution count, for the starts
    of one transfer (the starts of a class share one problem; filled as it goes)."""
    n_rev = max(0, eq5_n_rev(transfer) + start.offset)
    problems = {} if problems is None else problems
    problem = problems.get(n_rev)
    if problem is None:
        problem = problems[n_rev] = ShapingProblem(replace(transfer, n_rev=n_rev), shape, start_options(options))
    if start.tof is None:
        return problem, problem.x_paper, n_rev
    lo, hi = transfer.tof_bounds
    return problem, problem.cubic_guess(lo + start.tof * (hi - lo)), n_rev


def solve_start(transfer: Transfer, shape: ShapeModel, options: SolverOptions, start: Start,
                screen_iter: int = 60, screen_ratio: float = 2.0):
    """Solve ``transfer`` from ``start`` (:func:`start_problem`) with IPOPT: ``(result, n_rev,
    iterations)``."""
    problem, x0, n_rev = start_problem(transfer, shape, options, start)
    res, _, iters = solve_point(problem.transfer, shape, problem.options, [(start.label, x0)], screen_iter,
                                screen_ratio)
    return res, n_rev, iters


def best_rows(df, n_starts: int = len(ORACLE_STARTS)):
    """Per transfer (``point_id // n_starts``) of a multistart's rows: the feasible row of
    lowest delta-V (NaN-free ``delta_v_km_s``), or none. Returns a DataFrame indexed by
    transfer with ``start_index`` and the row's columns; unsolved transfers are absent."""
    d = df.assign(transfer=df["point_id"] // n_starts, start_index=df["point_id"] % n_starts)
    ok = d[d["success"]]
    return ok.loc[ok.groupby("transfer")["delta_v_km_s"].idxmin()].set_index("transfer")
