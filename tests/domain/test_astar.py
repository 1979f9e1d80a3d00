"""Optimal-plan search: T1-T5 lengths, plans reach the goal, A* agrees with BFS, caps."""

import numpy as np
import pytest

from uamcts.errors import UamctsError, UnknownNameError
from uamcts.domain import rules as D
from uamcts.domain.initial import layout_names, sample_initial
from uamcts.domain.astar import (
    Goal,
    NoPlanError,
    PlanningError,
    SearchLimitError,
    heuristic,
    optimal_length,
    search,
)
from uamcts.domain.tasks import TASKS, get_task, training_tasks


def test_plan_error_classes_are_uamcts_errors():
    assert issubclass(SearchLimitError, PlanningError)
    assert issubclass(NoPlanError, PlanningError)
    assert issubclass(PlanningError, UamctsError)


@pytest.mark.parametrize("layout", layout_names())
def test_t1_to_t5_optimal_lengths_lie_in_15_to_25(layout):
    for task in TASKS:
        facts = sample_initial(task, layout, np.random.default_rng(0)).facts()
        result = search(facts, task.goal)
        assert 15 <= result.length <= 25, (task.id, result.length, result.names)
        end = D.run_plan(facts, result.plan)
        assert task.is_success(end) and task.goal.satisfied(end)


def test_t1_to_t5_lengths_are_stable_across_seeds():
    for task in TASKS:
        lengths = {
            optimal_length(sample_initial(task, "galley", np.random.default_rng(s)).facts(), task)
            for s in range(8)
        }
        assert min(lengths) >= 15 and max(lengths) <= 25, (task.id, lengths)


def test_known_plans():
    facts = sample_initial(get_task("T2"), "galley", np.random.default_rng(0)).facts()
    plan = search(facts, get_task("T2")).names
    assert "slice(bread)" in plan and plan.index("pickup(knife)") < plan.index("slice(bread)")
    assert plan[-1].startswith("close(") or plan[-1].startswith("toggle_off(")


def test_search_is_deterministic():
    task = get_task("T1")
    facts = sample_initial(task, "galley", np.random.default_rng(3)).facts()
    assert search(facts, task).names == search(facts, task).names


def test_empty_plan_when_the_goal_holds():
    facts = sample_initial(get_task("T4"), "galley", np.random.default_rng(0)).facts()
    goal = Goal(true=("in(apple,fridge)",))
    assert search(facts, goal).length == 0
    assert search(facts, goal, method="bfs").length == 0


def _short_problems(suffix=7):
    """The last ``suffix`` steps of T1-T5 and of one family task per template: short enough for
    uninformed BFS, and covering cleaning, slicing, heating and cooling."""
    tasks = list(TASKS)
    seen = set()
    for task in training_tasks(60, seed=1):
        if task.template not in seen:
            seen.add(task.template)
            tasks.append(task)
    out = []
    for task in tasks:
        facts = sample_initial(task, "galley", np.random.default_rng(0)).facts()
        plan = search(facts, task).plan
        out.append((task, D.run_plan(facts, plan[: max(0, len(plan) - suffix)])))
    return out


def test_astar_agrees_with_bfs_and_the_heuristic_is_admissible():
    problems = _short_problems()
    assert len(problems) == 10
    for task, facts in problems:
        a = search(facts, task)
        b = search(facts, task, method="bfs", max_nodes=300_000)
        assert a.length == b.length, (task.id, a.names, b.names)
        # along the optimal plan, h never exceeds the true remaining cost
        s = facts
        for k, act in enumerate(a.plan):
            assert heuristic(D.to_compact(s), task.goal) <= a.length - k
            s = D.apply(s, act)[0]
        assert heuristic(D.to_compact(s), task.goal) == 0


def test_family_tasks_are_solvable_and_plans_reach_the_goal():
    for task in training_tasks(25, seed=2):
        facts = sample_initial(task, "island", np.random.default_rng(1)).facts()
        result = search(facts, task)
        assert task.is_success(D.run_plan(facts, result.plan)), task.id


def test_node_cap_raises():
    task = get_task("T1")
    facts = sample_initial(task, "galley", np.random.default_rng(0)).facts()
    with pytest.raises(SearchLimitError):
        search(facts, task, max_nodes=10)
    with pytest.raises(SearchLimitError):
        search(facts, task, max_depth=5)


def test_unsolvable_goal_raises_no_plan():
    # an empty kitchen (no objects): only doors, appliances and stations change, and the pan that
    # the goal wants on the burner is nowhere; the 2048 reachable states are exhausted quickly
    facts = np.zeros(D.NUM_FACTS, dtype=bool)
    from uamcts.domain.vocabulary import FACT_INDEX

    facts[FACT_INDEX["at(stove)"]] = True
    with pytest.raises(NoPlanError):
        search(facts, Goal(true=("on(pan,burner_left)",)))
    with pytest.raises(NoPlanError):
        search(facts, Goal(true=("on(pan,burner_left)",)), method="bfs")


def test_goal_rejects_unknown_facts_and_search_unknown_methods():
    with pytest.raises(UnknownNameError):
        Goal(true=("floating(mug)",))
    facts = sample_initial(get_task("T1"), "galley", np.random.default_rng(0)).facts()
    with pytest.raises(UnknownNameError):
        search(facts, get_task("T1"), method="dfs")
