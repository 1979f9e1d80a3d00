"""The ``cascade`` grounder: the rules grounder first, a language model where the rules are unsure.

The rules grounder is precise where it reads (readings at confidence >= 0.95 were right 93-97%
of the time on every development set, docs/language.md) and reads few of a new person's
phrasings; the ``hf`` grounder (SmolLM2-135M and its adapter trained here) reads more of them
and is slower (seconds a text on two cores). The cascade keeps the rules' reading when it is
sure (``sure``), and its refusals of what the kitchen cannot do or what contradicts itself (the
rules read those clearly; not where the only thing it cannot do is an unknown word after "in" or
"on", "on Friday", "in this house", which is asked, unless the word names a kitchen thing this
kitchen lacks or the robot's hand, :data:`~uamcts.models.grounders.lexicon.ABSENT_PLACES` and its
neighbours; and not where they read one thing in two places, which is asked and whose second
reading is taken only at ``two_places_sure`` or more, with the thing in one of those places: an
aside misread as a second place is common, a real contradiction the second grounder reads
unsure); every other text is asked
of the second grounder, whose reading is taken where it understands it and it passes three
checks, else the rules' own answer stands:

- **every object its goal names is named in the text** (a vocabulary phrase of the object, or for
  a slice its loaf or a slice phrase): a language model trained to answer with vocabulary facts
  writes some object into a request the kitchen cannot do ("heat the knife" read as a hot mug);
  the rules' lexicon says which objects a text names, whatever the grammar around them;
- **every place its goal puts an object is named in the text** (a phrase of that place; for a
  counter, any counter or the fixture it stands beside; for a burner, any burner or the stove): a
  request for a place the kitchen lacks ("the mug in the car") must not become a place it has;
- **it does not drop what the rules read**: where the rules' own reading holds every literal of
  the language model's and more, the rules' reading stands (the small model's measured failure is
  writing one object goal of a composition, docs/language.md).

A text that names nothing in the kitchen (no object, receptacle or appliance the lexicon knows)
is refused without asking: no reading of it could pass the first check. Where the second
grounder cannot be built (its extra not installed: ``pip install 'uamcts[hf-grounder]'``), the
rules' answer stands, counted in ``usage()["second_unavailable"]`` with the reason.

Options: ``second`` (a registry name, default ``hf``), ``second_options`` (its keyword options),
``sure`` (the rules' confidence kept without asking, default 0.95), ``two_places_sure`` (default
0.9), ``threshold``.
"""

from __future__ import annotations

import re
from functools import lru_cache
from typing import Any

import numpy as np

from uamcts.errors import ConfigError
from uamcts.models.grounders.base import GoalGrounder, Grounding

#: refusals of the rules grounder that stand: it read the request and it cannot be done
DEFINITE_REFUSALS = ("the kitchen cannot do this", "the goal contradicts itself", "the goal puts the",
                     "the goal holds two things", "unknown fact")


class CascadeGrounder(GoalGrounder):
    """``rules``, then ``second`` where the rules are unsure (see the module docstring)."""

    name = "cascade"

    def __init__(self, *, second: str = "hf", second_options: dict | None = None, sure: float = 0.95,
                 two_places_sure: float = 0.9, **kw: Any):
        super().__init__(**kw)
        from uamcts.models.grounders.rules import RulesGrounder

        if second in ("cascade", "rules"):
            raise ConfigError(f"option 'second' must be another grounder than {second!r}")
        for option, value in (("sure", sure), ("two_places_sure", two_places_sure)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= float(value) <= 1.0:
                raise ConfigError(f"option '{option}' must be a number in [0, 1], got {value!r}")
        if second_options is not None and not isinstance(second_options, dict):
            raise ConfigError(f"option 'second_options' must be a dict, got {second_options!r}")
        from uamcts.models.grounders.base import grounder_class
        from uamcts.models.options import check_options

        self.sure = float(sure)
        self.two_places_sure = float(two_places_sure)
        self.first = RulesGrounder(threshold=self.threshold, cache_size=0)
        check_options("grounder", second, grounder_class(second), second_options or {})
        self._second_spec = (second, dict(second_options or {}))
        self._second: GoalGrounder | None = None
        self.asked = 0  # texts the second grounder was asked
        self.rejected = {"two_places": 0, "unnamed_object": 0, "unnamed_place": 0, "fewer_literals": 0}  # its readings not taken, by check
        self.unavailable: str | None = None  # why the second grounder could not be built
        self.unavailable_count = 0

    @property
    def second(self) -> GoalGrounder:
        """Built when first asked: a language model takes half a minute to load, and the rules
        are sure of every built-in task's own instruction."""
        if self._second is None:
            from uamcts.models.grounders.base import make_grounder

            name, options = self._second_spec
            self._second = make_grounder(name, threshold=self.threshold, **options)
        return self._second

    def _cache_extra(self) -> str:
        name, options = self._second_spec
        return f"{super()._cache_extra()}|{self.sure}|{self.two_places_sure}|{name}|{sorted(options.items())!r}"

    def info(self) -> dict[str, Any]:
        name, options = self._second_spec
        return {**super().info(), "sure": self.sure, "two_places_sure": self.two_places_sure, "second": name,
                "second_options": options}

    def usage(self) -> dict[str, Any]:
        out = {**super().usage(), "second_asked": self.asked, "second_rejected": dict(self.rejected)}
        if self.unavailable is not None:
            out["second_unavailable"] = {"count": self.unavailable_count, "reason": self.unavailable}
        if self._second is not None:
            out["second"] = self._second.usage()
        return out

    def _ground(self, instruction: str, facts: np.ndarray | None) -> Grounding:
        first = self.first._ground(instruction, facts)
        if first.goal is not None and first.confidence >= self.sure:
            return Grounding(first.goal, first.confidence, "cascade:rules", reason=first.reason)
        two_places = _TWO_PLACES.match(first.reason) if first.goal is None else None
        if first.goal is None and first.reason.startswith(DEFINITE_REFUSALS) and \
                not only_unknown_places(first.reason) and two_places is None:
            return Grounding(None, 0.0, "cascade:rules", reason=first.reason)
        if not names_a_kitchen_thing(instruction):
            return Grounding(first.goal, first.confidence, "cascade:rules", reason=first.reason)
        if self.unavailable is None:
            try:
                second_grounder = self.second
            except (ImportError, ConfigError) as e:  # its extra missing (options were checked above)
                self.unavailable = f"{type(e).__name__}: {e}"
        if self.unavailable is not None:
            self.unavailable_count += 1
            return Grounding(first.goal, first.confidence, "cascade:rules", reason=first.reason)
        self.asked += 1
        second = second_grounder.ground(instruction, facts)
        if two_places is not None and not _one_of_the_places(second, two_places, self.two_places_sure):
            # the rules read one thing put in two places: a contradiction, or their misreading of
            # an aside ("sponge in the drawer - pan in the cupboard - knife, sink"); the second
            # reading is taken only where it is sure and puts the thing in one of those places
            self.rejected["two_places"] += 1
            return Grounding(None, 0.0, "cascade:rules", reason=first.reason)
        if second.understood(self.threshold):
            for check, find in (("unnamed_object", objects_not_named), ("unnamed_place", places_not_named)):
                unnamed = find(second.goal, instruction)
                if unnamed:
                    self.rejected[check] += 1
                    reason = (f"{second.grounder} read {', '.join(unnamed)}, which the text does not name"
                              if first.goal is None else first.reason)
                    return Grounding(first.goal, first.confidence if first.goal is not None else 0.0,
                                     "cascade:rules", reason=reason)
            if first.goal is not None and _literals(second.goal) < _literals(first.goal):
                self.rejected["fewer_literals"] += 1
                return Grounding(first.goal, first.confidence, "cascade:rules", reason=first.reason)
            return Grounding(second.goal, second.confidence, f"cascade:{second.grounder}",
                             reason=second.reason)
        return Grounding(first.goal, first.confidence, "cascade:rules", reason=first.reason)

    def close(self) -> None:
        if self._second is not None:
            self._second.close()
        super().close()


def names_a_kitchen_thing(text: str) -> bool:
    """Whether ``text`` names an object, a receptacle or an appliance of the kitchen (the
    lexicon's phrases)."""
    from uamcts.models.grounders.lexicon import mentions, normalise

    return any(m.kind in ("object", "receptacle", "appliance", "group") for m in mentions(normalise(text)))


_UNKNOWN_PLACE = re.compile(r"^there is no (\S+) in this kitchen$")
_TWO_PLACES = re.compile(r"^the goal puts the (\w+) in two places at once: ([\w, ]+)$")


def _one_of_the_places(second: Grounding, two_places: re.Match, sure: float) -> bool:
    """Whether ``second`` is sure (``sure``) and puts the thing the rules put in two places in
    one of them (``two_places``: the rules' refusal, matched)."""
    if second.goal is None or second.confidence < sure:
        return False
    from uamcts.domain.goals import object_goals

    thing, places = two_places.group(1), {p.strip() for p in two_places.group(2).split(",")}
    return any(og.obj == thing and og.where in places for og in object_goals(second.goal))


@lru_cache(maxsize=1)
def _absent_words() -> frozenset[str]:
    """The words of the kitchen things this kitchen lacks, and of the robot's hand."""
    from uamcts.models.grounders.lexicon import ABSENT_OBJECTS, ABSENT_PLACES, SELF_PLACES

    return frozenset(w for phrase in ABSENT_PLACES | ABSENT_OBJECTS | SELF_PLACES for w in phrase.split())


def only_unknown_places(reason: str) -> bool:
    """Whether the rules refused only for words after "in" or "on" they do not know, none of
    them a kitchen thing this kitchen lacks or the robot's own hand (``reason``: the rules'
    refusal)."""
    prefix = "the kitchen cannot do this: "
    if not reason.startswith(prefix):
        return False
    for part in reason[len(prefix):].split("; "):
        m = _UNKNOWN_PLACE.match(part)
        if m is None or m.group(1) in _absent_words():
            return False
    return True


def places_not_named(goal, text: str) -> list[str]:
    """The places of ``goal``'s object goals that ``text`` names nowhere: a receptacle by one of
    its phrases; a counter by any counter phrase, a counter word, or the fixture it stands beside;
    a burner by any burner phrase or a word for the stove."""
    from uamcts.domain.goals import object_goals
    from uamcts.models.grounders.lexicon import _COUNTER_OF, mentions, normalise

    low = normalise(text)
    said = mentions(low)
    places = {m.name for m in said if m.kind in ("receptacle", "appliance")}
    stove = any(m.kind in ("group", "burner") for m in said)  # "the stove", "the hob"
    counter_words = bool(re.search(r"\b(counter|countertop|worktop|work ?top|work ?surface|surface|side)s?\b", low))
    out = []
    for og in object_goals(goal):
        where = og.where
        if where is None or where in places:
            continue
        if where.startswith("counter_") and (counter_words or any(p.startswith("counter_") for p in places)
                                             or any(t in low for t in _COUNTER_OF[where])):
            continue
        if where.startswith("burner_") and (stove or any(p.startswith("burner_") for p in places)):
            continue
        out.append(where)
    return list(dict.fromkeys(out))


def _literals(goal) -> frozenset:
    from uamcts.domain.goals import goal_key

    true, false = goal_key(goal)
    return frozenset(true) | frozenset(f"not {k}" for k in false)


def objects_not_named(goal, text: str) -> list[str]:
    """The objects of ``goal``'s object goals that ``text`` names nowhere (lexicon mentions: the
    object's own phrases; for a slice also its loaf's, or a slice phrase such as "a slice")."""
    from uamcts.domain.goals import object_goals
    from uamcts.domain.vocabulary import object_spec
    from uamcts.models.grounders.lexicon import mentions, normalise

    said = mentions(normalise(text))
    objects = {m.name for m in said if m.kind == "object"}
    slice_words = any(m.kind == "pronoun" and ("slice" in m.name or "piece" in m.name or "cut" in m.name)
                      for m in said)
    out = []
    for og in object_goals(goal):
        loaf = object_spec(og.obj).slice_of
        if og.obj in objects or (loaf is not None and (loaf in objects or slice_words)):
            continue
        out.append(og.obj)
    return out


__all__ = ["CascadeGrounder", "DEFINITE_REFUSALS", "names_a_kitchen_thing", "objects_not_named",
           "only_unknown_places", "places_not_named"]
