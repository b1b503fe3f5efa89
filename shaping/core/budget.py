"""A bound on long work and a voice while it runs: ``--time-limit`` and progress on stderr.

A :class:`Budget` is made active for a block of work with :func:`active` (a context variable, so
a thread or a Dask worker that did not enter it runs unbounded and silent). Inside it:

- every IPOPT run stops at the deadline: :func:`ipopt_callback` is the ``iteration_callback`` of
  every solver :func:`shaping.solvers.status.ipopt_options` makes, and IPOPT reports
  ``User_Requested_Stop``, read as :attr:`shaping.solvers.status.Status.TIME_LIMIT`;
- the strategies (revolution search, refinement pipeline, adaptive mesh, sweeps) ask
  :func:`expired` between solves and return the best result so far, with the stage they reached
  (:func:`shaping.solvers.status.time_limited`) when :func:`was_cut` says the limit stopped any work;
- :func:`report` sends one line of progress (stage, class, mesh round, best so far) to the
  budget's ``progress`` callable once the work has run for ``quiet_s`` seconds, so a solve of
  a second prints nothing.

A long single IPOPT run (the Earth-Moon continuous flight: seconds to tens of minutes) speaks
from inside: :class:`Heartbeat` is the deadline's callback with a line of its own every
``every_s`` seconds (the iteration, the objective, the largest constraint violation).

A run can also be cut short on what its iterate looks like: a :class:`Screen` made active with
:func:`screening` is shown IPOPT's iterate once, at its iteration, by the callback of
:func:`watcher` (the deadline's, with the iterate), and a screen that says stop ends the run
there (``User_Requested_Stop``, :attr:`Screen.stopped` set). Up to that iteration the run is
the one IPOPT takes without it.
"""

from __future__ import annotations

import contextlib
import contextvars
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import casadi as ca
import numpy as np


@dataclass
class Budget:
    """``seconds`` of wall time from when it was made (None: no limit) and where progress goes."""

    seconds: float | None = None
    progress: Callable[[str], None] | None = None
    quiet_s: float = 2.0
    start: float = field(default_factory=time.monotonic)
    stage: str = "start"
    cut: bool = False  # whether the limit stopped or skipped any work

    def __post_init__(self) -> None:
        if self.seconds is not None and not (math.isfinite(self.seconds) and self.seconds > 0):
            raise ValueError(f"time-limit: expected a number of seconds > 0, got {self.seconds!r}")

    def elapsed(self) -> float:
        return time.monotonic() - self.start

    def remaining(self) -> float:
        return math.inf if self.seconds is None else self.seconds - self.elapsed()

    def expired(self) -> bool:
        """Whether the time is up; True also marks the work as cut (the caller skips a step)."""
        if self.remaining() > 0.0:
            return False
        self.cut = True
        return True


_CURRENT: contextvars.ContextVar[Budget | None] = contextvars.ContextVar("shaping_budget", default=None)


@contextlib.contextmanager
def _holding(var: contextvars.ContextVar, value):
    """``var`` set to ``value`` for the block."""
    token = var.set(value)
    try:
        yield value
    finally:
        var.reset(token)


def active(budget: Budget) -> contextlib.AbstractContextManager[Budget]:
    """Run the block under ``budget``."""
    return _holding(_CURRENT, budget)


def current() -> Budget | None:
    return _CURRENT.get()


def detach() -> None:
    """Leave the active budget in this context for good: a process forked inside a bounded
    block (a sweep's local worker) then runs unbounded and silent, as a Dask worker does; the
    process that forked it keeps the limit and stops it."""
    _CURRENT.set(None)


def expired() -> bool:
    """Whether the active budget's time is up (False without one). A caller that asks skips
    its next step when it is, so the work counts as cut (:func:`was_cut`)."""
    b = _CURRENT.get()
    return b is not None and b.expired()


def was_cut() -> bool:
    """Whether the active budget stopped or skipped any work so far."""
    b = _CURRENT.get()
    return b is not None and b.cut


def stage() -> str:
    """The last stage :func:`report` named (``"start"`` before any)."""
    b = _CURRENT.get()
    return "start" if b is None else b.stage


def report(stage: str, detail: str = "") -> None:
    """Record ``stage`` and, past the budget's quiet time, print ``[elapsed s] stage: detail``."""
    b = _CURRENT.get()
    if b is None:
        return
    b.stage = stage
    if b.progress is not None and b.elapsed() >= b.quiet_s:
        b.progress(f"[{b.elapsed():6.1f} s] {stage}" + (f": {detail}" if detail else ""))


def best_so_far(values: dict[int, float]) -> str:
    """``"; best so far class K, X km/s"`` for a progress line from class -> delta-V (m/s) of the
    classes solved so far (non-finite values left out), or nothing while there is none."""
    done = [(v, k) for k, v in values.items() if math.isfinite(v)]
    if not done:
        return ""
    dv, k = min(done)
    return f"; best so far class {k}, {dv / 1e3:.4f} km/s"


def expiry_text() -> str:
    """The sentence a result stopped by the limit carries."""
    b = _CURRENT.get()
    limit = "the time limit" if b is None or b.seconds is None else f"the time limit of {b.seconds:g} s"
    return f"{limit} was reached in stage {stage()!r}"


class _Stop(ca.Callback):
    """IPOPT's iteration callback: a non-zero return stops the solve (``User_Requested_Stop``)."""

    def __init__(self) -> None:
        ca.Callback.__init__(self)
        self.construct("shaping_deadline", {})

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "stop"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(0, 0)  # the iterate is not needed: only the clock is read

    def eval(self, arg) -> list:
        return [1 if expired() else 0]


_CALLBACK: _Stop | None = None


def ipopt_callback() -> _Stop:
    """The one iteration callback every solver shares (made on first use)."""
    global _CALLBACK
    if _CALLBACK is None:
        _CALLBACK = _Stop()
    return _CALLBACK


@dataclass
class Screen:
    """A test of one IPOPT run's iterate at ``iteration``: the iterate of the run's
    ``iteration``-th iteration callback (0: the start; IPOPT's own ``iter_count`` there can be a
    few lower), ``stop(x)`` True ends the run there. Counts the callbacks it is shown
    (:func:`watcher`'s)."""

    iteration: int
    stop: Callable[[np.ndarray], bool]
    calls: int = 0
    stopped: bool = False

    def __post_init__(self) -> None:
        if isinstance(self.iteration, bool) or not isinstance(self.iteration, int) or self.iteration < 0:
            raise ValueError(f"iteration: expected an IPOPT iteration >= 0, got {self.iteration!r}")
        if not callable(self.stop):
            raise ValueError(f"stop: expected a callable of the iterate, got {self.stop!r}")

    def shown(self, x) -> bool:
        """Whether the run stops at this iterate (the next of the run's iterations)."""
        iteration, self.calls = self.calls, self.calls + 1
        if iteration == self.iteration and self.stop(np.asarray(x, dtype=float).ravel()):
            self.stopped = True
        return self.stopped


_SCREEN: contextvars.ContextVar[Screen | None] = contextvars.ContextVar("shaping_screen", default=None)


def screening(screen: Screen) -> contextlib.AbstractContextManager[Screen]:
    """Show ``screen`` the iterates of the IPOPT runs in the block (one run per screen)."""
    return _holding(_SCREEN, screen)


class _Watch(_Stop):
    """:class:`_Stop` with IPOPT's iterate ``x`` (``n_x`` variables), shown to the active
    :class:`Screen`."""

    def __init__(self, n_x: int) -> None:
        self.n_x = int(n_x)
        self._x = ca.nlpsol_out().index("x")  # where the iterate is among the callback's inputs
        ca.Callback.__init__(self)
        self.construct(f"shaping_watch_{self.n_x}", {})

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        return ca.Sparsity.dense(self.n_x, 1) if ca.nlpsol_out(i) == "x" else ca.Sparsity.dense(0, 0)

    def eval(self, arg) -> list:
        screen = _SCREEN.get()
        if screen is not None and screen.shown(arg[self._x]):
            return [1]
        return [1 if expired() else 0]


_WATCHES: dict[int, _Watch] = {}


def watcher(n_x: int) -> _Watch:
    """The iteration callback of NLPs of ``n_x`` variables that can be screened (:class:`Screen`):
    the deadline's stop, and the iterate shown to the active screen. One per size, kept for the
    process (CasADi holds no reference)."""
    if n_x not in _WATCHES:
        _WATCHES[n_x] = _Watch(n_x)
    return _WATCHES[n_x]


class Heartbeat(_Stop):
    """:class:`_Stop` for one NLP that also calls ``say(iteration, f, violation)`` at most every
    ``every_s`` seconds of its run (0: every iteration; restoration iterations count as IPOPT
    counts them), ``violation`` the largest excess of the constraints ``g`` over ``[lbg, ubg]``
    (0 where all hold). Keep a reference while the solver lives (CasADi does not)."""

    def __init__(self, lbg, ubg, say: Callable[[int, float, float], None], every_s: float = 30.0) -> None:
        if not (math.isfinite(every_s) and every_s >= 0):
            raise ValueError(f"every_s: expected seconds >= 0, got {every_s!r}")
        self.lbg, self.ubg = np.asarray(lbg, float).ravel(), np.asarray(ubg, float).ravel()
        if self.lbg.shape != self.ubg.shape:
            raise ValueError(f"lbg, ubg: expected bounds of one size, got {self.lbg.size} and {self.ubg.size}")
        self.say, self.every_s = say, float(every_s)
        self.calls, self.last = 0, time.monotonic()
        ca.Callback.__init__(self)
        self.construct("shaping_heartbeat", {})

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        name = ca.nlpsol_out(i)
        if name == "f":
            return ca.Sparsity.dense(1, 1)
        if name == "g":
            return ca.Sparsity.dense(self.lbg.size, 1)
        return ca.Sparsity.dense(0, 0)

    def eval(self, arg) -> list:
        iteration, self.calls = self.calls, self.calls + 1  # IPOPT's first call is iteration 0
        now = time.monotonic()
        if iteration > 0 and now - self.last >= self.every_s:
            self.last = now
            names = ca.nlpsol_out()
            g = np.asarray(arg[names.index("g")], float).ravel()
            excess = np.max(np.maximum(self.lbg - g, g - self.ubg), initial=0.0)  # 0 where every row holds
            self.say(iteration, float(arg[names.index("f")]), float(excess))
        return [1 if expired() else 0]
