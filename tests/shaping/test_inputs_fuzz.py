"""Property-based tests (hypothesis) of the other inputs a user hands the project: sweep files
and ``shaping export``'s result files and options. Each input either works or gives one error
naming a field (one ``shaping: error:`` line from the command, no traceback, no partial file).

The fast suite runs a bounded number of examples; ``python -m pytest -m slow`` runs thousands.
"""

from __future__ import annotations

import copy
import io
import json
import math
import tomllib
from contextlib import redirect_stderr, redirect_stdout
from importlib import resources
from pathlib import Path

import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from shaping import cli, sweep  # noqa: E402
from shaping.config import ConfigError  # noqa: E402
from shaping.core.resources import ENV_LIMIT  # noqa: E402

from .test_config_fuzz import VALUES, _delete, _names_a_field, _paths, _set  # noqa: E402
from .test_sweep import SMALL  # noqa: E402

SWEEPS = Path(str(resources.files("shaping") / "sweeps"))
SWEEP_DOCS = [tomllib.loads((SWEEPS / f"{n}.toml").read_text()) for n in sweep.builtin_sweeps()]
SWEEP_DOCS.append(tomllib.loads(SMALL))

FAST = settings(max_examples=150, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
FAST_FEW = settings(max_examples=40, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
SLOW = settings(max_examples=3000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
SLOW_FEW = settings(max_examples=400, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])


@pytest.fixture(autouse=True)
def _memory_limit(monkeypatch):
    monkeypatch.setenv(ENV_LIMIT, "4")  # the same verdicts on every machine


def _mutate(draw, doc: dict) -> dict:
    doc = copy.deepcopy(doc)
    for _ in range(draw(st.integers(1, 3))):
        paths = list(_paths(doc))
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        action = draw(st.sampled_from(["replace", "replace", "delete", "add"]))
        if action == "replace":
            _set(doc, path, draw(VALUES))
        elif action == "delete":
            _delete(doc, path)
        else:
            target = doc
            for k in path[:-1]:
                target = target[k]
            target[draw(st.text(min_size=1, max_size=8))] = draw(VALUES)
    return doc


@st.composite
def sweep_documents(draw):
    return _mutate(draw, draw(st.sampled_from(SWEEP_DOCS)))


def _check_sweep(doc):
    try:
        cfg = sweep.parse_sweep(doc, source="fuzz.toml", base_dir=SWEEPS)
    except ConfigError as exc:
        text = str(exc)
        assert _names_a_field(text), f"the error names no field: {text!r}"
        assert "\n" not in text and "Traceback" not in text
        return
    assert 0 < cfg.n_points <= sweep.MAX_POINTS
    assert cfg.tofs_days and all(math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi for lo, hi in cfg.tofs_days)
    assert all(math.isfinite(jd) for jd in cfg.departures_jd)
    assert cfg.methods and cfg.targets
    assert sum(len(t) for t in sweep.tasks(cfg)) * len(cfg.tofs_days) == cfg.n_points


@FAST
@given(sweep_documents())
def test_mutated_sweep_files_parse_or_name_a_field(doc):
    _check_sweep(doc)


@pytest.mark.slow
@SLOW
@given(sweep_documents())
def test_mutated_sweep_files_parse_or_name_a_field_many(doc):
    _check_sweep(doc)


# ---------------------------------------------------------------------------- shaping export
@pytest.fixture(scope="module")
def solved(tmp_path_factory):
    """One `shaping solve` result.json of the default scenario."""
    out = tmp_path_factory.mktemp("solved")
    with redirect_stdout(io.StringIO()):
        assert cli.main(["solve", "earth-mars", "--json", "--no-plots", "--out", str(out)]) == 0
    return json.loads((out / "result.json").read_text())


EXPORT_KEYS = ("x", "method", "orders", "nodes", "n_rev", "source", "scenario", "ephemeris", "tof_days")
STEPS = st.one_of(st.none(), st.floats(allow_nan=True, allow_infinity=True),
                  st.sampled_from([1e-9, -1.0, 0.0, 86400.0, 1e12]))
FORMATS = st.sampled_from(["csv", "oem", "oem-xml", "csv,oem", "xls", "", "csv,,", "OEM"])


@st.composite
def export_inputs(draw, payload):
    doc = copy.deepcopy(payload)
    for _ in range(draw(st.integers(0, 2))):
        key = draw(st.sampled_from(EXPORT_KEYS))
        if draw(st.booleans()) and key in doc:
            del doc[key]
        else:
            doc[key] = draw(VALUES)
    if draw(st.integers(0, 9)) == 0 and isinstance(doc.get("x"), list) and doc["x"]:
        i = draw(st.integers(0, len(doc["x"]) - 1))
        doc["x"][i] = draw(st.sampled_from([math.nan, math.inf, 1e300, -1e300, "a"]))
    text = json.dumps(doc) if draw(st.integers(0, 9)) else draw(st.sampled_from(["", "{", "[]", "null", "\x00"]))
    return text, draw(FORMATS), draw(STEPS)


def _check_export(tmp_path, text, fmt, step):
    src = tmp_path / "result.json"
    src.write_text(text)
    target = tmp_path / "exported.out"
    target.unlink(missing_ok=True)
    argv = ["export", str(src), "--format", fmt, "--out", str(target)]
    if step is not None:
        argv.append(f"--step={step!r}")
    err, out = io.StringIO(), io.StringIO()
    with redirect_stderr(err), redirect_stdout(out):
        rc = cli.main(argv)
    lines = err.getvalue().strip().splitlines()
    if rc == 0:
        written = [Path(line.removeprefix("wrote ")) for line in out.getvalue().splitlines()]
        assert written and all(p.is_file() and p.stat().st_size > 0 for p in written)
        return
    assert rc == 2, (rc, err.getvalue())
    assert len(lines) == 1 and lines[0].startswith("shaping: error: "), err.getvalue()
    assert _names_a_field(lines[0].removeprefix("shaping: error: ")), lines[0]
    assert not target.exists(), "an error must leave no partial file"
    assert not [p for p in tmp_path.iterdir() if p.name not in ("result.json",) and p.suffix != ".json"]


@FAST_FEW
@given(data=st.data())
def test_export_inputs_write_or_name_a_field(solved, tmp_path_factory, data):
    tmp = tmp_path_factory.mktemp("export")
    _check_export(tmp, *data.draw(export_inputs(solved)))


@pytest.mark.slow
@SLOW_FEW
@given(data=st.data())
def test_export_inputs_write_or_name_a_field_many(solved, tmp_path_factory, data):
    tmp = tmp_path_factory.mktemp("export")
    _check_export(tmp, *data.draw(export_inputs(solved)))
