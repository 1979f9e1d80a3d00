"""The symbolic domain: ground-truth preconditions and effects of every primitive over facts.

Physics, not these rules, decides what happens when a primitive is executed. The rules serve
expert plans, optimal plan lengths, progress labels and the exact-model upper bound. They follow
ALFRED / AI2-THOR semantics for a robot with ONE arm:

``navigate(s)``
    Always possible, from anywhere (also from no station). ``at`` is exclusive. Navigating to the
    station the robot is already at succeeds and changes nothing (a no-op). Held objects travel
    with the robot.
``pickup(o)``
    The object exists (a slice exists only once its loaf is sliced; until then it has no
    in/on/holding fact); the hand is empty; the robot is at the station of the receptacle that
    holds ``o``; that receptacle is open if it is openable. Effect: ``holding(o)``, and ``o``
    leaves its receptacle.
``put(r)``
    The robot holds something; it is at ``r``'s station; ``r`` is open if openable; ``r`` holds
    fewer objects than its :data:`CAPACITY`. Effect: ``in(o,r)`` (containers) or ``on(o,r)``
    (surfaces), the hand is empty. Side effects: a cleanable object put into the sink basin while
    the faucet runs becomes clean; a heatable object put on a burner that is on becomes hot.
``open(r)`` / ``close(r)``
    At ``r``'s station, hand empty, ``r`` currently closed / open. The microwave cannot be opened
    while it runs (switch it off first). Side effect of ``close(fridge)``: every coolable object
    inside becomes cold (and stops being hot).
``toggle_on(a)`` / ``toggle_off(a)``
    At the appliance's station, hand empty, ``a`` currently off / on. The microwave only starts
    with its door closed; switching it on makes every heatable object inside hot. Switching the
    faucet on makes every cleanable object in the sink basin clean. Switching a burner on makes a
    heatable object on it hot. Switching off has no side effect. Becoming hot clears cold and
    becoming cold clears hot.
``slice(o)``
    The robot holds a knife (``is_knife``); ``o`` is sliceable and not yet sliced; ``o`` lies ON a
    surface at the robot's station (not inside a container: a knife is not swung inside a fridge
    or a drawer, which is also how ALFRED's expert slices, on a counter or table); that surface has
    room for the slice. Effect: ``sliced(o)``, and the slice object appears on the same surface,
    with the loaf's temperature (hot / cold). The knife stays in the hand.

Dirty means not clean: only ``clean`` facts exist. Nothing makes an object dirty again.

The facts are assumed consistent (at most one ``at``, at most one ``holding``, at most one
location per object and none while held); inconsistent input is canonicalised (the first true
fact wins) before the rules apply. On a precondition failure the facts come back unchanged, with
:attr:`Violation.PRECONDITION` and a one-line reason such as ``"hand not empty (holding the mug)"``.

Internally the rules run on a compact tuple (:class:`Compact`), which is what the search expands;
:func:`apply` converts to and from the fact vector, so there is one implementation of the rules.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from uamcts.errors import UamctsError
from uamcts.domain.outcome import Violation
from uamcts.domain.state import State
from uamcts.domain.vocabulary import (
    ACTIONS,
    APPLIANCES,
    FACTS,
    NUM_ACTIONS,
    NUM_FACTS,
    OBJECTS,
    RECEPTACLES,
    STATIONS,
    Action,
    ReceptacleKind,
    Verb,
    action as action_by_name,
    fact_index,
)

# --------------------------------------------------------------------------------------------
# Capacities: how many objects each receptacle holds (the initial sampler respects it, `put`
# refuses a full receptacle, `slice` needs room for the slice). Small on purpose: the physics
# kitchen places objects geometrically inside the receptacle's region.
# --------------------------------------------------------------------------------------------

CAPACITY: dict[str, int] = {
    "fridge": 4,
    "drawer": 3,
    "sink_basin": 2,
    "microwave": 1,
    "cabinet": 3,
    "trash_can": 3,
    "counter_fridge": 3,
    "counter_drawer": 3,
    "counter_sink": 3,
    "burner_left": 1,
    "burner_right": 1,
    "counter_microwave": 3,
    "counter_cabinet": 3,
    "dining_table": 4,
}
assert set(CAPACITY) == {r.name for r in RECEPTACLES}, "every receptacle needs a capacity"

# --------------------------------------------------------------------------------------------
# Index tables
# --------------------------------------------------------------------------------------------

NO = len(OBJECTS)
NR = len(RECEPTACLES)
NA = len(APPLIANCES)
NS = len(STATIONS)

_ST = {s.name: i for i, s in enumerate(STATIONS)}
_OB = {o.name: i for i, o in enumerate(OBJECTS)}
_RE = {r.name: i for i, r in enumerate(RECEPTACLES)}
_AP = {a.name: i for i, a in enumerate(APPLIANCES)}

OBJ_NAMES = tuple(o.name for o in OBJECTS)
REC_NAMES = tuple(r.name for r in RECEPTACLES)
APP_NAMES = tuple(a.name for a in APPLIANCES)
ST_NAMES = tuple(s.name for s in STATIONS)

REC_STATION = tuple(_ST[r.station] for r in RECEPTACLES)
REC_CONTAINER = tuple(r.kind is ReceptacleKind.CONTAINER for r in RECEPTACLES)
REC_OPENABLE = tuple(r.openable for r in RECEPTACLES)
REC_CAPACITY = tuple(CAPACITY[r.name] for r in RECEPTACLES)
APP_STATION = tuple(_ST[a.station] for a in APPLIANCES)

CLEANABLE = sum(1 << i for i, o in enumerate(OBJECTS) if o.cleanable)
HEATABLE = sum(1 << i for i, o in enumerate(OBJECTS) if o.heatable)
COOLABLE = sum(1 << i for i, o in enumerate(OBJECTS) if o.coolable)
SLICEABLE = sum(1 << i for i, o in enumerate(OBJECTS) if o.sliceable)
KNIVES = tuple(i for i, o in enumerate(OBJECTS) if o.is_knife)
IS_KNIFE = tuple(o.is_knife for o in OBJECTS)
IS_SLICE = tuple(o.slice_of is not None for o in OBJECTS)
#: loaf index -> its slice's index
SLICE_OF_LOAF: dict[int, int] = {_OB[o.slice_of]: i for i, o in enumerate(OBJECTS) if o.slice_of}

SINK_BASIN = _RE["sink_basin"]
FRIDGE = _RE["fridge"]
MICROWAVE_R = _RE["microwave"]
FAUCET = _AP["faucet"]
MICROWAVE_A = _AP["microwave"]
BURNERS_R = tuple(i for i, r in enumerate(RECEPTACLES) if r.appliance and r.appliance.startswith("burner"))
BURNER_APP = {i: _AP[RECEPTACLES[i].appliance] for i in BURNERS_R}  # burner receptacle -> appliance
BURNER_REC = {a: r for r, a in BURNER_APP.items()}  # burner appliance -> receptacle

# verb codes (ints are faster to dispatch on than Enum members)
V_NAV, V_PICK, V_PUT, V_OPEN, V_CLOSE, V_ON, V_OFF, V_SLICE = range(8)
_VERB_CODE = {
    Verb.NAVIGATE: V_NAV,
    Verb.PICKUP: V_PICK,
    Verb.PUT: V_PUT,
    Verb.OPEN: V_OPEN,
    Verb.CLOSE: V_CLOSE,
    Verb.TOGGLE_ON: V_ON,
    Verb.TOGGLE_OFF: V_OFF,
    Verb.SLICE: V_SLICE,
}


def _target_index(a: Action) -> int:
    v = a.verb
    if v is Verb.NAVIGATE:
        return _ST[a.target]
    if v in (Verb.PICKUP, Verb.SLICE):
        return _OB[a.target]
    if v in (Verb.PUT, Verb.OPEN, Verb.CLOSE):
        return _RE[a.target]
    return _AP[a.target]


#: per action index: (verb code, target index)
ACTION_CODES: tuple[tuple[int, int], ...] = tuple((_VERB_CODE[a.verb], _target_index(a)) for a in ACTIONS)


def _action_station(code: int, t: int) -> int:
    """The station where the action is (possibly) applicable; -1 for navigate / slice (anywhere)."""
    if code in (V_PUT, V_OPEN, V_CLOSE):
        return REC_STATION[t]
    if code in (V_ON, V_OFF):
        return APP_STATION[t]
    return -1


# --------------------------------------------------------------------------------------------
# The compact state
# --------------------------------------------------------------------------------------------


class Compact(NamedTuple):
    """A canonical, hashable form of a consistent fact vector.

    ``station``/``held`` are indices or -1; ``loc[o]`` is a receptacle index or -1 (held or not
    existing); ``opened``/``on`` are bitmasks over receptacle / appliance indices; ``clean``,
    ``sliced``, ``hot``, ``cold`` are bitmasks over object indices.
    """

    station: int
    held: int
    loc: tuple[int, ...]
    opened: int
    on: int
    clean: int
    sliced: int
    hot: int
    cold: int


def _build_fact_decoder():
    dec = []
    for f in FACTS:
        p, args = f.predicate, f.args
        if p == "at":
            dec.append((0, _ST[args[0]], 0))
        elif p == "holding":
            dec.append((1, _OB[args[0]], 0))
        elif p in ("in", "on"):
            dec.append((2, _OB[args[0]], _RE[args[1]]))
        elif p == "open":
            dec.append((3, _RE[args[0]], 0))
        elif p == "is_on":
            dec.append((4, _AP[args[0]], 0))
        elif p == "clean":
            dec.append((5, _OB[args[0]], 0))
        elif p == "sliced":
            dec.append((6, _OB[args[0]], 0))
        elif p == "hot":
            dec.append((7, _OB[args[0]], 0))
        elif p == "cold":
            dec.append((8, _OB[args[0]], 0))
        else:  # pragma: no cover - the vocabulary grew a predicate the domain does not know
            raise AssertionError(f"unknown predicate {p!r}")
    return tuple(dec)


_DECODE = _build_fact_decoder()
_AT_F = tuple(fact_index("at", s) for s in ST_NAMES)
_HOLD_F = tuple(fact_index("holding", o) for o in OBJ_NAMES)
_LOC_F = tuple(
    tuple(fact_index("in" if REC_CONTAINER[r] else "on", o, REC_NAMES[r]) for r in range(NR))
    for o in OBJ_NAMES
)
_OPEN_F = {r: fact_index("open", REC_NAMES[r]) for r in range(NR) if REC_OPENABLE[r]}
_ON_F = tuple(fact_index("is_on", a) for a in APP_NAMES)


def _mask_facts(pred: str, mask: int) -> dict[int, int]:
    return {i: fact_index(pred, o.name) for i, o in enumerate(OBJECTS) if mask >> i & 1}


_CLEAN_F = _mask_facts("clean", CLEANABLE)
_SLICED_F = _mask_facts("sliced", SLICEABLE)
_HOT_F = _mask_facts("hot", HEATABLE)
_COLD_F = _mask_facts("cold", COOLABLE)


def to_compact(facts: np.ndarray) -> Compact:
    """Canonicalise a fact vector (first true ``at`` / ``holding`` / location fact wins)."""
    facts = np.asarray(facts, dtype=bool).reshape(-1)
    if facts.shape != (NUM_FACTS,):
        raise ValueError(f"facts must have {NUM_FACTS} entries, got {facts.shape[0]}")
    station = held = -1
    loc = [-1] * NO
    opened = on = clean = sliced = hot = cold = 0
    for i in np.flatnonzero(facts):
        kind, a, b = _DECODE[i]
        if kind == 0:
            if station < 0:
                station = a
        elif kind == 1:
            if held < 0:
                held = a
        elif kind == 2:
            if loc[a] < 0:
                loc[a] = b
        elif kind == 3:
            opened |= 1 << a
        elif kind == 4:
            on |= 1 << a
        elif kind == 5:
            clean |= 1 << a
        elif kind == 6:
            sliced |= 1 << a
        elif kind == 7:
            hot |= 1 << a
        else:
            cold |= 1 << a
    if held >= 0:
        loc[held] = -1
    return Compact(station, held, tuple(loc), opened, on, clean, sliced, hot, cold)


def to_facts(s: Compact) -> np.ndarray:
    facts = np.zeros(NUM_FACTS, dtype=bool)
    if s.station >= 0:
        facts[_AT_F[s.station]] = True
    if s.held >= 0:
        facts[_HOLD_F[s.held]] = True
    for o, r in enumerate(s.loc):
        if r >= 0:
            facts[_LOC_F[o][r]] = True
    for r, fi in _OPEN_F.items():
        if s.opened >> r & 1:
            facts[fi] = True
    for a, fi in enumerate(_ON_F):
        if s.on >> a & 1:
            facts[fi] = True
    for mask, table in ((s.clean, _CLEAN_F), (s.sliced, _SLICED_F), (s.hot, _HOT_F), (s.cold, _COLD_F)):
        for o, fi in table.items():
            if mask >> o & 1:
                facts[fi] = True
    return facts


def exists(s: Compact, o: int) -> bool:
    return s.held == o or s.loc[o] >= 0


# --------------------------------------------------------------------------------------------
# The rules
# --------------------------------------------------------------------------------------------


def _n_at(s: Compact, r: int) -> int:
    return s.loc.count(r)


def _not_at(station: int, s: Compact) -> str:
    where = ST_NAMES[s.station] if s.station >= 0 else "no station"
    return f"not at the {ST_NAMES[station]} station (at {where})"


def check(s: Compact, code: int, t: int) -> str | None:
    """The reason the action's preconditions fail in ``s``, or None when they hold."""
    if code == V_NAV:
        return None
    if code == V_PICK:
        if not exists(s, t):
            return f"the {OBJ_NAMES[t]} does not exist yet"
        if s.held >= 0:
            return f"hand not empty (holding the {OBJ_NAMES[s.held]})"
        r = s.loc[t]
        if s.station != REC_STATION[r]:
            return _not_at(REC_STATION[r], s)
        if REC_OPENABLE[r] and not s.opened >> r & 1:
            return f"the {REC_NAMES[r]} is closed"
        return None
    if code == V_PUT:
        if s.held < 0:
            return "hand is empty"
        if s.station != REC_STATION[t]:
            return _not_at(REC_STATION[t], s)
        if REC_OPENABLE[t] and not s.opened >> t & 1:
            return f"the {REC_NAMES[t]} is closed"
        if _n_at(s, t) >= REC_CAPACITY[t]:
            return f"the {REC_NAMES[t]} is full"
        return None
    if code in (V_OPEN, V_CLOSE):
        if s.station != REC_STATION[t]:
            return _not_at(REC_STATION[t], s)
        if s.held >= 0:
            return f"hand not empty (holding the {OBJ_NAMES[s.held]})"
        is_open = s.opened >> t & 1
        if code == V_OPEN:
            if is_open:
                return f"the {REC_NAMES[t]} is already open"
            if t == MICROWAVE_R and s.on >> MICROWAVE_A & 1:
                return "the microwave is running"
        elif not is_open:
            return f"the {REC_NAMES[t]} is already closed"
        return None
    if code in (V_ON, V_OFF):
        if s.station != APP_STATION[t]:
            return _not_at(APP_STATION[t], s)
        if s.held >= 0:
            return f"hand not empty (holding the {OBJ_NAMES[s.held]})"
        is_on = s.on >> t & 1
        if code == V_ON:
            if is_on:
                return f"the {APP_NAMES[t]} is already on"
            if t == MICROWAVE_A and s.opened >> MICROWAVE_R & 1:
                return "the microwave door is open"
        elif not is_on:
            return f"the {APP_NAMES[t]} is already off"
        return None
    if code == V_SLICE:
        if s.held < 0 or not IS_KNIFE[s.held]:
            return "not holding a knife"
        if not SLICEABLE >> t & 1:  # pragma: no cover - the action list only slices sliceables
            return f"the {OBJ_NAMES[t]} cannot be sliced"
        if s.sliced >> t & 1:
            return f"the {OBJ_NAMES[t]} is already sliced"
        r = s.loc[t]
        if r < 0:
            return f"the {OBJ_NAMES[t]} is nowhere to slice"
        if s.station != REC_STATION[r]:
            return _not_at(REC_STATION[r], s)
        if REC_CONTAINER[r]:
            return f"the {OBJ_NAMES[t]} is not on a surface (it is in the {REC_NAMES[r]})"
        if _n_at(s, r) >= REC_CAPACITY[r]:
            return f"no room for the slice on the {REC_NAMES[r]}"
        return None
    raise AssertionError(code)  # pragma: no cover


def _heat(s_hot: int, s_cold: int, mask: int) -> tuple[int, int]:
    mask &= HEATABLE
    return s_hot | mask, s_cold & ~mask


def _cool(s_hot: int, s_cold: int, mask: int) -> tuple[int, int]:
    mask &= COOLABLE
    return s_hot & ~mask, s_cold | mask


def _contents(s: Compact, r: int) -> int:
    m = 0
    for o, x in enumerate(s.loc):
        if x == r:
            m |= 1 << o
    return m


def effect(s: Compact, code: int, t: int) -> Compact:
    """The successor of ``s`` under an action whose preconditions hold (see :func:`check`)."""
    if code == V_NAV:
        return s if s.station == t else s._replace(station=t)
    if code == V_PICK:
        loc = list(s.loc)
        loc[t] = -1
        return s._replace(held=t, loc=tuple(loc))
    if code == V_PUT:
        o = s.held
        loc = list(s.loc)
        loc[o] = t
        clean, hot, cold = s.clean, s.hot, s.cold
        if t == SINK_BASIN and s.on >> FAUCET & 1:
            clean |= (1 << o) & CLEANABLE
        if t in BURNER_APP and s.on >> BURNER_APP[t] & 1:
            hot, cold = _heat(hot, cold, 1 << o)
        return s._replace(held=-1, loc=tuple(loc), clean=clean, hot=hot, cold=cold)
    if code == V_OPEN:
        return s._replace(opened=s.opened | 1 << t)
    if code == V_CLOSE:
        s = s._replace(opened=s.opened & ~(1 << t))
        if t == FRIDGE:
            hot, cold = _cool(s.hot, s.cold, _contents(s, FRIDGE))
            s = s._replace(hot=hot, cold=cold)
        return s
    if code == V_ON:
        s = s._replace(on=s.on | 1 << t)
        if t == FAUCET:
            s = s._replace(clean=s.clean | (_contents(s, SINK_BASIN) & CLEANABLE))
        elif t == MICROWAVE_A:
            hot, cold = _heat(s.hot, s.cold, _contents(s, MICROWAVE_R))
            s = s._replace(hot=hot, cold=cold)
        elif t in BURNER_REC:
            hot, cold = _heat(s.hot, s.cold, _contents(s, BURNER_REC[t]))
            s = s._replace(hot=hot, cold=cold)
        return s
    if code == V_OFF:
        return s._replace(on=s.on & ~(1 << t))
    if code == V_SLICE:
        r = s.loc[t]
        sl = SLICE_OF_LOAF[t]
        loc = list(s.loc)
        loc[sl] = r
        bit = 1 << sl
        hot = (s.hot | bit) if s.hot >> t & 1 and HEATABLE & bit else s.hot & ~bit
        cold = (s.cold | bit) if s.cold >> t & 1 and COOLABLE & bit else s.cold & ~bit
        return s._replace(loc=tuple(loc), sliced=s.sliced | 1 << t, hot=hot, cold=cold)
    raise AssertionError(code)  # pragma: no cover


def step_compact(s: Compact, index: int) -> tuple[Compact, str | None]:
    """Apply action ``index`` to a compact state: (successor, None) or (s, reason)."""
    code, t = ACTION_CODES[index]
    reason = check(s, code, t)
    if reason is not None:
        return s, reason
    return effect(s, code, t), None


def _expansion_rank(i: int) -> tuple[int, int]:
    # Puts on surfaces before puts into containers: among equally short plans the search then
    # prefers setting a thing down on the counter to stowing it in the nearest cupboard.
    code, t = ACTION_CODES[i]
    return (1 if code == V_PUT and REC_CONTAINER[t] else 0, i)


#: per station: the action indices that can possibly apply there (navigate and slice anywhere),
#: in expansion order (action-index order, except puts on surfaces before puts into containers)
STATION_ACTIONS: tuple[tuple[int, ...], ...] = tuple(
    tuple(
        sorted(
            (
                i
                for i, (code, t) in enumerate(ACTION_CODES)
                if code in (V_NAV, V_SLICE, V_PICK) or _action_station(code, t) == st
            ),
            key=_expansion_rank,
        )
    )
    for st in range(NS)
)
_ALL_ACTIONS = tuple(sorted(range(NUM_ACTIONS), key=_expansion_rank))


def successors(s: Compact) -> list[tuple[int, Compact]]:
    """Every (action index, successor) that changes the state, in expansion order."""
    out = []
    cands = STATION_ACTIONS[s.station] if s.station >= 0 else _ALL_ACTIONS
    for i in cands:
        code, t = ACTION_CODES[i]
        if code == V_NAV:
            if t == s.station:
                continue
        elif check(s, code, t) is not None:
            continue
        out.append((i, effect(s, code, t)))
    return out


# --------------------------------------------------------------------------------------------
# The public API over fact vectors
# --------------------------------------------------------------------------------------------


def as_action(a: Action | int | str) -> Action:
    """An :class:`Action` from an Action, its index, or its name (``"open(fridge)"``)."""
    if isinstance(a, Action):
        return a
    if isinstance(a, (int, np.integer)):
        if not 0 <= int(a) < NUM_ACTIONS:
            raise IndexError(f"action index {int(a)} out of range 0..{NUM_ACTIONS - 1}")
        return ACTIONS[int(a)]
    return action_by_name(str(a))


def apply(facts: np.ndarray, action: Action | int | str) -> tuple[np.ndarray, Violation | None, str]:
    """Apply one primitive to a fact vector; pure.

    Returns ``(next_facts, violation, detail)``. On success ``violation`` is None and ``detail`` is
    ``""`` (or ``"already at the X station"`` for a navigate no-op); on a precondition failure
    ``next_facts`` equals ``facts`` (a copy), ``violation`` is :attr:`Violation.PRECONDITION` and
    ``detail`` says why.
    """
    a = as_action(action)
    facts = np.asarray(facts, dtype=bool)
    s = to_compact(facts)
    code, t = ACTION_CODES[a.index]
    reason = check(s, code, t)
    if reason is not None:
        return facts.copy(), Violation.PRECONDITION, reason
    if code == V_NAV and s.station == t:
        return facts.copy(), None, f"already at the {ST_NAMES[t]} station"
    return to_facts(effect(s, code, t)), None, ""


def precondition_failure(facts: np.ndarray, action: Action | int | str) -> str | None:
    """Why ``action`` is not applicable to ``facts``, or None if it is."""
    a = as_action(action)
    code, t = ACTION_CODES[a.index]
    return check(to_compact(facts), code, t)


def applicable(facts: np.ndarray, *, useful: bool = False) -> np.ndarray:
    """bool[NUM_ACTIONS]: whose preconditions hold in ``facts``.

    With ``useful=True`` also drop actions that would change nothing (navigating to the current
    station), which is what a search or an exact-model planner expands.
    """
    s = to_compact(facts)
    mask = np.zeros(NUM_ACTIONS, dtype=bool)
    for i, (code, t) in enumerate(ACTION_CODES):
        if check(s, code, t) is None:
            mask[i] = not (useful and code == V_NAV and s.station == t)
    return mask


def step_state(state: State, action: Action | int | str) -> tuple[State, Violation | None, str]:
    """:func:`apply` on a :class:`State`; the continuous features are carried over unchanged."""
    nxt, violation, detail = apply(state.facts, action)
    if violation is not None:
        return state, violation, detail
    return State(nxt, state.features), None, detail


def run_plan(facts: np.ndarray, plan) -> np.ndarray:
    """Apply a sequence of actions; raises :class:`PlanError` at the first violation."""
    for k, a in enumerate(plan):
        facts, violation, detail = apply(facts, a)
        if violation is not None:
            raise PlanError(f"step {k} {as_action(a).name}: {detail}")
    return facts


class PlanError(UamctsError, ValueError):
    """A plan hit a precondition violation in the symbolic model."""


__all__ = [
    "CAPACITY",
    "Compact",
    "PlanError",
    "applicable",
    "apply",
    "as_action",
    "precondition_failure",
    "run_plan",
    "step_state",
    "successors",
    "to_compact",
    "to_facts",
]
