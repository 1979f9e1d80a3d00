"""The adapters from the kitchen and the models to the planner's protocols."""

from __future__ import annotations

import numpy as np
import pytest

from uamcts.agent.bindings import BoundPrior, BoundScorer, KitchenTaskModel, TaskView, task_view
from uamcts.models.observation import Observation
from uamcts.domain import rules as D
from uamcts.domain.initial import sample_initial
from uamcts.domain.astar import search
from uamcts.domain.state import NUM_FEATURES, State
from uamcts.domain.tasks import get_task
from uamcts.domain.vocabulary import ACTIONS, NUM_ACTIONS

T2 = get_task("T2")


def _state(facts) -> State:
    return State(facts, np.zeros(NUM_FEATURES, np.float32))


@pytest.fixture(scope="module")
def plan_states():
    """The states along T2's optimal plan from seed 0 (start ... goal)."""
    facts = sample_initial(T2, "galley", np.random.default_rng(0)).facts()
    states = [_state(facts)]
    for a in search(facts, T2).plan:
        facts, violation, _ = D.apply(facts, a)
        assert violation is None
        states.append(_state(facts))
    return states


def test_task_view_defaults_to_the_tasks_text():
    v = task_view(T2)
    assert isinstance(v, TaskView) and v.instruction == T2.instruction and v.task is T2
    assert task_view(T2, "").instruction == T2.instruction
    assert task_view(T2, None).instruction == T2.instruction


def test_task_view_rewords_only_the_text(plan_states):
    v = task_view(T2, "toast something for me")
    assert v.instruction == "toast something for me"
    assert v.id == "T2" and v.task is T2
    # the privileged channel still judges by the task
    for s in plan_states:
        assert v.checklist_progress(s) == T2.checklist_progress(s)
    assert v.goal_true == T2.goal_true  # other lookups go to the task (the oracle's noise model)
    with pytest.raises(AttributeError):
        v.no_such_attribute


def test_kitchen_task_model_rewards_reaching_the_goal_once(plan_states):
    m = KitchenTaskModel(T2)
    start, before_goal, goal = plan_states[0], plan_states[-2], plan_states[-1]
    assert not T2.is_success(before_goal) and T2.is_success(goal)
    states = [start, before_goal, goal]
    nxt = [plan_states[1], goal, goal]
    r = m.reward(states, np.zeros(3, int), nxt)
    assert r.dtype == np.float64 and r.tolist() == [0.0, 1.0, 0.0]  # goal -> goal earns nothing
    assert m.is_terminal(plan_states).tolist() == [False] * (len(plan_states) - 1) + [True]
    assert m.is_goal([goal, start]).tolist() == [True, False]


class _Spy:
    def __init__(self, result):
        self.calls = []
        self.result = result

    def score(self, observations, task):
        self.calls.append((list(observations), task))
        n = len(observations)
        return np.full(n, 0.25), np.full(n, 0.1)

    def distribution(self, observation, task, actions):
        self.calls.append((observation, task, actions))
        return self.result


def test_bound_scorer_passes_observations_and_the_view(plan_states):
    spy = _Spy(None)
    view = task_view(T2, "reworded")
    phi, u = BoundScorer(spy, view).score(plan_states[:3])
    assert phi.tolist() == [0.25] * 3 and u.tolist() == [0.1] * 3
    (obs, task), = spy.calls
    assert task is view and task.instruction == "reworded"
    assert all(isinstance(o, Observation) for o in obs)
    assert [o.state for o in obs] == plan_states[:3]


def test_bound_prior_asks_about_every_action(plan_states):
    probs = np.full(NUM_ACTIONS, 1.0 / NUM_ACTIONS)
    spy = _Spy((probs, 0.7))
    view = task_view(T2)
    p, h = BoundPrior(spy, view).distribution(plan_states[0])
    assert p is probs and h == 0.7
    (obs, task, actions), = spy.calls
    assert obs.state == plan_states[0] and task is view
    assert list(actions) == list(ACTIONS)


@pytest.mark.parametrize("name", ["learned", pytest.param("embedding", marks=pytest.mark.slow)])
def test_real_prior_reads_the_reworded_text(name, plan_states):
    from uamcts.models import make_prior

    prior = make_prior(name, entropy_unit="normalized")
    s = plan_states[0]
    p0, h0 = BoundPrior(prior, task_view(T2)).distribution(s)
    p1, h1 = BoundPrior(prior, task_view(T2, get_task("T4").instruction)).distribution(s)
    for p, h in ((p0, h0), (p1, h1)):
        assert p.shape == (NUM_ACTIONS,) and np.isclose(p.sum(), 1.0) and (p >= 0).all()
        assert 0.0 <= h <= 1.0 + 1e-9  # normalized entropy
    assert not np.allclose(p0, p1), "the prior ignored the instruction it was given"


def test_real_scorer_through_the_binding(plan_states):
    from uamcts.models import make_scorer

    scorer = make_scorer("oracle")
    phi, u = BoundScorer(scorer, task_view(T2, "anything at all")).score(
        [plan_states[0], plan_states[-1]])
    assert phi.shape == u.shape == (2,) and np.isfinite(phi).all() and np.isfinite(u).all()
    assert phi[1] > phi[0]  # the oracle reads the task's checklist, not the reworded text
