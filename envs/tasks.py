"""Task distributions: where a rendezvous problem comes from at each ``reset``.

``kind``:

* ``"scenario"``: always the transfer of a built-in scenario (or a TOML path).
* ``"window"``: Earth to a built-in body, the departure date uniform in a window.
* ``"sampled"`` (default): Earth to a target with sampled elements (a, e, i uniform in ranges, the
  angles uniform), a_max log-uniform, departure uniform in a window, the time of flight free
  within ``tof_factor`` times a reference time, N_rev by eq. (5).

The reference time (``tof_model``) is twice a delta-V estimate over a_max, at least 150 days:
``"edelbaum"`` (default) takes Edelbaum's delta-V with the target's inclination as the plane
change; ``"hohmann"`` is T_APP of eq. (17) of Fan et al. (the Hohmann delta-V, no plane change:
one problem in five then needs more delta-V than a_max x TOF_max can give, docs/rl.md). The
version-0 environments keep ``"hohmann"``, the distribution they were published with.

The default ranges (a in [0.7, 2.5] AU, e <= 0.3, i <= 15 deg, a_max in [1e-4, 3.2e-4] m/s^2,
departures 2020-2040) contain the built-in ``earth-mars`` and ``earth-1989ml`` cases; the upper
a_max bound is 3.2e-4 rather than 3e-4 so that 1989ML's 3.1e-4 lies inside. The lower bound was
5e-5 (kept by the v0 and v1 environments, :data:`LEGACY`): below 1e-4 the multistart oracle
solves 38 % of the problems (near 1 AU with a plane change the flight needs more revolutions
than the shapes' z coordinate can follow), above it 83 % (docs/rl.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from shaping import KeplerianBody, Transfer, get_body, load_scenario
from shaping.core.constants import DAY
from shaping.ephem.epochs import iso_to_jd
from shaping.models import HELIOCENTRIC as _U
from shaping.shapes.boundary import edelbaum_delta_v, hohmann_tof_estimate

KINDS = ("scenario", "window", "sampled")
TOF_MODELS = ("edelbaum", "hohmann")

#: The defaults of the version-0 and -1 environments where they differ from today's.
LEGACY = {"tof_model": "hohmann", "max_accel": (5e-5, 3.2e-4)}

#: Shortest reference time of flight (days) of a sampled problem.
MIN_TOF_REF_DAYS = 150.0


def tof_reference_days(model: str, a_au, inc_rad, amax_m_s2) -> np.ndarray:
    """The reference time of flight (days) of sampled problems, elementwise: twice the
    ``model``'s delta-V from 1 AU over a_max, at least :data:`MIN_TOF_REF_DAYS`."""
    amax = np.asarray(amax_m_s2, float) / _U.A
    if model == "hohmann":
        t = hohmann_tof_estimate(1.0, np.asarray(a_au, float), amax)
    else:
        t = 2.0 * edelbaum_delta_v(1.0, np.asarray(a_au, float), inc_rad) / amax
    return np.maximum(t * _U.TIME / DAY, MIN_TOF_REF_DAYS)


def budget_ratio(a_au, inc_rad, amax_m_s2, tof_max_days) -> np.ndarray:
    """The feasibility feature: Edelbaum's delta-V (with the plane change) over the most a_max
    can give in the longest time of flight, ``dV_E / (a_max T_max)``, elementwise. Above 1 no
    trajectory of the class exists (Edelbaum's is the minimum between circular orbits); the
    observation holds its log10."""
    dv = edelbaum_delta_v(1.0, np.asarray(a_au, float), inc_rad) * _U.V
    return dv / (np.asarray(amax_m_s2, float) * np.asarray(tof_max_days, float) * DAY)


@dataclass(frozen=True)
class TaskDistribution:
    """Where problems come from (see the module docstring); validated at construction."""

    kind: str = "sampled"
    scenario: str = "earth-mars"
    target: str = "mars"
    departure_window: tuple[str, str] = ("2020-01-01", "2040-01-01")
    a_au: tuple[float, float] = (0.7, 2.5)
    e: tuple[float, float] = (0.0, 0.3)
    i_deg: tuple[float, float] = (0.0, 15.0)
    max_accel: tuple[float, float] = (1e-4, 3.2e-4)
    tof_factor: tuple[float, float] = (0.8, 1.6)
    tof_days: tuple[float, float] | None = None
    tof_model: str = "edelbaum"

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"task.kind: unknown kind {self.kind!r}; choose from {', '.join(KINDS)}")
        if self.tof_model not in TOF_MODELS:
            raise ValueError(f"task.tof_model: unknown model {self.tof_model!r}; choose from {', '.join(TOF_MODELS)}")
        for key in ("a_au", "e", "i_deg", "max_accel", "tof_factor"):
            lo, hi = getattr(self, key)
            if not (math.isfinite(lo) and math.isfinite(hi)) or lo > hi:
                raise ValueError(f"task.{key}: expected finite (lo, hi) with lo <= hi, got {(lo, hi)!r}")
        if self.a_au[0] <= 0 or self.max_accel[0] <= 0 or self.tof_factor[0] <= 0:
            raise ValueError("task: a_au, max_accel and tof_factor must be positive")
        if not 0 <= self.e[0] <= self.e[1] < 1:
            raise ValueError(f"task.e: need 0 <= e < 1, got {self.e!r}")
        lo, hi = (iso_to_jd(d) for d in self.departure_window)
        if lo > hi:
            raise ValueError(f"task.departure_window: inverted {self.departure_window!r}")
        if self.kind == "scenario":
            tr = load_scenario(self.scenario).transfer
            if tr.excess_ends or tr.power is not None:  # the batched shapes pose rendezvous at a constant limit
                raise ValueError(f"task.scenario: {self.scenario!r} has a hyperbolic excess or a power-limited "
                                 "thruster, which the environments do not pose")
        if self.kind == "window":
            get_body(self.target)

    @classmethod
    def from_dict(cls, d: dict | None, version: int | None = None) -> TaskDistribution:
        """The distribution of a dict of its fields (None: the defaults). ``version`` is the
        environment's: versions 0 and 1 default to :data:`LEGACY` (the Hohmann window and the
        a_max range they were published with)."""
        if isinstance(d, TaskDistribution):
            return d
        d = dict(d or {})
        if version is not None and version < 2:
            for key, value in LEGACY.items():
                d.setdefault(key, value)
        unknown = set(d) - set(cls.__dataclass_fields__)
        if unknown:
            raise ValueError(f"task.{sorted(unknown)[0]}: unknown key")
        d = {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}
        return cls(**d)

    def sample(self, rng: np.random.Generator) -> Transfer:
        """One transfer problem."""
        if self.kind == "scenario":
            return load_scenario(self.scenario).transfer
        jd_lo, jd_hi = (iso_to_jd(d) for d in self.departure_window)
        jd0 = float(rng.uniform(jd_lo, jd_hi))
        earth = get_body("earth")
        if self.kind == "window":
            target = get_body(self.target)
            amax = float(np.exp(rng.uniform(*np.log(self.max_accel))))
        else:
            a = float(rng.uniform(*self.a_au))
            target = KeplerianBody.from_elements(
                "sampled", a, float(rng.uniform(*self.e)), float(rng.uniform(*self.i_deg)),
                float(rng.uniform(0, 360)), float(rng.uniform(0, 360)), float(rng.uniform(0, 360)), jd0)
            amax = float(np.exp(rng.uniform(*np.log(self.max_accel))))
        if self.tof_days is not None:
            tof = self.tof_days
        else:
            r2 = target.semi_major_axis or 1.5
            lin = target.linear_elements(jd0)
            inc = 0.0 if lin is None else lin[4]
            t_ref = float(tof_reference_days(self.tof_model, r2, inc, amax))
            tof = (self.tof_factor[0] * t_ref, self.tof_factor[1] * t_ref)
        return Transfer(earth, target, jd0, tof, "auto", amax, name=f"earth-{target.name}")
