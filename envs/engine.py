"""What the single and the batched rendezvous environments share: observation sizes, the
action maps (deviations from the papers' cubic guess), the rewards of each version, the action
check and :class:`Engine` (batched sampling, observation, decoding and reward on
:mod:`shaping.shapes.batch`). Neither environment imports the other; both import this."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from shaping import KeplerianBody, ShapeSpec, Transfer, get_body
from shaping.core.constants import DAY, JD_J2000, R_MIN
from shaping.core.frames import cartesian_to_cylindrical
from shaping.ephem.epochs import iso_to_jd
from shaping.models import HELIOCENTRIC as _U
from shaping.shapes.batch import BatchBoundary, BatchShape, departure_states, orbit_parameters, tof_reference
from shaping.shapes.boundary import arrival_parameters
from shaping.solvers.status import LIMIT_TOL, within_limit

from .tasks import TaskDistribution, budget_ratio, tof_reference_days

#: Observation size per environment version (version 2 adds the feasibility feature).
OBS_DIMS = {0: 29, 1: 29, 2: 30}
#: The action moves the shape, not its coefficients: per coordinate, the deviations from the
#: papers' cubic guess at ``n_free`` interior points (Chebyshev-spaced in tau), at most these at
#: action +-1 (AU, rad, AU; what NLP optima of the default distribution need). Bezier control
#: points of high order stray meters-of-AU from their curve, a poor thing for a network to predict;
#: curve values are smooth in the problem features, and the map is linear and invertible.
DEVIATION_SCALE = (0.75, 3.0, 0.5)


def deviation_points(n: int) -> np.ndarray:
    """``n`` interior Chebyshev-spaced scaled times."""
    j = np.arange(1, n + 1)
    return (1.0 - np.cos(np.pi * j / (n + 1))) / 2.0


@dataclass(frozen=True)
class ActionMap:
    """How an action component in [-1, 1] becomes a deviation of the shape at a deviation point:
    ``scale_q * g(a)`` per coordinate q, with ``g(a) = a`` (``sharpness = 0``, version 0) or
    ``g(a) = sinh(k a) / sinh(k)`` (``k = sharpness``): odd, monotone, ``g(+-1) = +-1``, small
    near zero, so random actions stay near the papers' guess while the box still reaches far."""

    scale: tuple[float, float, float]
    sharpness: float = 0.0

    def deviation(self, a: np.ndarray, q: int) -> np.ndarray:
        k = self.sharpness
        g = a if k == 0.0 else np.sinh(k * a) / math.sinh(k)
        return self.scale[q] * g

    def action(self, dev: np.ndarray, q: int) -> np.ndarray:
        """The inverse of :meth:`deviation`."""
        y = np.asarray(dev) / self.scale[q]
        k = self.sharpness
        return y if k == 0.0 else np.arcsinh(y * math.sinh(k)) / k


#: Version 0: linear, ``DEVIATION_SCALE`` at +-1.
ACTION_V0 = ActionMap(DEVIATION_SCALE)
#: Version 1: reaches ``ACTION_V1.scale`` at +-1 (AU, rad, AU: above the largest deviation of
#: the 141 NLP optima of 300 problems of the default distribution, where version 0 holds 81 %;
#: benchmarks/action_coverage.py),
#: sinh-shaped with k = 8 so that uniformly random actions stay physical in 63 % of episodes
#: (version 0: none; docs/rl.md).
ACTION_V1 = ActionMap((1.6, 9.5, 1.2), sharpness=8.0)
ACTION_MAPS = {0: ACTION_V0, 1: ACTION_V1, 2: ACTION_V1}


def deviation_maps(shape) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per coordinate of ``shape``: H at the deviation points (shape values per free
    coefficient) and its inverse; constant per shape model."""
    maps = []
    for fam in shape.families:
        if fam.n_free == 0:
            maps.append((np.zeros((0, 0)), np.zeros((0, 0))))
            continue
        _, H = fam.reduced(deviation_points(fam.n_free), 0)
        maps.append((H, np.linalg.inv(H)))
    return maps


#: Largest revolution offset from eq. (5) the action can choose.
MAX_REV_OFFSET = 1


#: Version 1 reward: the delta-V unit of its logarithm (km/s).
V1_DV_REF_KM_S = 1.0


def reward(ev: dict, dv_scale: float = 1e4, penalty: float = 1.0, invalid_reward: float = 20.0, version: int = 0,
           weights: np.ndarray | None = None) -> tuple[float, bool]:
    """The environment's reward and feasibility of an evaluation (``ShapingProblem.evaluate``,
    one problem; :func:`rewards` for the formulas)."""
    ratio = ev["max_accel_ratio"]
    r, ok = rewards({"delta_v": np.array([ev["delta_v"]]), "physical": np.array([ev["physical"]]),
                     "max_accel_ratio": np.array([np.inf if ratio is None and not ev["physical"] else
                                                  (1.0 if ratio is None else ratio)]),
                     "r": np.atleast_2d(ev["r"]),
                     "nonfinite": np.array([1.0 - np.mean(np.isfinite(ev["accel"]))])},
                    dv_scale, penalty, invalid_reward, version, weights)
    return float(r[0]), bool(ok[0]) and within_limit(ratio)


def rewards(ev: dict, dv_scale: float, penalty: float, invalid_reward: float, version: int = 0,
            weights: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Rewards and feasibility of a batch of evaluations.

    Version 0: ``-min(dV / dv_scale, 10) - penalty * min(max(0, ratio - 1), 10)``, and
    ``-invalid_reward`` for a non-physical shape (r <= 0 or non-finite at a node).
    Version 1: ``-L`` with ``L = ln(1 + dV / 1 km/s) + penalty * ln(1 + max(0, ratio - 1))`` up
    to L = 15, then ``-15 - 5 tanh((L - 15) / 5)`` (strictly decreasing, above -20), for a shape
    with r >= R_MIN (0.1 AU) and a finite thrust at every node, else
    ``-invalid_reward - 10 m / (1 + m)``, ``m = d + f``, with ``d`` the node-quadrature mean of
    ``max(0, R_MIN - r) / R_MIN`` over the flight (how far below R_MIN, for how much of it) and
    ``f`` the fraction of nodes where r or the thrust is not finite: continuous in the action and
    strictly decreasing in the measure, so no plateau.
    """
    ratio = ev["max_accel_ratio"]
    with np.errstate(all="ignore"):
        violation = np.maximum(0.0, ratio - 1.0)
        feasible = ev["physical"] & (violation <= LIMIT_TOL)
        if version == 0:
            r = -np.minimum(ev["delta_v"] / dv_scale, 10.0) - penalty * np.minimum(violation, 10.0)
            return np.where(ev["physical"], r, -invalid_reward), feasible
        radii = np.asarray(ev["r"], dtype=float)
        finite = np.isfinite(radii)
        below = np.where(finite, np.maximum(0.0, R_MIN - radii) / R_MIN, 0.0)
        w = np.full(radii.shape[1], 1.0 / radii.shape[1]) if weights is None else weights
        m = below @ w + np.maximum(1.0 - finite.mean(axis=1), ev.get("nonfinite", 0.0))
        ok = ev["physical"] & np.all(finite & (radii >= R_MIN), axis=1)
        L = np.log1p(ev["delta_v"] / (V1_DV_REF_KM_S * 1e3)) + penalty * np.log1p(violation)
        r = np.where(L <= 15.0, -L, -15.0 - 5.0 * np.tanh((L - 15.0) / 5.0))
        r = np.where(np.isfinite(r), r, -20.0)
        return np.where(ok, r, -invalid_reward - 10.0 * m / (1.0 + m)), feasible & ok


_DEG = math.pi / 180.0


def checked_action(action, space) -> np.ndarray:
    """``action`` as a float array of ``space``'s shape, finite (a ``ValueError`` otherwise)."""
    action = np.asarray(action, dtype=float)
    if action.shape != space.shape:
        raise ValueError(f"action: expected shape {space.shape}, got {action.shape}")
    if not np.all(np.isfinite(action)):
        raise ValueError("action: contains NaN or infinite entries")
    return action


def checked_options(options, allowed: tuple[str, ...]) -> dict:
    """``reset(options=...)`` as a dict with only ``allowed`` keys (``None``: no options); a
    ``TypeError`` / ``ValueError`` naming ``options`` otherwise."""
    if options is None:
        return {}
    if not isinstance(options, dict):
        raise TypeError(f"options: expected a dict or None, got {type(options).__name__}")
    extra = sorted(map(repr, set(options) - set(allowed)))
    if extra:
        raise ValueError(f"options: unknown key {extra[0]} (allowed: {', '.join(allowed) or 'none'})")
    return options


class Engine:
    """The numerics both environments share: one shape model prepared for batches
    (:class:`shaping.shapes.batch.BatchShape`), the action maps and the reward, over problems held as
    arrays (from the task distribution, :meth:`sample`, or from transfers, :meth:`from_transfers`)."""

    def __init__(self, shape: ShapeSpec, n_app: int, task: TaskDistribution,
                 dv_scale_km_s: float, penalty: float, invalid_reward: float, version: int = 0) -> None:
        if dv_scale_km_s <= 0 or penalty < 0 or invalid_reward <= 0:
            raise ValueError("dv_scale_km_s and invalid_reward must be > 0 and penalty >= 0")
        if version not in ACTION_MAPS:
            raise ValueError(f"version: expected one of {sorted(ACTION_MAPS)}, got {version!r}")
        self.shape = shape.build()
        self.kernel = BatchShape(self.shape, int(n_app))
        self._hinv = [hinv for _, hinv in deviation_maps(self.shape)]
        self.version = version
        self.action_map = ACTION_MAPS[version]
        self.dv_scale, self.penalty, self.invalid_reward = dv_scale_km_s * 1e3, penalty, invalid_reward
        self.task_distribution = task
        earth = get_body("earth")
        self._earth = np.asarray(earth.linear_elements(JD_J2000), dtype=float)
        self._earth_a = earth.semi_major_axis
        self._window = tuple(iso_to_jd(d) for d in task.departure_window)
        self._target = get_body(task.target) if task.kind == "window" else None

    def sample(self, rng: np.random.Generator, n: int) -> dict:
        """``n`` problems drawn from the task distribution (kinds "sampled" and "window"), as arrays."""
        td = self.task_distribution
        if td.kind not in ("sampled", "window"):
            raise ValueError(f"task.kind: batched sampling draws 'sampled' or 'window' tasks, got {td.kind!r}")
        jd0 = rng.uniform(*self._window, n)
        amax = np.exp(rng.uniform(*np.log(td.max_accel), n))
        if self._target is None:
            a = rng.uniform(*td.a_au, n)
            els = (a, rng.uniform(*td.e, n), rng.uniform(*td.i_deg, n) * _DEG, rng.uniform(0, 360, n) * _DEG,
                   rng.uniform(0, 360, n) * _DEG, rng.uniform(0, 360, n) * _DEG)
            target = orbit_parameters(*els)
        else:
            a = np.full(n, self._target.semi_major_axis)
            target = np.array([self._target.linear_elements(float(j)) for j in jd0])
        dep = departure_states(self._earth, (jd0 - JD_J2000) * (DAY / _U.TIME))
        if td.tof_days is not None:
            bounds = np.tile(np.asarray(td.tof_days, float) * DAY / _U.TIME, (n, 1))
        else:
            t_ref = tof_reference_days(td.tof_model, a, target[:, 4], amax)
            bounds = np.column_stack([td.tof_factor[0] * t_ref, td.tof_factor[1] * t_ref]) * DAY / _U.TIME
        tref = tof_reference(self._earth_a, a, amax / _U.A, bounds)
        return {"jd0": jd0, "amax": amax, "target": target, "boundary": BatchBoundary(dep, target, bounds, tref)}

    @staticmethod
    def take(b: dict, idx) -> dict:
        """The problems ``idx`` of a batch (an index array or slice)."""
        return {k: (v.take(idx) if k == "boundary" else v[idx]) for k, v in b.items() if not k.startswith("_")}

    def transfer(self, b: dict, i: int):
        """Problem ``i`` of a sampled batch as a :class:`shaping.Transfer` (for the NLP)."""
        q = b["target"][i]
        td = self.task_distribution
        if self._target is not None:
            target = self._target
        else:
            target = KeplerianBody("sampled", float(q[0]), float(q[2]), float(q[4]), float(q[6]), float(q[8]),
                                   float(q[10]), float(b["jd0"][i]))
        lo, hi = (float(v) * _U.TIME / DAY for v in b["boundary"].tof_bounds[i])
        if td.tof_days is not None:
            lo, hi = td.tof_days
        return Transfer(get_body("earth"), target, float(b["jd0"][i]), (lo, hi), "auto", float(b["amax"][i]),
                        name=f"earth-{target.name}")

    @staticmethod
    def from_transfers(transfers) -> dict | None:
        """The problems of :class:`shaping.Transfer` objects as arrays (None when a target is not
        on an orbit, e.g. a fixed point, or a limit is missing: the caller keeps the NLP's path)."""
        deps, targets, bounds, tref, amax, n_rev = [], [], [], [], [], []
        for tr in transfers:
            kind, q = arrival_parameters(tr.arrival, tr.departure_jd)
            if kind != "orbit" or tr.max_accel is None:
                return None
            deps.append([float(v) for v in cartesian_to_cylindrical(*tr.departure.state(tr.departure_jd))])
            targets.append(q)
            bounds.append(tr.tof_bounds)
            tref.append(tr.tof_estimate())
            amax.append(tr.max_accel)
            n_rev.append(tr.n_rev)
        fixed = None if any(k == "auto" for k in n_rev) else n_rev
        return {"jd0": np.array([tr.departure_jd for tr in transfers]), "amax": np.array(amax),
                "target": np.array(targets),
                "boundary": BatchBoundary(np.array(deps), np.array(targets), np.array(bounds), np.array(tref), fixed)}

    def observe(self, b: dict) -> np.ndarray:
        """The observation of :meth:`envs.rendezvous.ShapedTask.observation`, batched."""
        bm = b["boundary"]
        d = bm.departure
        a = bm.arrival(bm.tof_ref)
        q = b["target"]
        lo, hi = bm.tof_bounds[:, 0], bm.tof_bounds[:, 1]
        cols = [d[:, 0], np.cos(d[:, 1]), np.sin(d[:, 1]), 10 * d[:, 2], 10 * d[:, 3], d[:, 4], 10 * d[:, 5],
                a[:, 0], np.cos(a[:, 1]), np.sin(a[:, 1]), 10 * a[:, 2], 10 * a[:, 3], a[:, 4], 10 * a[:, 5],
                (a[:, 1] - d[:, 1]) / (2 * math.pi) / 10, bm.n_rev / 10,
                q[:, 0] / 2.5, q[:, 2], q[:, 4] / 0.25, np.cos(q[:, 6]), np.sin(q[:, 6]), np.cos(q[:, 8]),
                np.sin(q[:, 8]), np.cos(q[:, 10]), np.sin(q[:, 10]), np.log10(b["amax"] / 1e-4),
                lo * _U.TIME / DAY / 1000, hi * _U.TIME / DAY / 1000, bm.tof_ref * _U.TIME / 86400 / 1000]
        if self.version >= 2:
            cols.append(np.log10(budget_ratio(q[:, 0], q[:, 4], b["amax"], hi * _U.TIME / DAY)))
        obs = np.column_stack(cols).astype(np.float32)
        return np.clip(np.nan_to_num(obs), -10, 10)

    def decode(self, actions: np.ndarray, b: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(n_rev, X, T)`` of a batch of actions (as :meth:`envs.rendezvous.ShapedTask.decode`)."""
        bm = b["boundary"]
        a = np.clip(np.asarray(actions, dtype=float), -1.0, 1.0)
        n_rev = np.maximum(0, bm.n_rev + np.rint(a[:, -1] * (MAX_REV_OFFSET + 0.49)).astype(int))
        lo, hi = bm.tof_bounds[:, 0], bm.tof_bounds[:, 1]
        T = lo + (a[:, -2] + 1.0) / 2.0 * (hi - lo)
        X = self.paper_guess(b, n_rev)
        devs = self.kernel.split(a[:, :-2])
        X = X + np.concatenate([self.action_map.deviation(d, q) @ hinv.T
                                for q, (hinv, d) in enumerate(zip(self._hinv, devs, strict=True))], axis=1)
        return n_rev, X, T

    def paper_guess(self, b: dict, n_rev: np.ndarray) -> np.ndarray:
        """The papers' cubic guess at T_APP for ``n_rev`` revolutions (memoised per batch and
        revolution choice: a one-problem batch is stepped many times)."""
        memo = b.setdefault("_guess", {})
        key = n_rev.tobytes()
        if key not in memo:
            if len(memo) > 8:
                memo.clear()
            bm = b["boundary"]
            memo[key] = self.kernel.paper_guess(bm.conditions(bm.tof_ref, n_rev))
        return memo[key]

    def evaluate(self, actions: np.ndarray, b: dict) -> dict:
        """Delta-V (m/s), peak |a| / a_max, physical and feasible flags of a batch of actions."""
        n_rev, X, T = self.decode(actions, b)
        ev = self.kernel.evaluate(b["boundary"].conditions(T, n_rev), X, T)
        with np.errstate(all="ignore"):
            peak = np.max(ev["accel"], axis=1) * _U.A
        phys = ev["physical"]
        ratio = np.where(phys, peak / b["amax"], np.inf)
        return {"delta_v": np.where(phys, ev["delta_v"] * _U.V, np.inf), "max_accel_ratio": ratio, "physical": phys,
                "tof_days": T * _U.TIME / DAY, "n_rev": n_rev, "X": X, "r": ev["r"],
                "nonfinite": 1.0 - np.mean(np.isfinite(ev["accel"]), axis=1)}

    def rewards(self, ev: dict) -> tuple[np.ndarray, np.ndarray]:
        """Rewards and feasibility (:func:`envs.rendezvous.rewards`)."""
        return rewards(ev, self.dv_scale, self.penalty, self.invalid_reward, self.version, self.kernel.weights)


