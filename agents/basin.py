"""A prior that chooses the basin: which start of the multistart oracle to solve first.

The oracle (:data:`shaping.strategies.multistart.ORACLE_STARTS`: the papers' start, then N_rev offsets -1,
0, +1 from eq. (5) x five TOF bins, each solved with T free through the iteration screen) finds
the best optimum a start can reach, at 16 solves per problem. The prior reads the problem's
observation (the v2 environments' 30 features, the feasibility feature among them) and predicts,
per start, the probability that it converges within the limit (``success``) and that it reaches
the oracle's best delta-V to 1 % (``good``), and the probability that any start does
(``solvable``). The solver then runs the starts in the order of the prior's score and stops at
the first feasible one (``top_k`` starts at most). The coefficients of a start are the papers'
cubic guess at the chosen class and time of flight: a regressed coefficient vector does not pay
once the class and the time are right (docs/rl.md, "A prior that chooses the basin").

Labels come from the oracle run by the sweep runner on training problems
(:func:`shaping.sweep.solve_transfers` with ``starts``: parallel on Dask, resumable), the
network is a small torch MLP (two hidden layers), trained full-batch with Adam, seeded.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from shaping import ShapeSpec, SolverOptions, Transfer
from shaping.strategies.multistart import ORACLE_STARTS

#: Solver settings of the prior, the oracle and every arm of the evaluation (the v2 environments'
#: shape model; MX graphs, as the sweeps).
SHAPE, N_APP, MAX_ITER = ShapeSpec("bezier", (12, 12, 8), 90), 300, 500
#: A start is "good" when it reaches the oracle's best delta-V to this fraction.
GOOD_TOL = 0.01
#: Seeds: training problems from 0, held-out problems from agents.train.HELD_OUT_SEED0.
TRAIN_SEED0 = 0
SHIPPED = "basin_bezier.pt"


def solver_options() -> SolverOptions:
    return SolverOptions(n_app=N_APP, max_iter=MAX_ITER, graph="mx")


def shipped_basin_path() -> Path:
    return Path(str(resources.files("agents") / "data" / SHIPPED))


def sample_transfers(n: int, seed0: int, task=None) -> list[Transfer]:
    """``n`` problems of the v2 task distribution (or ``task``), problem k from seed ``seed0 + k``."""
    from envs import TaskDistribution

    dist = TaskDistribution.from_dict(task, 2)
    return [dist.sample(np.random.default_rng(seed0 + k)) for k in range(n)]


def observations(transfers) -> np.ndarray:
    """The v2 observation of each transfer (the batched engine's, equal to the single env's)."""
    from envs import TaskDistribution
    from envs.engine import Engine

    eng = Engine(SHAPE, N_APP, TaskDistribution(), 10.0, 1.0, 20.0, version=2)
    b = eng.from_transfers(transfers)
    if b is None:
        raise ValueError("transfers: the prior reads problems with an orbiting target and a thrust limit")
    return eng.observe(b)


#: Transfers per task of the oracle's rows: the batched solver takes every start of a task at once
#: (a larger task shares the few slowest starts' last iterations, whose fixed work each costs about
#: a whole iteration's, among more starts).
ORACLE_TASK = 64


def oracle_rows(transfers, out: str | Path | None = None, workers: int = 0, progress: bool = True,
                resume: bool = False, solver: str = "batch"):
    """Every start of :data:`ORACLE_STARTS` on every transfer, by the sweep runner (rows in
    ``out``, resumable): a DataFrame with ``transfer`` and ``start_index`` columns. ``solver``
    ``"batch"``: the starts of a task at once by the batched solver, IPOPT for those it leaves
    (:func:`shaping.sweep.runner.starts_by_batch`); ``"solve"``: each start by IPOPT."""
    from shaping.sweep import solve_transfers

    df = solve_transfers(transfers, SHAPE, solver_options(), out=out, workers=workers, progress=progress,
                         resume=resume, starts=ORACLE_STARTS, points_per_task=len(ORACLE_STARTS) * ORACLE_TASK,
                         solver=solver)
    n = len(ORACLE_STARTS)
    return df.assign(transfer=df["point_id"] // n, start_index=df["point_id"] % n)


#: Training labels are kept in chunks of this many problems (``seeds-<first>-<stop>`` folders),
#: so a larger training set solves only the problems it adds.
LABEL_CHUNK = 500


def training_labels(n: int, labels: str | Path | None = None, workers: int = 0, progress: bool = True):
    """The oracle's rows on training problems 0..n-1 (seeds ``TRAIN_SEED0 + k``): ``labels``
    keeps them in resumable chunks of :data:`LABEL_CHUNK` problems (the last one may be
    shorter and is its own folder), so growing ``n`` reuses every complete chunk. Returns
    ``(transfers, rows)`` with ``transfer`` numbered from 0 across chunks."""
    import pandas as pd

    transfers, frames = [], []
    for first in range(0, n, LABEL_CHUNK):
        stop = min(n, first + LABEL_CHUNK)
        chunk = sample_transfers(stop - first, TRAIN_SEED0 + first)
        out = None if labels is None else Path(labels) / f"seeds-{first:07d}-{stop:07d}"
        df = oracle_rows(chunk, out, workers=workers, progress=progress, resume=out is not None)
        frames.append(df.assign(transfer=df["transfer"] + first))
        transfers += chunk
    return transfers, pd.concat(frames, ignore_index=True)


def label_arrays(df, n_transfers: int) -> dict:
    """Per transfer x start arrays of an oracle's rows: success, delta-V (inf when failed),
    iterations, wall time, and the derived labels (good, solvable, best start)."""
    k = len(ORACLE_STARTS)
    shape = (n_transfers, k)
    ok = np.zeros(shape, bool)
    dv = np.full(shape, np.inf)
    it = np.zeros(shape)
    wall = np.zeros(shape)
    t, s = df["transfer"].to_numpy(), df["start_index"].to_numpy()
    ok[t, s] = df["success"].to_numpy(bool)
    dv[t, s] = np.where(ok[t, s], df["delta_v_km_s"].fillna(np.inf).to_numpy(float), np.inf)
    it[t, s] = df["iterations"].to_numpy(float)
    wall[t, s] = df["wall_time_s"].to_numpy(float)
    best = dv.min(axis=1)
    good = ok & (dv <= best[:, None] * (1.0 + GOOD_TOL))
    return {"success": ok, "delta_v": dv, "iterations": it, "wall": wall, "good": good,
            "solvable": ok.any(axis=1), "best_dv": best}


@dataclass
class BasinPrior:
    """The trained network and its input standardisation."""

    net: object
    mean: np.ndarray
    std: np.ndarray
    meta: dict

    def predict(self, obs: np.ndarray) -> dict:
        """Per problem: ``success`` and ``good`` probabilities per start, ``solvable``, and
        ``score`` (the ranking: ``P(success) (1 + P(good)) / 2``; docs/rl.md has the validation
        that chose it)."""
        import torch

        x = torch.as_tensor((np.atleast_2d(obs) - self.mean) / self.std, dtype=torch.float32)
        with torch.no_grad():
            out = torch.sigmoid(self.net(x)).numpy().astype(float)
        k = len(ORACLE_STARTS)
        p_ok, p_good, p_solv = out[:, :k], out[:, k:2 * k], out[:, 2 * k]
        return {"success": p_ok, "good": p_good, "solvable": p_solv, "score": p_ok * (0.5 + 0.5 * p_good)}

    #: Starts of one revolution class before the ranking moves to the next class: failures
    #: within a class are correlated, so the top-3 spreads over classes (chosen on validation
    #: splits of the training problems: top-3 solves 99.0 % of the solvable ones against 98.0 %
    #: by score alone; docs/rl.md).
    PER_CLASS = 2

    def ranking(self, obs: np.ndarray, prediction: dict | None = None) -> np.ndarray:
        """Start indices per problem, best first: by score, at most :attr:`PER_CLASS` starts of
        one N_rev offset before every other class has had its best, then the rest by score.
        ``prediction``: :meth:`predict`'s output for ``obs`` when the caller has it."""
        prediction = self.predict(obs) if prediction is None else prediction
        order = np.argsort(-prediction["score"], axis=1, kind="stable")
        offsets = np.array([s.offset for s in ORACLE_STARTS])
        out = np.empty_like(order)
        for i, row in enumerate(order):
            count: dict[int, int] = {}
            first = []
            for j in row:
                if count.get(offsets[j], 0) < self.PER_CLASS:
                    first.append(j)
                    count[offsets[j]] = count.get(offsets[j], 0) + 1
            out[i] = first + [j for j in row if j not in first]
        return out

    def save(self, path: str | Path) -> Path:
        import torch

        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + ".tmp")
        torch.save({"state": self.net.state_dict(), "mean": self.mean.tolist(), "std": self.std.tolist(),
                    "meta": json.dumps(self.meta)}, tmp)
        tmp.replace(path)
        return path

    @classmethod
    def load(cls, path: str | Path | None = None) -> BasinPrior:
        import torch

        path = Path(path) if path is not None else shipped_basin_path()
        if not path.is_file():
            raise ValueError(f"model: no such file {str(path)!r}")
        try:
            d = torch.load(path, map_location="cpu", weights_only=True)
            meta = json.loads(d["meta"])
            net = _network(len(d["mean"]), meta["hidden"])
            net.load_state_dict(d["state"])
        except Exception as exc:
            raise ValueError(f"model: {path} is not a basin prior saved by shaping-rl train-basin ({exc})") from exc
        net.eval()
        return cls(net, np.asarray(d["mean"]), np.asarray(d["std"]), meta)


def _network(n_in: int, hidden: int):
    import torch

    k = len(ORACLE_STARTS)
    return torch.nn.Sequential(torch.nn.Linear(n_in, hidden), torch.nn.Tanh(), torch.nn.Linear(hidden, hidden),
                               torch.nn.Tanh(), torch.nn.Linear(hidden, 2 * k + 1))


def fit(obs: np.ndarray, labels: dict, hidden: int = 32, steps: int = 2000, lr: float = 3e-3,
        weight_decay: float = 1e-3, seed: int = 0, meta: dict | None = None) -> BasinPrior:
    """Train the prior on observations and :func:`label_arrays` labels (full batch, Adam)."""
    import torch

    torch.manual_seed(seed)
    mean, std = obs.mean(axis=0), obs.std(axis=0) + 1e-6
    x = torch.as_tensor((obs - mean) / std, dtype=torch.float32)
    y = torch.as_tensor(np.column_stack([labels["success"], labels["good"], labels["solvable"]]), dtype=torch.float32)
    net = _network(obs.shape[1], hidden)
    opt = torch.optim.Adam(net.parameters(), lr=lr, weight_decay=weight_decay)
    loss_fn = torch.nn.BCEWithLogitsLoss()
    for _ in range(steps):
        opt.zero_grad()
        loss = loss_fn(net(x), y)
        loss.backward()
        opt.step()
    net.eval()
    info = {"hidden": hidden, "steps": steps, "lr": lr, "weight_decay": weight_decay, "seed": seed,
            "n_train": int(obs.shape[0]), "final_loss": float(loss.detach()),
            "starts": [s.label for s in ORACLE_STARTS],
            "method": SHAPE.method, "orders": list(SHAPE.orders), "nodes": SHAPE.nodes, "n_app": N_APP,
            "max_iter": MAX_ITER}
    return BasinPrior(net, mean, std, {**info, **(meta or {})})


# ---------------------------------------------------------------------------- the arms
ARMS = ("papers", "papers_fallback", "search", "prior_top1", "prior_top3", "prior_top5", "oracle")


def _picked(order: np.ndarray, lab: dict, i: int, k: int):
    """Run the starts ``order[:k]`` of problem ``i`` until one is feasible: (success, delta-V,
    solves, iterations, wall)."""
    solves = iters = wall = 0.0
    for j in order[:k]:
        solves += 1
        iters += lab["iterations"][i, j]
        wall += lab["wall"][i, j]
        if lab["success"][i, j]:
            return True, lab["delta_v"][i, j], solves, iters, wall
    return False, math.inf, solves, iters, wall


def _unique_cost(df_i) -> tuple[int, float, float]:
    """Solves, iterations and wall time of an oracle's rows of one problem, each distinct solve
    once (a class clipped at 0 repeats rows)."""
    u = df_i.drop_duplicates(subset=["n_rev", "iterations", "wall_time_s", "delta_v_km_s"])
    return len(u), float(u["iterations"].sum()), float(u["wall_time_s"].sum())


def arms_summary(n: int, lab: dict, rows: dict, oracle_df, prior_order: np.ndarray, prior_time: float) -> dict:
    """The JSON of the evaluation: per arm, success over all problems and over the
    oracle-solvable ones, mean solves, total iterations and mean wall time per problem (failed
    starts included), median delta-V gap to the oracle's best (problems both solve)."""
    solvable = lab["solvable"]
    best = lab["best_dv"]
    per_arm: dict[str, list] = {a: [] for a in ARMS}
    groups = dict(tuple(oracle_df.groupby("transfer")))
    for i in range(n):
        for name, key in (("papers_fallback", "fallback"), ("search", "search")):
            r = rows[key][i]
            per_arm[name].append((bool(r["success"]), r["delta_v_km_s"] if r["success"] else math.inf,
                                  r["solves"], r["iterations"], r["wall_time_s"]))
        per_arm["papers"].append(_picked(np.array([0]), lab, i, 1))
        per_arm["prior_top1"].append(_picked(prior_order[i], lab, i, 1))
        per_arm["prior_top3"].append(_picked(prior_order[i], lab, i, 3))
        per_arm["prior_top5"].append(_picked(prior_order[i], lab, i, 5))
        s, it, w = _unique_cost(groups[i])
        per_arm["oracle"].append((bool(solvable[i]), best[i], s, it, w))
    out = {}
    for name in ARMS:
        v = per_arm[name]
        ok = np.array([x[0] for x in v])
        dv = np.array([x[1] for x in v], float)
        both = ok & solvable
        extra = prior_time / n if name.startswith("prior") else 0.0
        out[name] = {
            "success_rate": float(ok.mean()),
            "success_rate_oracle_solvable": float(ok[solvable].mean()) if solvable.any() else None,
            "mean_solves": float(np.mean([x[2] for x in v])),
            "total_iterations": int(sum(x[3] for x in v)),
            "wall_time_s": float(np.mean([x[4] for x in v]) + extra),
            "median_dv_gap_km_s": float(np.median(dv[both] - best[both])) if both.any() else None,
        }
    return out


def evaluate_arms(prior: BasinPrior, n: int, seed0: int, workers: int = 0, progress: bool = True,
                  cache: str | Path | None = None) -> dict:
    """Every arm on the same ``n`` held-out problems (seeds from ``seed0``) with the same solver
    settings (:func:`solver_options`): the oracle's rows (which also give the papers' start and
    the prior's picks), the papers' start with fallback starts, the revolution search. ``cache``
    keeps the runs (resumable folders)."""
    from shaping.sweep import solve_transfers

    transfers = sample_transfers(n, seed0)
    sub = (lambda name: None) if cache is None else (lambda name: Path(cache) / name)  # noqa: E731
    odf = oracle_rows(transfers, sub("oracle"), workers, progress, resume=cache is not None)
    lab = label_arrays(odf, n)
    rows = {}
    for key, solver in (("fallback", "solve"), ("search", "search")):
        df = solve_transfers(transfers, SHAPE, solver_options(), out=sub(key), workers=workers,
                             progress=progress, resume=cache is not None, solver=solver, points_per_task=4)
        rows[key] = [{"success": bool(r.success), "delta_v_km_s": float(r.delta_v_km_s) if r.success else None,
                      "iterations": int(r.iterations), "wall_time_s": float(r.wall_time_s),
                      "solves": int(r.solves)} for r in df.itertuples()]
    t0 = time.perf_counter()
    obs = observations(transfers)
    prediction = prior.predict(obs)
    order = prior.ranking(obs, prediction)
    prior_time = time.perf_counter() - t0
    arms = arms_summary(n, lab, rows, odf, order, prior_time)
    p = prediction["solvable"]
    return {"n": n, "seed0": seed0, "solvable_rate": float(lab["solvable"].mean()),
            "solvable_auc": _auc(p, lab["solvable"]), "arms": arms,
            "settings": {"method": SHAPE.method, "orders": list(SHAPE.orders), "nodes": SHAPE.nodes, "n_app": N_APP,
                         "max_iter": MAX_ITER, "graph": "mx", "screen": [60, 2.0],
                         "starts": [s.label for s in ORACLE_STARTS]}}


def _auc(p: np.ndarray, y: np.ndarray) -> float | None:
    """Area under the ROC curve of scores ``p`` for labels ``y`` (Mann-Whitney)."""
    y = np.asarray(y, bool)
    if y.all() or not y.any():
        return None
    from scipy.stats import rankdata

    r = rankdata(p)
    n1, n0 = int(y.sum()), int((~y).sum())
    return float((r[y].sum() - n1 * (n1 + 1) / 2) / (n1 * n0))
