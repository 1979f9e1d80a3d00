"""Goals as the agent understands them: the literal form, English, object goals, goal tasks."""

from __future__ import annotations

import numpy as np
import pytest

from uamcts.errors import ConfigError, SceneError
from uamcts.domain.goals import (
    GOAL_TEMPLATE,
    TIDY_FALSE,
    describe_goal,
    format_goal,
    goal_from_dict,
    goal_task,
    goal_to_dict,
    make_goal,
    object_goal_spec,
    object_goals,
    parse_goal,
    same_goal,
)
from uamcts.domain.initial import sample_initial
from uamcts.domain.astar import Goal
from uamcts.domain.tasks import TASKS, Scenario, get_task


def test_parse_reads_facts_negations_and_tidy():
    g = parse_goal("in(mug, microwave), clean(mug), not open(fridge), tidy")
    assert g.true == ("in(mug,microwave)", "clean(mug)")
    assert set(g.false) == set(TIDY_FALSE)
    assert format_goal(g) == "in(mug,microwave), clean(mug), tidy"


def test_parse_round_trips_every_builtin_goal():
    for t in TASKS:
        g = parse_goal(format_goal(t.goal))
        assert same_goal(g, t.goal)
        assert same_goal(goal_from_dict(goal_to_dict(t.goal)), t.goal)


@pytest.mark.parametrize("text, needle", [
    ("", "empty"),
    ("in(mug,moon)", "unknown fact"),
    ("hot(knife)", "unknown fact"),
    ("in(mug,fridge), not in(mug,fridge)", "contradicts"),
    ("in(mug,fridge), on(mug,dining_table)", "two places"),
    ("not tidy", "not tidy"),
    ("in(mug,fridge) and clean(mug)", "cannot read"),
    ("holding(mug), holding(apple)", "two things"),
])
def test_parse_refuses_malformed_goals(text, needle):
    with pytest.raises(ConfigError, match=needle):
        parse_goal(text)


def test_unknown_fact_suggests_the_nearest():
    with pytest.raises(ConfigError, match=r"did you mean in\(mug,microwave\)"):
        parse_goal("in(mug,microwav)")


def test_object_goals_fold_a_loafs_slicing_into_its_slice():
    g = make_goal(["sliced(bread)", "cold(bread_slice)", "in(apple,fridge)"], [])
    ogs = object_goals(g)
    assert [(o.obj, o.properties, o.where) for o in ogs] == [
        ("bread_slice", ("cold",), None), ("apple", (), "fridge")]
    assert object_goal_spec(ogs[0]) == ("slice_place", "bread", None)
    assert object_goal_spec(ogs[1]) == ("place", "apple", "fridge")


def test_describe_says_it_in_english():
    g = parse_goal("clean(mug), in(mug,cabinet), not open(fridge), is_on(faucet)")
    text = describe_goal(g)
    assert "the mug is clean and in the cabinet" in text
    assert "the fridge is closed" in text and "the faucet is on" in text
    assert "every door" in describe_goal(get_task("T1").goal)


def test_goal_task_never_starts_with_its_goal_met():
    g = parse_goal("in(apple,fridge), on(mug,dining_table)")
    task = goal_task(g, "x", "put the apple in the fridge and the mug on the table")
    assert task.template == GOAL_TEMPLATE
    for seed in range(20):
        facts = sample_initial(task, "galley", np.random.default_rng(seed)).facts()
        assert not task.is_success(facts)
    # the checklist passes through each object goal, then tidiness is absent (not asked)
    assert [s.text for s in task.checklist] == ["the apple is in the fridge",
                                                "the mug is on the dining table"]


def test_a_goal_that_holds_in_every_start_is_refused():
    # nothing open at the start and the goal only asks for the fridge closed: always met
    g = Goal((), ("open(fridge)",))
    task = goal_task(g, "x", "close the fridge", Scenario())
    with pytest.raises(SceneError, match="already holds"):
        sample_initial(task, "galley", np.random.default_rng(0))
    # with the fridge open at the start there is something to do
    task = goal_task(g, "x", "close the fridge", Scenario(open=("fridge",)))
    assert not task.is_success(sample_initial(task, "galley", np.random.default_rng(0)).facts())


def test_builtin_tasks_draw_as_before():
    """T1-T5 are no goal tasks: their draws do not go through the redraw loop."""
    for t in TASKS:
        assert t.template != GOAL_TEMPLATE
