"""benchmarks/physics_fingerprint.py: its case parser and its comparison (the episodes themselves
are physics the skills' tests already cover)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "physics_fingerprint.py"


@pytest.fixture(scope="module")
def tool():
    spec = importlib.util.spec_from_file_location("physics_fingerprint", _PATH)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_a_case_is_task_layout_robot_seed(tool):
    assert tool.parse_case("T3/l_shape/UR5e/7") == ("T3", "l_shape", "UR5e", 7)
    for bad, says in (("T1/galley/Panda", "expected"), ("T1/galley/Panda/x", "expected"),
                      ("T9/galley/Panda/0", "T1, T2"), ("T1/attic/Panda/0", "galley"),
                      ("T1/galley/R2D2/0", "Panda")):
        with pytest.raises(ValueError, match=says):
            tool.parse_case(bad)


def test_the_comparison_names_the_first_primitive_that_differs(tool):
    old = {"T1/galley/Panda/0": ["navigate(sink):True:968:aaa-1", "pickup(mug):True:500:bbb-2"]}
    assert tool.first_difference(old, {k: list(v) for k, v in old.items()}) is None
    changed = {"T1/galley/Panda/0": ["navigate(sink):True:968:aaa-1", "pickup(mug):True:500:ccc-2"]}
    assert "primitive 2" in tool.first_difference(old, changed)
    shorter = {"T1/galley/Panda/0": ["navigate(sink):True:968:aaa-1"]}
    assert "2 primitives -> 1" in tool.first_difference(old, shorter)
    assert "missing" in tool.first_difference(old, {})


def test_bad_cases_exit_2_before_any_episode(tool, capsys):
    assert tool.main(["--cases", "T1/galley/Panda"]) == 2
    assert "expected TASK/LAYOUT/ROBOT/SEED" in capsys.readouterr().err
