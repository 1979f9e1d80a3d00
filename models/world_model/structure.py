"""How the world model reads and writes the fact vector: categorical groups plus free bits.

The fact vector (``uamcts.domain.vocabulary.FACTS``) has mutually exclusive groups:

* ``at(*)``: the robot is at one station (or none);
* ``holding(*)``: the hand holds at most one object;
* for every object ``o``: ``in(o, *)`` / ``on(o, *)``: it lies in at most one receptacle (none while
  held, before a slice exists, or after it fell on the floor).

Each group becomes one categorical head with a ``none`` class (class 0) and one class per fact of
the group; every other fact (``open``, ``is_on``, ``clean``, ``sliced``, ``hot``, ``cold``) is an
independent Bernoulli head. All categorical groups are padded to the same width ``W`` (padding
logits are masked with a large negative number) so that the network computes them as one
``[B, G, W]`` tensor.

The structure is derived from the vocabulary, not hard-coded, so it follows the vocabulary if it
grows. Facts that break a group's exclusivity (two ``at`` facts at once, which physics may in
principle report) are canonicalised like the symbolic domain does: the first true fact wins;
:func:`FactStructure.encode` counts how often that happened.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from uamcts.domain.vocabulary import FACTS, NUM_FACTS, OBJECTS

NEG = -1e4  # logit of a padding class


@dataclass(frozen=True)
class FactStructure:
    group_names: tuple[str, ...]
    #: [G, W] fact index of each (group, class); -1 for the none class and for padding
    table: np.ndarray
    #: [G, W] True where a class exists (none + one per fact)
    valid: np.ndarray
    #: indices of the Bernoulli facts
    bits: np.ndarray

    @property
    def num_groups(self) -> int:
        return len(self.group_names)

    @property
    def width(self) -> int:
        return int(self.table.shape[1])

    @property
    def num_bits(self) -> int:
        return int(self.bits.shape[0])

    def encode(self, facts: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
        """facts [N, F] -> (classes int64 [N, G], bits float32 [N, Nb], number of conflicts)."""
        facts = np.asarray(facts, dtype=bool)
        n = facts.shape[0]
        G, W = self.table.shape
        safe = np.where(self.table >= 0, self.table, 0)
        member = facts[:, safe] & (self.table >= 0)[None]  # [N, G, W]
        anyc = member.any(axis=2)
        first = np.argmax(member, axis=2)  # first true class (>= 1) or 0
        classes = np.where(anyc, first, 0).astype(np.int64)
        conflicts = int((member.sum(axis=2) > 1).sum())
        bits = facts[:, self.bits].astype(np.float32)
        return classes.reshape(n, G), bits, conflicts

    def decode(self, classes: np.ndarray, bits: np.ndarray) -> np.ndarray:
        """(classes [N, G], bits bool [N, Nb]) -> facts bool [N, F]."""
        n = classes.shape[0]
        facts = np.zeros((n, NUM_FACTS + 1), dtype=bool)  # the extra column swallows "none"
        idx = self.table[np.arange(self.num_groups)[None, :], classes]  # [N, G]
        idx = np.where(idx >= 0, idx, NUM_FACTS)
        np.put_along_axis(facts, idx, True, axis=1)
        facts[:, self.bits] = bits
        return facts[:, :NUM_FACTS]

    def canonical(self, facts: np.ndarray) -> np.ndarray:
        """The facts with every group reduced to at most one true fact (first wins)."""
        c, b, _ = self.encode(np.atleast_2d(facts))
        return self.decode(c, b > 0.5)


def build_structure(categorical: bool = True) -> FactStructure:
    """The grouped structure; ``categorical=False``: every fact a free bit (no groups)."""
    groups: list[tuple[str, list[int]]] = []
    if not categorical:
        return FactStructure((), np.full((0, 1), -1, np.int64), np.zeros((0, 1), bool),
                             np.arange(NUM_FACTS, dtype=np.int64))
    at = [i for i, f in enumerate(FACTS) if f.predicate == "at"]
    holding = [i for i, f in enumerate(FACTS) if f.predicate == "holding"]
    groups.append(("at", at))
    groups.append(("holding", holding))
    for o in OBJECTS:
        loc = [i for i, f in enumerate(FACTS) if f.predicate in ("in", "on") and f.args[0] == o.name]
        if loc:
            groups.append((f"loc({o.name})", loc))
    in_group = {i for _, idx in groups for i in idx}
    bits = np.array([i for i in range(NUM_FACTS) if i not in in_group], dtype=np.int64)
    W = 1 + max(len(idx) for _, idx in groups)
    table = np.full((len(groups), W), -1, dtype=np.int64)
    valid = np.zeros((len(groups), W), dtype=bool)
    for g, (_, idx) in enumerate(groups):
        table[g, 1 : 1 + len(idx)] = idx
        valid[g, : 1 + len(idx)] = True
    return FactStructure(tuple(n for n, _ in groups), table, valid, bits)


STRUCTURE = build_structure()

__all__ = ["FactStructure", "STRUCTURE", "build_structure", "NEG"]
