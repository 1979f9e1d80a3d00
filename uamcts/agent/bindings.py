"""Bindings from the kitchen and the models to the planner's protocols.

The planner (:mod:`uamcts.planner`) is task-agnostic: it calls ``scorer.score(states)``,
``prior.distribution(state)`` and ``task.reward / is_terminal``. The models of
:mod:`uamcts.models` take an observation *and* the task. These small adapters bind one task (its
instruction possibly reworded by the user) to each model for one episode.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from uamcts.domain.state import State
from uamcts.domain.tasks import Task
from uamcts.domain.vocabulary import ACTIONS


@dataclass(frozen=True)
class TaskView:
    """What the models are told about the task: its instruction and nothing privileged.

    ``task`` is kept for scorers that are *named* privileged (the oracle reads its checklist);
    every other backend only reads ``instruction``. ``--instruction`` rewords the text while
    success is still judged by ``task``.
    """

    task: Task
    instruction: str
    #: the goal the agent's grounder read from the instruction (None: not grounded); learned
    #: backends read it instead of parsing the text themselves
    understood_goal: Any = None

    def checklist_progress(self, state) -> float:  # the oracle's privileged channel
        return self.task.checklist_progress(state)

    @property
    def id(self) -> str:
        return self.task.id

    def __getattr__(self, name: str) -> Any:
        if name.startswith("__") or name in ("task", "understood_goal"):
            raise AttributeError(name)
        # relevant-object lookups of the oracle's noise model (goal literals, scenario) go to the
        # task; nothing here is used by non-privileged backends.
        return getattr(self.task, name)


def task_view(task: Task, instruction: str | None = None, understood_goal=None) -> TaskView:
    return TaskView(task, instruction if instruction else task.instruction, understood_goal)


class KitchenTaskModel:
    """The planner's ``TaskModel``: reward 1 on the transition that reaches the goal, terminal there.

    The goal is the one the agent understood from the instruction (a
    :class:`uamcts.domain.astar.Goal`), tested on the (imagined) facts: the reward the paper's
    MCTS maximises. It is never the task's own goal, which only the referee knows. Progress
    shaping comes from the scorer, not from here.
    """

    def __init__(self, goal, uncertainty: float = 0.0):
        from uamcts.domain.tasks import Task as _Task

        self.goal = goal.goal if isinstance(goal, _Task) else goal
        #: u_goal, read by a planner with lambda_goal > 0
        self.uncertainty = float(uncertainty)

    def _goal(self, states: Sequence[State]) -> np.ndarray:
        g = self.goal
        return np.fromiter((g.satisfied(s.facts) for s in states), dtype=bool, count=len(states))

    def reward(self, states, actions, next_states) -> np.ndarray:
        before = self._goal(states)
        after = self._goal(next_states)
        return (after & ~before).astype(np.float64)

    def is_terminal(self, states) -> np.ndarray:
        return self._goal(states)

    def is_goal(self, states) -> np.ndarray:
        return self._goal(states)


class BoundScorer:
    """``ProgressScorer`` protocol over a :class:`uamcts.models.ScorerBackend` and one task.

    A scorer that reads pixels (``accepts_images``) is shown each state, imagined or observed, as
    rendered by ``renderer`` (an :class:`uamcts.sim.imagine.ImaginedRenderer`: the State
    written into a scratch copy of the kitchen).
    """

    def __init__(self, scorer, view: TaskView, renderer=None, camera: str = "overview",
                 frames=None):
        self.scorer = scorer
        self.view = view
        self.renderer = renderer if getattr(scorer, "accepts_images", False) else None
        self.camera = camera
        self.frames = frames if getattr(scorer, "accepts_frames", False) else None

    def score(self, states: Sequence[State]) -> tuple[np.ndarray, np.ndarray]:
        from uamcts.models.observation import Observation

        if self.frames is not None and getattr(self.scorer, "available", True):
            obs = []
            for s in states:
                frames, frames_id = self.frames.frames(s)
                obs.append(Observation(s, frames=frames, frames_id=frames_id))
            return self.scorer.score(obs, self.view)
        # a scorer whose breaker is open answers by its fallback: rendering its frames is wasted
        if self.renderer is None or not getattr(self.scorer, "available", True):
            return self.scorer.score([Observation(s) for s in states], self.view)
        obs = [Observation(s, rgb=self.renderer.render(s, self.camera)) for s in states]
        return self.scorer.score(obs, self.view)


class FrameSource:
    """The robot's camera frames of a state, for a scorer that reads frames.

    The state the agent observed now is shown the real capture of the robot's cameras in the
    live kitchen; any other state (imagined by the world model) is written into a scratch
    kitchen (:class:`uamcts.sim.imagine.ImaginedRenderer`) and captured by the same cameras
    there. Call :meth:`observe` after every observation."""

    def __init__(self, kitchen, size: int):
        from uamcts.sim.cameras import RobotCameras
        from uamcts.sim.imagine import ImaginedRenderer

        self.kitchen = kitchen
        self.live = RobotCameras(kitchen, size)
        self.imagined = ImaginedRenderer(like=kitchen, width=16)
        self.imagined_cameras = RobotCameras(self.imagined.kitchen, size)
        self._observed = None
        self._capture = None
        self._count = 0

    def observe(self, state: State) -> None:
        self._observed = state.key
        self._capture = None
        self._count += 1
        self.imagined.copy_episode(self.kitchen)

    def frames(self, state: State):
        """``(Frames, frames_id)`` of ``state``."""
        if state.key == self._observed:
            if self._capture is None:
                self._capture = self.live.capture()
            return self._capture, f"live:{self._count}"
        self.imagined.write(state)
        return self.imagined_cameras.capture(), "imagined"

    def close(self) -> None:
        self.live.close()
        self.imagined_cameras.close()
        self.imagined.close()


class BoundPrior:
    """``Prior`` protocol over a :class:`uamcts.models.PriorBackend` and one task, over all actions."""

    def __init__(self, prior, view: TaskView):
        self.prior = prior
        self.view = view

    def distribution(self, state: State) -> tuple[np.ndarray, float]:
        from uamcts.models.observation import Observation

        return self.prior.distribution(Observation(state), self.view, ACTIONS)


class ExperiencedWorldModel:
    """The world model, corrected by what the agent has seen fail in the world.

    ``failed[state.key][action]`` counts real failures of ``action`` from those observed facts;
    once it exceeds ``retry_limit`` the imagination agrees with experience: the action keeps the
    state and succeeds with probability 0. Nothing is learned; the network is untouched. Without
    this, a model that is confidently wrong (a full sink basin it believes empty) sends the agent
    round the same loop: go away, come back, try the imagined shortcut again.
    """

    def __init__(self, world_model, failed: dict, retry_limit: int):
        self.world_model = world_model
        self.failed = failed
        self.retry_limit = int(retry_limit)
        self.num_actions = world_model.num_actions
        self.source = getattr(world_model, "source", "unknown")

    def step(self, states, actions):
        nxt, p, u = self.world_model.step(states, actions)
        if not self.failed:
            return nxt, p, u
        failed, limit = self.failed, self.retry_limit
        acts = np.asarray(actions).reshape(-1)
        p = np.array(p, dtype=np.float64, copy=True)
        nxt = list(nxt)
        for i, s in enumerate(states):
            seen = failed.get(s.key)
            if seen and seen.get(int(acts[i]), 0) > limit:
                p[i] = 0.0
                nxt[i] = s
        return nxt, p, u


__all__ = ["BoundPrior", "BoundScorer", "ExperiencedWorldModel", "KitchenTaskModel", "TaskView",
           "task_view"]
