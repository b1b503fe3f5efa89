"""GPM phases: Earth-Mars min-dV (Fan et al. 2020, Table 1 GPM row: 5.674 km/s) on one phase of
12 equal segments against burn / coast / burn phases with their own duration variables (5, 3
and 5 segments, 8 LG points each), both from the Bezier shape. Writes the `gpm-phases` section
of docs/benchmarks.md.

    python benchmarks/gpm_phases.py
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

sys.path.insert(0, str(Path(__file__).resolve().parent))

from _report import markdown_table, update_section  # noqa: E402

from shaping import load_scenario  # noqa: E402
from shaping.solvers.refine import GPMProblem, Phase, RefineOptions  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--no-write", action="store_true")
    args = ap.parse_args(argv)
    sc = load_scenario("earth-mars")
    shaped = sc.problem("bezier").solve()
    opts = RefineOptions(nodes=8, segments=12)
    meshes = [("one phase, 12 equal segments", None),
              ("burn 0.35 (5) / coast 0.3 (3) / burn 0.35 (5)", [Phase(0.35, 5), Phase(0.3, 3, coast=True),
                                                               Phase(0.35, 5)])]
    rows = []
    for label, phases in meshes:
        gpm = GPMProblem(sc.transfer, opts, phases=phases)
        r = gpm.solve(gpm.guess_from_shaping(shaped))
        durations = r.summary().get("phases")
        split = " / ".join(f"{p['duration_days']:.1f}" for p in durations) if durations else f"{r.tof_days:.1f}"
        rows.append([label, "yes" if r.success else "no", f"{r.nit}", f"{r.delta_v / 1e3:.5f}", "5.674",
                     f"{r.tof_days:.2f}", split, f"{r.verification.position_error_km:.3g}" if r.success else "-"])
        print(" | ".join(rows[-1]), flush=True)
    body = "\n".join([
        "## GPM phases (issue 12)",
        "",
        "`python benchmarks/gpm_phases.py`: Earth-Mars min-dV from the Bezier shape, 8 LG points per segment; "
        "a coast phase holds its controls at zero, each phase's duration is a decision variable.",
        "",
        markdown_table(["mesh", "success", "iterations", "dV [km/s]", "Fan et al. GPM [km/s]", "TOF [d]",
                        "phase durations [d]", "arrival error [km]"], rows),
    ])
    if not args.no_write:
        update_section("gpm-phases", body)
    print(body)
    return 0


if __name__ == "__main__":
    sys.exit(main())
