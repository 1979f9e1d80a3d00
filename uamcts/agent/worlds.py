"""Where the agent's actions are executed: the physics kitchen, or the symbolic domain.

``physics`` is the execution domain of the paper's evaluation (the "real world"): every action is
a real motion in MuJoCo (:class:`uamcts.skills.physics_world.PhysicsWorld`), and its failures are
feasibility violations. ``symbolic`` executes the same actions in the symbolic domain
(:class:`uamcts.sim.symbolic_world.SymbolicWorld`, features synthesised): no physics, for fast
planner studies and tests. Every result records which world it ran in.

Both implement :class:`uamcts.domain.world.World`: ``reset(task, seed) -> State``,
``step(action) -> (State, Outcome)``, ``frame(camera, width, height) -> uint8[H, W, 3] | None``,
``close()``, and observers (:class:`uamcts.domain.world.WorldObserver`) for videos and monitors.
"""

from __future__ import annotations

from uamcts.errors import UnknownNameError
from uamcts.sim.symbolic_world import SymbolicWorld
from uamcts.domain.world import FrameRecorder, World, WorldObserver

WORLDS = ("physics", "symbolic")


def make_world(name: str, kitchen=None, skills=None) -> World:
    """The world ``name`` of the kitchen ``kitchen`` (a :class:`uamcts.sim.kitchen.KitchenConfig`:
    layout, robot, physics step; None for the defaults) with the skills ``skills`` (a
    :class:`uamcts.skills.config.SkillConfig`, physics only). The symbolic world reads only the
    layout."""
    if name == "physics":
        from uamcts.skills.physics_world import PhysicsWorld

        return PhysicsWorld(kitchen, skills)
    if name == "symbolic":
        from uamcts.domain.layout_names import DEFAULT_LAYOUT

        return SymbolicWorld(DEFAULT_LAYOUT if kitchen is None else kitchen.layout)
    raise UnknownNameError("world", name, WORLDS)


def __getattr__(name: str):
    # PhysicsWorld by its old address, without importing the skills for the symbolic world
    if name == "PhysicsWorld":
        from uamcts.skills.physics_world import PhysicsWorld

        return PhysicsWorld
    raise AttributeError(name)


__all__ = ["FrameRecorder", "PhysicsWorld", "SymbolicWorld", "WORLDS", "World", "WorldObserver",
           "make_world"]
