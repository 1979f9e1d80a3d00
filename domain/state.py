"""The State the planner and the world model see: a binary fact vector and continuous features.

The fact vector (order: :data:`uamcts.domain.vocabulary.FACTS`) is the node identity for
transpositions; the features (order: :data:`FEATURE_NAMES`) are object-centric poses, normalised
fixture and control joints, the gripper opening and the base pose.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from uamcts.domain.vocabulary import (
    APPLIANCES,
    FACT_INDEX,
    FACTS,
    NUM_FACTS,
    OBJECTS,
    OPENABLES,
    Fact,
)


def _feature_names() -> tuple[str, ...]:
    names: list[str] = []
    for o in OBJECTS:
        names += [f"{o.name}.{c}" for c in ("x", "y", "z", "qw", "qx", "qy", "qz")]
    names += [f"{r.name}.joint" for r in OPENABLES]  # 0 closed .. 1 fully open
    names += [f"{a.name}.control" for a in APPLIANCES]  # 0 off .. 1 on (normalised joint)
    names += ["gripper.opening"]  # 0 closed .. 1 open
    names += ["base.x", "base.y", "base.sin_yaw", "base.cos_yaw"]
    return tuple(names)


FEATURE_NAMES: tuple[str, ...] = _feature_names()
FEATURE_INDEX: dict[str, int] = {n: i for i, n in enumerate(FEATURE_NAMES)}
NUM_FEATURES = len(FEATURE_NAMES)


@dataclass(frozen=True, eq=False)
class State:
    """Facts (bool[NUM_FACTS]) and features (float32[NUM_FEATURES]); immutable by convention."""

    facts: np.ndarray
    features: np.ndarray
    _key: bytes = field(default=b"", repr=False)

    def __post_init__(self) -> None:
        facts = np.asarray(self.facts, dtype=bool).reshape(-1)
        feats = np.asarray(self.features, dtype=np.float32).reshape(-1)
        if facts.shape != (NUM_FACTS,):
            raise ValueError(f"facts must have {NUM_FACTS} entries, got {facts.shape[0]}")
        if feats.shape != (NUM_FEATURES,):
            raise ValueError(f"features must have {NUM_FEATURES} entries, got {feats.shape[0]}")
        facts.setflags(write=False)
        feats.setflags(write=False)
        object.__setattr__(self, "facts", facts)
        object.__setattr__(self, "features", feats)
        object.__setattr__(self, "_key", np.packbits(facts).tobytes())

    @property
    def key(self) -> bytes:
        """Canonical identity: the packed fact vector (poses are not part of it)."""
        return self._key

    def __eq__(self, other: object) -> bool:
        return isinstance(other, State) and self._key == other._key

    def __hash__(self) -> int:
        return hash(self._key)

    def holds(self, predicate: str, *args: str) -> bool:
        return bool(self.facts[FACT_INDEX[Fact(predicate, tuple(args)).key]])

    def true_facts(self) -> list[str]:
        return [FACTS[i].key for i in np.flatnonzero(self.facts)]

    def feature(self, name: str) -> float:
        return float(self.features[FEATURE_INDEX[name]])

    def vector(self) -> np.ndarray:
        """Facts then features, as one float32 vector (the world model's input)."""
        return np.concatenate([self.facts.astype(np.float32), self.features])

    @classmethod
    def from_facts(cls, true_facts: list[str] | tuple[str, ...], features=None) -> "State":
        """Build a State from fact keys such as ``"open(fridge)"`` (features default to zero)."""
        facts = np.zeros(NUM_FACTS, dtype=bool)
        for key in true_facts:
            facts[FACT_INDEX[key]] = True
        if features is None:
            features = np.zeros(NUM_FEATURES, dtype=np.float32)
        return cls(facts, features)
