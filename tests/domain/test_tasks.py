"""Tasks T1-T5, success, checklist progress, and the disjoint task family."""

import numpy as np
import pytest

from uamcts.errors import UnknownNameError
from uamcts.domain import rules as D
from uamcts.domain.initial import sample_initial
from uamcts.domain.astar import search
from uamcts.domain.state import NUM_FEATURES, State
from uamcts.domain.tasks import (
    EVALUATION_TRIPLES,
    TASK_IDS,
    TASKS,
    TEMPLATES,
    TIDY_FALSE,
    Scenario,
    family_triples,
    get_task,
    make_task,
    task_family,
    training_tasks,
    valid_triple,
)


def test_the_five_tasks():
    assert TASK_IDS == ("T1", "T2", "T3", "T4", "T5")
    assert get_task("t3") is get_task("T3")
    expected = {
        "T1": ("in(mug,microwave)", "clean(mug)"),
        "T2": ("in(bread_slice,fridge)",),
        "T3": ("on(knife,dining_table)", "clean(knife)"),
        "T4": ("in(apple,trash_can)",),
        "T5": ("on(pan,burner_left)", "clean(pan)"),
    }
    for task in TASKS:
        assert set(expected[task.id]) <= set(task.goal.true)
        assert set(TIDY_FALSE) == set(task.goal.false)
        assert "door" in task.instruction and "switched off" in task.instruction
        assert task.checklist and task.to_dict()["id"] == task.id


def test_unknown_task():
    with pytest.raises(UnknownNameError, match="T1, T2"):
        get_task("T9")


def test_task_is_frozen():
    with pytest.raises(Exception):
        get_task("T1").id = "X"


@pytest.mark.parametrize("task_id", TASK_IDS)
def test_success_and_progress_along_the_optimal_plan(task_id):
    task = get_task(task_id)
    facts = sample_initial(task, "galley", np.random.default_rng(0)).facts()
    plan = search(facts, task).plan
    assert not task.is_success(facts)
    assert task.checklist_progress(facts) == 0.0
    progress = [task.checklist_progress(facts)]
    for a in plan:
        facts = D.apply(facts, a)[0]
        progress.append(task.checklist_progress(facts))
    assert all(b >= a for a, b in zip(progress, progress[1:])), progress
    assert progress[-1] == 1.0 and task.is_success(facts)
    assert task.is_success(State(facts, np.zeros(NUM_FEATURES)))  # a State works too
    assert len(set(progress)) == len(task.checklist) + 1  # every item is reached in turn


def test_progress_counts_the_satisfied_prefix_only():
    task = get_task("T1")  # out of the cabinet, clean, in the microwave, tidy
    assert [len(s.true) + len(s.false) for s in task.checklist][:3] == [1, 1, 1]
    facts = State.from_facts(["at(sink)", "in(mug,microwave)"]).facts  # in place but dirty
    assert task.checklist_progress(facts) == pytest.approx(1 / 4)
    facts = State.from_facts(["at(sink)", "in(mug,microwave)", "clean(mug)"]).facts
    assert task.checklist_progress(facts) == 1.0 and task.is_success(facts)
    facts = State.from_facts(["at(sink)", "in(mug,microwave)", "clean(mug)", "open(fridge)"]).facts
    assert task.checklist_progress(facts) == pytest.approx(3 / 4) and not task.is_success(facts)


def test_family_is_disjoint_from_the_evaluation_tasks():
    triples = family_triples()
    assert len(triples) > 100 and len(set(triples)) == len(triples)
    assert not set(triples) & EVALUATION_TRIPLES
    assert {t[0] for t in triples} == set(TEMPLATES)
    tasks = task_family(np.random.default_rng(0), 300)  # more than one round
    assert len(tasks) == 300 and len({t.id for t in tasks}) == 300
    for t in tasks:
        assert t.triple not in EVALUATION_TRIPLES
        assert valid_triple(*t.triple)
        assert t.id not in TASK_IDS


def test_family_is_deterministic_and_seeded():
    a = [t.to_dict() for t in training_tasks(30, seed=5)]
    b = [t.to_dict() for t in training_tasks(30, seed=5)]
    c = [t.to_dict() for t in training_tasks(30, seed=6)]
    assert a == b and a != c


def test_family_templates_make_sensible_goals():
    for t in training_tasks(60, seed=0):
        if t.template == "clean_place":
            assert f"clean({t.obj})" in t.goal.true and t.obj in t.scenario.dirty
        if t.template == "slice_place":
            assert any(k.startswith(f"in({t.obj}_slice") or k.startswith(f"on({t.obj}_slice") for k in t.goal.true)
        if t.template == "heat_place":
            assert f"hot({t.obj})" in t.goal.true
        if t.template == "cool_place":
            assert f"cold({t.obj})" in t.goal.true
    assert not valid_triple("place", "knife", "trash_can")
    assert not valid_triple("place", "pan", "microwave")
    assert not valid_triple("clean_place", "sponge", "counter_sink")  # not cleanable
    assert not valid_triple("slice_place", "apple", "fridge")  # not sliceable


def test_family_restricted_to_templates():
    tasks = task_family(np.random.default_rng(0), 10, templates=("heat_place",))
    assert {t.template for t in tasks} == {"heat_place"}
    with pytest.raises(UnknownNameError):
        task_family(np.random.default_rng(0), 3, templates=("juggle",))


def test_make_task_rejects_invalid_triples():
    with pytest.raises(UnknownNameError):
        make_task("x", "place", "pan", "microwave", Scenario())
