"""Helpers shared by the agent tests: wall-time stripping, scripted worlds, tiny tasks."""

from __future__ import annotations

import dataclasses

from uamcts.agent import AgentConfig
from uamcts.domain.outcome import Outcome, Violation
from uamcts.domain.astar import goal_from_literals
from uamcts.domain.tasks import Subgoal, get_task

#: the agents of the tests: tiny budgets (the tests check the loop, not the planner's quality)
FULL = AgentConfig(world="symbolic", method="full", num_simulations=8, max_steps=4)
WM = AgentConfig(world="symbolic", method="wm", num_simulations=8, max_steps=4)

#: measured, not part of what happened: never compared
#: fields that depend on the machine's speed or on what the process did before (the backends'
#: cache hits and calls depend on the episodes the worker ran earlier), not on the episode
EPISODE_WALL = ("wall_time_s", "plan_wall_s", "exec_wall_s", "backend_usage")
STEP_WALL = ("plan_wall_s", "exec_wall_s")


def strip_wall(d: dict) -> dict:
    """An episode dict (result or results.jsonl row) without its wall-time fields."""
    out = {k: v for k, v in d.items() if k not in EPISODE_WALL}
    if "trace" in out:
        out["trace"] = [{k: v for k, v in (s if isinstance(s, dict) else s.to_dict()).items()
                         if k not in STEP_WALL} for s in out["trace"]]
    return out


class RecordingWorld:
    """Wraps a world and records what happened: ``states[0]`` the reset state, then one
    ``(before, action, outcome, after)`` per step."""

    def __init__(self, inner):
        self.inner = inner
        self.name = inner.name
        self.initial = None
        self.steps: list[tuple] = []
        self._state = None

    def reset(self, task, seed):
        self._state = self.initial = self.inner.reset(task, seed)
        self.steps = []
        return self._state

    def step(self, action):
        before = self._state
        after, outcome = self.inner.step(action)
        self.steps.append((before, int(action), outcome, after))
        self._state = after
        return after, outcome

    def set_frame_callback(self, callback, every=50):
        self.inner.set_frame_callback(callback, every)

    def frame(self, *a, **k):
        return self.inner.frame(*a, **k)

    def close(self):
        self.inner.close()


class FailingWorld(RecordingWorld):
    """Every action fails (the facts do not change) with ``violation``."""

    def __init__(self, inner, violation: Violation = Violation.PRECONDITION):
        super().__init__(inner)
        self.violation = violation

    def step(self, action):
        before = self._state
        outcome = Outcome(False, self.violation, "scripted failure")
        self.steps.append((before, int(action), outcome, before))
        return before, outcome


def station_task(station: str, base: str = "T2"):
    """``base`` (its scenario and id) with the goal "be at ``station``": one navigate away."""
    lit = f"at({station})"
    return dataclasses.replace(get_task(base), goal=goal_from_literals([lit]),
                               checklist=(Subgoal(f"be at the {station}", (lit,)),))


def initial_station(state) -> str:
    at = [f for f in state.true_facts() if f.startswith("at(")]
    assert len(at) == 1, at
    return at[0][3:-1]
