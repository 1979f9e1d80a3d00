"""The symbolic domain as a world: the same actions as the physics kitchen, no physics.

Facts follow the rules of :mod:`uamcts.domain.rules` from the initial conditions of
:mod:`uamcts.domain.initial`; success means no precondition violation. The continuous features
are SYNTHESISED: the base stands at its station's pose in the layout, objects sit at a random
spot of their receptacle's region (world coordinates from
:func:`uamcts.sim.layouts.resolve_layout`), a held object is in front of the gripper, a slice
that does not exist yet is parked at ``PARKING`` like the physics kitchen does, doors and
appliance controls read 0 / 1, the gripper 1 (open) or 0.3 (holding); small Gaussian noise is
added to whatever changed. Only what a primitive changed moves. Results, datasets and
checkpoints made from it are labelled ``symbolic``.
"""

from __future__ import annotations

import math

import numpy as np

from uamcts.errors import ConfigError
from uamcts.domain import rules as D
from uamcts.domain.outcome import Outcome
from uamcts.domain.state import FEATURE_INDEX, NUM_FEATURES, State
from uamcts.domain.vocabulary import APPLIANCES, OBJECTS, OPENABLES, RECEPTACLES, STATIONS
from uamcts.domain.world import World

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
        from uamcts.sim.geometry import rotate_z
        from uamcts.sim.layouts import resolve_layout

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


class SymbolicWorld(World):
    """The symbolic domain of one layout as a world, with synthesised features (see the module
    docstring). ``noise``: the spread of the Gaussian noise on what a primitive changed."""

    name = "symbolic"

    def __init__(self, layout: str = "galley", noise: float = 0.01):
        super().__init__()
        self.layout = layout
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

    # -- the world's lifecycle --------------------------------------------------------------
    def _reset(self, task, seed: int) -> State:
        from uamcts.domain.initial import sample_initial

        ic = sample_initial(task, self.layout, np.random.default_rng(seed))
        self.rng = np.random.default_rng([seed, 7919])
        self.geom = _Geometry.of(self.layout)
        self.facts = ic.facts()
        c = D.to_compact(self.facts)
        self.features = self._synthesise(c, None, np.zeros(NUM_FEATURES, np.float32))
        return State(self.facts, self.features)

    def _step(self, action: int) -> tuple[State, Outcome]:
        if self.facts is None:
            raise ConfigError("symbolic world: call reset() before step()")
        nxt, violation, detail = D.apply(self.facts, int(action))
        if violation is None:
            prev, c = D.to_compact(self.facts), D.to_compact(nxt)
            self.features = self._synthesise(c, prev, self.features)
            self.facts = nxt
        return State(self.facts, self.features), Outcome(violation is None, violation, detail)

    def probe(self, action: int, state: State) -> tuple[State, Outcome]:
        """The outcome of ``action`` from ``state`` (of the current episode), without moving on."""
        if self.geom is None:
            raise ConfigError("symbolic world: call reset() before probe()")
        facts = np.asarray(state.facts, bool)
        nxt, violation, detail = D.apply(facts, int(action))
        if violation is None:
            feats = self._synthesise(D.to_compact(nxt), D.to_compact(facts), np.asarray(state.features))
            return State(nxt, feats), Outcome(True, None, detail)
        return State(facts, np.asarray(state.features, np.float32)), Outcome(False, violation, detail)


__all__ = ["PARKING", "SymbolicWorld"]
