"""Where the agent's actions are executed: the physics kitchen, or the symbolic domain.

``physics`` is the execution domain of the paper's evaluation (the "real world"): every action is
a real motion in MuJoCo through :class:`uamcts.skills.env.KitchenEnv`, and its failures are
feasibility violations. ``symbolic`` executes the same actions in the symbolic domain
(:mod:`uamcts.scenes.domain`, features synthesised): no physics, for fast planner studies and
tests. Every result records which world it ran in.

A world has ``reset(task, seed) -> State``, ``step(action) -> (State, Outcome)``,
``frame(camera, width, height) -> uint8[H, W, 3] | None`` and ``close()``.
"""

from __future__ import annotations

from uamcts.errors import UnknownNameError
from uamcts.scenes.outcome import Outcome
from uamcts.scenes.state import State

WORLDS = ("physics", "symbolic")


class PhysicsWorld:
    name = "physics"

    def __init__(self, layout: str = "galley", robot: str = "Panda", skill_config=None,
                 timestep: float | None = None):
        from uamcts.skills.env import KitchenEnv

        # the agent enforces its own step limit; the environment's is set out of the way
        self.env = KitchenEnv(layout=layout, robot=robot, max_steps=10_000, skill_config=skill_config,
                              timestep=timestep)
        self._renderers: dict[tuple[int, int], object] = {}

    def reset(self, task, seed: int) -> State:
        _obs, info = self.env.reset(seed=int(seed), options={"task": task})
        return info["state"]

    def step(self, action: int) -> tuple[State, Outcome]:
        _obs, _r, _term, _trunc, info = self.env.step(int(action))
        return info["state"], info["outcome"]

    def set_frame_callback(self, callback, every: int = 50) -> None:
        """``callback(world)`` every ``every`` physics steps of execution (videos)."""
        self.env.set_frame_callback(None if callback is None else (lambda _k: callback(self)), every)

    def frame(self, camera: str = "overview", width: int = 320, height: int = 240):
        from uamcts.scenes.render import KitchenRenderer

        r = self._renderers.get((width, height))
        if r is None:
            r = self._renderers[(width, height)] = KitchenRenderer(self.env.kitchen, width, height)
        return r.render(camera)

    @property
    def kitchen(self):
        return self.env.kitchen

    def close(self) -> None:
        for r in self._renderers.values():
            r.close()
        self._renderers.clear()
        self.env.close()


class SymbolicWorld:
    """The symbolic domain as the execution world (no physics; labelled as such in results)."""

    name = "symbolic"

    def __init__(self, layout: str = "galley", robot: str = "Panda", skill_config=None,
                 timestep: float | None = None):
        from uamcts.models.world_model.sources import SymbolicSource

        self.layout = layout
        self.source = SymbolicSource()

    def reset(self, task, seed: int) -> State:
        return self.source.reset(task, self.layout, int(seed))

    def step(self, action: int) -> tuple[State, Outcome]:
        state, outcome, _ = self.source.step(int(action))
        return state, outcome

    def set_frame_callback(self, callback, every: int = 50) -> None:
        pass  # nothing moves: there are no frames

    def frame(self, camera: str = "overview", width: int = 320, height: int = 240):
        return None

    def close(self) -> None:
        pass


def make_world(name: str, layout: str = "galley", robot: str = "Panda", skill_config=None,
               timestep: float | None = None):
    """``timestep``: the physics step (None: the kitchen's default; the symbolic world has none)."""
    if name == "physics":
        return PhysicsWorld(layout, robot, skill_config, timestep)
    if name == "symbolic":
        return SymbolicWorld(layout, robot, skill_config)
    raise UnknownNameError("world", name, WORLDS)


__all__ = ["PhysicsWorld", "SymbolicWorld", "WORLDS", "make_world"]
