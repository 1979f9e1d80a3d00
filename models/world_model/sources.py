"""Transition sources: where collected transitions come from.

A source has ``name``, ``reset(task, layout, seed) -> State`` and ``step(action) -> (State,
Outcome, done)``: a world (:mod:`uamcts.domain.world`) per layout, behind one object, since a
collection's episodes move between layouts.

``symbolic``
    The symbolic domain with synthesised features
    (:class:`uamcts.sim.symbolic_world.SymbolicWorld`, whose docstring says how the features
    are made). Datasets and checkpoints made from it are labelled ``source: symbolic``.
``physics``
    The same exploration policy executed in physics through the gymnasium environment
    ``uamcts.skills.env.KitchenEnv`` (a thin adapter over
    :class:`uamcts.skills.physics_world.PhysicsWorld`): ``KitchenEnv(layout=...)``, ``reset(seed=...,
    options={"task": task})`` whose observation has ``facts`` and ``features``, and
    ``step(action_index)`` whose info has ``outcome`` (an Outcome) and ``state`` (a State);
    ``done`` is the env's terminated or truncated (its 60-step limit).
"""

from __future__ import annotations

import importlib
import importlib.util

from uamcts.errors import DatasetError, UnknownNameError
from uamcts.domain.outcome import Outcome
from uamcts.domain.state import State
from uamcts.sim.symbolic_world import PARKING, SymbolicWorld

SOURCES = ("symbolic", "physics")


class SymbolicSource:
    """The symbolic worlds (:class:`uamcts.sim.symbolic_world.SymbolicWorld`, one per layout)
    as a transition source; ``probe`` answers an action from a state without moving on."""

    name = "symbolic"

    def __init__(self, noise: float = 0.01):
        self.noise = float(noise)
        self._worlds: dict[str, SymbolicWorld] = {}
        self.world: SymbolicWorld | None = None

    def reset(self, task, layout: str, seed: int) -> State:
        w = self._worlds.get(layout)
        if w is None:
            w = self._worlds[layout] = SymbolicWorld(layout, self.noise)
        self.world = w
        return w.reset(task, int(seed))

    def _world(self) -> SymbolicWorld:
        if self.world is None:
            raise DatasetError("symbolic source: call reset() first")
        return self.world

    def step(self, action: int) -> tuple[State, Outcome, bool]:
        state, outcome = self._world().step(int(action))
        return state, outcome, False

    def probe(self, action: int, state: State) -> tuple[State, Outcome]:
        """The outcome of ``action`` from ``state`` (of the current episode), without moving on."""
        return self._world().probe(int(action), state)

    @property
    def facts(self):
        return None if self.world is None else self.world.facts

    @property
    def features(self):
        return None if self.world is None else self.world.features

    def close(self) -> None:
        self._worlds.clear()
        self.world = None


class PhysicsSource:
    """The physics kitchen through ``uamcts.skills.env.KitchenEnv`` (see the module docstring)."""

    name = "physics"
    MODULE = "uamcts.skills.env"

    def __init__(self, **env_kwargs):
        try:
            found = importlib.util.find_spec(self.MODULE) is not None
        except ModuleNotFoundError:
            found = False
        if not found:
            raise DatasetError(f"the physics source needs {self.MODULE} (not available)")
        self._cls = importlib.import_module(self.MODULE).KitchenEnv
        self._kwargs = env_kwargs
        self._envs: dict[str, object] = {}
        self.env = None

    def reset(self, task, layout: str, seed: int) -> State:
        env = self._envs.get(layout)
        if env is None:
            env = self._envs[layout] = self._cls(layout=layout, **self._kwargs)
        self.env = env
        obs, info = env.reset(seed=int(seed), options={"task": task})
        state = info.get("state") if isinstance(info, dict) else None
        return state if isinstance(state, State) else State(obs["facts"], obs["features"])

    def step(self, action: int) -> tuple[State, Outcome, bool]:
        obs, _reward, terminated, truncated, info = self.env.step(int(action))
        state = info.get("state")
        if not isinstance(state, State):
            state = State(obs["facts"], obs["features"])
        return state, info["outcome"], bool(terminated or truncated)

    def close(self) -> None:
        for env in self._envs.values():
            close = getattr(env, "close", None)
            if close:
                close()
        self._envs.clear()


def make_source(name: str):
    if name == "symbolic":
        return SymbolicSource()
    if name == "physics":
        return PhysicsSource()
    raise UnknownNameError("transition source", name, SOURCES)


__all__ = ["PARKING", "PhysicsSource", "SOURCES", "SymbolicSource", "make_source"]
