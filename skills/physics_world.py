"""``PhysicsWorld``: the physics kitchen as a world, the execution domain of the evaluation.

Every action is a real motion in MuJoCo (:class:`uamcts.skills.executor.Executor`), and its
failures are feasibility violations. The world's lifecycle and its observers are those of
:mod:`uamcts.domain.world`; here ``after_substep`` runs after every physics step of a primitive,
which is how videos are recorded without touching the motion code. The gymnasium environment
(:class:`uamcts.skills.env.KitchenEnv`) is a thin adapter over this class.
"""

from __future__ import annotations

from uamcts.sim.kitchen import Kitchen, KitchenConfig
from uamcts.domain.outcome import Outcome
from uamcts.sim.predicates import read_state
from uamcts.domain.state import State
from uamcts.domain.world import World, WorldObserver


class PhysicsWorld(World):
    """One kitchen (``kitchen``: its :class:`KitchenConfig`, which owns the layout, the robot and
    the physics step; None for the defaults) and the skills that move in it (``skills``: a
    :class:`~uamcts.skills.config.SkillConfig`). ``state`` is the last observed state,
    ``initial`` the episode's initial conditions, ``task`` its task."""

    name = "physics"

    def __init__(self, kitchen: KitchenConfig | None = None, skills=None):
        super().__init__()
        from uamcts.errors import ConfigError
        from uamcts.skills.config import SkillConfig

        if kitchen is None:
            kitchen = KitchenConfig()
        if not isinstance(kitchen, KitchenConfig):
            raise ConfigError(f"kitchen must be a KitchenConfig (layout, robot, timestep, ...), "
                              f"got {type(kitchen).__name__}")
        self._kitchen = Kitchen(kitchen)
        self.layout = kitchen.layout
        self.skill_config = skills or SkillConfig()
        # the grasp mode's physics options (the noslip solver by friction) from the start, so that
        # every reset settles the scene under the options its episode runs with, the first one
        # included (the executor, built on first use, would set them only at the first step)
        from uamcts.skills.grasp import configure

        configure(self._kitchen, self.skill_config.grasp_mode)
        self._executor = None
        self._renderers: dict[tuple[int, int], object] = {}
        self.task = None
        self.state: State | None = None
        self.initial = None

    @property
    def kitchen(self) -> Kitchen:
        return self._kitchen

    @property
    def executor(self):
        """The skill executor (built on first use: it holds the IK model)."""
        if self._executor is None:
            from uamcts.skills.executor import Executor

            self._executor = Executor(self._kitchen, self.skill_config)
            self._observers_changed()
        return self._executor

    def _observers_changed(self) -> None:
        # the per-step hook exists only while an observer wants sub-steps: the step loop of
        # every motion checks an empty list and nothing else
        if self._executor is None:
            return
        wanted = [o for o in self._observers
                  if type(o).after_substep is not WorldObserver.after_substep]
        self._executor.motion.substep_hooks = [
            (lambda steps, _o=o: _o.after_substep(self, steps)) for o in wanted]

    def add_observer(self, observer: WorldObserver) -> WorldObserver:
        if type(observer).after_substep is not WorldObserver.after_substep:
            self.executor  # the hook lives in the executor's motion: build it first
        return super().add_observer(observer)

    # -- the lifecycle ---------------------------------------------------------------------
    def _reset(self, task, seed: int) -> State:
        from uamcts.domain.tasks import get_task

        self.task = get_task(task) if isinstance(task, str) else task
        self.initial = self._kitchen.reset_task(self.task, int(seed))
        self.state = read_state(self._kitchen)
        return self.state

    def _step(self, action: int) -> tuple[State, Outcome]:
        from uamcts.errors import ConfigError
        from uamcts.skills.executor import resolve_action

        if self.state is None:
            raise ConfigError("call reset() before step()")
        outcome = self.executor.execute(resolve_action(int(action)))
        self.state = read_state(self._kitchen)
        return self.state, outcome

    @property
    def last_predicted(self):
        """The facts the executor's own rules predicted for the last primitive."""
        return None if self._executor is None else self._executor.last_predicted

    def frame(self, camera: str = "overview", width: int = 320, height: int = 240):
        from uamcts.sim.render import KitchenRenderer

        r = self._renderers.get((width, height))
        if r is None:
            r = self._renderers[(width, height)] = KitchenRenderer(self._kitchen, width, height)
        return r.render(camera)

    def close(self) -> None:
        for r in self._renderers.values():
            r.close()
        self._renderers.clear()


__all__ = ["PhysicsWorld"]
