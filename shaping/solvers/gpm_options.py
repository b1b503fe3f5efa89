"""The GPM's settings and inputs: the problems and bounds it poses, ``RefineOptions``, the
``Spacecraft``, a ``Guess`` (states, controls, T) and a ``Phase`` of a phased problem, and the
memory estimate of a mesh (``gpm_memory``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

PROBLEMS = ("min-dv", "min-fuel")


#: How the control limit applies: to the magnitude (|u| <= a_max, the issue's and the physical
#: reading) or to each inertial Cartesian component (|u_x|, |u_y|, |u_z| <= a_max, the box
#: bounds of a GPOPS-style setup; the reading that reproduces Fan et al.'s Earth-Dionysus GPM
#: row, docs/conventions.md).
BOUNDS = ("magnitude", "components")


#: Smoothing of |u| in the slack constraint sqrt(|u|^2 + eps^2) <= s (units of the control
#: bound): a convex, smooth form of the cone |u| <= s, which IPOPT handles far better than the
#: equivalent but nonconvex |u|^2 - s^2 <= 0. It biases delta-V by at most eps * a_max * T.
EPS = 1e-3


#: The smoothing with a power-limited thruster (:attr:`GPMProblem.eps`).
POWER_EPS = 1e-3


#: Starting mesh when none is given: segments per revolution (plus one) of the transfer's class,
#: and the fewest segments.
SEGMENTS_PER_REV = 4


MIN_SEGMENTS = 8


#: Memory of the GPM's SX graph and derivatives (bytes): per segment, per point and per point
#: squared (the segment's dense differentiation matrix), and once: a bound fitted to the peak
#: resident memory of building the Earth-Mars graph (8, 32, 64 segments of 10 points: 16, 43,
#: 80 MB; 16 of 20: 59 MB; min-fuel 32 x 10: 50 MB).
GPM_BYTES_PER_POINT = 1e5
GPM_BYTES_PER_POINT2 = 6e3
GPM_BYTES_BASE = 20e6


def gpm_memory(segments: int, nodes: int) -> float:
    """The memory (bytes) that building the GPM of ``segments`` segments of ``nodes`` LG points
    would take, from its sizes alone."""
    return GPM_BYTES_BASE + int(segments) * (GPM_BYTES_PER_POINT * int(nodes) + GPM_BYTES_PER_POINT2 * int(nodes) ** 2)


@dataclass(frozen=True)
class Spacecraft:
    """Mass, specific impulse and (optionally) maximum thrust for the min-fuel problem.

    ``max_thrust_n = None`` takes F_max = max over the shaped trajectory of a(t) m(t), as
    Taheri (2014) section 4.4 does.
    """

    mass_kg: float
    isp_s: float
    max_thrust_n: float | None = None

    def __post_init__(self) -> None:
        for key in ("mass_kg", "isp_s"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
                raise ValueError(f"spacecraft.{key}: must be a finite number > 0, got {v!r}")
        v = self.max_thrust_n
        if v is not None and (isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v)
                              or v <= 0):
            raise ValueError(f"spacecraft.max_thrust_n: must be a finite number > 0, got {v!r}")


@dataclass(frozen=True)
class RefineOptions:
    """GPM settings.

    Parameters
    ----------
    nodes
        LG points per segment (>= 4).
    segments
        Number of equal-length phases (mesh segments) of the starting mesh; ``None``:
        ``SEGMENTS_PER_REV`` per revolution of the transfer's class plus one, at least
        ``MIN_SEGMENTS`` (a bang-bang control switches a few times per revolution).
    problem
        ``"min-dv"`` or ``"min-fuel"``.
    departure_window_days
        ``(lo, hi)`` offsets in days of a free departure date around the transfer's, or None.
    tol, max_iter
        IPOPT tolerance and iteration limit.
    bound
        ``"magnitude"`` (|u| <= limit) or ``"components"`` (each inertial component within
        +-limit): see :data:`BOUNDS`.
    fixed_tof_first
        With T free, first solve with T held at the guess's, then free T from that solution
        (iterations are summed). Freeing T at once let IPOPT run T to its bound on finer meshes.
    mesh_tol_km, mesh_rounds, max_segments
        Adaptive mesh of :func:`shaping.strategies.pipeline.refine`: split segments until the forward
        integration meets the target within ``mesh_tol_km``, in at most ``mesh_rounds`` rounds
        and ``max_segments`` segments (``nodes`` x ``segments`` is the starting mesh).
    """

    nodes: int = 10
    segments: int | None = None
    problem: str = "min-dv"
    departure_window_days: tuple[float, float] | None = None
    tol: float = 1e-8
    max_iter: int = 3000
    bound: str = "magnitude"
    fixed_tof_first: bool = True
    mesh_tol_km: float = 5.0
    mesh_rounds: int = 10
    max_segments: int = 96

    def __post_init__(self) -> None:
        if isinstance(self.nodes, bool) or not isinstance(self.nodes, int) or self.nodes < 4:
            raise ValueError(f"nodes: the GPM needs an integer >= 4 LG points, got {self.nodes!r}")
        if self.segments is not None and (isinstance(self.segments, bool) or not isinstance(self.segments, int)
                                          or self.segments < 1):
            raise ValueError(f"segments: need an integer >= 1, got {self.segments!r}")
        if self.problem not in PROBLEMS:
            raise ValueError(f"problem: unknown problem {self.problem!r}; choose from {', '.join(PROBLEMS)}")
        if self.bound not in BOUNDS:
            raise ValueError(f"bound: unknown control bound {self.bound!r}; choose from {', '.join(BOUNDS)}")
        if not (isinstance(self.mesh_tol_km, int | float) and math.isfinite(self.mesh_tol_km)
                and self.mesh_tol_km > 0):
            raise ValueError(f"mesh_tol_km: must be a finite number > 0, got {self.mesh_tol_km!r}")
        for key in ("mesh_rounds", "max_segments"):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int) or v < (0 if key == "mesh_rounds" else 1):
                raise ValueError(f"{key}: expected a whole number >= {0 if key == 'mesh_rounds' else 1}, got {v!r}")
        w = self.departure_window_days
        if w is not None and (len(w) != 2 or not all(math.isfinite(float(v)) for v in w) or w[0] > w[1]):
            raise ValueError(f"departure_window_days: expected (lo, hi) with lo <= hi, got {w!r}")


@dataclass(frozen=True)
class Guess:
    """A starting point of the GPM: the time of flight ``T`` (canonical), per segment the states
    ``X`` ((N + 1, ns) cylindrical, theta unwrapped; a seventh column of mass in min-fuel) and the
    controls ``U`` ((N, 3) radial / transverse / axial, canonical), and where it came from
    (``kind``: "shaping", "naive", "user", a pipeline route...)."""

    T: float
    X: tuple
    U: tuple
    kind: str = "user"
    durations: tuple | None = None  # per phase (canonical); None: the phases' fractions of T

    @classmethod
    def of(cls, guess) -> Guess:
        """A :class:`Guess` from a Guess or a mapping with ``T``, ``X``, ``U`` (and ``kind``)."""
        if isinstance(guess, Guess):
            return guess
        try:
            for key in ("T", "X", "U"):
                if key not in guess:
                    raise ValueError(f"guess: missing {key!r}")
        except TypeError:
            raise ValueError(f"guess: expected a Guess or a mapping with T, X, U, got {type(guess).__name__}") from None
        d = guess.get("durations")
        return cls(float(guess["T"]), tuple(guess["X"]), tuple(guess["U"]), str(guess.get("kind", "user")),
                   None if d is None else tuple(float(v) for v in d))


@dataclass(frozen=True)
class Phase:
    """One phase of a GPM trajectory: its share of the time of flight in the guess
    (``fraction``), its equal-length mesh segments, and whether it is a coast arc (controls
    held at zero). Each phase's duration is a decision variable; the states are continuous
    across phases (the way dymos links the phases of a trajectory) and the durations add up to
    the time of flight, within its bounds."""

    fraction: float
    segments: int = 4
    coast: bool = False

    def __post_init__(self) -> None:
        if not (isinstance(self.fraction, int | float) and 0.0 < self.fraction < 1.0 + 1e-12):
            raise ValueError(f"phase.fraction: a share of the time of flight in (0, 1], got {self.fraction!r}")
        if isinstance(self.segments, bool) or not isinstance(self.segments, int) or self.segments < 1:
            raise ValueError(f"phase.segments: need an integer >= 1, got {self.segments!r}")
