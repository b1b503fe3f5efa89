"""Resource guards (shaping.core.resources): a problem too large for the memory limit is refused
from its sizes, at once, with the field named; nothing is built."""

from __future__ import annotations

import time

import pytest

from shaping import ShapeSpec, ShapingProblem, build_shape, load_scenario
from shaping.config import ConfigError, parse_scenario
from shaping.core.resources import ENV_LIMIT, ResourceError, memory_limit
from shaping.solvers.nlp import nlp_memory

# peak resident memory of building the Earth-Mars Bezier 12/12/8 NLP on 90 nodes: 68 MB
# (measured with resource.getrusage around ShapingProblem(...); the constants of nlp_memory)
EARTH_MARS_BUILD_MB = 68.0


def _earth_mars_doc(nodes: int) -> dict:
    import tomllib
    from importlib import resources

    doc = tomllib.loads((resources.files("shaping") / "scenarios" / "earth-mars.toml").read_text())
    doc["shape"]["nodes"] = nodes
    for m in ("bezier", "fourier"):
        doc["shape"].get(m, {}).pop("nodes", None)
        doc["shape"].get(m, {}).pop("n_app", None)
    return doc


def test_the_estimate_bounds_a_measured_build_without_overshooting_it_much():
    est = nlp_memory(ShapeSpec("bezier", (12, 12, 8), 90)) / 1024**2
    assert EARTH_MARS_BUILD_MB <= est <= 1.6 * EARTH_MARS_BUILD_MB


def test_a_typo_in_nodes_is_refused_at_once_naming_the_field(monkeypatch):
    monkeypatch.setenv(ENV_LIMIT, "8")
    t0 = time.perf_counter()
    want = r"shape(\.bezier)?\.nodes: the bezier NLP on 20000 nodes would take about 1\d"
    with pytest.raises(ConfigError, match=want):
        parse_scenario(_earth_mars_doc(20000))
    assert time.perf_counter() - t0 < 2.0


def test_the_problem_itself_checks_before_building(monkeypatch):
    sc = load_scenario("earth-mars")
    shape = build_shape("bezier", (12, 12, 8), 90)
    monkeypatch.setenv(ENV_LIMIT, "0.01")
    with pytest.raises(ResourceError, match=r"shape\.nodes: .* 90 nodes .* over the limit of 10 MB"):
        ShapingProblem(sc.transfer, shape)


@pytest.mark.parametrize("bad", ["zero", "0", "-1"])
def test_a_bad_limit_is_named(monkeypatch, bad):
    monkeypatch.setenv(ENV_LIMIT, bad)
    with pytest.raises(ResourceError, match=ENV_LIMIT):
        memory_limit()


def test_the_gpm_is_sized_before_it_is_built(monkeypatch):
    """A typo in [refine] segments is refused by its memory estimate, naming the field; the
    estimate bounds the measured builds (Earth-Mars 8, 32, 64 x 10: 16, 43, 80 MB)."""
    from shaping.solvers.refine import gpm_memory

    for seg, mb in ((8, 16.0), (32, 43.0), (64, 80.0)):
        assert mb <= gpm_memory(seg, 10) / 1024**2 <= 2.5 * mb
    monkeypatch.setenv(ENV_LIMIT, "1")
    sc = load_scenario("earth-mars")
    with pytest.raises(ResourceError, match=r"refine\.segments: the GPM on 5000 segments of 40 points"):
        sc.gpm_problem(segments=5000, nodes=40)
