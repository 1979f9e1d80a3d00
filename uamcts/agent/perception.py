"""What the agent plans from: the simulator's state (``privileged``) or its own belief (``learned``).

The world's ``step`` returns the simulator's state: that is the REFEREE's, used to judge
success. The agent's state comes from a :class:`Perception`:

* ``privileged``: the simulator's state itself (read from contacts, regions and joints), named
  so in every result;
* ``learned``: :class:`uamcts.models.perception.estimator.StateEstimator` on the robot's head and
  wrist cameras (RGB-D), its odometry and its memory of what it did. Physics world only.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from uamcts.agent.config import PERCEPTIONS
from uamcts.errors import ConfigError, UnknownNameError
from uamcts.domain.state import State



class Perception(ABC):
    """The agent's view of the world. ``reset`` after the world's reset, ``update`` after each
    step; both return the State the agent plans from."""

    name = "perception"
    label = ""

    @abstractmethod
    def reset(self, world, true_state: State) -> State:
        """The belief at the start of an episode."""

    @abstractmethod
    def update(self, world, action: int, outcome, true_state: State) -> State:
        """The belief after ``action`` ran with ``outcome``."""

    def uncertainty(self, fact_indices) -> float | None:
        """The belief's uncertainty over ``fact_indices`` (None: no belief is estimated)."""
        return None

    def close(self) -> None:
        pass


class PrivilegedPerception(Perception):
    name = "privileged"

    def __init__(self, world_name: str = "physics"):
        self.label = ("privileged: the state the agent plans from is read from the simulator "
                      "(contacts, regions, joints, object poses)" if world_name == "physics" else
                      "privileged: the symbolic world's own state")

    def reset(self, world, true_state: State) -> State:
        return true_state

    def update(self, world, action: int, outcome, true_state: State) -> State:
        return true_state


class LearnedPerception(Perception):
    """The robot's cameras through the trained perception network and the state estimator."""

    name = "learned"

    def __init__(self, checkpoint=None):
        from uamcts.models.perception.model import PerceptionModel

        self.model = PerceptionModel.load(checkpoint)
        self.label = (f"learned: head and wrist RGB-D cameras ({self.model.size} px), odometry and "
                      f"memory through the perception network ({self.model.path.parent.name})")
        self._cameras = None
        self._kitchen = None
        self.estimator = None

    def _bind(self, world) -> None:
        kitchen = getattr(world, "kitchen", None)
        if kitchen is None:
            raise ConfigError("learned perception needs the physics world: the symbolic world has "
                              "no cameras")
        if kitchen is not self._kitchen:
            from uamcts.models.perception.estimator import StateEstimator
            from uamcts.sim.cameras import RobotCameras

            self.close()
            self._cameras = RobotCameras(kitchen, self.model.size)
            self._kitchen = kitchen
            self.estimator = StateEstimator(self.model, self._cameras, kitchen)

    def reset(self, world, true_state: State) -> State:
        self._bind(world)
        return self.estimator.reset()

    def update(self, world, action: int, outcome, true_state: State) -> State:
        return self.estimator.update(int(action), bool(outcome.success))

    def uncertainty(self, fact_indices) -> float | None:
        return self.estimator.uncertainty(fact_indices)

    def close(self) -> None:
        if self._cameras is not None:
            self._cameras.close()
        self._cameras = None
        self._kitchen = None


def make_perception(name: str, world_name: str = "physics", checkpoint=None) -> Perception:
    if name == "privileged":
        return PrivilegedPerception(world_name)
    if name == "learned":
        if world_name != "physics":
            raise ConfigError("learned perception needs the physics world: the symbolic world "
                              "has no cameras")
        return LearnedPerception(checkpoint)
    raise UnknownNameError("perception", name, PERCEPTIONS)


def belief_errors(belief: State, truth: State) -> int:
    """Facts where the agent's belief differs from the simulator's (REFEREE: evaluation only)."""
    return int(np.count_nonzero(belief.facts != truth.facts))


def belief_diff(belief: State, truth: State) -> list[str]:
    """The facts the belief gets wrong: ``+f`` believed but false, ``-f`` true but not believed
    (REFEREE: evaluation only)."""
    from uamcts.domain.vocabulary import FACTS

    return [("+" if belief.facts[i] else "-") + FACTS[i].key
            for i in np.flatnonzero(belief.facts != truth.facts)]


__all__ = ["PERCEPTIONS", "LearnedPerception", "Perception", "PrivilegedPerception",
           "belief_diff", "belief_errors", "make_perception"]
