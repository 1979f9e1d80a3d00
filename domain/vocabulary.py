"""The kitchen's fixed vocabulary: objects, receptacles, appliances, stations, facts and actions.

Every layout of the kitchen shares this vocabulary, so a world model trained on one layout reads
the State of another, and a checkpoint can be checked against the scene by one hash
(:func:`vocabulary_hash`). Layouts differ in where things stand, never in what exists.

Nothing here touches physics: the physics kitchen (``uamcts.sim.kitchen``) builds bodies named
after these entities and reads facts in this order; the symbolic domain (``uamcts.domain.rules``)
reasons over the same facts.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from enum import Enum
from functools import cached_property

# --------------------------------------------------------------------------------------------
# Entities
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ObjectSpec:
    """A movable object. ``slice_of`` names the loaf a pre-made slice belongs to."""

    name: str
    text: str  # how a language model reads it: "the mug"
    cleanable: bool = False
    sliceable: bool = False
    heatable: bool = False  # may become hot in a running microwave
    coolable: bool = False  # may become cold in a closed fridge
    is_knife: bool = False
    slice_of: str | None = None  # a slice exists in the world only once its loaf is sliced
    distractor: bool = False


class ReceptacleKind(str, Enum):
    CONTAINER = "container"  # in(o, r): an inside region box
    SURFACE = "surface"  # on(o, r): a top region and contact


@dataclass(frozen=True)
class ReceptacleSpec:
    name: str
    text: str
    kind: ReceptacleKind
    station: str  # the station from which the robot reaches it
    openable: bool = False  # has a door or is a drawer: must be open to put in or take out
    appliance: str | None = None  # the appliance that acts on its contents (sink, microwave, ...)


@dataclass(frozen=True)
class ApplianceSpec:
    """Something that is switched on and off: ToggleOn/ToggleOff act on it."""

    name: str
    text: str
    station: str
    control: str  # "lever", "button" or "knob": how the skill operates it


@dataclass(frozen=True)
class StationSpec:
    name: str
    text: str


STATIONS: tuple[StationSpec, ...] = (
    StationSpec("fridge", "the fridge"),
    StationSpec("drawer", "the drawer unit"),
    StationSpec("sink", "the sink"),
    StationSpec("stove", "the stove"),
    StationSpec("microwave", "the microwave"),
    StationSpec("cabinet", "the cabinet"),
    StationSpec("dining_table", "the dining table"),
    StationSpec("trash_can", "the trash can"),
)

OBJECTS: tuple[ObjectSpec, ...] = (
    ObjectSpec("mug", "the mug", cleanable=True, heatable=True),
    ObjectSpec("bread", "the bread loaf", sliceable=True, heatable=True, coolable=True),
    ObjectSpec("bread_slice", "the bread slice", heatable=True, coolable=True, slice_of="bread"),
    ObjectSpec("knife", "the knife", cleanable=True, is_knife=True),
    ObjectSpec("apple", "the apple", cleanable=True, heatable=True, coolable=True),
    ObjectSpec("pan", "the pan", cleanable=True),
    ObjectSpec("bowl", "the bowl", cleanable=True, heatable=True, distractor=True),
    ObjectSpec("cup", "the cup", cleanable=True, heatable=True, coolable=True, distractor=True),
    ObjectSpec(
        "tomato", "the tomato", sliceable=True, cleanable=True, coolable=True, distractor=True
    ),
    ObjectSpec("tomato_slice", "the tomato slice", coolable=True, slice_of="tomato", distractor=True),
    ObjectSpec("sponge", "the sponge", distractor=True),
)

RECEPTACLES: tuple[ReceptacleSpec, ...] = (
    # containers
    ReceptacleSpec("fridge", "the fridge", ReceptacleKind.CONTAINER, "fridge", openable=True),
    ReceptacleSpec("drawer", "the drawer", ReceptacleKind.CONTAINER, "drawer", openable=True),
    ReceptacleSpec(
        "sink_basin", "the sink basin", ReceptacleKind.CONTAINER, "sink", appliance="faucet"
    ),
    ReceptacleSpec(
        "microwave",
        "the microwave",
        ReceptacleKind.CONTAINER,
        "microwave",
        openable=True,
        appliance="microwave",
    ),
    ReceptacleSpec("cabinet", "the cabinet", ReceptacleKind.CONTAINER, "cabinet", openable=True),
    ReceptacleSpec("trash_can", "the trash can", ReceptacleKind.CONTAINER, "trash_can"),
    # surfaces: every station has somewhere to put a thing down (one arm: the hand must be empty
    # to open a door)
    ReceptacleSpec(
        "counter_fridge", "the counter beside the fridge", ReceptacleKind.SURFACE, "fridge"
    ),
    ReceptacleSpec("counter_drawer", "the counter above the drawer", ReceptacleKind.SURFACE, "drawer"),
    ReceptacleSpec("counter_sink", "the counter beside the sink", ReceptacleKind.SURFACE, "sink"),
    ReceptacleSpec(
        "burner_left", "the left burner", ReceptacleKind.SURFACE, "stove", appliance="burner_left"
    ),
    ReceptacleSpec(
        "burner_right",
        "the right burner",
        ReceptacleKind.SURFACE,
        "stove",
        appliance="burner_right",
    ),
    ReceptacleSpec(
        "counter_microwave",
        "the counter beside the microwave",
        ReceptacleKind.SURFACE,
        "microwave",
    ),
    ReceptacleSpec(
        "counter_cabinet", "the counter beside the cabinet", ReceptacleKind.SURFACE, "cabinet"
    ),
    ReceptacleSpec("dining_table", "the dining table", ReceptacleKind.SURFACE, "dining_table"),
)

APPLIANCES: tuple[ApplianceSpec, ...] = (
    ApplianceSpec("faucet", "the faucet", "sink", control="lever"),
    ApplianceSpec("microwave", "the microwave", "microwave", control="button"),
    ApplianceSpec("burner_left", "the left burner", "stove", control="knob"),
    ApplianceSpec("burner_right", "the right burner", "stove", control="knob"),
)


def _index(specs) -> dict[str, int]:
    return {s.name: i for i, s in enumerate(specs)}


OBJECT_INDEX = _index(OBJECTS)
RECEPTACLE_INDEX = _index(RECEPTACLES)
APPLIANCE_INDEX = _index(APPLIANCES)
STATION_INDEX = _index(STATIONS)

OPENABLES: tuple[ReceptacleSpec, ...] = tuple(r for r in RECEPTACLES if r.openable)
CONTAINERS: tuple[ReceptacleSpec, ...] = tuple(
    r for r in RECEPTACLES if r.kind is ReceptacleKind.CONTAINER
)
SURFACES: tuple[ReceptacleSpec, ...] = tuple(r for r in RECEPTACLES if r.kind is ReceptacleKind.SURFACE)


def object_spec(name: str) -> ObjectSpec:
    return OBJECTS[OBJECT_INDEX[name]]


def receptacle_spec(name: str) -> ReceptacleSpec:
    return RECEPTACLES[RECEPTACLE_INDEX[name]]


def appliance_spec(name: str) -> ApplianceSpec:
    return APPLIANCES[APPLIANCE_INDEX[name]]


# --------------------------------------------------------------------------------------------
# Facts: the binary predicate vocabulary. Its order is the State's fact vector order.
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Fact:
    predicate: str  # at, holding, in, on, open, is_on, clean, sliced, hot, cold
    args: tuple[str, ...]

    @property
    def key(self) -> str:
        return f"{self.predicate}({','.join(self.args)})"

    def __str__(self) -> str:
        return self.key


def _build_facts() -> tuple[Fact, ...]:
    facts: list[Fact] = []
    facts += [Fact("at", (s.name,)) for s in STATIONS]
    facts += [Fact("holding", (o.name,)) for o in OBJECTS]
    facts += [Fact("in", (o.name, r.name)) for o in OBJECTS for r in CONTAINERS]
    facts += [Fact("on", (o.name, r.name)) for o in OBJECTS for r in SURFACES]
    facts += [Fact("open", (r.name,)) for r in OPENABLES]
    # "is_on" for appliances, to keep it apart from on(object, surface)
    facts += [Fact("is_on", (a.name,)) for a in APPLIANCES]
    facts += [Fact("clean", (o.name,)) for o in OBJECTS if o.cleanable]
    facts += [Fact("sliced", (o.name,)) for o in OBJECTS if o.sliceable]
    facts += [Fact("hot", (o.name,)) for o in OBJECTS if o.heatable]
    facts += [Fact("cold", (o.name,)) for o in OBJECTS if o.coolable]
    return tuple(facts)


FACTS: tuple[Fact, ...] = _build_facts()
FACT_INDEX: dict[str, int] = {f.key: i for i, f in enumerate(FACTS)}
NUM_FACTS = len(FACTS)


def fact_index(predicate: str, *args: str) -> int:
    """Index of ``predicate(args)`` in the fact vector; KeyError if it is not in the vocabulary."""
    return FACT_INDEX[Fact(predicate, tuple(args)).key]


# --------------------------------------------------------------------------------------------
# Actions: the type-legal action list. NOT filtered by the current state (see docs/design.md):
# learning what is infeasible where is the world model's job.
# --------------------------------------------------------------------------------------------


class Verb(str, Enum):
    NAVIGATE = "navigate"
    PICKUP = "pickup"
    PUT = "put"
    OPEN = "open"
    CLOSE = "close"
    TOGGLE_ON = "toggle_on"
    TOGGLE_OFF = "toggle_off"
    SLICE = "slice"


@dataclass(frozen=True)
class Action:
    """One discrete primitive with its argument and its stable index in :data:`ACTIONS`."""

    index: int
    verb: Verb
    target: str  # station, object, receptacle or appliance name

    @property
    def name(self) -> str:
        return f"{self.verb.value}({self.target})"

    @cached_property
    def text(self) -> str:
        """The action as a language model reads it."""
        v = self.verb
        if v is Verb.NAVIGATE:
            return f"go to {STATIONS[STATION_INDEX[self.target]].text}"
        if v is Verb.PICKUP:
            return f"pick up {object_spec(self.target).text}"
        if v is Verb.PUT:
            spec = receptacle_spec(self.target)
            prep = "in" if spec.kind is ReceptacleKind.CONTAINER else "on"
            return f"put the held object {prep} {spec.text}"
        if v is Verb.OPEN:
            return f"open {receptacle_spec(self.target).text}"
        if v is Verb.CLOSE:
            return f"close {receptacle_spec(self.target).text}"
        if v is Verb.TOGGLE_ON:
            return f"turn on {appliance_spec(self.target).text}"
        if v is Verb.TOGGLE_OFF:
            return f"turn off {appliance_spec(self.target).text}"
        if v is Verb.SLICE:
            return f"slice {object_spec(self.target).text} with the held knife"
        raise AssertionError(v)  # pragma: no cover

    def __str__(self) -> str:
        return self.name


def _build_actions() -> tuple[Action, ...]:
    pairs: list[tuple[Verb, str]] = []
    pairs += [(Verb.NAVIGATE, s.name) for s in STATIONS]
    pairs += [(Verb.PICKUP, o.name) for o in OBJECTS]
    pairs += [(Verb.PUT, r.name) for r in RECEPTACLES]
    pairs += [(Verb.OPEN, r.name) for r in OPENABLES]
    pairs += [(Verb.CLOSE, r.name) for r in OPENABLES]
    pairs += [(Verb.TOGGLE_ON, a.name) for a in APPLIANCES]
    pairs += [(Verb.TOGGLE_OFF, a.name) for a in APPLIANCES]
    pairs += [(Verb.SLICE, o.name) for o in OBJECTS if o.sliceable]
    return tuple(Action(i, v, t) for i, (v, t) in enumerate(pairs))


ACTIONS: tuple[Action, ...] = _build_actions()
ACTION_INDEX: dict[str, int] = {a.name: a.index for a in ACTIONS}
NUM_ACTIONS = len(ACTIONS)


def action(name: str) -> Action:
    """Look an action up by its name, e.g. ``"open(microwave)"``."""
    from uamcts.errors import UnknownNameError

    try:
        return ACTIONS[ACTION_INDEX[name]]
    except KeyError:
        raise UnknownNameError("action", name, ACTION_INDEX) from None


def vocabulary_hash() -> str:
    """A short hash of facts, actions and the continuous-feature layout.

    Checkpoints and datasets store it; loading refuses a mismatch.
    """
    from uamcts.domain.state import FEATURE_NAMES

    h = hashlib.sha256()
    for part in (FACTS, ACTIONS, FEATURE_NAMES):
        h.update("|".join(str(x) for x in part).encode())
        h.update(b"#")
    return h.hexdigest()[:16]
