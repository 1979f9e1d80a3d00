"""The ``cascade`` grounder: the rules grounder and a language model, each checking the other.

The rules grounder is precise where it is sure (readings at confidence >= 0.95 were right 93-97%
of the time on every development set, docs/language.md) and reads few of a new person's
phrasings; the ``hf`` grounder (SmolLM2-135M and its adapter trained here) reads more of them, is
slower (seconds a text on two cores), and drops a part of a long request more often than it
misreads one. The cascade reads every text with the rules, and asks the second grounder of every
text that names a kitchen thing:

- **a refusal the rules read clearly** (what the kitchen cannot do, a contradiction) stands
  unless the second grounder is sure of a goal (``overrule_sure``) that passes the checks below,
  and the refusal is not that a thing cannot take a state ("heat the knife": a language model
  drops the state and reads the rest). The rules misread asides and a new voice's words as a
  second place, a contradiction or a fixture to move ("the left stove plate ... but the plate
  stays off" read as both burners on and off; "Max, NOT on the sofa"); on the texts to refuse the
  second grounder is seldom sure. Taken more readily: (i) where the only impossibility is an
  unknown word after "in" or "on" ("on Friday", "in this house"; not a kitchen thing this
  kitchen lacks nor the robot's hand, :data:`~uamcts.models.grounders.lexicon.ABSENT_PLACES` and
  its neighbours), the second reading is judged as any text's; (ii) where the rules read one
  thing in two places (an aside misread as a second place is common, a real contradiction the
  second grounder reads unsure), it is taken at ``two_places_sure`` or more with the thing in
  one of those places; (iii) where every impossibility is a verb the rules gave the wrong thing
  ("warm the loaf, and wash the mug" read as a washed loaf; "the cup in the icebox" read as
  moving the fridge), at ``misread_sure`` or more where it gives that state to another thing the
  text names, or uses that fixture as a place;
- **where both read the same goal** it is taken, at the higher confidence and at least
  ``agree_sure``: two readers this unlike seldom agree on a wrong conjunction (all 95 rewordings of
  ``test16``/``test17`` they read alike were right), while each alone is unsure of texts in a voice
  neither was built on (an operation order's "MISSION: ... secured in refrigerator"). The second
  reading agrees too where it reads the same and more only about things the text never names
  (a language model adds "in(mug,trash_can)" to a request for the apple): those are dropped first;
- **where the rules are sure** (``sure``) their reading stands, unless the second grounder reads
  every literal of the rules' and more, passing the checks below (the rules skip a phrase they do
  not know, "put the pan on the right fire", and are sure of the rest), and more than the place a
  text names as the means of a state ("heat the apple in the microwave": hot, not in the
  microwave; :func:`only_means`, wherever the rules read a goal). A second grounder that
  reads no request where the rules are sure is not heeded: the shipped ``hf`` adapter refused
  short plain requests ("Put the mug in the microwave") until it was trained on them;
- **elsewhere** the second reading is taken where it is understood and passes three checks, else
  the rules' own answer stands:

  - **every object its goal names is named in the text** (a vocabulary phrase of the object, or
    for a slice its loaf or a slice phrase): a language model trained to answer with vocabulary
    facts writes some object into a request the kitchen cannot do ("heat the knife" read as a
    hot mug); the rules' lexicon says which objects a text names, whatever the grammar around
    them;
  - **every place its goal puts an object is named in the text** (a phrase of that place; for a
    counter, any counter or the fixture it stands beside; for a burner, any burner or the stove):
    a request for a place the kitchen lacks ("the mug in the car") must not become a place it
    has;
  - **it does not drop what the rules read**: where the rules' own reading holds every literal
    of the language model's and more, the rules' reading stands.

A text that names nothing in the kitchen (no object, receptacle or appliance the lexicon knows)
is refused without asking: no reading of it could pass the first check. Where the second
grounder cannot be built (its extra not installed: ``pip install 'uamcts[hf-grounder]'``), the
rules' answer stands, counted in ``usage()["second_unavailable"]`` with the reason.

Options: ``second`` (a registry name, default ``hf``), ``second_options`` (its keyword options),
``sure`` (default 0.95), ``verify`` (ask the second grounder of the rules' sure readings too,
default true; false keeps a sure reading without asking, and never loads the language model for
the built-in tasks' own instructions), ``two_places_sure`` (default 0.7), ``misread_sure``
(default 0.7), ``agree_sure`` (default 0.6), ``overrule_sure`` (default 0.8; 1 keeps every
clear refusal of the rules without asking), ``threshold``.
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
                 verify: bool = True, two_places_sure: float = 0.7, misread_sure: float = 0.7, agree_sure: float = 0.6,
                 overrule_sure: float = 0.8, **kw: Any):
        super().__init__(**kw)
        from uamcts.models.grounders.rules import RulesGrounder

        if second in ("cascade", "rules"):
            raise ConfigError(f"option 'second' must be another grounder than {second!r}")
        if not isinstance(verify, bool):
            raise ConfigError(f"option 'verify' must be true or false, got {verify!r}")
        for option, value in (("sure", sure), ("two_places_sure", two_places_sure), ("misread_sure", misread_sure),
                              ("agree_sure", agree_sure), ("overrule_sure", overrule_sure)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= float(value) <= 1.0:
                raise ConfigError(f"option '{option}' must be a number in [0, 1], got {value!r}")
        if second_options is not None and not isinstance(second_options, dict):
            raise ConfigError(f"option 'second_options' must be a dict, got {second_options!r}")
        from uamcts.models.grounders.base import grounder_class
        from uamcts.models.options import check_options

        self.sure = float(sure)
        self.two_places_sure = float(two_places_sure)
        self.misread_sure = float(misread_sure)
        self.agree_sure = float(agree_sure)
        self.overrule_sure = float(overrule_sure)
        self.verify = verify
        self.first = RulesGrounder(threshold=self.threshold, cache_size=0)
        check_options("grounder", second, grounder_class(second), second_options or {})
        self._second_spec = (second, dict(second_options or {}))
        self._second: GoalGrounder | None = None
        self.asked = 0  # texts the second grounder was asked
        self.rejected = {"two_places": 0, "misread": 0, "unnamed_object": 0, "unnamed_place": 0,
                         "fewer_literals": 0, "means": 0}  # its readings not taken, by check
        self.confirmed = 0  # texts both read the same
        self.unavailable: str | None = None  # why the second grounder could not be built
        self.unavailable_count = 0

    @property
    def second(self) -> GoalGrounder:
        """Built when first asked: a language model takes seconds to load, and with ``verify``
        off the rules are sure of every built-in task's own instruction."""
        if self._second is None:
            from uamcts.models.grounders.base import make_grounder

            name, options = self._second_spec
            self._second = make_grounder(name, threshold=self.threshold, **options)
        return self._second

    def _cache_extra(self) -> str:
        name, options = self._second_spec
        return (f"{super()._cache_extra()}|{self.sure}|{self.verify}|{self.two_places_sure}|{self.misread_sure}|"
                f"{self.agree_sure}|{self.overrule_sure}|{name}|{sorted(options.items())!r}")

    def info(self) -> dict[str, Any]:
        name, options = self._second_spec
        return {**super().info(), "sure": self.sure, "verify": self.verify, "two_places_sure": self.two_places_sure,
                "misread_sure": self.misread_sure, "agree_sure": self.agree_sure,
                "overrule_sure": self.overrule_sure, "second": name,
                "second_options": options}

    def usage(self) -> dict[str, Any]:
        out = {**super().usage(), "second_asked": self.asked, "second_confirmed": self.confirmed,
               "second_rejected": dict(self.rejected)}
        if self.unavailable is not None:
            out["second_unavailable"] = {"count": self.unavailable_count, "reason": self.unavailable}
        if self._second is not None:
            out["second"] = self._second.usage()
        return out

    def _ground(self, instruction: str, facts: np.ndarray | None) -> Grounding:
        first = self.first._ground(instruction, facts)
        sure = first.goal is not None and first.confidence >= self.sure
        rules = Grounding(first.goal, first.confidence if first.goal is not None else 0.0, "cascade:rules",
                          reason=first.reason)
        if sure and not self.verify:
            return rules
        two_places = _TWO_PLACES.match(first.reason) if first.goal is None else None
        definite = first.goal is None and first.reason.startswith(DEFINITE_REFUSALS) and \
            not only_unknown_places(first.reason) and two_places is None
        if definite and not may_be_misread(first.reason) and self.overrule_sure >= 1.0:
            return rules
        if not names_a_kitchen_thing(instruction):
            return rules
        second = self._ask(instruction, facts)
        if second is None:
            return rules
        if two_places is not None:
            # the rules read one thing put in two places: a contradiction, or their misreading of
            # an aside ("sponge in the drawer - pan in the cupboard - knife, sink"); the second
            # reading is taken only where it is sure and puts the thing in one of those places
            if not _one_of_the_places(second, two_places, self.two_places_sure):
                self.rejected["two_places"] += 1
                return rules
        elif definite:
            # a refusal the rules read clearly stands unless the second reading is sure of a goal
            # (``overrule_sure``) or explains every impossibility as a verb the rules gave the
            # wrong thing (``misread_sure``); the name checks below still apply
            explained = second.goal is not None and second.confidence >= self.misread_sure \
                and misread(first.reason, second.goal)
            overruled = second.goal is not None and second.confidence >= self.overrule_sure \
                and not asks_an_impossible_state(first.reason)
            if not explained and not overruled:
                self.rejected["misread"] += 1
                return rules
        first_literals = _literals(first.goal) if first.goal is not None else None
        second_literals = _literals(second.goal) if second.goal is not None else None
        # the objects of the second reading the text never names (read once: the agreement and
        # the name check below both use them)
        invented = objects_not_named(second.goal, instruction) if second.goal is not None else []
        if first_literals is not None and second_literals is not None:
            # both read the same goal, or the second the same with facts about things the text
            # never names (a language model adds "in(mug,trash_can)" to a request for the apple)
            if first_literals == _without_objects(second_literals, invented):
                self.confirmed += 1
                details = {"confirmed_by": second.grounder, "second_confidence": float(second.confidence)}
                if invented:
                    details["second_invented"] = invented
                return Grounding(first.goal, max(first.confidence, second.confidence, self.agree_sure),
                                 "cascade:rules", reason=first.reason, details=details)
        if not second.understood(self.threshold):
            return rules
        for check, unnamed in (("unnamed_object", invented), ("unnamed_place", places_not_named(second.goal, instruction))):
            if unnamed:
                self.rejected[check] += 1
                if first.goal is None and not definite:  # a clear refusal keeps its own reason
                    return Grounding(None, 0.0, "cascade:rules",
                                     reason=f"{second.grounder} read {', '.join(unnamed)}, which the text does not name")
                return rules
        if first.goal is not None:
            if second_literals > first_literals and only_means(second_literals - first_literals, first_literals):
                self.rejected["means"] += 1
                return rules  # "heat the apple in the microwave": the rules read how, not where
            if sure and not second_literals > first_literals:
                return rules  # sure rules are kept unless the second reads all of theirs and more
            if second_literals < first_literals:
                self.rejected["fewer_literals"] += 1
                return rules
        return Grounding(second.goal, second.confidence, f"cascade:{second.grounder}", reason=second.reason)

    def _ask(self, instruction: str, facts: np.ndarray | None) -> Grounding | None:
        """The second grounder's reading, or None where it cannot be built."""
        if self.unavailable is None:
            try:
                second_grounder = self.second
            except (ImportError, ConfigError) as e:  # its extra missing (options were checked above)
                self.unavailable = f"{type(e).__name__}: {e}"
        if self.unavailable is not None:
            self.unavailable_count += 1
            return None
        self.asked += 1
        return second_grounder.ground(instruction, facts)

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


_CANNOT_PREFIX = "the kitchen cannot do this: "
_CANNOT_STATE = re.compile(r"^(.+) cannot be (cleaned|heated|cooled|sliced)$")
_CANNOT_MOVE = re.compile(r"^(.+) is not something the robot can move$")
_STATE_OF = {"cleaned": "clean", "heated": "hot", "cooled": "cold", "sliced": "sliced"}


@lru_cache(maxsize=1)
def _names_of_texts() -> dict[str, str]:
    """The vocabulary name of each object's and receptacle's text ("the bread loaf": bread)."""
    from uamcts.domain.vocabulary import OBJECTS, RECEPTACLES

    return {spec.text: spec.name for spec in (*OBJECTS, *RECEPTACLES)}


def _misread_parts(reason: str) -> list[tuple[str, str, str]] | None:
    """The parts of a "cannot do" refusal (``reason``) a misattributed verb explains, as
    (kind, name, state): ("state", object, predicate) for "X cannot be heated", ("move",
    receptacle, "") for "X is not something the robot can move", ("word", w, "") for an unknown
    word after "in"/"on" that names no kitchen thing this kitchen lacks; None where any part is
    something else (the request really asks what the kitchen cannot do)."""
    if not reason.startswith(_CANNOT_PREFIX):
        return None
    names = _names_of_texts()
    parts = []
    for part in reason[len(_CANNOT_PREFIX):].split("; "):
        if (m := _UNKNOWN_PLACE.match(part)) is not None and m.group(1) not in _absent_words():
            parts.append(("word", m.group(1), ""))
        elif (m := _CANNOT_STATE.match(part)) is not None and m.group(1) in names:
            parts.append(("state", names[m.group(1)], _STATE_OF[m.group(2)]))
        elif (m := _CANNOT_MOVE.match(part)) is not None and m.group(1) in names:
            parts.append(("move", names[m.group(1)], ""))
        else:
            return None
    return parts


#: where a state is given: the place a text names as the means ("heat it in the microwave")
_MEANS_PLACE = {"hot": "microwave", "clean": "sink_basin", "cold": "fridge"}


def only_means(extra, literals) -> bool:
    """Whether every literal of ``extra`` puts a thing where ``literals`` give it its state
    ("in(apple,microwave)" beside "hot(apple)"): the place a text names as the way to the state,
    which the rules read as no end condition and a language model may read as one."""
    def means(lit: str) -> bool:
        m = re.fullmatch(r"in\((\w+),(\w+)\)", lit)
        return m is not None and any(place == m.group(2) and f"{state}({m.group(1)})" in literals
                                     for state, place in _MEANS_PLACE.items())

    return bool(extra) and all(means(lit) for lit in extra)


def asks_an_impossible_state(reason: str) -> bool:
    """Whether the rules' refusal (``reason``) says a thing cannot take a state ("the knife cannot
    be heated"): a language model reads such a request without the state more often than it
    reads it right ("Apple sliced and secured in refrigerator" read as the apple in the fridge),
    so no sure second reading overrules it."""
    if not reason.startswith(_CANNOT_PREFIX):
        return False
    return any(_CANNOT_STATE.match(part) for part in reason[len(_CANNOT_PREFIX):].split("; "))


def may_be_misread(reason: str) -> bool:
    """Whether every impossibility of the rules' refusal (``reason``) could be a verb they gave
    the wrong thing (:func:`misread`)."""
    return _misread_parts(reason) is not None


def misread(reason: str, goal) -> bool:
    """Whether ``goal`` (another reading) explains every impossibility of the rules' refusal
    (``reason``) as a verb the rules gave the wrong thing: the state they could not give an
    object it gives another ("warm up the loaf, wash the mug" read as a washed loaf), the fixture
    they read as moved it uses as a place ("the cup in the icebox" read as moving the fridge)."""
    from uamcts.domain.goals import object_goals

    parts = _misread_parts(reason)
    if parts is None or goal is None:
        return False
    literals = _literals(goal)
    places = {og.where for og in object_goals(goal)}
    for kind, name, state in parts:
        if kind == "state" and not any(lit.startswith(f"{state}(") and lit != f"{state}({name})"
                                       for lit in literals):
            return False
        if kind == "move" and name not in places:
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


def _without_objects(literals: frozenset, objects) -> frozenset:
    """``literals`` less those about any of ``objects`` (an argument of the literal)."""
    if not objects:
        return literals
    drop = set(objects)
    return frozenset(lit for lit in literals
                     if not drop & set(lit.removeprefix("not ").partition("(")[2].rstrip(")").split(",")))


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


__all__ = ["CascadeGrounder", "DEFINITE_REFUSALS", "asks_an_impossible_state", "may_be_misread", "only_means", "misread", "names_a_kitchen_thing",
           "objects_not_named", "only_unknown_places", "places_not_named"]
