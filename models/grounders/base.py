"""Goal grounders: an instruction (and what the robot sees) to the goal it asks for.

``GoalGrounder.ground(instruction, observation=None) -> Grounding``: the goal (a conjunction of
vocabulary facts, true or false; see :mod:`uamcts.domain.goals`), a confidence in [0, 1], and a
reason where the text was not (fully) understood. ``u_goal = 1 - confidence`` is the fourth
uncertainty the agent records.

Every grounder is a :class:`uamcts.models.backend.ModelBackend` like the priors and scorers
(cache, circuit breaker, counted fallbacks, ``usage()``, ``strict``, ``info()``, ``close()``),
with input checks of its own (a string, not empty, at most :data:`MAX_INSTRUCTION_CHARS`). A
failed call of a backend that asks a model service falls back to the ``rules`` grounder, and is
counted by reason.

A grounding is **understood** when it has a goal and its confidence reaches the threshold
(:data:`DEFAULT_THRESHOLD`, the grounder's ``threshold`` option). The CLI refuses anything else
before an episode starts, naming what was not understood and the nearest goals the text could
mean (:func:`nearest_goals`).
"""

from __future__ import annotations

import difflib
import importlib
import logging
from abc import abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any

import numpy as np

from uamcts.errors import BackendError, ConfigError, UamctsError, UnknownNameError
from uamcts.models.backend import ModelBackend
from uamcts.models.cache import call_key
from uamcts.domain.goals import (
    Goal,
    describe_goal,
    format_goal,
    goal_to_dict,
    make_goal,
)
from uamcts.domain.vocabulary import OBJECTS

log = logging.getLogger(__name__)

#: instructions longer than this are refused unread (a kitchen request fits in a paragraph)
MAX_INSTRUCTION_CHARS = 2000
#: the confidence below which a grounding is not understood
DEFAULT_THRESHOLD = 0.5


class NotUnderstoodError(UamctsError):
    """An instruction was not understood well enough to plan for (the CLI exits 2 with it)."""

    def __init__(self, instruction: str, grounding: "Grounding", nearest: Sequence[str] = ()):
        self.instruction = instruction
        self.grounding = grounding
        self.nearest = tuple(nearest)
        short = instruction if len(instruction) <= 80 else instruction[:77] + "..."
        why = grounding.reason or (
            f"confidence {grounding.confidence:.2f} is below the threshold"
            if grounding.goal is not None else "nothing in it could be grounded")
        msg = f"instruction not understood ({grounding.grounder}): {short!r}: {why}"
        if grounding.goal is not None:
            msg += f"; read as: {format_goal(grounding.goal)}"
        if self.nearest:
            msg += "; nearest goals it could mean: " + " | ".join(self.nearest)
        msg += " (--force plans anyway; --goal FACTS gives the goal itself)"
        super().__init__(msg)


@dataclass(frozen=True)
class Grounding:
    """What a grounder understood: ``goal`` (None when nothing), ``confidence``, and why not."""

    goal: Goal | None
    confidence: float
    grounder: str
    reason: str = ""
    details: dict = field(default_factory=dict, compare=False)

    @property
    def u_goal(self) -> float:
        return float(1.0 - self.confidence)

    def understood(self, threshold: float = DEFAULT_THRESHOLD) -> bool:
        return self.goal is not None and self.confidence >= threshold

    def to_dict(self) -> dict[str, Any]:
        return {
            "grounder": self.grounder,
            "goal": None if self.goal is None else goal_to_dict(self.goal),
            "description": None if self.goal is None else describe_goal(self.goal),
            "confidence": float(self.confidence),
            "u_goal": self.u_goal,
            "reason": self.reason,
        }


_SLICE_OF = {o.slice_of: o.name for o in OBJECTS if o.slice_of}


def normalise_goal(goal: Goal) -> Goal:
    """The goal without literals another one implies: ``sliced(bread)`` when the bread's slice
    is named (the slice exists only once the loaf is cut), so equal requests compare equal."""
    named = {k[k.index("(") + 1:].split(",")[0].rstrip(")") for k in goal.true}
    true = [k for k in goal.true
            if not (k.startswith("sliced(") and _SLICE_OF.get(k[7:-1]) in named)]
    return make_goal(true, goal.false)


class GoalGrounder(ModelBackend):
    """Base of every goal grounder; subclasses implement :meth:`_ground`.

    On :class:`uamcts.models.backend.ModelBackend`: the cache, the circuit breaker, counted
    fallbacks (a failed call is answered by the ``rules`` grounder, reason counted;
    ``strict=True`` raises :class:`~uamcts.models.backend.BackendFallbackError`), ``usage()``.
    """

    kind = "goal grounder"
    name: str = "base"
    #: whether the backend calls a model service that can fail (then it falls back to rules)
    remote: bool = False

    def __init__(self, *, threshold: float = DEFAULT_THRESHOLD, cache_size: int = 256, **kw: Any):
        if (isinstance(threshold, bool) or not isinstance(threshold, (int, float))
                or not 0.0 <= float(threshold) <= 1.0):
            raise ConfigError(f"option 'threshold' must be a number in [0, 1], got {threshold!r}")
        super().__init__(cache_size=cache_size, **kw)
        self.threshold = float(threshold)
        self._fallback_grounder: GoalGrounder | None = None

    # -- public --------------------------------------------------------------------------------
    def ground(self, instruction: str, observation=None) -> Grounding:
        """The goal ``instruction`` asks for; ``observation`` (a State, an Observation or a fact
        vector) lets "everything on the table" name what is there."""
        if not isinstance(instruction, str):
            raise ConfigError(f"an instruction is text, got {type(instruction).__name__}")
        text = instruction.strip()
        if not text:
            raise ConfigError("the instruction is empty")
        if len(text) > MAX_INSTRUCTION_CHARS:
            return Grounding(None, 0.0, self.name,
                             reason=f"it is {len(text)} characters long; at most "
                                    f"{MAX_INSTRUCTION_CHARS} are read")
        facts = _facts_of(observation)
        state_key = "-" if facts is None else np.packbits(facts).tobytes().hex()
        key = call_key(state_key, text, (), self._cache_extra())
        return self._guarded(
            key,
            compute=lambda: self._ground(text, facts),
            fallback=lambda reason, err: self._fallback(text, facts, reason),
            validate=self._checked,
        )

    def info(self) -> dict[str, Any]:
        return {**super().info(), "threshold": self.threshold}

    # -- for subclasses ------------------------------------------------------------------------
    @abstractmethod
    def _ground(self, instruction: str, facts: np.ndarray | None) -> Grounding:
        """The grounding of a checked, stripped instruction; raise BackendError on a failed call."""

    def _cache_extra(self) -> str:
        return f"{self.name}|{self.threshold}"

    # -- internals -----------------------------------------------------------------------------
    def _checked(self, g: Any) -> Grounding:
        if not isinstance(g, Grounding) or not (0.0 <= g.confidence <= 1.0):
            err = BackendError(f"the {self.name} grounder answered no grounding")
            err.kind = "malformed"
            raise err
        return g

    def _fallback(self, text: str, facts, reason: str) -> Grounding:
        if self._fallback_grounder is None:
            from uamcts.models.grounders.rules import RulesGrounder

            self._fallback_grounder = RulesGrounder(threshold=self.threshold, cache_size=0)
        g = self._fallback_grounder._ground(text, facts)
        return Grounding(g.goal, g.confidence, f"{self.name}->rules (fallback: {reason})",
                         reason=g.reason)


def _facts_of(observation) -> np.ndarray | None:
    if observation is None:
        return None
    facts = getattr(observation, "facts", None)
    if facts is None:
        state = getattr(observation, "state", None)
        facts = getattr(state, "facts", None) if state is not None else observation
    return np.asarray(facts, dtype=bool)


# -- the nearest goals a text could mean -------------------------------------------------------


@lru_cache(maxsize=1)
def _candidates() -> tuple[tuple[str, str], ...]:
    """(normalised text, goal text) of every single-object task the kitchen can do, with the
    tidy clause left off (a refusal names the request, not the housekeeping)."""
    from uamcts.models.grounders.lexicon import normalise
    from uamcts.domain.tasks import TEMPLATES, _ALL_RECEPTACLE_NAMES, default_instruction, valid_triple

    out = []
    for template in TEMPLATES:
        for o in OBJECTS:
            for r in _ALL_RECEPTACLE_NAMES:
                if valid_triple(template, o.name, r):
                    text = default_instruction(template, o.name, r).split(",")[0]
                    out.append((normalise(text), text))
    return tuple(out)


def nearest_goals(instruction: str, k: int = 3) -> list[str]:
    """The ``k`` requests of the kitchen's task family whose words are closest to the text's
    (difflib's ratio on the normalised words): what a refusal suggests instead."""
    from uamcts.models.grounders.lexicon import normalise

    text = normalise(instruction)[:300]
    if not text:
        return []
    scored = sorted(((difflib.SequenceMatcher(None, text, c).ratio(), shown)
                     for c, shown in _candidates()), reverse=True)
    return [shown for _, shown in scored[:k]]


# -- registry ----------------------------------------------------------------------------------
_REGISTRY: dict[str, str] = {
    "rules": "uamcts.models.grounders.rules:RulesGrounder",
    "embedding": "uamcts.models.grounders.embedding:EmbeddingGrounder",
    "openai": "uamcts.models.grounders.llm:OpenAIGrounder",
    "llamacpp": "uamcts.models.grounders.llm:LlamaCppGrounder",
    "hf": "uamcts.models.grounders.hf:HFGrounder",
    "cascade": "uamcts.models.grounders.cascade:CascadeGrounder",
}
GROUNDER_NAMES: tuple[str, ...] = tuple(_REGISTRY)
#: the rules where they are sure, SmolLM2 and its adapter where not (docs/language.md: it reads
#: more of a new person's phrasing than the rules alone, and refuses as much)
DEFAULT_GROUNDER = "cascade"


def grounder_class(name: str) -> type[GoalGrounder]:
    if name not in _REGISTRY:
        raise UnknownNameError("grounder", name, GROUNDER_NAMES)
    module, cls = _REGISTRY[name].split(":")
    return getattr(importlib.import_module(module), cls)


def make_grounder(name: str = DEFAULT_GROUNDER, **kwargs: Any) -> GoalGrounder:
    """Build a grounder by registry name: ``rules``, ``embedding``, ``openai``, ``llamacpp``, ``hf``."""
    from uamcts.models.options import check_options

    cls = grounder_class(name)
    check_options("grounder", name, cls, kwargs)
    return cls(**kwargs)


__all__ = ["DEFAULT_GROUNDER", "DEFAULT_THRESHOLD", "GROUNDER_NAMES", "GoalGrounder", "Grounding",
           "MAX_INSTRUCTION_CHARS", "NotUnderstoodError", "grounder_class", "make_grounder",
           "nearest_goals", "normalise_goal"]
