"""The one interface of every world the agent acts in, and the observers that watch it.

A world is where actions are executed: the physics kitchen (:class:`uamcts.skills.physics_world.
PhysicsWorld`, the "real world" of the evaluation) or the symbolic domain
(:class:`uamcts.sim.symbolic_world.SymbolicWorld`, no physics). Both have the same lifecycle,
in the manner of dm_control's composer:

* ``reset(task, seed) -> State``: a new episode (observers' ``initialise_episode``);
* ``step(action) -> (State, Outcome)``: one primitive (``before_primitive``, then
  ``after_substep`` once per physics step while it executes, in physics only, then
  ``after_primitive``);
* ``frame(camera, width, height)``: a picture, or None where the world has none;
* ``close()``.

Video capture, monitors and data collection plug in as :class:`WorldObserver` s instead of
patching the world; an observer changes nothing the world computes (the physics with and
without one is the same).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

from uamcts.domain.outcome import Outcome
from uamcts.domain.state import State


class WorldObserver:
    """Hooks into a world's lifecycle; each does nothing unless overridden."""

    def initialise_episode(self, world: "World", task: Any, seed: int, state: State) -> None:
        """After ``reset``: the episode's first observed state."""

    def before_primitive(self, world: "World", action: int) -> None:
        """Before ``step`` executes ``action`` (an index into the vocabulary's actions)."""

    def after_substep(self, world: "World", substep: int) -> None:
        """After each physics step of the executing primitive (``substep``: the steps taken in
        this primitive so far, from 1). Never called in a world without physics."""

    def after_primitive(self, world: "World", action: int, state: State, outcome: Outcome) -> None:
        """After ``step``: the state reached and the primitive's outcome."""


class World(ABC):
    """Where actions are executed (see the module docstring). Subclasses implement
    ``_reset`` and ``_step``; ``reset`` and ``step`` run the observers around them."""

    name: str = "world"

    def __init__(self) -> None:
        self._observers: list[WorldObserver] = []
        self._frame_recorder: FrameRecorder | None = None  # the one set_frame_callback installed

    # -- observers -------------------------------------------------------------------------
    @property
    def observers(self) -> tuple[WorldObserver, ...]:
        return tuple(self._observers)

    def add_observer(self, observer: WorldObserver) -> WorldObserver:
        """Attach ``observer`` (returned, for ``remove_observer`` later)."""
        if not isinstance(observer, WorldObserver):
            raise TypeError(f"an observer must be a WorldObserver, got {type(observer).__name__}")
        self._observers.append(observer)
        self._observers_changed()
        return observer

    def remove_observer(self, observer: WorldObserver) -> None:
        """Detach ``observer`` (nothing happens if it is not attached)."""
        if observer in self._observers:
            self._observers.remove(observer)
            self._observers_changed()

    def _observers_changed(self) -> None:
        """A world with sub-steps (physics) installs or removes its per-step hook here."""

    def set_frame_callback(self, callback, every: int = 50) -> None:
        """``callback(world)`` every ``every`` physics steps of execution (videos; never in a
        world without physics); None removes it. One :class:`FrameRecorder` observer."""
        recorder = None if callback is None else FrameRecorder(callback, every)
        if self._frame_recorder is not None:
            self.remove_observer(self._frame_recorder)
        self._frame_recorder = recorder
        if recorder is not None:
            self.add_observer(recorder)

    # -- the lifecycle ---------------------------------------------------------------------
    def reset(self, task: Any, seed: int) -> State:
        state = self._reset(task, int(seed))
        for o in self._observers:
            o.initialise_episode(self, task, int(seed), state)
        return state

    def step(self, action: int) -> tuple[State, Outcome]:
        action = int(action)
        for o in self._observers:
            o.before_primitive(self, action)
        state, outcome = self._step(action)
        for o in self._observers:
            o.after_primitive(self, action, state, outcome)
        return state, outcome

    @abstractmethod
    def _reset(self, task: Any, seed: int) -> State:
        """Start an episode of ``task`` from its initial conditions drawn with ``seed``."""

    @abstractmethod
    def _step(self, action: int) -> tuple[State, Outcome]:
        """Execute one primitive."""

    def frame(self, camera: str = "overview", width: int = 320, height: int = 240):
        """An RGB picture (``uint8[H, W, 3]``), or None in a world that has none."""
        return None

    @property
    def kitchen(self):
        """The physics kitchen, or None in a world without physics."""
        return None

    def close(self) -> None:
        """Release what the world holds (renderers, the simulation)."""

    def __enter__(self) -> "World":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class FrameRecorder(WorldObserver):
    """Calls ``callback(world)`` every ``every`` physics steps of execution: a video's frames.
    In a world without physics nothing moves between primitives, so it is never called."""

    def __init__(self, callback, every: int = 50) -> None:
        from uamcts.errors import ConfigError

        if int(every) < 1:
            raise ConfigError(f"every must be >= 1, got {every}")
        self.callback = callback
        self.every = int(every)

    def after_substep(self, world: World, substep: int) -> None:
        if substep % self.every == 0:
            self.callback(world)


__all__ = ["FrameRecorder", "World", "WorldObserver"]
