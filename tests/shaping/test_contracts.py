"""The library's value contracts: one result contract (declared fields, Status members), the
shape as one value (ShapeSpec), the starts of a solve as composable steps, and the Earth-Moon
solver's settings in one dataclass."""

from __future__ import annotations

import dataclasses
import importlib
import pkgutil

import numpy as np
import pytest

import shaping
from shaping import Result, ShapeSpec, ShapingProblem, SolverOptions, Status, build_shape, load_scenario
from shaping.solvers.nlp import nlp_memory
from shaping.solvers.nlp_starts import DEFAULT_STARTS, FirstStart, Starts
from shaping.solvers.result import ShapingResult


def _result_classes() -> list[type]:
    """Every class in shaping/ whose name ends in Result, or that derives from OptimizeResult."""
    from scipy.optimize import OptimizeResult

    found = {}
    for info in pkgutil.walk_packages(shaping.__path__, "shaping."):
        if info.name.endswith(("cli", "__main__")):
            continue
        mod = importlib.import_module(info.name)
        for name, obj in vars(mod).items():
            if isinstance(obj, type) and obj.__module__ == mod.__name__ and (
                    name.endswith("Result") or issubclass(obj, OptimizeResult) or name == "WindowedPhase"):
                found[f"{obj.__module__}.{name}"] = obj
    return list(found.values())


def test_every_result_derives_from_the_one_contract_and_declares_its_fields():
    classes = _result_classes()
    names = {c.__name__ for c in classes}
    assert {"ShapingResult", "RefineResult", "OnOffResult", "IPResult", "FlightResult", "EarthMoonResult",
            "WindowedPhase", "PhaseResult"} <= names
    for cls in classes:
        assert issubclass(cls, Result), cls
        assert "FIELDS" in vars(cls) or cls is Result, f"{cls.__name__} declares no FIELDS"
        assert {"success", "status", "message"} <= cls.DECLARED
        assert all(isinstance(v, str) and v for v in vars(cls).get("FIELDS", {}).values()), cls


def test_an_undeclared_field_or_a_raw_status_is_refused():
    r = ShapingResult(success=False, status=Status.SOLVER_FAILED, message="m")
    r["verification"] = None  # declared
    r.n_solves = 3
    with pytest.raises(KeyError, match="ShapingResult has no field 'colour'"):
        r["colour"] = "red"
    with pytest.raises(KeyError, match="has no field 'colour'"):
        r.colour = "red"
    with pytest.raises(KeyError, match="has no field"):
        r.update(colour="red")
    with pytest.raises(KeyError, match="has no field"):
        ShapingResult(success=True, colour="red")
    with pytest.raises(TypeError, match="status must be a Status member, got 2"):
        r["status"] = 2
    r._cache = {}  # a private cache lives beside the fields
    assert "_cache" not in r and r._cache == {}


def test_the_shape_travels_as_one_value():
    spec = ShapeSpec("bezier", [8, 8, 6], 30)
    assert spec == ShapeSpec("bezier", (8, 8, 6), 30) and hash(spec) == hash(ShapeSpec("bezier", (8, 8, 6), 30))
    shape = spec.build()
    ref = build_shape("bezier", (8, 8, 6), 30)
    assert (shape.method, shape.orders, shape.n_free) == (ref.method, ref.orders, ref.n_free)
    np.testing.assert_array_equal(shape.nodes, ref.nodes)
    assert ShapeSpec.of(shape) == spec
    assert nlp_memory(spec) > 0
    sc = load_scenario("earth-mars").shape_config()
    assert sc.spec == ShapeSpec(sc.method, sc.orders, sc.nodes)
    with pytest.raises(ValueError, match="method"):
        ShapeSpec("spline", (8, 8, 6), 30)
    with pytest.raises(ValueError, match="nodes"):
        ShapeSpec("bezier", (8, 8, 6), 2)
    with pytest.raises(ValueError, match="free_ends"):
        ShapeSpec("bezier", (8, 8), 30, free_ends=("z",))
    with pytest.raises(ValueError, match="order"):
        ShapeSpec("bezier", (2, 8, 6), 30).build()


def test_the_starts_are_steps_a_caller_composes():
    """One IPOPT run from the papers' guess is the default's first run; the default is what
    solve() uses. Earth-Mars, Bezier 8/8/6 on 30 nodes: the first start converges within the
    limit (5780.348 m/s, 372 iterations on this machine), so the default makes that one run."""
    tr = load_scenario("earth-mars").transfer
    p = ShapingProblem(tr, build_shape("bezier", (8, 8, 6), 30), SolverOptions(n_app=100))
    one = p.solve(starts=Starts((FirstStart(),), recentre=False))
    default = p.solve()
    again = p.solve(starts=DEFAULT_STARTS)
    assert one["n_solves"] == default["n_solves"] == 1
    assert one.delta_v == default.delta_v == again.delta_v and one.nit == default.nit == again.nit
    assert default.success and default.delta_v == pytest.approx(5780.348, abs=0.05)


def test_the_earth_moon_settings_are_one_checked_dataclass():
    from shaping.missions.earthmoon import SETTINGS, EarthMoonSettings

    assert SETTINGS == EarthMoonSettings()
    assert dataclasses.is_dataclass(SETTINGS) and len(dataclasses.fields(SETTINGS)) >= 30
    with pytest.raises(dataclasses.FrozenInstanceError):
        SETTINGS.window_turns = 2.0  # type: ignore[misc]
    with pytest.raises(ValueError, match="window_tide"):
        EarthMoonSettings(window_tide=-0.1)
    assert dataclasses.replace(SETTINGS, window_turns=2.0).window_turns == 2.0
