"""One table of outcomes for shaping and refinement; atomic JSON writes."""

from __future__ import annotations

import json
import math

import pytest

from shaping.core.io import atomic_path, clean_json, write_json
from shaping.solvers import refine, result
from shaping.solvers.status import TEXT, Status, from_ipopt, ipopt_options, within_limit


def test_one_status_table_for_shaping_and_refinement():
    assert result.STATUS is TEXT and refine.STATUS is TEXT
    assert set(TEXT) == set(Status)
    assert len(set(TEXT.values())) == len(TEXT)  # one meaning per code
    assert Status.UNDER_RESOLVED == 6 and Status.INVALID_SHAPE == 5


def test_ipopt_statuses_and_the_limit_predicate():
    assert from_ipopt("Solve_Succeeded") is Status.CONVERGED
    assert from_ipopt("Maximum_Iterations_Exceeded") is Status.ITERATION_LIMIT
    assert from_ipopt("Restoration_Failed") is Status.SOLVER_FAILED
    assert within_limit(None) and within_limit(1.0 + 5e-7) and not within_limit(1.0 + 2e-6)
    opts = ipopt_options(1e-9, 10, {"mu_init": 0.1})
    assert opts["ipopt.max_iter"] == 10 and opts["ipopt.mu_init"] == 0.1


def test_json_is_cleaned_and_written_whole(tmp_path):
    p = write_json(tmp_path / "a" / "r.json", {"x": math.inf, "y": [1.0, math.nan], "z": (2, 3)})
    assert json.loads(p.read_text()) == {"x": None, "y": [1.0, None], "z": [2, 3]}
    assert clean_json({"k": -math.inf}) == {"k": None}
    target = tmp_path / "b.json"
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("crash mid-write")
    assert not target.exists() and list(tmp_path.glob(".b.*")) == []
