"""A stored sweep read back: the rows as a DataFrame, the best points, the summary, the refinement
of the best points and the plots.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np

from ..core.io import atomic_path, write_text
from ..ephem.epochs import jd_to_iso
from .files import SweepConfig
from .grid import finite, row_schema
from .store import MANIFEST, PART, SweepStoreError, require_extra


# ---------------------------------------------------------------------------- reading back
def load(out: str | Path):
    """The stored points of a sweep folder as a pandas DataFrame, one row per point, ordered by
    ``point_id`` (raises :class:`SweepStoreError` on a damaged part)."""
    require_extra()
    import pandas as pd
    import pyarrow.parquet as pq

    out = Path(out)
    if not (out / MANIFEST).is_file():
        raise SweepStoreError(f"{out}: not a sweep folder (no {MANIFEST})")
    parts = sorted(p for p in out.glob("part-*.parquet") if PART.match(p.name))
    if not parts:
        return pd.DataFrame({f.name: pd.Series(dtype=object) for f in row_schema()})
    tables = []
    for p in parts:
        try:
            tables.append(pq.read_table(p, schema=row_schema()))
        except Exception as exc:
            raise SweepStoreError(f"{p}: not a readable Parquet file ({exc})") from exc
    import pyarrow as pa

    df = pa.concat_tables(tables).to_pandas()
    return df.sort_values("point_id", kind="stable").reset_index(drop=True)


def best(df, per: str = "target", top: int = 1):
    """The ``top`` feasible points of lowest delta-V per value of ``per``."""
    ok = df[df["success"]].sort_values(["delta_v_km_s", "point_id"])
    return ok.groupby(per, sort=False).head(top).sort_values([per, "delta_v_km_s"]).reset_index(drop=True)


def summary(out: str | Path, top: int = 3) -> str:
    """A text table of the best points per target of a stored sweep."""
    df = load(out)
    meta = json.loads((Path(out) / MANIFEST).read_text())
    lines = [f"{meta.get('name')}: {len(df)} of {meta.get('points')} points stored, "
             f"{int(df['success'].sum()) if len(df) else 0} feasible"]
    b = best(df, top=top) if len(df) else df
    head = f"{'target':28s} {'dV [km/s]':>9s}  {'departure':10s} {'TOF [d]':>8s} {'N_rev':>5s} {'method':8s} start"
    lines += [head]
    for _, r in b.iterrows():
        lines.append(f"{r['target'][:28]:28s} {r['delta_v_km_s']:9.4f}  {r['departure_date']:10s} "
                     f"{r['tof_days']:8.1f} {int(r['n_rev']):5d} {r['method']:8s} {r['start']}")
    if len(df):
        failed = df[~df["success"]]
        if len(failed):
            lines.append(f"infeasible or failed: {len(failed)} (status counts "
                         + ", ".join(f"{k}: {v}" for k, v in failed["status"].value_counts().sort_index().items())
                         + ")")
    return "\n".join(lines)


def refine_best(out: str | Path, cfg: SweepConfig, k: int = 1, progress: bool = True) -> Path:
    """Refine the ``k`` best feasible points per target of a stored sweep by the GPM pipeline
    (:func:`shaping.strategies.pipeline.refine`, from the point's shape method and revolution class) and
    write ``refined.json`` (one entry per point: the shape's and the refined delta-V, final
    mass, route, arrival error, message)."""
    from ..strategies.pipeline import refine

    out = Path(out)
    picks = best(load(out), top=k)
    rows = []
    for r in picks.itertuples():
        target = next(b for b in cfg.targets if b.name == r.target)
        sc = cfg.scenario.with_transfer(arrival=target, departure_jd=float(r.departure_jd),
                                        tof_days=(float(r.tof_min_days), float(r.tof_max_days)), n_rev=int(r.n_rev),
                                        max_accel=None if math.isnan(r.max_accel_m_s2) else float(r.max_accel_m_s2))
        res = refine(sc, r.method)
        v = res.get("verification")
        rows.append({"point_id": int(r.point_id), "target": r.target, "departure_date": r.departure_date,
                     "tof_days": float(r.tof_days), "n_rev": int(r.n_rev), "shape_delta_v_km_s": float(r.delta_v_km_s),
                     "problem": res.problem.options.problem, "success": bool(res.success),
                     "delta_v_km_s": finite(res.delta_v / 1e3), "final_mass_kg": finite(res.final_mass),
                     "route": res.get("route"), "message": str(res.message),
                     "arrival_error_km": None if v is None else finite(v.position_error_km)})
        if progress:
            print(f"refined {r.target} {r.departure_date} {r.tof_days:.0f} d: "
                  f"{rows[-1]['delta_v_km_s'] or float('nan'):.4f} km/s ({res.message})", file=sys.stderr)
    path = out / "refined.json"
    write_text(path, json.dumps(rows, indent=1))
    return path


# ---------------------------------------------------------------------------- plots
# Long by design: one figure builder: the contour, the porkchop and the targets' panel share the
# loaded rows and colour scales.
def plot(out: str | Path) -> list[Path]:
    """Write the sweep's pictures into ``out``: the delta-V contour over departure date x TOF
    (best class per point, infeasible points marked; Taheri 2014 Figs. 4.1 / 4.6), the best
    class per point (a porkchop coloured by revolution count with delta-V contour lines), and
    for several targets a bar chart of the best transfer per target."""
    df = load(out)
    out = Path(out)
    files: list[Path] = []
    if not len(df):
        return files
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.dates as mdates
    import matplotlib.pyplot as plt

    first = df["target"].iloc[0]
    sub = df[(df["target"] == first) & (df["method"] == df["method"].iloc[0])]
    sub = sub[sub["max_accel_m_s2"].isna() if sub["max_accel_m_s2"].isna().all()
              else sub["max_accel_m_s2"] == sub["max_accel_m_s2"].iloc[0]]
    dates = np.sort(sub["departure_jd"].unique())
    tofs = np.sort(sub["tof_min_days"].unique())
    if len(dates) > 1 and len(tofs) > 1:
        dv = np.full((len(tofs), len(dates)), np.nan)
        cls = np.full_like(dv, np.nan)
        tried = np.zeros(dv.shape, bool)
        di = {v: i for i, v in enumerate(dates)}
        ti = {v: i for i, v in enumerate(tofs)}
        for r in sub.itertuples():
            i, j = ti[r.tof_min_days], di[r.departure_jd]
            tried[i, j] = True
            if r.success and (np.isnan(dv[i, j]) or r.delta_v_km_s < dv[i, j]):
                dv[i, j], cls[i, j] = r.delta_v_km_s, r.n_rev
        x = [mdates.date2num(np.datetime64(jd_to_iso(float(d))[:19])) for d in dates]
        X, Y = np.meshgrid(x, tofs)
        bad = tried & np.isnan(dv)
        lim = sub["max_accel_m_s2"]
        title = f"{first}: {sub['method'].iloc[0]}, " + (
            "unconstrained" if lim.isna().all() else f"a_max {lim.iloc[0]:.3g} m/s^2")
        for name, kind in (("contour.png", "dv"), ("porkchop.png", "class")):
            fig, ax = plt.subplots(figsize=(10, 5.5))
            if kind == "dv":
                finite = dv[np.isfinite(dv)]
                if finite.size >= 3:
                    cs = ax.contourf(X, Y, np.ma.masked_invalid(dv), levels=_levels(finite, 95, 21), extend="max",
                                     cmap="viridis")
                    fig.colorbar(cs, ax=ax, label="delta-V [km/s] (best revolution class)")
                elif finite.size:  # too few feasible points for a contour: mark them
                    sc = ax.scatter(X[np.isfinite(dv)], Y[np.isfinite(dv)], c=finite, cmap="viridis")
                    fig.colorbar(sc, ax=ax, label="delta-V [km/s] (best revolution class)")
                ax.set_title(f"delta-V contour, {title}")
            else:
                classes = np.unique(cls[np.isfinite(cls)]).astype(int)
                if classes.size:
                    cmap = plt.get_cmap("tab10", max(classes.size, 1))
                    idx = np.full_like(cls, np.nan)
                    for n, c in enumerate(classes):
                        idx[cls == c] = n
                    pm = ax.pcolormesh(X, Y, np.ma.masked_invalid(idx), cmap=cmap, vmin=-0.5,
                                       vmax=classes.size - 0.5, shading="nearest")
                    cb = fig.colorbar(pm, ax=ax, ticks=range(classes.size), label="best N_rev")
                    cb.ax.set_yticklabels([str(c) for c in classes])
                    finite = dv[np.isfinite(dv)]
                    if finite.size > 3 and np.ptp(finite) > 0:
                        cl = ax.contour(X, Y, np.ma.masked_invalid(dv), levels=_levels(finite, 90, 8), colors="k",
                                        linewidths=0.6)
                        ax.clabel(cl, fmt="%.1f", fontsize=7)
                ax.set_title(f"porkchop: best revolution class and delta-V [km/s], {title}")
            if bad.any():
                ax.plot(X[bad], Y[bad], "x", color="red", ms=3, mew=0.7, label="infeasible / failed")
                ax.legend(loc="upper right", fontsize=8)
            loc = mdates.AutoDateLocator()
            ax.xaxis.set_major_locator(loc)
            ax.xaxis.set_major_formatter(mdates.ConciseDateFormatter(loc))
            ax.set_xlabel("departure date")
            ax.set_ylabel("time of flight [days]")
            fig.tight_layout()
            files.append(_save(fig, out / name))
            plt.close(fig)
    if df["target"].nunique() > 1:
        b = best(df).sort_values("delta_v_km_s").head(40)
        if len(b):
            fig, ax = plt.subplots(figsize=(9, max(3.0, 0.28 * len(b) + 1)))
            ax.barh(range(len(b)), b["delta_v_km_s"], color="tab:blue")
            ax.set_yticks(range(len(b)), [f"{t} ({d}, {tof:.0f} d)" for t, d, tof in
                                          zip(b["target"], b["departure_date"], b["tof_days"], strict=True)],
                          fontsize=7)
            ax.invert_yaxis()
            ax.set_xlabel("best delta-V [km/s]")
            ax.set_title(f"best transfer per target ({len(b)} of {df['target'].nunique()} targets shown)")
            fig.tight_layout()
            files.append(_save(fig, out / "targets.png"))
            plt.close(fig)
    return files


def _levels(values: np.ndarray, upper_percentile: float, n: int) -> np.ndarray:
    """Increasing contour levels from the smallest value to a percentile (a small span when the
    values are all equal)."""
    lo, hi = float(np.min(values)), float(np.percentile(values, upper_percentile))
    if not hi > lo:
        hi = lo + max(1e-3, 1e-3 * abs(lo))
    return np.linspace(lo, hi, n)


def _save(fig, path: Path) -> Path:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    return path
