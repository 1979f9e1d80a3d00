"""Tasks: instruction, goal literals, an ordered progress checklist, a success check, a scenario.

The five evaluation tasks T1-T5 follow the paper; :func:`task_family` generates training tasks
from five templates that never coincide with them.

Templates (``template``, ``obj``, ``target``):

* ``place``        place ``obj`` in / on ``target``
* ``clean_place``  clean ``obj`` (sink basin + running faucet), then place it
* ``slice_place``  slice the loaf ``obj`` with a knife, then place its slice
* ``heat_place``   heat ``obj`` (microwave or a burner), then place it
* ``cool_place``   cool ``obj`` (a closed fridge), then place it

Every goal also carries the tidiness literals ``not open(r)`` for every door / drawer and
``not is_on(a)`` for every appliance, and every instruction says so ("... then leave every door
closed and everything switched off").

**Disjointness.** A task is identified by its triple (template, obj, target). T1-T5 are the
triples in :data:`EVALUATION_TRIPLES`; every task of the family has a triple outside that set, so
a model trained on the family is tested on (template, object, target) combinations it never saw.

**Progress.** ``checklist_progress(state) = k / n`` where ``n`` is the number of checklist items
and ``k`` the length of the longest PREFIX of the checklist whose items all hold in ``state``
(item i counts only if items 1..i-1 hold too). Items are chosen to stay true once reached along
the expert plan (the object has left its start container, it is clean, it is in place, the
kitchen is tidy), so the progress of an optimal plan never decreases and ends at 1.

**Scenario.** How the task-relevant objects start (allowed receptacles, dirty / clean), where the
robot may start, which doors start open and which appliances start on, and which receptacles no
distractor may occupy. :func:`uamcts.domain.initial.sample_initial` realises it.

The default kitchen of T1-T5: the objects a task needs are stored inside closed containers, the
sink basin holds the dirty bowl and cup, and the robot starts at a station none of the task's
actions need. T4's kitchen was also left untidy (the water runs, the right burner is on, three
doors stand open): throwing an apple away is otherwise a seven-step task in this action space.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from uamcts.errors import UnknownNameError
from uamcts.domain.astar import Goal
from uamcts.domain.state import State
from uamcts.domain.vocabulary import (
    APPLIANCES,
    OBJECTS,
    OPENABLES,
    RECEPTACLES,
    ReceptacleKind,
    object_spec,
    receptacle_spec,
)

# --------------------------------------------------------------------------------------------
# Where objects may sensibly be asked to go
# --------------------------------------------------------------------------------------------

COUNTERS = ("counter_fridge", "counter_drawer", "counter_sink", "counter_microwave", "counter_cabinet")
_TABLE = ("dining_table",)

#: receptacles a task may ask an object to end in (sensible ones: no pan in the microwave, no
#: knife in the trash, no mug on a burner)
TARGET_PLACES: dict[str, tuple[str, ...]] = {
    "mug": COUNTERS + _TABLE + ("cabinet", "sink_basin", "microwave"),
    "bread": COUNTERS + _TABLE + ("fridge", "cabinet", "microwave", "trash_can"),
    "bread_slice": COUNTERS + _TABLE + ("fridge", "microwave", "trash_can"),
    "knife": COUNTERS + _TABLE + ("drawer", "sink_basin"),
    "apple": COUNTERS + _TABLE + ("fridge", "sink_basin", "microwave", "trash_can"),
    "pan": COUNTERS + ("burner_left", "burner_right", "cabinet", "sink_basin"),
    "bowl": COUNTERS + _TABLE + ("cabinet", "sink_basin", "microwave", "fridge"),
    "cup": COUNTERS + _TABLE + ("cabinet", "sink_basin", "microwave", "fridge"),
    "tomato": COUNTERS + _TABLE + ("fridge", "sink_basin", "trash_can"),
    "tomato_slice": COUNTERS + _TABLE + ("fridge", "trash_can"),
    "sponge": COUNTERS + ("sink_basin", "drawer", "cabinet", "trash_can"),
}
assert set(TARGET_PLACES) == {o.name for o in OBJECTS}

TEMPLATES = ("place", "clean_place", "slice_place", "heat_place", "cool_place")

TIDY_FALSE: tuple[str, ...] = tuple(f"open({r.name})" for r in OPENABLES) + tuple(
    f"is_on({a.name})" for a in APPLIANCES
)
TIDY_TEXT = "then leave every door closed and everything switched off"


def loc_fact(obj: str, receptacle: str) -> str:
    """``in(obj,r)`` for a container, ``on(obj,r)`` for a surface."""
    kind = receptacle_spec(receptacle).kind
    return f"{'in' if kind is ReceptacleKind.CONTAINER else 'on'}({obj},{receptacle})"


# --------------------------------------------------------------------------------------------
# Data
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Subgoal:
    """One checklist item: a conjunction of literals, with a text for people and language models."""

    text: str
    true: tuple[str, ...] = ()
    false: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "_goal", Goal(tuple(self.true), tuple(self.false)))

    def satisfied(self, state_or_facts) -> bool:
        return self._goal.satisfied(_facts(state_or_facts))


@dataclass(frozen=True)
class Scenario:
    """How a task's kitchen starts (see the module docstring); names from the vocabulary.

    ``start`` maps each constrained object to the receptacles it may start in (one is drawn
    uniformly among those with room); ``dirty`` / ``clean`` fix the cleanliness of cleanable
    objects (the others are drawn at random); ``robot_start`` lists the stations the robot may
    start at (empty: any); ``open`` / ``on`` list the doors that start open and the appliances
    that start on; ``keep_free`` lists receptacles no unconstrained object may start in.
    """

    start: tuple[tuple[str, tuple[str, ...]], ...] = ()
    dirty: tuple[str, ...] = ()
    clean: tuple[str, ...] = ()
    robot_start: tuple[str, ...] = ()
    open: tuple[str, ...] = ()
    on: tuple[str, ...] = ()
    keep_free: tuple[str, ...] = ()

    @property
    def start_places(self) -> dict[str, tuple[str, ...]]:
        return dict(self.start)

    def to_dict(self) -> dict:
        return {
            "start": {o: list(rs) for o, rs in self.start},
            "dirty": list(self.dirty),
            "clean": list(self.clean),
            "robot_start": list(self.robot_start),
            "open": list(self.open),
            "on": list(self.on),
            "keep_free": list(self.keep_free),
        }


def _facts(state_or_facts) -> np.ndarray:
    if isinstance(state_or_facts, State):
        return state_or_facts.facts
    return np.asarray(state_or_facts, dtype=bool)


@dataclass(frozen=True)
class Task:
    id: str
    instruction: str
    goal: Goal
    checklist: tuple[Subgoal, ...]
    scenario: Scenario
    template: str
    obj: str
    target: str

    @property
    def triple(self) -> tuple[str, str, str]:
        return (self.template, self.obj, self.target)

    @property
    def goal_true(self) -> tuple[str, ...]:
        return self.goal.true

    @property
    def goal_false(self) -> tuple[str, ...]:
        return self.goal.false

    def is_success(self, state_or_facts) -> bool:
        """Whether every goal literal holds (facts read from physics, or a symbolic State)."""
        return self.goal.satisfied(_facts(state_or_facts))

    def checklist_progress(self, state_or_facts) -> float:
        """Fraction of the checklist satisfied in order: (longest satisfied prefix) / items."""
        facts = _facts(state_or_facts)
        k = 0
        for item in self.checklist:
            if not item.satisfied(facts):
                break
            k += 1
        return k / len(self.checklist) if self.checklist else float(self.is_success(facts))

    def to_dict(self) -> dict:
        return {
            "id": self.id,
            "instruction": self.instruction,
            "template": self.template,
            "object": self.obj,
            "target": self.target,
            "goal_true": list(self.goal.true),
            "goal_false": list(self.goal.false),
            "checklist": [
                {"text": s.text, "true": list(s.true), "false": list(s.false)} for s in self.checklist
            ],
            "scenario": self.scenario.to_dict(),
        }


# --------------------------------------------------------------------------------------------
# Building tasks from a template
# --------------------------------------------------------------------------------------------


def _name(obj: str) -> str:
    return object_spec(obj).text.removeprefix("the ")


def _place_phrase(target: str) -> str:
    spec = receptacle_spec(target)
    prep = "in" if spec.kind is ReceptacleKind.CONTAINER else "on"
    return f"{prep} {spec.text}"


def default_instruction(template: str, obj: str, target: str) -> str:
    n, where = _name(obj), _place_phrase(target)
    if template == "place":
        body = f"Put the {n} {where}"
    elif template == "clean_place":
        body = f"Put a clean {n} {where}"
    elif template == "slice_place":
        body = f"Put a slice of {n.removesuffix(' loaf')} {where}"
    elif template == "heat_place":
        body = f"Put a hot {n} {where}"
    elif template == "cool_place":
        body = f"Put a cold {n} {where}"
    else:
        raise UnknownNameError("task template", template, TEMPLATES)
    return f"{body}, {TIDY_TEXT}."


def _placed_object(template: str, obj: str) -> str:
    """The object that must end at the target (the slice for slice_place)."""
    if template == "slice_place":
        slices = [o.name for o in OBJECTS if o.slice_of == obj]
        if not slices:
            raise UnknownNameError("sliceable object", obj, [o.name for o in OBJECTS if o.sliceable])
        return slices[0]
    return obj


def valid_triple(template: str, obj: str, target: str) -> bool:
    """Whether (template, obj, target) is a sensible task."""
    if template not in TEMPLATES or obj not in TARGET_PLACES:
        return False
    spec = object_spec(obj)
    if spec.slice_of is not None:
        return False  # slices do not exist at the start; slice_place names the loaf
    if template == "slice_place":
        if not spec.sliceable:
            return False
        return target in TARGET_PLACES[_placed_object(template, obj)]
    if target not in TARGET_PLACES[obj]:
        return False
    if template == "clean_place":
        return spec.cleanable and target != "sink_basin"
    if template == "heat_place":
        # not the fridge either: the goal wants its door closed, and closing it cools what is inside
        return spec.heatable and target not in ("microwave", "burner_left", "burner_right", "fridge")
    if template == "cool_place":
        return spec.coolable and target != "fridge"
    return True


def make_task(
    task_id: str,
    template: str,
    obj: str,
    target: str,
    scenario: Scenario,
    instruction: str | None = None,
) -> Task:
    """A task from a template; the goal and checklist follow from (template, obj, target)."""
    if not valid_triple(template, obj, target):
        raise UnknownNameError("task triple", f"{template}:{obj}:{target}", ["see TARGET_PLACES"])
    placed = _placed_object(template, obj)
    at_target = loc_fact(placed, target)
    true: list[str] = []
    items: list[Subgoal] = []
    starts = scenario.start_places.get(obj, ())
    if template != "slice_place" and len(starts) == 1 and starts[0] != target:
        s = starts[0]
        items.append(Subgoal(f"the {_name(obj)} is out of {receptacle_spec(s).text}", false=(loc_fact(obj, s),)))
    if template == "clean_place":
        true.append(f"clean({obj})")
        items.append(Subgoal(f"the {_name(obj)} is clean", true=(f"clean({obj})",)))
    elif template == "slice_place":
        true.append(f"sliced({obj})")
        items.append(Subgoal(f"the {_name(obj)} is sliced", true=(f"sliced({obj})",)))
    elif template == "heat_place":
        true.append(f"hot({obj})")
        items.append(Subgoal(f"the {_name(obj)} is hot", true=(f"hot({obj})",)))
    elif template == "cool_place":
        true.append(f"cold({obj})")
        items.append(Subgoal(f"the {_name(obj)} is cold", true=(f"cold({obj})",)))
    true.append(at_target)
    items.append(Subgoal(f"the {_name(placed)} is {_place_phrase(target)}", true=(at_target,)))
    items.append(Subgoal("every door is closed and everything is switched off", false=TIDY_FALSE))
    if template == "slice_place":
        true.remove(f"sliced({obj})")  # implied by the slice existing; keep the goal minimal
    goal = Goal(tuple(true), TIDY_FALSE)
    return Task(
        id=task_id,
        instruction=instruction or default_instruction(template, obj, target),
        goal=goal,
        checklist=tuple(items),
        scenario=scenario,
        template=template,
        obj=obj,
        target=target,
    )


# --------------------------------------------------------------------------------------------
# T1-T5
# --------------------------------------------------------------------------------------------

_DISHES = (("bowl", ("sink_basin",)), ("cup", ("sink_basin",)))
_STATIONS_ALL = ("fridge", "drawer", "sink", "stove", "microwave", "cabinet", "dining_table", "trash_can")


def _away(*used: str) -> tuple[str, ...]:
    return tuple(s for s in _STATIONS_ALL if s not in used)


TASKS: tuple[Task, ...] = (
    make_task(
        "T1",
        "clean_place",
        "mug",
        "microwave",
        Scenario(
            start=(("mug", ("cabinet",)),) + _DISHES,
            dirty=("mug", "bowl", "cup"),
            robot_start=_away("cabinet", "sink", "microwave"),
            keep_free=("microwave", "counter_sink"),
        ),
        "Put a clean mug in the microwave, " + TIDY_TEXT + ".",
    ),
    make_task(
        "T2",
        "slice_place",
        "bread",
        "fridge",
        Scenario(
            start=(("bread", ("fridge",)), ("knife", ("drawer",))) + _DISHES,
            dirty=("bowl", "cup"),
            robot_start=_away("fridge", "drawer"),
            keep_free=("counter_fridge", "counter_drawer"),
        ),
        "Store a slice of bread in the fridge, " + TIDY_TEXT + ".",
    ),
    make_task(
        "T3",
        "clean_place",
        "knife",
        "dining_table",
        Scenario(
            start=(("knife", ("drawer",)),) + _DISHES,
            dirty=("knife", "bowl", "cup"),
            robot_start=_away("drawer", "sink", "dining_table"),
            keep_free=("dining_table", "counter_sink"),
        ),
        "Take the knife from the drawer, wash it and place it on the dining table, " + TIDY_TEXT + ".",
    ),
    make_task(
        "T4",
        "place",
        "apple",
        "trash_can",
        Scenario(
            start=(("apple", ("fridge",)),) + _DISHES,
            dirty=("bowl", "cup"),
            robot_start=_away("fridge", "trash_can", "sink", "stove", "cabinet", "microwave", "drawer"),
            open=("cabinet", "drawer", "microwave"),
            on=("faucet", "burner_right"),
            keep_free=("trash_can",),
        ),
        "Throw away the apple in the trash can, then tidy up: the kitchen was left with doors open "
        "and things switched on, so leave every door closed and everything switched off.",
    ),
    make_task(
        "T5",
        "clean_place",
        "pan",
        "burner_left",
        Scenario(
            start=(("pan", ("cabinet",)),) + _DISHES,
            dirty=("pan", "bowl", "cup"),
            robot_start=_away("cabinet", "sink", "stove"),
            keep_free=("burner_left", "counter_sink"),
        ),
        "Put a clean pan on the left burner of the stove, " + TIDY_TEXT + ".",
    ),
)
TASK_IDS: tuple[str, ...] = tuple(t.id for t in TASKS)
EVALUATION_TRIPLES: frozenset[tuple[str, str, str]] = frozenset(t.triple for t in TASKS)
_BY_ID = {t.id.lower(): t for t in TASKS}


def get_task(task_id: str) -> Task:
    """T1..T5 by id (case-insensitive), or a suite's task as ``<suite>/<id>`` (``unseen/U01``,
    see :mod:`uamcts.domain.suites`); :class:`UnknownNameError` otherwise."""
    key = str(task_id)
    if "/" in key:
        from uamcts.domain.suites import suite_task

        return suite_task(key)
    try:
        return _BY_ID[key.lower()]
    except KeyError:
        raise UnknownNameError("task", task_id, TASK_IDS) from None


# --------------------------------------------------------------------------------------------
# The task family
# --------------------------------------------------------------------------------------------


def family_triples(exclude: Iterable[tuple[str, str, str]] = EVALUATION_TRIPLES) -> tuple[tuple[str, str, str], ...]:
    """Every valid (template, obj, target) outside ``exclude``, in a fixed order."""
    excluded = set(exclude)
    out = []
    for template in TEMPLATES:
        for o in OBJECTS:
            for target in _ALL_RECEPTACLE_NAMES:
                t = (template, o.name, target)
                if t not in excluded and valid_triple(*t):
                    out.append(t)
    return tuple(out)


_ALL_RECEPTACLE_NAMES = tuple(r.name for r in RECEPTACLES)

#: where a family task's object may start (closed containers are favoured by the sampler below)
_FAMILY_START: dict[str, tuple[str, ...]] = {
    "mug": ("cabinet", "sink_basin", "dining_table") + COUNTERS,
    "bread": ("fridge", "cabinet", "dining_table") + COUNTERS,
    "knife": ("drawer", "sink_basin", "dining_table") + COUNTERS,
    "apple": ("fridge", "dining_table", "sink_basin") + COUNTERS,
    "pan": ("cabinet", "sink_basin", "burner_left", "burner_right") + COUNTERS,
    "bowl": ("cabinet", "fridge", "sink_basin", "dining_table") + COUNTERS,
    "cup": ("cabinet", "fridge", "sink_basin", "dining_table") + COUNTERS,
    "tomato": ("fridge", "sink_basin", "dining_table") + COUNTERS,
    "sponge": ("drawer", "cabinet", "sink_basin") + COUNTERS,
}
_HEAT_PLACES = ("microwave", "burner_left", "burner_right")


def _family_scenario(rng: np.random.Generator, template: str, obj: str, target: str) -> Scenario:
    starts = [r for r in _FAMILY_START[obj] if r != target]
    if template == "heat_place":
        starts = [r for r in starts if r not in _HEAT_PLACES]
    if template == "cool_place":
        starts = [r for r in starts if r != "fridge"]
    closed = [r for r in starts if receptacle_spec(r).openable]
    # objects start inside closed containers three times in four (when one is sensible)
    pool = closed if closed and rng.random() < 0.75 else starts
    start = str(pool[rng.integers(len(pool))])
    constrained = [(obj, (start,))]
    dirty: tuple[str, ...] = ()
    if template == "clean_place":
        dirty = (obj,)
    if template == "slice_place":
        knife_start = ("drawer", "counter_drawer", "dining_table", "counter_sink")
        k = str(knife_start[rng.integers(len(knife_start))])
        if k != start:
            constrained.append(("knife", (k,)))
    # the default kitchen's dirty dishes in the sink half the time: without them no training
    # episode ever meets a full basin, and a world model trained on the family would believe
    # there is always room to wash something (the evaluation kitchen has them)
    if (rng.random() < 0.5 and obj not in ("bowl", "cup") and start != "sink_basin"
            and target != "sink_basin"):
        constrained += [(d, where) for d, where in _DISHES]
        dirty = dirty + tuple(d for d, _ in _DISHES)
    used = {receptacle_spec(start).station, receptacle_spec(target).station}
    robot = tuple(s for s in _STATIONS_ALL if s not in used)
    # a little untidiness now and then
    opened = tuple(r.name for r in OPENABLES if rng.random() < 0.15 and r.name != start)
    on = tuple(
        a.name
        for a in APPLIANCES
        if rng.random() < 0.1 and not (a.name == "microwave" and "microwave" in opened)
    )
    return Scenario(
        start=tuple(constrained),
        dirty=dirty,
        robot_start=robot,
        open=opened,
        on=on,
        keep_free=(target,),
    )


def task_family(
    rng: np.random.Generator,
    n: int,
    *,
    templates: Sequence[str] = TEMPLATES,
    exclude: Iterable[tuple[str, str, str]] = EVALUATION_TRIPLES,
) -> list[Task]:
    """``n`` training tasks whose (template, obj, target) triples are never those of T1-T5.

    Triples are drawn without replacement (in a random order) until all are used, then again;
    each task gets its own scenario drawn from ``rng``. Ids are ``"template:obj:target#k"`` with
    ``k`` counting the repeats of a triple. Deterministic given ``rng``.
    """
    for t in templates:
        if t not in TEMPLATES:
            raise UnknownNameError("task template", t, TEMPLATES)
    pool = [t for t in family_triples(exclude) if t[0] in templates]
    if not pool:
        raise UnknownNameError("task template", ",".join(templates), TEMPLATES)
    tasks: list[Task] = []
    seen: dict[tuple[str, str, str], int] = {}
    order: list[int] = []
    while len(tasks) < n:
        if not order:
            order = [int(i) for i in rng.permutation(len(pool))]
        triple = pool[order.pop(0)]
        k = seen.get(triple, 0)
        seen[triple] = k + 1
        scenario = _family_scenario(rng, *triple)
        tasks.append(make_task(f"{':'.join(triple)}#{k}", *triple, scenario))
    return tasks


def training_tasks(n: int = 64, seed: int = 0, **kw) -> list[Task]:
    """:func:`task_family` with ``np.random.default_rng(seed)``."""
    return task_family(np.random.default_rng(seed), n, **kw)


__all__ = [
    "EVALUATION_TRIPLES",
    "Scenario",
    "Subgoal",
    "TARGET_PLACES",
    "TASKS",
    "TASK_IDS",
    "TEMPLATES",
    "TIDY_FALSE",
    "Task",
    "family_triples",
    "get_task",
    "loc_fact",
    "make_task",
    "task_family",
    "training_tasks",
    "valid_triple",
]
