"""Task suites: the shipped unseen suite and the evaluation texts beside it, and user suites."""

from __future__ import annotations

import json

import numpy as np
import pytest

from uamcts.errors import ConfigError, UnknownNameError
from uamcts.domain.goals import GOAL_TEMPLATE, object_goals
from uamcts.domain.initial import sample_initial
from uamcts.domain.suites import SUITES_DIR, load_suite, suite_task
from uamcts.domain.tasks import family_triples, get_task, make_task, Scenario
from uamcts.domain.goals import goal_key


def test_the_unseen_suite_composes_goals_nobody_trained_on():
    suite = load_suite("unseen")
    assert len(suite) >= 20
    family = {goal_key(make_task("x", *t, Scenario()).goal) for t in family_triples(())}
    for st in suite:
        task = st.task
        assert task.template == GOAL_TEMPLATE and task.id.startswith("unseen/")
        assert 2 <= len(object_goals(task.goal)) <= 3, task.id
        assert goal_key(task.goal) not in family, task.id
        assert len(st.rewordings) >= 3, task.id
        facts = sample_initial(task, "galley", np.random.default_rng(0)).facts()
        assert not task.is_success(facts), task.id


def test_suite_tasks_resolve_by_id():
    assert get_task("unseen/U01").id == "unseen/U01"
    with pytest.raises(UnknownNameError, match="U99"):
        suite_task("unseen/U99")
    with pytest.raises(UnknownNameError):
        get_task("nosuite/U01")


def test_every_evaluation_text_names_a_known_task():
    for name in ("table1_rewordings.json", "heldout_rewordings.json", "test_rewordings.json"):
        data = json.loads((SUITES_DIR / name).read_text())
        for tid, texts in data.items():
            get_task(tid)
            assert texts and all(isinstance(t, str) and t.strip() for t in texts), (name, tid)
    for name in ("refused_instructions.json", "heldout_refused.json", "test_refused.json"):
        entries = json.loads((SUITES_DIR / name).read_text())
        assert entries and all("text" in e and "why" in e for e in entries), name


def _write(tmp_path, entries):
    p = tmp_path / "suite.json"
    p.write_text(json.dumps({"tasks": entries}))
    return str(p)


def test_a_users_suite_file(tmp_path):
    path = _write(tmp_path, [{"id": "a", "instruction": "Put the apple in the fridge",
                              "goal": ["in(apple,fridge)"], "tidy": True,
                              "scenario": {"start": {"apple": ["dining_table"]}}}])
    (st,) = load_suite(path)
    assert st.task.id == f"{path}/a" and get_task(f"{path}/a") is st.task
    assert "not open(fridge)" not in st.task.goal.true and "open(fridge)" in st.task.goal.false
    facts = sample_initial(st.task, "galley", np.random.default_rng(0)).facts()
    from uamcts.domain.vocabulary import FACT_INDEX

    assert facts[FACT_INDEX["on(apple,dining_table)"]]


@pytest.mark.parametrize("entry, needle", [
    ({"instruction": "x", "goal": ["in(apple,fridge)"]}, "'id'"),
    ({"id": "a/b", "instruction": "x", "goal": ["in(apple,fridge)"]}, "without '/'"),
    ({"id": "a", "goal": ["in(apple,fridge)"]}, "instruction"),
    ({"id": "a", "instruction": "x", "goal": "in(apple,fridge)"}, "list of facts"),
    ({"id": "a", "instruction": "x", "goal": ["in(apple,moon)"]}, "unknown fact"),
    ({"id": "a", "instruction": "x", "goal": []}, "empty"),
    ({"id": "a", "instruction": "x", "goal": ["in(apple,fridge)"], "tidy": "yes"}, "tidy"),
    ({"id": "a", "instruction": "x", "goal": ["in(apple,fridge)"], "colour": 1}, "colour"),
    ({"id": "a", "instruction": "x", "goal": ["in(apple,fridge)"],
      "scenario": {"start": {"apple": ["moon"]}}}, "receptacles"),
    ({"id": "a", "instruction": "x", "goal": ["in(apple,fridge)"], "rewordings": [""]}, "rewordings"),
])
def test_bad_suite_entries_are_one_clear_error(tmp_path, entry, needle):
    with pytest.raises(ConfigError, match=needle):
        load_suite(_write(tmp_path, [entry]))


def test_missing_or_unknown_suites(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        load_suite(str(tmp_path / "none.json"))
    with pytest.raises(UnknownNameError, match="nope"):
        load_suite("nope")
