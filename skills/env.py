"""``KitchenEnv``: the physics kitchen as a gymnasium environment over discrete primitives.

* action space: ``Discrete(NUM_ACTIONS)`` over the type-legal action list of the vocabulary (not
  filtered by state: an infeasible action is tried in physics and comes back as a violation);
  ``env.action_text(i)`` is the text a language model reads;
* observation: ``{"facts": MultiBinary(NUM_FACTS), "features": Box(NUM_FEATURES)}``, plus
  ``"rgb"`` (``uint8[H, W, 3]``) when built with ``render_size``;
* reward: 1.0 on the step that reaches the task's goal, else 0.0; ``terminated`` on success,
  ``truncated`` at ``max_steps``;
* info: ``outcome`` (an :class:`Outcome`), ``state`` (the :class:`State`), ``success``,
  ``progress`` (checklist progress), ``violation`` (its value or None), ``initial`` (at reset).

Seeding: ``reset(seed=S)`` gives the same initial conditions and physics for the same S; the
task is chosen with ``options={"task": "T1"}`` (a Task or an id) or at construction.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from uamcts.errors import ConfigError
from uamcts.domain.state import NUM_FEATURES
from uamcts.domain.vocabulary import ACTIONS, NUM_ACTIONS, NUM_FACTS


class KitchenEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        task="T1",
        layout: str = "galley",
        robot: str = "Panda",
        max_steps: int = 60,
        render_size: int | None = None,
        camera: str = "overview",
        skill_config=None,
        render_mode: str | None = None,
        timestep: float | None = None,
    ):
        from uamcts.domain.tasks import get_task
        from uamcts.skills.physics_world import PhysicsWorld

        if max_steps <= 0:
            raise ConfigError(f"max_steps must be positive, got {max_steps}")
        self.task = get_task(task) if isinstance(task, str) else task
        from uamcts.sim.kitchen import KitchenConfig

        step = {} if timestep is None else {"timestep": float(timestep)}
        kitchen = KitchenConfig(layout=layout, robot=robot, **step)
        self.world = PhysicsWorld(kitchen, skill_config)
        self.max_steps = int(max_steps)
        self.render_size = render_size
        self.camera = camera
        self.render_mode = render_mode
        self._renderer = None
        obs = {
            "facts": spaces.MultiBinary(NUM_FACTS),
            "features": spaces.Box(-np.inf, np.inf, (NUM_FEATURES,), np.float32),
        }
        if render_size:
            obs["rgb"] = spaces.Box(0, 255, (render_size, render_size, 3), np.uint8)
        self.observation_space = spaces.Dict(obs)
        self.action_space = spaces.Discrete(NUM_ACTIONS)
        self.steps = 0
        self.state = None
        self.initial = None

    @property
    def kitchen(self):
        return self.world.kitchen

    @property
    def skill_config(self):
        return self.world.skill_config

    @property
    def executor(self):
        """The skill executor (built on first use)."""
        return self.world.executor

    # -- gymnasium API ---------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        from uamcts.domain.tasks import get_task

        if options and "task" in options:
            t = options["task"]
            self.task = get_task(t) if isinstance(t, str) else t
        if seed is None:
            seed = int(self.np_random.integers(0, 2**31 - 1))
        self.state = self.world.reset(self.task, int(seed))
        self.initial = self.world.initial
        self.steps = 0
        return self._obs(), {
            "state": self.state,
            "initial": self.initial,
            "progress": self.task.checklist_progress(self.state),
            "success": self.task.is_success(self.state),
        }

    def set_frame_callback(self, callback, every: int = 50) -> None:
        """Call ``callback(kitchen)`` every ``every`` physics steps while primitives execute (for
        videos); ``None`` removes it. The physics is the same with or without it."""
        self.world.set_frame_callback(None if callback is None else (lambda w: callback(w.kitchen)),
                                      every)

    def step(self, action):
        from uamcts.skills.executor import resolve_action

        if self.state is None:
            raise ConfigError("call reset() before step()")
        a = resolve_action(int(action) if isinstance(action, (int, np.integer)) else action)
        self.state, outcome = self.world.step(a.index)
        self.steps += 1
        success = bool(self.task.is_success(self.state))
        truncated = not success and self.steps >= self.max_steps
        info = {
            "outcome": outcome,
            "state": self.state,
            "success": success,
            "progress": self.task.checklist_progress(self.state),
            "violation": outcome.violation.value if outcome.violation else None,
            "action": a.name,
            "predicted_facts": self.world.last_predicted,
        }
        return self._obs(), 1.0 if success else 0.0, success, truncated, info

    def render(self):
        return self._frame(self.render_size or 256)

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        self.world.close()

    # -- helpers ---------------------------------------------------------------------------
    @staticmethod
    def action_text(index: int) -> str:
        return ACTIONS[int(index)].text

    def _frame(self, size: int) -> np.ndarray:
        from uamcts.sim.render import KitchenRenderer

        if self._renderer is None or self._renderer._renderer.width != size:
            if self._renderer is not None:
                self._renderer.close()
            self._renderer = KitchenRenderer(self.kitchen, size)
        return self._renderer.render(self.camera)

    def _obs(self) -> dict:
        obs = {
            "facts": self.state.facts.astype(np.int8),
            "features": self.state.features.copy(),
        }
        if self.render_size:
            obs["rgb"] = self._frame(self.render_size)
        return obs
