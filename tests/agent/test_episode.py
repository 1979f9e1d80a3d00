"""The closed loop (Algorithm 1) in the symbolic world: results, determinism, the reworded
instruction, remembered failures, the end of an episode; one physics episode (slow)."""

from __future__ import annotations

import dataclasses
import json
from collections import Counter

import numpy as np
import pytest

from agent_helpers import (FULL, WM, FailingWorld, RecordingWorld, initial_station, station_task,
                           strip_wall)
from uamcts.agent import FEASIBILITY_KINDS, Agent, AgentConfig, EpisodeResult, StepRecord
from uamcts.agent.worlds import SymbolicWorld
from uamcts.errors import UnknownNameError
from uamcts.domain.outcome import Violation
from uamcts.domain.tasks import get_task
from uamcts.domain.vocabulary import ACTIONS, NUM_ACTIONS

STEP_FIELDS = {f.name for f in dataclasses.fields(StepRecord)}
END_REASONS = {"success", "step_limit", "unrecoverable"}


def _record(agent, monkeypatch, world_cls=RecordingWorld, **kw):
    """Run the agent's episodes in a wrapper that records states and outcomes."""
    w = world_cls(SymbolicWorld(agent.config.layout), **kw)
    monkeypatch.setattr(agent, "_world", w)
    return w


@pytest.fixture(scope="module")
def full_result(full_agent):
    return full_agent.run_episode("T2", 0)


@pytest.fixture(scope="module")
def wm_result(wm_agent):
    return wm_agent.run_episode("T2", 0)


# -- what a result holds ---------------------------------------------------------------------
@pytest.mark.parametrize("which", ["full", "wm"])
def test_result_has_every_field(which, full_result, wm_result):
    r = full_result if which == "full" else wm_result
    cfg = FULL if which == "full" else WM
    assert isinstance(r, EpisodeResult)
    assert (r.task, r.method, r.seed, r.world, r.layout, r.robot) == (
        "T2", cfg.method, 0, "symbolic", "galley", "Panda")
    assert r.config_hash == cfg.config_hash() and r.instruction == get_task("T2").instruction
    assert r.end_reason in END_REASONS and r.success == (r.end_reason == "success")
    assert 1 <= r.steps == len(r.trace) <= cfg.max_steps
    if not r.success and r.end_reason == "step_limit":
        assert r.steps == cfg.max_steps
    assert r.simulations == sum(s.simulations for s in r.trace)
    kinds = Counter(s.violation for s in r.trace if s.violation)
    assert r.violation_kinds == dict(kinds) and r.violations == sum(kinds.values())
    assert r.feasibility_violations == sum(n for k, n in kinds.items() if k in FEASIBILITY_KINDS)
    assert r.sim_time_s == 0.0  # no physics
    assert r.wall_time_s >= r.plan_wall_s + r.exec_wall_s - 1e-6 > 0
    assert r.backends["world"] == "symbolic" and "world_model" in r.backends
    # the symbolic world is judged on its own facts: no simulator, nothing privileged
    assert "physics" not in r.backends["referee"] and "privileged" not in r.backends["referee"]
    assert ("scorer" in r.backends) == cfg.uses_scorer and ("prior" in r.backends) == cfg.uses_prior

    for i, s in enumerate(r.trace):
        assert isinstance(s, StepRecord) and set(s.to_dict()) == STEP_FIELDS
        assert s.step == i and 0 <= s.action < NUM_ACTIONS
        assert s.action_name == ACTIONS[s.action].name
        assert isinstance(s.success, bool) and isinstance(s.imagined_match, bool)
        assert (s.violation is None) == s.success
        assert s.violation is None or s.violation in {v.value for v in Violation}
        assert isinstance(s.detail, str) and isinstance(s.stop_reason, str) and s.stop_reason
        assert 0 <= s.simulations <= cfg.num_simulations
        assert s.visits >= 0  # N(root, a) may include visits of a reused subtree
        assert 0.0 <= s.p_success <= 1.0 and s.u_wm >= 0.0
        assert 0.0 <= s.progress <= 1.0
        assert s.physics_steps == 0 and s.plan_wall_s > 0 and s.exec_wall_s >= 0
        assert s.q is None or np.isfinite(s.q)
        if cfg.uses_scorer:
            assert 0.0 <= s.phi <= 1.0 and s.u_vlm >= 0.0
        else:
            assert s.phi is None and s.u_vlm is None
        if cfg.uses_prior:
            assert 0.0 <= s.prior <= 1.0 and s.u_pi >= 0.0
        else:
            assert s.prior is None and s.u_pi is None


def test_result_json_round_trip(full_result):
    d = json.loads(json.dumps(full_result.to_dict()))
    assert EpisodeResult.from_dict(d) == full_result
    short = full_result.to_dict(trace=False)
    assert "trace" not in short and short["steps"] == full_result.steps


def test_progress_and_success_are_the_referees(full_agent, monkeypatch):
    w = _record(full_agent, monkeypatch)
    task = get_task("T3")
    r = full_agent.run_episode(task, 1)
    assert len(w.steps) == r.steps
    for rec, (before, a, outcome, after) in zip(r.trace, w.steps):
        assert rec.action == a and rec.success == outcome.success
        assert rec.progress == task.checklist_progress(after)
        assert rec.imagined_match in (True, False)
    assert r.success == task.is_success(w.steps[-1][3])


def test_on_step_and_keep_trees(wm_agent):
    seen = []
    r = wm_agent.run_episode("T1", 0, on_step=lambda rec, world: seen.append((rec, world.name)),
                             keep_trees=True)
    assert [s for s, _ in seen] == r.trace and {n for _, n in seen} == {"symbolic"}
    assert len(wm_agent.trees) == r.steps
    assert wm_agent.first_search is not None and wm_agent.initial_state is not None
    assert int(wm_agent.first_search.action) == r.trace[0].action


def test_keep_trees_keeps_one_tree_per_decision(wm_agent):
    assert wm_agent.config.planner_config().reuse_subtree  # the agent's default
    r = wm_agent.run_episode("T1", 0, keep_trees=True)
    assert r.steps >= 2 and any(s.stop_reason == "reused" or s.success for s in r.trace)
    trees = wm_agent.trees
    assert len({id(t) for t in trees}) == len(trees)
    t0 = trees[0]
    root = t0.edges[t0.root]
    assert root.n.index(max(root.n)) == r.trace[0].action


def test_unknown_task_raises(wm_agent):
    with pytest.raises(UnknownNameError, match="unknown task 'T9'"):
        wm_agent.run_episode("T9", 0)


# -- determinism ----------------------------------------------------------------------------
def test_same_seed_same_trace(full_agent, full_result):
    # the same agent after other episodes, and a fresh agent: identical but for wall times
    full_agent.run_episode("T4", 3)
    again = full_agent.run_episode("T2", 0)
    assert strip_wall(again.to_dict()) == strip_wall(full_result.to_dict())
    fresh = Agent(FULL)
    try:
        assert strip_wall(fresh.run_episode("T2", 0).to_dict()) == strip_wall(full_result.to_dict())
    finally:
        fresh.close()


def test_other_seed_other_episode(wm_agent, wm_result):
    other = wm_agent.run_episode("T2", 2)
    assert other.seed == 2
    assert wm_agent.initial_state != SymbolicWorld().reset(get_task("T2"), 0)


# -- the reworded instruction -----------------------------------------------------------------
class _Spy:
    """Records the instruction each backend call receives, then delegates."""

    def __init__(self, inner):
        self.inner, self.seen = inner, []
        for k in ("name", "label"):
            if hasattr(inner, k):
                setattr(self, k, getattr(inner, k))

    def score(self, observations, task):
        self.seen.append(task.instruction)
        return self.inner.score(observations, task)

    def distribution(self, observation, task, actions):
        self.seen.append(task.instruction)
        return self.inner.distribution(observation, task, actions)


def test_instruction_reaches_the_models_but_success_is_the_tasks(full_agent, monkeypatch):
    # the agent plans for what it was told (a hot apple); the referee judges T2's goal
    text = "please heat the apple in the microwave"
    prior, scorer = _Spy(full_agent.prior), _Spy(full_agent.scorer)
    monkeypatch.setattr(full_agent, "prior", prior)
    monkeypatch.setattr(full_agent, "scorer", scorer)
    w = _record(full_agent, monkeypatch)
    task = get_task("T2")
    r = full_agent.run_episode(task, 0, instruction=text)
    assert prior.seen and set(prior.seen) == {text}
    assert scorer.seen and set(scorer.seen) == {text}
    assert r.instruction == text and r.task == "T2"
    assert r.goal["true"] == ["hot(apple)"] and r.goal_correct is False
    # judged by T2's goal and checklist on the observed facts, never by the text
    assert r.success == task.is_success(w.steps[-1][3])
    assert [s.progress for s in r.trace] == [task.checklist_progress(a) for *_x, a in w.steps]


def test_instruction_changes_what_the_prior_says(full_agent, full_result):
    r = full_agent.run_episode("T2", 0, instruction=get_task("T4").instruction)
    first, base = r.trace[0], full_result.trace[0]
    assert (first.u_pi, first.prior, first.action) != (base.u_pi, base.prior, base.action)


def test_reworded_instruction_can_succeed(wm_agent):
    # a task one navigate away, told in other words: the agent plans for the goal it reads
    seed = 2
    here = initial_station(SymbolicWorld().reset(get_task("T2"), seed))
    there = "sink" if here != "sink" else "fridge"
    text = f"head over to the {there} and wait there"
    r = wm_agent.run_episode(station_task(there), seed, instruction=text)
    assert r.success and r.end_reason == "success" and r.trace[-1].progress == 1.0
    assert r.trace[-1].action_name == f"navigate({there})"
    assert r.instruction == text and r.goal_correct is True


def test_an_instruction_not_understood_ends_the_episode_at_once(wm_agent):
    r = wm_agent.run_episode("T2", 0, instruction="go somewhere nice")
    assert r.end_reason == "not_understood" and r.steps == 0 and r.goal is None
    assert not r.success and r.goal_confidence == 0.0


def test_the_agent_stops_when_it_believes_it_is_done(wm_agent):
    # it is told to be at the sink, the referee wants the fridge: once at the sink it stops
    seed = 2
    here = initial_station(SymbolicWorld().reset(get_task("T2"), seed))
    told, truth = ("sink", "fridge") if here not in ("sink", "fridge") else (
        ("drawer", "cabinet") if here not in ("drawer", "cabinet") else ("stove", "cabinet"))
    r = wm_agent.run_episode(station_task(truth), seed, instruction=f"go to the {told}")
    assert r.end_reason == "believed_done" and not r.success
    assert r.trace[-1].action_name == f"navigate({told})"


def test_success_at_reset_takes_no_step(wm_agent):
    here = initial_station(SymbolicWorld().reset(get_task("T2"), 0))
    r = wm_agent.run_episode(station_task(here), 0)
    assert r.success and r.end_reason == "success"
    assert r.steps == 0 and r.trace == [] and r.simulations == 0


# -- remembered failures --------------------------------------------------------------------
@pytest.mark.parametrize("retry_limit", [0, 1, 2])
def test_failed_action_is_not_retried_beyond_the_limit(retry_limit, monkeypatch):
    agent = Agent(WM.replace(retry_limit=retry_limit, max_steps=6))
    try:
        w = _record(agent, monkeypatch, FailingWorld)
        r = agent.run_episode("T2", 0)
    finally:
        agent.close()
    assert r.steps == 6 and not r.success and r.end_reason == "step_limit"
    assert {s[0].key for s in w.steps} == {w.initial.key}  # always the same observed facts
    tries = Counter(s.action for s in r.trace)
    assert max(tries.values()) <= retry_limit + 1, tries
    assert r.violations == r.feasibility_violations == 6
    assert r.violation_kinds == {"precondition": 6}


def test_failures_are_remembered_per_observed_facts(full_agent, monkeypatch):
    # in a real episode: no (observed facts, action) pair fails more than retry_limit + 1 times
    w = _record(full_agent, monkeypatch)
    for seed in range(3):
        full_agent.run_episode("T5", seed)
        fails = Counter((before.key, a) for before, a, outcome, _ in w.steps if not outcome.success)
        assert not fails or max(fails.values()) <= full_agent.config.retry_limit + 1


@pytest.mark.slow
def test_every_action_failed_is_unrecoverable(monkeypatch):
    # every action fails and keeps the facts, so each is tried once: the no-op and revisit
    # masks only narrow the choice, and the no-ops are tried last, not never
    agent = Agent(WM.replace(retry_limit=0, max_steps=NUM_ACTIONS + 5))
    try:
        _record(agent, monkeypatch, FailingWorld)
        r = agent.run_episode("T2", 0)
    finally:
        agent.close()
    assert r.end_reason == "unrecoverable" and r.steps == NUM_ACTIONS
    assert sorted(s.action for s in r.trace) == list(range(NUM_ACTIONS))


def test_unreachable_goal_after_a_failure_ends_the_episode(wm_agent, monkeypatch):
    import uamcts.agent.episode as episode

    _record(wm_agent, monkeypatch, FailingWorld)
    monkeypatch.setattr(episode, "_goal_reachable", lambda state, task: False)
    r = wm_agent.run_episode("T2", 0)
    assert r.steps == 1 and r.end_reason == "unrecoverable" and not r.success


@pytest.mark.parametrize("kind, feasibility", [(Violation.SIM_UNSTABLE, 0), (Violation.DROP, 1)])
def test_violation_kinds(kind, feasibility, wm_agent, monkeypatch):
    _record(wm_agent, monkeypatch, FailingWorld, violation=kind)
    r = wm_agent.run_episode("T2", 0)
    assert r.violation_kinds == {kind.value: r.steps}
    assert r.feasibility_violations == feasibility * r.steps
    if kind is Violation.SIM_UNSTABLE:  # the simulation is gone: the episode ends there
        assert r.steps == 1 and r.end_reason == "unrecoverable"


def test_default_step_limit_is_twice_the_optimal_plan_plus_ten(monkeypatch):
    import uamcts.agent.episode as episode

    assert episode._optimal_length(get_task("T2"), "galley", 0) == _optimal(get_task("T2"), 0)
    monkeypatch.setattr(episode, "_optimal_length", lambda task, layout, seed: 1)
    agent = Agent(WM.replace(max_steps=None))
    try:
        _record(agent, monkeypatch, FailingWorld)
        r = agent.run_episode("T2", 0)
    finally:
        agent.close()
    assert r.steps == 12 and r.end_reason == "step_limit"


def _optimal(task, seed):
    from uamcts.domain.initial import sample_initial
    from uamcts.domain.astar import search

    return search(sample_initial(task, "galley", np.random.default_rng(seed)).facts(), task).length


# -- physics --------------------------------------------------------------------------------
@pytest.mark.slow
def test_physics_episode():
    agent = Agent(AgentConfig(world="physics", num_simulations=8, max_steps=2))
    try:
        r = agent.run_episode("T3", 0)
    finally:
        agent.close()
    assert r.world == "physics" and r.backends["world"] == "physics"
    assert "privileged" in r.backends["referee"]  # success read from the simulator, and said so
    assert 1 <= r.steps <= 2 and r.sim_time_s > 0
    for s in r.trace:
        assert set(s.to_dict()) == STEP_FIELDS
        if s.success:
            assert s.physics_steps > 0, s  # a real motion was executed
    assert sum(s.physics_steps for s in r.trace) > 0
    assert sum(s.physics_steps for s in r.trace) * 0.004 == pytest.approx(r.sim_time_s, rel=0.01)


@pytest.mark.slow
def test_the_agents_kitchen_steps_at_the_configured_step():
    for timestep, expected in ((None, 0.004), (0.002, 0.002)):
        agent = Agent(AgentConfig(world="physics", timestep=timestep))
        try:
            assert agent.world().kitchen.model.opt.timestep == expected
        finally:
            agent.close()


# -- actions imagined to change nothing --------------------------------------------------------
def test_no_op_mask_marks_actions_imagined_to_keep_the_facts():
    from uamcts.agent.episode import _no_op_mask

    s = SymbolicWorld().reset(get_task("T4"), 0)
    other = SymbolicWorld().reset(get_task("T1"), 3)
    assert other.key != s.key
    np.testing.assert_array_equal(_no_op_mask([s, other, s], s), [False, True, False])


@pytest.mark.slow
def test_no_op_mask_removes_the_double_close_of_t4():
    # T4 seed 139 at the Table I budget: the learned prior still favours close(fridge) and
    # close(drawer) right after they succeeded, and the world model gives them p 0.18-0.83; with
    # the mask off the agent executes such an action (a precondition violation), with it none
    cfg = AgentConfig(world="symbolic", method="full")
    results = {}
    for mask in (False, True):
        agent = Agent(cfg.replace(mask_no_ops=mask))
        try:
            results[mask] = agent.run_episode("T4", 139)
        finally:
            agent.close()
    assert results[False].violation_kinds.get("precondition", 0) >= 1
    assert results[True].violations == 0 and results[True].success


def test_the_agents_masks_narrow_the_choice_but_never_empty_it():
    from uamcts.agent.episode import _narrowed

    legal = np.array([True, True, False])
    np.testing.assert_array_equal(_narrowed(legal, np.array([False, True, True])),
                                  [False, True, False])
    np.testing.assert_array_equal(_narrowed(legal, np.array([False, False, True])), legal)


def test_every_result_names_what_the_agent_is_given_that_a_robot_would_not_have():
    from uamcts.agent import Agent
    from uamcts.agent.episode import _grasp_label

    sym = Agent(dataclasses.replace(WM, world="symbolic")).backends()
    assert sym["perception"].startswith("privileged") and "grasp" not in sym
    assert "privileged" in sym["referee"] or "evaluation only" in sym["referee"]
    # physics, without building the kitchen: the labels come from the configuration
    phys = Agent(dataclasses.replace(WM, world="physics")).backends()
    assert phys["perception"].startswith("privileged") and "simulator" in phys["perception"]
    # friction by default; the weld only when asked for, and named a simulator assist
    assert phys["grasp"] == _grasp_label("physical") and "friction" in phys["grasp"]
    weld = Agent(dataclasses.replace(WM, world="physics", grasp="assisted")).backends()
    assert weld["grasp"] == _grasp_label("assisted") and "simulator assist" in weld["grasp"]
    assert dataclasses.replace(WM, world="physics", grasp="assisted").config_hash() != \
        dataclasses.replace(WM, world="physics").config_hash()
    # the weld, the default of every configuration kept before, is not hashed, so they keep
    # their hashes; the default friction hashes as the runs that named it
    assert "grasp" not in dataclasses.replace(WM, world="physics", grasp="assisted").to_dict()
    assert dataclasses.replace(WM, world="physics").to_dict()["grasp"] == "physical"
    assert "grasp" not in dataclasses.replace(WM, world="symbolic").to_dict()
