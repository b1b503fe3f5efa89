"""The revolution search with its class screen by the batched solver, beside IPOPT's screen.

:func:`shaping.strategies.revolutions.search` on every built-in scenario the batch poses, with
``n_rev = "auto"`` (the scenario's time-of-flight range, its limit), plus the shared literature
problem that searches its class (``../shared/benchmarks/earth-encke.toml``, when present) and
one transfer nobody tuned for (Earth-Mars departing 2031-03-01, T free in 500-1300 d, 2e-4
m/s^2): ``screen="batch"`` (every class at once in one batch, IPOPT's full solve of the best)
and ``screen="ipopt"`` (one class at a time), in one process, graphs and kernels built by a
first run of each that is not timed, then ``--repeats`` alternating runs; the tables give the
medians and each way's class, delta-V and the classes it screened.

    python benchmarks/batch_search.py [--repeats 3] [--shared PATH] [--no-write]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _report import markdown_table, update_section  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "benchmarks" / "earth-encke.toml"


def cases(shared: Path):
    from shaping import load_scenario
    from shaping.config import builtin_scenarios
    from shaping.ephem.epochs import iso_to_jd
    from shaping.solvers.batch_nlp import supported

    out = []
    for name in builtin_scenarios():
        sc = load_scenario(name).with_transfer(n_rev="auto")
        p = sc.problem()
        if supported(p) is None and p.transfer.max_accel is not None:
            out.append((name, sc.transfer, p))
    if shared.exists():
        sc = load_scenario(shared)
        out.append((f"shared: {shared.stem}", sc.transfer, sc.problem()))
    sc = load_scenario("earth-mars").with_transfer(n_rev="auto", departure_jd=iso_to_jd("2031-03-01 TDB"),
                                                     tof_days=(500.0, 1300.0), max_accel=2e-4)
    out.append(("new: Earth-Mars 2031-03-01, 500-1300 d, 2e-4", sc.transfer, sc.problem()))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--shared", type=Path, default=SHARED, help="the shared literature problem's file")
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args()
    from shaping.strategies.revolutions import search

    rows, ratios = [], []
    for name, tr, p in cases(args.shared):
        tr = replace(tr, n_rev="auto")
        got = {}
        times = {"batch": [], "ipopt": []}
        for way in times:  # builds the graphs and kernels
            got[way] = search(tr, p.shape, p.options, screen=way)
        for _ in range(args.repeats):
            for way in times:
                t0 = time.perf_counter()
                got[way] = search(tr, p.shape, p.options, screen=way)
                times[way].append(time.perf_counter() - t0)
        med = {w: float(np.median(t)) for w, t in times.items()}
        ratios.append(med["ipopt"] / med["batch"])

        def cell(r):
            return f"{r.delta_v:.3f} (class {r.n_rev_class})" if r.success else f"failed ({r.status})"

        b, i = got["batch"], got["ipopt"]
        diff = (b.delta_v - i.delta_v) / i.delta_v if b.success and i.success else math.nan
        rows.append([name, f"{med['batch']:.2f}", f"{med['ipopt']:.2f}", f"{ratios[-1]:.1f}x", cell(b), cell(i),
                     "" if math.isnan(diff) else f"{100 * diff:+.4f} %",
                     f"{len(b.n_rev_candidates)} / {len(i.n_rev_candidates)}"])
        print(" | ".join(rows[-1]), file=sys.stderr)
    body = "\n".join([
        "## The revolution search: the class screen by the batch beside IPOPT's", "",
        f"`python benchmarks/batch_search.py`: `shaping.strategies.revolutions.search` with `n_rev = \"auto\"`, "
        f"`screen=\"batch\"` (the default: every class in one batch, IPOPT's full solve of the best screened "
        f"classes, the better of the two kept) and `screen=\"ipopt\"` (one class at a time, the walk from eq. (5)'s "
        f"class), one process and one core, graphs built, medians of {args.repeats} alternating runs. "
        f"Median speed-up {float(np.median(ratios)):.1f}x.", "",
        markdown_table(["transfer", "batch [s]", "IPOPT [s]", "speed-up", "batch: delta-V [m/s]",
                        "IPOPT: delta-V [m/s]", "difference", "classes screened"], rows),
    ])
    print(body)
    if not args.no_write:
        update_section("batch-search", body)


if __name__ == "__main__":
    main()
