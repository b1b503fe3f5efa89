"""One table of outcomes for every solve (shaping NLP, GPM refinement, sweeps), the one result
contract every result derives from (:class:`Result`), the IPOPT options both NLPs start from, and
the limit test they share.

A result's ``status`` is a :class:`Status` (an ``int``, so JSON keeps the number); its
``message`` starts with :data:`TEXT` of that code and adds the numbers of the case.
"""

from __future__ import annotations

import copy
import ctypes
import functools
import glob
import os
from collections.abc import Mapping
from enum import IntEnum
from typing import ClassVar

from scipy.optimize import OptimizeResult

from ..core import budget


class Status(IntEnum):
    """Outcome codes; one meaning per code everywhere."""

    CONVERGED = 0
    ACCEPTABLE = 1
    INFEASIBLE = 2
    ITERATION_LIMIT = 3
    SOLVER_FAILED = 4
    INVALID_SHAPE = 5
    UNDER_RESOLVED = 6
    DYNAMICS_NOT_MET = 7
    TIME_LIMIT = 8


class Result(OptimizeResult):
    """The one result contract: a :class:`scipy.optimize.OptimizeResult` whose keys are declared.

    Each subclass lists its fields in ``FIELDS`` (name: meaning); a result holds only the
    fields its class and its bases declare, at construction or later, and a ``status`` is
    always a :class:`Status` member. Setting an undeclared name raises ``KeyError`` naming the
    class, so no key is bolted on unannounced. Names starting with ``_`` are the object's own
    caches, kept beside the fields (never in them). ``DEFAULTS`` fills fields a constructor
    leaves out.
    """

    FIELDS: ClassVar[Mapping[str, str]] = {
        "success": "whether the result meets everything its problem asks",
        "status": "the outcome code (a Status member)",
        "message": "the outcome in words, starting with the status's text",
    }
    DEFAULTS: ClassVar[Mapping[str, object]] = {}
    #: Every field name this class accepts (its own ``FIELDS`` and its bases').
    DECLARED: ClassVar[frozenset[str]] = frozenset(FIELDS)

    def __init_subclass__(cls, **kwargs) -> None:
        super().__init_subclass__(**kwargs)
        cls.DECLARED = frozenset(k for c in cls.__mro__ for k in vars(c).get("FIELDS", {}))

    def __init__(self, *args, **kwargs) -> None:
        values = {**type(self).DEFAULTS, **dict(*args, **kwargs)}
        for key, value in values.items():
            self._check(key, value)
        super().__init__(values)

    def _check(self, key: str, value) -> None:
        if key not in type(self).DECLARED:
            raise KeyError(f"{type(self).__name__} has no field {key!r} (declared: {sorted(type(self).DECLARED)})")
        if key == "status" and not isinstance(value, Status):
            raise TypeError(f"{type(self).__name__}.status must be a Status member, got {value!r}")

    def __setitem__(self, key: str, value) -> None:
        self._check(key, value)
        super().__setitem__(key, value)

    def __setattr__(self, key: str, value) -> None:
        if key.startswith("_"):
            object.__setattr__(self, key, value)
        else:
            self[key] = value

    def update(self, *args, **kwargs) -> None:
        for key, value in dict(*args, **kwargs).items():
            self[key] = value

    def setdefault(self, key: str, default=None):
        if key not in self:
            self[key] = default
        return self[key]


#: The statuses of a converged point.
SOLVED = (Status.CONVERGED, Status.ACCEPTABLE)

#: The statuses of a point that ended where a forward flight can judge it: converged, over the
#: limit, or at the iteration limit.
ENDED = (Status.CONVERGED, Status.ACCEPTABLE, Status.INFEASIBLE, Status.ITERATION_LIMIT)

#: The text each message starts with.
TEXT: dict[int, str] = {
    Status.CONVERGED: "converged",
    Status.ACCEPTABLE: "converged to an acceptable point (looser tolerance)",
    Status.INFEASIBLE: "infeasible",
    Status.ITERATION_LIMIT: "iteration limit reached before convergence",
    Status.SOLVER_FAILED: "solver failed",
    Status.INVALID_SHAPE: "invalid shape: the trajectory leaves the physical domain (r <= 0 or non-finite values)",
    Status.UNDER_RESOLVED: "under-resolved",
    Status.DYNAMICS_NOT_MET: "the equations of motion are not met",
    Status.TIME_LIMIT: "time limit reached",
}

#: IPOPT return statuses that count as converged.
IPOPT_CONVERGED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")

#: Relative tolerance on |a| / a_max counted as meeting the limit.
LIMIT_TOL = 1e-6


def from_ipopt(return_status: str) -> Status:
    """The code of an IPOPT return status (anything unlisted: solver failed)."""
    return {"Solve_Succeeded": Status.CONVERGED, "Solved_To_Acceptable_Level": Status.ACCEPTABLE,
            "Infeasible_Problem_Detected": Status.INFEASIBLE,
            "Maximum_Iterations_Exceeded": Status.ITERATION_LIMIT,
            "User_Requested_Stop": Status.TIME_LIMIT}.get(str(return_status), Status.SOLVER_FAILED)


def converged(stats: dict) -> bool:
    """Whether IPOPT's statistics report convergence."""
    return stats.get("return_status") in IPOPT_CONVERGED


def check_setup(stats: dict, ipopt: dict | None) -> None:
    """Raise ``ValueError`` naming the user's IPOPT options when IPOPT rejected one of them
    (``Invalid_Option``: for example a linear solver this IPOPT build does not have); a bad
    option is an input error, not an unsolved problem (its statistics are garbage)."""
    if stats.get("return_status") == "Invalid_Option":
        raise ValueError(f"ipopt: IPOPT rejected an option of {dict(ipopt or {})!r} (Invalid_Option; CasADi's "
                         "IPOPT has the MUMPS linear solver, not HSL's ma27/ma57)")


def check_ipopt(extra: dict) -> None:
    """Raise ``ValueError`` when IPOPT rejects a name or value of ``extra`` (options without the
    ``ipopt.`` prefix), found by a solve of a one-variable problem with them (a few ms), so a
    bad option is reported before any real work starts."""
    import casadi as ca

    x = ca.SX.sym("x")
    try:
        solver = ca.nlpsol("ipopt_check", "ipopt", {"x": x, "f": x * x}, ipopt_options(1e-8, 3, extra))
        solver(x0=1.0)
    except RuntimeError as exc:
        raise ValueError(f"ipopt: CasADi rejected an option of {dict(extra)!r}: {str(exc).splitlines()[-1]}") from None
    check_setup(solver.stats(), extra)


def time_limited(result):
    """A copy of ``result`` as the answer of work the active time limit cut short
    (:func:`shaping.core.budget.was_cut`): status ``TIME_LIMIT``, unsuccessful, its message saying in
    which stage the limit struck and what the result so far is (its fields, its verification
    where it has one, are kept)."""
    out = copy.copy(result)
    if out.get("status") != Status.TIME_LIMIT or not str(out.get("message", "")).startswith(TEXT[Status.TIME_LIMIT]):
        out["message"] = f"{TEXT[Status.TIME_LIMIT]}: {budget.expiry_text()}; the best result so far: {out.message}"
    out["status"], out["success"] = Status.TIME_LIMIT, False
    return out


def within_limit(ratio: float | None) -> bool:
    """Whether a peak |a| / a_max meets the limit (``None``: no limit)."""
    return ratio is None or ratio <= 1.0 + LIMIT_TOL


@functools.lru_cache(maxsize=1)
def one_ipopt_thread() -> int | None:
    """Put IPOPT's linear algebra (CasADi's bundled OpenBLAS, under MUMPS) on one thread, once per
    process; returns the thread count it had (None where the wheel ships no such library).

    IPOPT's path on the Earth-Moon flights depends on the last bits of rounding, and the BLAS
    threads change them: on a 2-core AMD EPYC case 1's tangential flight converged with
    ``OMP_NUM_THREADS=1`` and wandered (3 s an iteration) without it. One thread makes a solve
    the same whatever the user's environment; the NLPs here are small enough that MUMPS gains
    little from more."""
    import casadi as ca

    for path in sorted(glob.glob(os.path.join(os.path.dirname(ca.__file__), "libcasadi-tp-openblas*"))):
        try:
            lib = ctypes.CDLL(path)
            get, put = lib.openblas_get_num_threads, lib.openblas_set_num_threads
        except (OSError, AttributeError):
            continue
        get.restype, put.argtypes = ctypes.c_int, [ctypes.c_int]
        before = int(get())
        put(1)
        return before
    return None


def ipopt_options(tol: float, max_iter: int, extra: dict | None = None, callback=None) -> dict:
    """CasADi ``nlpsol`` options of both NLPs: silent IPOPT, adaptive barrier, the active
    time limit's stop (:func:`shaping.core.budget.ipopt_callback`, or ``callback``: a
    :class:`shaping.core.budget.Heartbeat`), ``extra`` IPOPT options (without the ``ipopt.``
    prefix) last. Making them puts IPOPT on one thread (:func:`one_ipopt_thread`)."""
    one_ipopt_thread()
    opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.tol": tol,
            "ipopt.max_iter": max_iter, "ipopt.mu_strategy": "adaptive",
            "iteration_callback": callback if callback is not None else budget.ipopt_callback()}
    opts.update({f"ipopt.{k}": v for k, v in (extra or {}).items()})
    return opts
