"""Property-based tests of the scenario parser (hypothesis): documents built from the schema
with bad values, wrong types, missing and extra keys and extreme magnitudes either parse into a
scenario or raise one :class:`ConfigError` that names a field. Never another exception.

The fast suite runs a bounded number of examples; ``python -m pytest -m slow`` runs thousands.
"""

from __future__ import annotations

import copy
import math
import re
import tomllib
from importlib import resources

import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from shaping.config import ConfigError, parse_scenario  # noqa: E402
from shaping.core.resources import ENV_LIMIT  # noqa: E402

BASES = ("earth-mars", "leo-phasing-90", "jiang-earth-venus-3rev")
DOCS = {n: tomllib.loads((resources.files("shaping") / "scenarios" / f"{n}.toml").read_text()) for n in BASES}

#: a value of any TOML-ish type, extreme magnitudes and non-finite floats included
VALUES = st.one_of(
    st.none(), st.booleans(), st.integers(min_value=-10**12, max_value=10**12),
    st.floats(allow_nan=True, allow_infinity=True), st.sampled_from([0, -1, 1e-300, 1e300, 2**63, 20000]),
    st.text(max_size=12), st.sampled_from(["auto", "free", "earth", "mars", "nowhere", "2020-05-19", "bezier"]),
    st.lists(st.floats(allow_nan=True), max_size=7), st.dictionaries(st.text(max_size=6), st.integers(), max_size=3),
)

def _names_a_field(text: str) -> bool:
    """Whether an error message starts with a field: ``key`` or ``table.key`` (``order.r``), each
    part a name, a number or a quoted odd key (``config.reject_unknown``), then ``: ``."""
    if ": " not in text:
        return False
    head = text.split(": ", 1)[0]
    for q in "'\"":  # a quoted odd key (last) may hold dots and colons of its own
        if q in head:
            head = head.split(q, 1)[0].rstrip(".")
            if not head:
                return True
    if head.startswith("--"):  # a command's option
        return head[2:].replace("-", "_").isidentifier()
    return all(re.sub(r"\[\d+\]$", "", p).isidentifier() or p.isdigit() or p.startswith("$")
               for p in head.split("."))


def _paths(doc, prefix=()):
    for k, v in doc.items():
        yield (*prefix, k)
        if isinstance(v, dict):
            yield from _paths(v, (*prefix, k))


def _set(doc, path, value):
    d = doc
    for k in path[:-1]:
        d = d[k]
    d[path[-1]] = value


def _delete(doc, path):
    d = doc
    for k in path[:-1]:
        d = d[k]
    del d[path[-1]]


@st.composite
def documents(draw):
    doc = copy.deepcopy(DOCS[draw(st.sampled_from(BASES))])
    for _ in range(draw(st.integers(1, 3))):
        paths = list(_paths(doc))
        action = draw(st.sampled_from(["replace", "replace", "delete", "add"]))
        if not paths:
            break
        path = draw(st.sampled_from(paths))
        if action == "replace":
            _set(doc, path, draw(VALUES))
        elif action == "delete":
            _delete(doc, path)
        else:
            parent = path[:-1]
            target = doc
            for k in parent:
                target = target[k]
            if isinstance(target, dict):
                target[draw(st.text(min_size=1, max_size=8))] = draw(VALUES)
    return doc


def _check(doc):
    try:
        sc = parse_scenario(doc)
    except ConfigError as exc:
        text = str(exc)
        assert _names_a_field(text), f"the error names no field: {text!r}"
        assert "\n" not in text and "Traceback" not in text
        return
    # parsed: a usable scenario, finite where the NLP needs it
    tr = sc.transfer
    lo, hi = tr.tof_bounds
    assert math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi
    assert tr.max_accel is None or (math.isfinite(tr.max_accel) and tr.max_accel > 0)
    for cfg in sc.shapes.values():
        assert cfg.nodes >= 3 and cfg.n_app > cfg.nodes


@pytest.fixture(autouse=True)
def _memory_limit(monkeypatch):
    monkeypatch.setenv(ENV_LIMIT, "4")  # the same verdicts on every machine


FAST = settings(max_examples=150, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
SLOW = settings(max_examples=3000, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@FAST
@given(documents())
def test_mutated_scenarios_parse_or_name_a_field(doc):
    _check(doc)


@pytest.mark.slow
@SLOW
@given(documents())
def test_mutated_scenarios_parse_or_name_a_field_many(doc):
    _check(doc)


@FAST
@given(st.dictionaries(st.text(max_size=10), VALUES, max_size=6))
def test_arbitrary_tables_name_a_field(doc):
    _check(doc)
