"""Goals as the agent understands them: conjunctions of vocabulary facts, true or false.

A goal is a :class:`uamcts.domain.astar.Goal` (``true`` and ``false`` fact keys). This module
gives it the forms people and programs write and read:

* :func:`parse_goal` reads the literal form ``"in(mug,microwave), clean(mug), not open(fridge),
  tidy"`` (facts as the vocabulary writes them, ``not FACT`` for a false one, ``tidy`` for every
  door closed and everything switched off); :func:`goal_literals` / :func:`format_goal` write it.
* :func:`describe_goal` says it in English ("the mug is clean and in the microwave; every door is
  closed and everything is switched off").
* :func:`object_goals` splits it per object (what must become true of each object: clean, hot,
  cold, sliced, where it ends), in the order the goal names them. A learned model trained on
  single-object tasks reads a compositional goal one object goal at a time
  (:func:`object_goal_spec` gives the (template, object, target) it was trained on).
* :func:`goal_task` makes a :class:`~uamcts.domain.tasks.Task` of any goal: its checklist (the
  object goals in order, then tidiness) and a scenario in which every object the goal names
  starts somewhere else than where the goal wants it and in the other state.

Checking goals is the symbolic domain's business (:meth:`Goal.satisfied`), not this module's.
"""

from __future__ import annotations

import difflib
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from uamcts.errors import ConfigError
from uamcts.domain.astar import Goal
from uamcts.domain.vocabulary import (
    APPLIANCES,
    FACT_INDEX,
    OBJECTS,
    OPENABLES,
    ReceptacleKind,
    appliance_spec,
    object_spec,
    receptacle_spec,
)

#: the literals of ``tidy``: every door and drawer closed, every appliance off
TIDY_FALSE: tuple[str, ...] = tuple(f"open({r.name})" for r in OPENABLES) + tuple(
    f"is_on({a.name})" for a in APPLIANCES
)
TIDY_WORD = "tidy"
#: object properties a goal may ask for, in the order a person would do them
PROPERTIES = ("clean", "sliced", "hot", "cold")
_PROPERTY_TEMPLATE = {"clean": "clean_place", "sliced": "slice_place", "hot": "heat_place",
                      "cold": "cool_place"}

_LITERAL_RE = re.compile(r"\s*(not\s+)?([a-z_]+\([a-z_,\s]*\)|[a-z_]+)\s*$")


# --------------------------------------------------------------------------------------------
# The literal form
# --------------------------------------------------------------------------------------------


def _split_literals(text: str) -> list[str]:
    """Split at commas outside parentheses: ``in(mug,sink_basin), tidy`` -> two literals."""
    out, depth, cur = [], 0, []
    for ch in text:
        if ch == "(":
            depth += 1
        elif ch == ")":
            depth -= 1
        if ch == "," and depth == 0:
            out.append("".join(cur))
            cur = []
        else:
            cur.append(ch)
    out.append("".join(cur))
    return [p.strip() for p in out if p.strip()]


def _fact_key(raw: str) -> str:
    key = re.sub(r"\s+", "", raw)
    if key not in FACT_INDEX:
        near = difflib.get_close_matches(key, FACT_INDEX, n=3, cutoff=0.6)
        hint = f"; did you mean {', '.join(near)}?" if near else ""
        raise ConfigError(
            f"unknown fact {key!r} in the goal{hint} (facts are written as the vocabulary writes "
            "them: in(mug,microwave), on(apple,dining_table), clean(mug), hot(apple), cold(cup), "
            "sliced(bread), open(fridge), is_on(faucet), holding(knife), at(sink); 'not FACT' for "
            "a false one; 'tidy' for every door closed and everything off)")
    return key


def parse_goal(text: str | Sequence[str]) -> Goal:
    """A Goal from its literal form (a string or a list of literals); ConfigError if malformed.

    Contradictions (a fact both required and forbidden) are refused here: no state meets them.
    """
    items = _split_literals(text) if isinstance(text, str) else [str(t).strip() for t in text]
    if not items:
        raise ConfigError("the goal is empty: give at least one fact (e.g. 'in(mug,microwave)')")
    true: list[str] = []
    false: list[str] = []
    for item in items:
        m = _LITERAL_RE.match(item.lower())
        if m is None:
            raise ConfigError(f"cannot read {item!r} as a goal literal (FACT, 'not FACT' or 'tidy')")
        negated, body = bool(m.group(1)), m.group(2)
        if body == TIDY_WORD:
            if negated:
                raise ConfigError("'not tidy' is not a goal: name the doors or appliances instead")
            false.extend(TIDY_FALSE)
            continue
        key = _fact_key(body)
        (false if negated else true).append(key)
    return make_goal(true, false)


def make_goal(true: Iterable[str], false: Iterable[str]) -> Goal:
    """A Goal with duplicates dropped (first mention kept); ConfigError on a contradiction."""
    t = tuple(dict.fromkeys(true))
    f = tuple(dict.fromkeys(false))
    both = sorted(set(t) & set(f))
    if both:
        raise ConfigError(f"the goal contradicts itself: {', '.join(both)} both true and false")
    places: dict[str, list[str]] = {}
    for key in t:
        if key.startswith(("in(", "on(")):
            obj, rec = key[key.index("(") + 1:-1].split(",")
            places.setdefault(obj, []).append(rec)
    for obj, recs in places.items():
        if len(recs) > 1:
            raise ConfigError(f"the goal puts the {obj} in two places at once: {', '.join(recs)}")
    both_temps = sorted({k[4:-1] for k in t if k.startswith("hot(")} &
                        {k[5:-1] for k in t if k.startswith("cold(")})
    if both_temps:
        # the domain's rules: becoming hot clears cold and the other way round
        raise ConfigError(f"the goal contradicts itself: the {both_temps[0]} both hot and cold")
    held = [k for k in t if k.startswith("holding(")]
    if len(held) > 1:
        raise ConfigError(f"the goal holds two things in one hand: {', '.join(held)}")
    for k in held:
        obj = k[8:-1]
        if obj in places:
            raise ConfigError(f"the goal contradicts itself: the {obj} held and "
                              f"at the {places[obj][0]} at once")
    return Goal(t, f)


def is_tidy(goal: Goal) -> bool:
    """Whether the goal asks for every door closed and everything switched off."""
    return set(TIDY_FALSE) <= set(goal.false)


def goal_literals(goal: Goal) -> list[str]:
    """The literal form as a list: true facts, ``not`` facts, and ``tidy`` for the tidy clause."""
    out = list(goal.true)
    tidy = is_tidy(goal)
    out += [f"not {k}" for k in goal.false if not (tidy and k in TIDY_FALSE)]
    if tidy:
        out.append(TIDY_WORD)
    return out


def format_goal(goal: Goal) -> str:
    return ", ".join(goal_literals(goal))


def goal_key(goal: Goal) -> tuple[frozenset, frozenset]:
    """Order-free identity: two goals are the same goal when their literal sets are."""
    return frozenset(goal.true), frozenset(goal.false)


def same_goal(a: Goal, b: Goal) -> bool:
    return goal_key(a) == goal_key(b)


def goal_to_dict(goal: Goal) -> dict:
    return {"true": list(goal.true), "false": list(goal.false), "text": format_goal(goal)}


def goal_from_dict(d: dict) -> Goal:
    return make_goal(d.get("true", ()), d.get("false", ()))


# --------------------------------------------------------------------------------------------
# Per object
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ObjectGoal:
    """What the goal asks of one object: properties to gain and where it must end (or None)."""

    obj: str
    properties: tuple[str, ...] = ()  # among PROPERTIES, for the object itself
    where: str | None = None  # a receptacle

    @property
    def literals(self) -> tuple[str, ...]:
        out = [f"{p}({self.obj})" for p in self.properties]
        if self.where is not None:
            out.append(location_fact(self.obj, self.where))
        return tuple(out)


def location_fact(obj: str, receptacle: str) -> str:
    """``in(obj,r)`` for a container, ``on(obj,r)`` for a surface."""
    kind = receptacle_spec(receptacle).kind
    return f"{'in' if kind is ReceptacleKind.CONTAINER else 'on'}({obj},{receptacle})"


def _args(key: str) -> tuple[str, list[str]]:
    pred, rest = key.split("(", 1)
    return pred, rest[:-1].split(",")


def object_goals(goal: Goal) -> list[ObjectGoal]:
    """The goal's positive object facts grouped by object, in the order the goal first names
    each object. A slice's loaf that must be sliced is folded into the slice's goal."""
    order: list[str] = []
    props: dict[str, list[str]] = {}
    where: dict[str, str] = {}
    for key in goal.true:
        pred, args = _args(key)
        if pred in PROPERTIES:
            obj = args[0]
            props.setdefault(obj, []).append(pred)
        elif pred in ("in", "on"):
            obj = args[0]
            where[obj] = args[1]
        else:
            continue
        if obj not in order:
            order.append(obj)
    out = []
    for obj in order:
        spec = object_spec(obj)
        if spec.slice_of is None and any(
                o.slice_of == obj and o.name in order for o in OBJECTS) and props.get(obj) == ["sliced"]:
            continue  # "sliced(bread)" next to the slice's own goal says nothing more
        p = tuple(sorted(props.get(obj, ()), key=PROPERTIES.index))
        out.append(ObjectGoal(obj, p, where.get(obj)))
    return out


def object_goal_spec(og: ObjectGoal) -> tuple[str, str, str | None]:
    """(template, object, target) of one object goal, as the single-object task family names it:
    a slice's goal is ``slice_place`` of its loaf; the first property picks the template."""
    spec = object_spec(og.obj)
    if spec.slice_of is not None:
        return "slice_place", spec.slice_of, og.where
    template = "place"
    for p in og.properties:
        template = _PROPERTY_TEMPLATE[p]
        break
    return template, og.obj, og.where


# --------------------------------------------------------------------------------------------
# In English
# --------------------------------------------------------------------------------------------


def _obj(o: str) -> str:
    return object_spec(o).text


def _where(r: str) -> str:
    spec = receptacle_spec(r)
    return f"{'in' if spec.kind is ReceptacleKind.CONTAINER else 'on'} {spec.text}"


def describe_object_goal(og: ObjectGoal) -> str:
    parts = []
    if og.properties:
        parts.append(" and ".join(og.properties))
    if og.where is not None:
        parts.append(_where(og.where))
    return f"{_obj(og.obj)} is {' and '.join(parts)}"


def describe_goal(goal: Goal) -> str:
    """The goal in English, one clause per object goal, then the other literals."""
    clauses = [describe_object_goal(og) for og in object_goals(goal)]
    covered = {lit for og in object_goals(goal) for lit in og.literals}
    for key in goal.true:
        if key in covered or key.startswith("sliced("):
            continue
        pred, args = _args(key)
        if pred == "open":
            clauses.append(f"{receptacle_spec(args[0]).text} is open")
        elif pred == "is_on":
            clauses.append(f"{appliance_spec(args[0]).text} is on")
        elif pred == "holding":
            clauses.append(f"the robot holds {_obj(args[0])}")
        elif pred == "at":
            clauses.append(f"the robot is at the {args[0].replace('_', ' ')}")
        else:
            clauses.append(key)
    tidy = is_tidy(goal)
    for key in goal.false:
        if tidy and key in TIDY_FALSE:
            continue
        pred, args = _args(key)
        if pred == "open":
            clauses.append(f"{receptacle_spec(args[0]).text} is closed")
        elif pred == "is_on":
            clauses.append(f"{appliance_spec(args[0]).text} is off")
        elif pred in ("in", "on"):
            clauses.append(f"{_obj(args[0])} is not {_where(args[1])}")
        else:
            clauses.append(f"not {key}")
    if tidy:
        clauses.append("every door is closed and everything is switched off")
    return "; ".join(clauses) if clauses else "(nothing)"


# --------------------------------------------------------------------------------------------
# Tasks from goals
# --------------------------------------------------------------------------------------------

#: template of tasks made from a goal (not one of the single-object family's templates)
GOAL_TEMPLATE = "goal"

#: where an object may start when a goal wants it elsewhere (closed containers favoured by the
#: order: the sampler draws uniformly, so this is the set, not a preference)
_START_OPTIONS: dict[str, tuple[str, ...]] = {
    "mug": ("cabinet", "sink_basin", "dining_table", "counter_fridge", "counter_drawer",
            "counter_microwave", "counter_cabinet"),
    "bread": ("fridge", "cabinet", "dining_table", "counter_fridge", "counter_cabinet"),
    "knife": ("drawer", "dining_table", "counter_drawer", "counter_sink"),
    "apple": ("fridge", "dining_table", "counter_fridge", "counter_microwave"),
    "pan": ("cabinet", "burner_right", "counter_cabinet", "counter_sink"),
    "bowl": ("cabinet", "fridge", "dining_table", "counter_microwave"),
    "cup": ("cabinet", "fridge", "dining_table", "counter_cabinet"),
    "tomato": ("fridge", "dining_table", "counter_fridge"),
    "sponge": ("drawer", "cabinet", "counter_sink"),
}
_HEATERS = ("microwave", "burner_left", "burner_right")


def goal_scenario(goal: Goal, *, open_: Sequence[str] = (), on: Sequence[str] = ()):
    """A scenario where the goal is not met at the start: every object the goal names starts
    away from its goal receptacle (and out of the fridge or heaters when it must become cold or
    hot), dirty when it must become clean; the goal's receptacles are kept free of distractors."""
    from uamcts.domain.tasks import Scenario

    start = []
    dirty = []
    keep_free = []
    for og in object_goals(goal):
        spec = object_spec(og.obj)
        obj = spec.slice_of or og.obj
        options = [r for r in _START_OPTIONS.get(obj, ()) if r != og.where]
        if "cold" in og.properties:
            options = [r for r in options if r != "fridge"]
        if "hot" in og.properties:
            options = [r for r in options if r not in _HEATERS]
        if spec.slice_of is None and options and obj not in dict(start):
            start.append((obj, tuple(options)))
        if "clean" in og.properties:
            dirty.append(og.obj)
        if og.where is not None and og.where not in keep_free:
            keep_free.append(og.where)
    return Scenario(start=tuple(start), dirty=tuple(dirty), open=tuple(open_), on=tuple(on),
                    keep_free=tuple(keep_free))


def goal_checklist(goal: Goal):
    """Subgoals in order: each object goal's properties, then its place; the other literals;
    tidiness last (what the progress of an ordered plan passes through)."""
    from uamcts.domain.tasks import Subgoal

    items = []
    covered: set[str] = set()
    for og in object_goals(goal):
        for p in og.properties:
            items.append(Subgoal(f"{_obj(og.obj)} is {p}", true=(f"{p}({og.obj})",)))
        if og.where is not None:
            lit = location_fact(og.obj, og.where)
            items.append(Subgoal(f"{_obj(og.obj)} is {_where(og.where)}", true=(lit,)))
        covered.update(og.literals)
    rest_true = tuple(k for k in goal.true if k not in covered)
    tidy = is_tidy(goal)
    rest_false = tuple(k for k in goal.false if not (tidy and k in TIDY_FALSE))
    if rest_true or rest_false:
        items.append(Subgoal("the other conditions hold", true=rest_true, false=rest_false))
    if tidy:
        items.append(Subgoal("every door is closed and everything is switched off", false=TIDY_FALSE))
    return tuple(items)


def goal_task(goal: Goal, task_id: str, instruction: str, scenario=None):
    """A Task whose success is ``goal`` (see the module docstring)."""
    from uamcts.domain.tasks import Task

    if not goal.true and not goal.false:
        raise ConfigError("the goal is empty")
    ogs = object_goals(goal)
    first = ogs[0] if ogs else None
    obj = first.obj if first else ""
    target = (first.where or "") if first else ""
    return Task(id=task_id, instruction=instruction, goal=goal, checklist=goal_checklist(goal),
                scenario=scenario if scenario is not None else goal_scenario(goal),
                template=GOAL_TEMPLATE, obj=obj, target=target)


__all__ = [
    "GOAL_TEMPLATE",
    "Goal",
    "ObjectGoal",
    "PROPERTIES",
    "TIDY_FALSE",
    "describe_goal",
    "describe_object_goal",
    "format_goal",
    "goal_checklist",
    "goal_from_dict",
    "goal_key",
    "goal_literals",
    "goal_scenario",
    "goal_task",
    "goal_to_dict",
    "is_tidy",
    "location_fact",
    "make_goal",
    "object_goal_spec",
    "object_goals",
    "parse_goal",
    "same_goal",
]
