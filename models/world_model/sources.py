"""Transition sources: where collected transitions come from.

A source has ``name``, ``reset(task, layout, seed) -> State`` and ``step(action) -> (State,
Outcome, done)``.

``symbolic``
    The symbolic domain (:mod:`uamcts.scenes.domain`) from the initial-condition sampler
    (:mod:`uamcts.scenes.initial`). Success means no precondition violation. The continuous
    features are SYNTHESISED (physics is not run): the base stands at its station's pose in the
    layout, objects sit at a random spot of their receptacle's region (world coordinates from
    :func:`uamcts.scenes.layouts.resolve_layout`), a held object is in front of the gripper, a slice
    that does not exist yet is parked at ``PARKING`` like the physics kitchen does, doors and
    appliance controls read 0 / 1, the gripper 1 (open) or 0.3 (holding); small Gaussian noise is
    added to whatever changed. Only what a primitive changed moves. Datasets and checkpoints made
    from it are labelled ``source: symbolic``.
``physics``
    The same exploration policy executed in physics through the gymnasium environment
    ``uamcts.skills.env.KitchenEnv``: ``KitchenEnv(layout=...)``, ``reset(seed=..., options={"task":
    task})`` whose observation has ``facts`` and ``features``, and ``step(action_index)`` whose info
    has ``outcome`` (an Outcome) and ``state`` (a State).
"""

from __future__ import annotations

import importlib
import importlib.util
import math

import numpy as np

from uamcts.errors import DatasetError, UnknownNameError
from uamcts.scenes import domain as D
from uamcts.scenes.outcome import Outcome
from uamcts.scenes.state import FEATURE_INDEX, NUM_FEATURES, State
from uamcts.scenes.vocabulary import APPLIANCES, OBJECTS, OPENABLES, RECEPTACLES, STATIONS

SOURCES = ("symbolic", "physics")
PARKING = np.array([12.0, 12.0, 0.05])

_POS = np.array([[FEATURE_INDEX[f"{o.name}.{c}"] for c in ("x", "y", "z", "qw", "qx", "qy", "qz")]
                 for o in OBJECTS])
_JOINT = {i: FEATURE_INDEX[f"{RECEPTACLES[i].name}.joint"] for i, r in enumerate(RECEPTACLES) if r.openable}
_CONTROL = [FEATURE_INDEX[f"{a.name}.control"] for a in APPLIANCES]
_GRIP = FEATURE_INDEX["gripper.opening"]
_BASE = [FEATURE_INDEX[n] for n in ("base.x", "base.y", "base.sin_yaw", "base.cos_yaw")]
assert len(_JOINT) == len(OPENABLES)


class _Geometry:
    """Station poses and receptacle regions of one layout, in world coordinates."""

    _cache: dict[str, "_Geometry"] = {}

    def __init__(self, layout: str):
        from uamcts.scenes.geometry import rotate_z
        from uamcts.scenes.layouts import resolve_layout

        lay = resolve_layout(layout)
        self.station = np.array([lay.station(s.name).as_array() for s in STATIONS])  # [S, 3]
        centre = {}
        half = {}
        for pf in lay.fixtures.values():
            for part, pos, yaw in pf.fixture.parts:
                for r in part.regions:
                    centre[r.receptacle] = pf.frame.apply(np.asarray(pos) + rotate_z(r.center, yaw))
                    half[r.receptacle] = np.abs(rotate_z(np.asarray(r.half), pf.frame.yaw + yaw))
        self.centre = np.array([centre[r.name] for r in RECEPTACLES])
        self.half = np.array([half[r.name] for r in RECEPTACLES])

    @classmethod
    def of(cls, layout: str) -> "_Geometry":
        g = cls._cache.get(layout)
        if g is None:
            g = cls._cache[layout] = cls(layout)
        return g


def _yaw_quat(yaw: float) -> np.ndarray:
    return np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])


class SymbolicSource:
    """The symbolic domain with synthesised features (see the module docstring)."""

    name = "symbolic"

    def __init__(self, noise: float = 0.01):
        self.noise = float(noise)
        self.rng = np.random.default_rng(0)
        self.facts: np.ndarray | None = None
        self.features: np.ndarray | None = None
        self.geom: _Geometry | None = None

    # -- feature synthesis ----------------------------------------------------------------
    def _base(self, f: np.ndarray, station: int) -> None:
        x, y, yaw = self.geom.station[station]
        n = self.noise
        yaw = yaw + self.rng.normal(0, 2 * n)
        f[_BASE] = (x + self.rng.normal(0, n), y + self.rng.normal(0, n), math.sin(yaw), math.cos(yaw))

    def _gripper_pose(self, f: np.ndarray) -> np.ndarray:
        x, y, s, c = f[_BASE]
        return np.array([x + 0.55 * c, y + 0.55 * s, 1.15])

    def _place(self, f: np.ndarray, o: int, where: int, c: D.Compact) -> None:
        n = self.noise
        if where == -2:  # held
            pos = self._gripper_pose(f) + self.rng.normal(0, n, 3)
        elif where == -1:  # does not exist
            pos = PARKING + np.array([0.3 * o, 0.0, 0.0])
        else:
            centre, half = self.geom.centre[where], self.geom.half[where]
            off = self.rng.uniform(-0.6, 0.6, 3) * np.array([half[0], half[1], 0.0])
            pos = centre + off - np.array([0, 0, half[2]]) + np.array([0, 0, 0.04])
        yaw = self.rng.uniform(-math.pi, math.pi) if where >= 0 else 0.0
        f[_POS[o]] = np.concatenate([pos, _yaw_quat(yaw)])

    def _synthesise(self, c: D.Compact, prev: D.Compact | None, f: np.ndarray) -> np.ndarray:
        f = f.copy()
        n = self.noise
        if prev is None or prev.station != c.station:
            if c.station >= 0:
                self._base(f, c.station)
        for o in range(len(OBJECTS)):
            where = -2 if c.held == o else c.loc[o]
            before = None if prev is None else (-2 if prev.held == o else prev.loc[o])
            if before != where or (where == -2 and prev is not None and prev.station != c.station):
                self._place(f, o, where, c)
        for r, fi in _JOINT.items():
            is_open = c.opened >> r & 1
            if prev is None or (prev.opened >> r & 1) != is_open:
                f[fi] = np.clip((0.95 if is_open else 0.0) + abs(self.rng.normal(0, n)), 0, 1)
        for a, fi in enumerate(_CONTROL):
            on = c.on >> a & 1
            if prev is None or (prev.on >> a & 1) != on:
                f[fi] = np.clip((1.0 if on else 0.0) - abs(self.rng.normal(0, n)) * (1 if on else -1), 0, 1)
        if prev is None or (prev.held >= 0) != (c.held >= 0):
            f[_GRIP] = (0.3 + self.rng.normal(0, n)) if c.held >= 0 else 1.0
        return f.astype(np.float32)

    # -- the source API ---------------------------------------------------------------------
    def reset(self, task, layout: str, seed: int) -> State:
        from uamcts.scenes.initial import sample_initial

        ic = sample_initial(task, layout, np.random.default_rng(seed))
        self.rng = np.random.default_rng([seed, 7919])
        self.geom = _Geometry.of(layout)
        self.facts = ic.facts()
        c = D.to_compact(self.facts)
        self.features = self._synthesise(c, None, np.zeros(NUM_FEATURES, np.float32))
        return State(self.facts, self.features)

    def step(self, action: int) -> tuple[State, Outcome, bool]:
        if self.facts is None:
            raise DatasetError("symbolic source: step before reset")
        nxt, violation, detail = D.apply(self.facts, int(action))
        if violation is None:
            prev, c = D.to_compact(self.facts), D.to_compact(nxt)
            self.features = self._synthesise(c, prev, self.features)
            self.facts = nxt
        return State(self.facts, self.features), Outcome(violation is None, violation, detail), False

    def probe(self, action: int, state: State) -> tuple[State, Outcome]:
        """The outcome of ``action`` from ``state`` (of the current episode), without moving on."""
        if self.geom is None:
            raise DatasetError("symbolic source: probe before reset")
        facts = np.asarray(state.facts, bool)
        nxt, violation, detail = D.apply(facts, int(action))
        if violation is None:
            feats = self._synthesise(D.to_compact(nxt), D.to_compact(facts), np.asarray(state.features))
            return State(nxt, feats), Outcome(True, None, detail)
        return State(facts, np.asarray(state.features, np.float32)), Outcome(False, violation, detail)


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


__all__ = ["PhysicsSource", "SOURCES", "SymbolicSource", "make_source"]
