"""The onboard software holds the onboard view and nothing else of the scenario (DESIGN.md, "The
knowledge seam"): walking every object the flight software and its estimators hold, no scenario,
fault specification, fault injector, World or truth state is reachable, and no array holds the
true initial state. The walker is checked to find what it looks for (a planted scenario)."""

from __future__ import annotations

import dataclasses
import types

import numpy as np
import pytest

from awareness.harness.runner import build
from faults import faults_from_tables
from faults.injector import FaultInjector
from faults.spec import FaultSpec
from sim.scenario import Scenario, default_scenario
from sim.state import TruthState
from sim.world import World

FORBIDDEN = (Scenario, FaultSpec, FaultInjector, World, TruthState)
GYRO_BIAS = {"target": "gyro", "kind": "bias", "onset": 600.0, "magnitude": 0.01}


def reachable(root, limit: int = 200_000):
    """Every object reachable from ``root`` through instance attributes, slots, dataclass
    fields and containers (not through modules, classes or functions: those are code, shared
    by every run)."""
    seen: set[int] = set()
    stack = [root]
    while stack:
        obj = stack.pop()
        if id(obj) in seen or isinstance(
            obj, (types.ModuleType, type, types.FunctionType, types.BuiltinFunctionType)
        ):
            continue
        seen.add(id(obj))
        if len(seen) > limit:
            raise AssertionError("object graph larger than expected")
        yield obj
        if isinstance(obj, (str, bytes, int, float, complex, bool, np.ndarray, np.generic)):
            continue
        if isinstance(obj, dict):
            stack.extend(obj.keys())
            stack.extend(obj.values())
            continue
        if isinstance(obj, (list, tuple, set, frozenset)):
            stack.extend(obj)
            continue
        if isinstance(obj, types.MethodType):
            stack.append(obj.__self__)
            continue
        if dataclasses.is_dataclass(obj):
            stack.extend(getattr(obj, f.name, None) for f in dataclasses.fields(obj))
        stack.extend(getattr(obj, "__dict__", {}).values())
        for cls in type(obj).__mro__:
            for name in getattr(cls, "__slots__", ()):
                if hasattr(obj, name):
                    stack.append(getattr(obj, name))


@pytest.fixture(scope="module")
def run():
    r = build(
        default_scenario(),
        faults_from_tables([GYRO_BIAS]),
        seed=5,
        knowledge="estimated",
        duration_s=1200.0,
    )
    return r


def _violations(root, world) -> list[str]:
    # The true initial position and velocity (the attitude is the identity quaternion, which
    # onboard code holds as a constant of its own).
    truth = [world.state.r_sc_sun_i.copy(), world.state.v_sc_sun_i.copy()]
    out = []
    for obj in reachable(root):
        if isinstance(obj, FORBIDDEN):
            out.append(type(obj).__name__)
        elif isinstance(obj, np.ndarray) and obj.dtype.kind == "f":
            for t in truth:
                if obj.shape == t.shape and np.array_equal(obj, t):
                    out.append(f"an array equal to the true initial state {t.tolist()}")
    return out


def test_the_onboard_software_reaches_no_truth_and_no_fault_table(run):
    assert run.onboard is not None and run.injector is not None  # there is something to find
    fsw = run.onboard.fsw
    assert not _violations(fsw, run.world)


def test_the_walker_finds_what_it_looks_for(run):
    planted = types.SimpleNamespace(inner=[{"x": run.world.scenario}])
    assert "Scenario" in _violations(planted, run.world)
    leak = types.SimpleNamespace(r=run.world.state.r_sc_sun_i.copy())
    assert any("true initial state" in v for v in _violations(leak, run.world))


def test_a_knowledge_factory_is_handed_the_onboard_view_only():
    """What a factory receives (the design, the OnboardConfig, the uplinked initial knowledge)
    reaches no scenario, fault table or truth: by construction, whatever the factory does."""
    from awareness.harness.runner import simulate
    from awareness.onboard.estimation.knowledge import estimated_knowledge
    from awareness.onboard.knowledge import InitialKnowledge, OnboardConfig

    got = []

    def factory(*args):
        got.append(args)
        return estimated_knowledge(*args)

    sc = default_scenario()
    rec = simulate(sc, faults_from_tables([GYRO_BIAS]), seed=5, knowledge=factory, duration_s=900.0)
    assert rec.complete and len(got) == 1
    design, config, initial = got[0]
    assert design is not None
    assert isinstance(config, OnboardConfig) and isinstance(initial, InitialKnowledge)
    assert config.estimation is sc.estimation
    for arg in got[0]:
        bad = [type(o).__name__ for o in reachable(arg) if isinstance(o, FORBIDDEN)]
        assert not bad, f"{type(arg).__name__} reaches {bad}"
