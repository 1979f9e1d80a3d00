"""Inputs of the learned scorer and prior: the State's facts seen through the instruction's parse.

Nothing here reads a task's goal literals or checklist: the instruction enters only through
:func:`~uamcts.models.scorers.task_text.parse_instruction` (template, object, target read from
the text), optionally with its MiniLM embedding.

:func:`state_inputs` (float32[B, STATE_DIM]):

* the parse's one-hots (template, object, target);
* three ROLE objects (the named object, the object to place: its slice for ``slice_place``, the
  knife): exists, held, where it is (one-hot over the receptacles), inside a closed container, at
  the target, the robot at its station, clean / sliced / hot / cold;
* the target: openable, open, the robot at its station, its appliance on, other objects in it;
* the kitchen: the robot's station, hand empty, each door open, each appliance on, the counts;
* optionally (``raw_facts``) the whole fact vector.

:func:`action_inputs` (float32[B, A, ACTION_DIM]): per action of the vocabulary, its verb, its
index (one-hot), whether its argument is one of the roles or the target, and where it happens
relative to the robot, the roles and the target, with its argument's door / switch state, and
room: whether a put goes into a full receptacle and whether a pickup takes from a full one (the
domain's capacity rule; what frees a full sink basin); and whether it closes the target while the
object to place is not yet in it (the door would have to be opened again; without this input the
many tasks that close a door once they are done with it teach the prior to close one it still
needs).
"""

from __future__ import annotations

import numpy as np

from uamcts.models.scorers.task_text import TEMPLATES, TaskSpec, spec_encoding
from uamcts.domain.vocabulary import (
    ACTIONS,
    APPLIANCE_INDEX,
    APPLIANCES,
    FACT_INDEX,
    NUM_FACTS,
    OBJECT_INDEX,
    OBJECTS,
    OPENABLES,
    RECEPTACLE_INDEX,
    RECEPTACLES,
    STATION_INDEX,
    STATIONS,
    ReceptacleKind,
    Verb,
)

NR, NO, NS, NA = len(RECEPTACLES), len(OBJECTS), len(STATIONS), len(ACTIONS)
_ZERO = NUM_FACTS  # index of an always-false column appended to the facts


def _fi(key: str) -> int:
    return FACT_INDEX.get(key, _ZERO)


# per object: location columns over the receptacles
_LOC = np.array(
    [[_fi(f"{'in' if r.kind is ReceptacleKind.CONTAINER else 'on'}({o.name},{r.name})") for r in RECEPTACLES]
     for o in OBJECTS], dtype=np.int64)  # [NO, NR]
_HOLD = np.array([_fi(f"holding({o.name})") for o in OBJECTS], dtype=np.int64)
_PROPS = np.array([[_fi(f"{p}({o.name})") for p in ("clean", "sliced", "hot", "cold")] for o in OBJECTS],
                  dtype=np.int64)  # [NO, 4]
_AT = np.array([_fi(f"at({s.name})") for s in STATIONS], dtype=np.int64)
_OPEN = np.array([_fi(f"open({r.name})") for r in OPENABLES], dtype=np.int64)
_ON = np.array([_fi(f"is_on({a.name})") for a in APPLIANCES], dtype=np.int64)
# receptacle -> its door column (ZERO if none), its station index, its appliance column
_REC_OPEN = np.array([_fi(f"open({r.name})") if r.openable else _ZERO for r in RECEPTACLES], dtype=np.int64)
_REC_OPENABLE = np.array([float(r.openable) for r in RECEPTACLES], dtype=np.float32)
_REC_STATION = np.array([STATION_INDEX[r.station] for r in RECEPTACLES], dtype=np.int64)
_REC_APPL = np.array([_fi(f"is_on({r.appliance})") if r.appliance else _ZERO for r in RECEPTACLES],
                     dtype=np.int64)
_REC_STATION_ONEHOT = np.eye(NS, dtype=np.float32)[_REC_STATION]  # [NR, NS]

ROLE_DIM = 3 + NR + 3 + 4
TARGET_DIM = 5
GLOBAL_DIM = NS + 1 + len(OPENABLES) + len(APPLIANCES) + 3
SPEC_DIM = len(TEMPLATES) + NO + NR


def state_dim(raw_facts: bool) -> int:
    return SPEC_DIM + 3 * ROLE_DIM + TARGET_DIM + GLOBAL_DIM + (NUM_FACTS if raw_facts else 0)


def _padded(facts: np.ndarray) -> np.ndarray:
    f = np.asarray(facts, dtype=np.float32).reshape(-1, NUM_FACTS)
    return np.concatenate([f, np.zeros((f.shape[0], 1), np.float32)], axis=1)


def _roles(spec: TaskSpec) -> list[str | None]:
    return [spec.obj, spec.placed, "knife"]


def _role_block(F: np.ndarray, obj: str | None, spec: TaskSpec) -> np.ndarray:
    B = F.shape[0]
    if obj is None:
        return np.zeros((B, ROLE_DIM), np.float32)
    o = OBJECT_INDEX[obj]
    loc = F[:, _LOC[o]]  # [B, NR]
    held = F[:, _HOLD[o]]
    exists = np.clip(held + loc.sum(1), 0, 1)
    closed_in = (loc * (1.0 - F[:, _REC_OPEN]) * _REC_OPENABLE).sum(1)
    at_target = loc[:, RECEPTACLE_INDEX[spec.target]] if spec.target is not None else np.zeros(B, np.float32)
    robot_station = F[:, _AT]  # [B, NS]
    where = loc @ _REC_STATION_ONEHOT  # [B, NS]
    robot_there = (where * robot_station).sum(1)
    props = F[:, _PROPS[o]]
    return np.concatenate([exists[:, None], held[:, None], np.clip(held + robot_there, 0, 1)[:, None], loc,
                           closed_in[:, None], at_target[:, None], robot_there[:, None], props], axis=1)


def _target_block(F: np.ndarray, spec: TaskSpec) -> np.ndarray:
    B = F.shape[0]
    if spec.target is None:
        return np.zeros((B, TARGET_DIM), np.float32)
    r = RECEPTACLE_INDEX[spec.target]
    others = [OBJECT_INDEX[o.name] for o in OBJECTS if o.name != spec.placed]
    occupied = F[:, _LOC[others, r]].sum(1)
    return np.stack([
        np.full(B, _REC_OPENABLE[r], np.float32), F[:, _REC_OPEN[r]], F[:, _AT[_REC_STATION[r]]],
        F[:, _REC_APPL[r]], np.clip(occupied, 0, 1)], axis=1)


def _global_block(F: np.ndarray) -> np.ndarray:
    at = F[:, _AT]
    empty = 1.0 - np.clip(F[:, _HOLD].sum(1), 0, 1)
    op, on = F[:, _OPEN], F[:, _ON]
    n_open, n_on = op.sum(1), on.sum(1)
    tidy = ((n_open + n_on) == 0).astype(np.float32)
    return np.concatenate([at, empty[:, None], op, on, (n_open / len(OPENABLES))[:, None],
                           (n_on / len(APPLIANCES))[:, None], tidy[:, None]], axis=1)


def state_inputs(facts: np.ndarray, spec: TaskSpec, *, raw_facts: bool = False) -> np.ndarray:
    """float32[B, state_dim(raw_facts)]; ``facts`` is bool[B, NUM_FACTS] (or one vector)."""
    F = _padded(facts)
    B = F.shape[0]
    parts = [np.broadcast_to(spec_encoding(spec), (B, SPEC_DIM))]
    parts += [_role_block(F, o, spec) for o in _roles(spec)]
    parts += [_target_block(F, spec), _global_block(F)]
    if raw_facts:
        parts.append(F[:, :NUM_FACTS])
    return np.ascontiguousarray(np.concatenate(parts, axis=1), dtype=np.float32)


# -- actions -----------------------------------------------------------------------------------
_VERBS = tuple(Verb)
_A_VERB = np.eye(len(_VERBS), dtype=np.float32)[[_VERBS.index(a.verb) for a in ACTIONS]]  # [NA, 8]
_A_OBJ = np.array([OBJECT_INDEX.get(a.target, -1) if a.verb in (Verb.PICKUP, Verb.SLICE) else -1
                   for a in ACTIONS])
_A_REC = np.array([RECEPTACLE_INDEX.get(a.target, -1) if a.verb in (Verb.PUT, Verb.OPEN, Verb.CLOSE) else -1
                   for a in ACTIONS])
_A_APPL = np.array([APPLIANCE_INDEX.get(a.target, -1) if a.verb in (Verb.TOGGLE_ON, Verb.TOGGLE_OFF) else -1
                    for a in ACTIONS])
_A_NAV = np.array([STATION_INDEX[a.target] if a.verb is Verb.NAVIGATE else -1 for a in ACTIONS])
#: the fixed station of an action (-1: it depends on where the object is)
_A_FIXED_STATION = np.array([
    _A_NAV[i] if _A_NAV[i] >= 0 else
    _REC_STATION[_A_REC[i]] if _A_REC[i] >= 0 else
    STATION_INDEX[APPLIANCES[_A_APPL[i]].station] if _A_APPL[i] >= 0 else -1
    for i in range(NA)])
_A_STATE_COL = np.array([  # the door / switch column the action reads
    _REC_OPEN[_A_REC[i]] if _A_REC[i] >= 0 and ACTIONS[i].verb in (Verb.OPEN, Verb.CLOSE) else
    _ON[_A_APPL[i]] if _A_APPL[i] >= 0 else _ZERO
    for i in range(NA)], dtype=np.int64)
_A_PUT_DOOR = np.array([_REC_OPEN[_A_REC[i]] if ACTIONS[i].verb is Verb.PUT and _REC_OPENABLE[_A_REC[i]] else _ZERO
                        for i in range(NA)], dtype=np.int64)
_A_IS_PUT = np.array([a.verb is Verb.PUT for a in ACTIONS], dtype=np.float32)

# receptacle capacities (the domain's rule: a full receptacle refuses a put)
from uamcts.domain.rules import CAPACITY as _CAPACITY  # noqa: E402

_CAP = np.array([_CAPACITY[r.name] for r in RECEPTACLES], dtype=np.float32)  # [NR]

_A_IS_CLOSE = np.array([a.verb is Verb.CLOSE for a in ACTIONS], dtype=np.float32)

ACTION_DIM = len(_VERBS) + NA + 6 + 7 + 6 + 2 + 1


def _object_station(F: np.ndarray, o: int) -> np.ndarray:
    """float32[B, NS]: the station where object o lies (all zero if held or absent)."""
    return F[:, _LOC[o]] @ _REC_STATION_ONEHOT


def action_inputs(facts: np.ndarray, spec: TaskSpec, *, action_onehot: bool = True) -> np.ndarray:
    """float32[B, A, ACTION_DIM] (see the module docstring)."""
    F = _padded(facts)
    B = F.shape[0]
    roles = [OBJECT_INDEX[o] if o is not None else -1 for o in _roles(spec)]
    tgt = RECEPTACLE_INDEX[spec.target] if spec.target is not None else -1
    tgt_station = _REC_STATION[tgt] if tgt >= 0 else -1
    tgt_appl = RECEPTACLES[tgt].appliance if tgt >= 0 else None
    # static relations [NA, 6]
    rel = np.zeros((NA, 6), np.float32)
    for k, o in enumerate(roles):
        if o >= 0:
            rel[:, k] = (_A_OBJ == o)
    if tgt >= 0:
        rel[:, 3] = (_A_REC == tgt)
        rel[:, 4] = (_A_FIXED_STATION == tgt_station)
        if tgt_appl is not None:
            rel[:, 5] = (_A_APPL == APPLIANCE_INDEX[tgt_appl])
    # where each action happens, per state [B, NA, NS]
    where = np.zeros((B, NA, NS), np.float32)
    fixed = _A_FIXED_STATION >= 0
    where[:, fixed, _A_FIXED_STATION[fixed]] = 1.0
    for i in np.flatnonzero(~fixed):
        where[:, i, :] = _object_station(F, _A_OBJ[i])
    robot = F[:, _AT]  # [B, NS]
    role_st = [(_object_station(F, o) if o >= 0 else np.zeros((B, NS), np.float32)) for o in roles]
    dyn = np.stack([
        np.einsum("bas,bs->ba", where, robot),
        *[np.einsum("bas,bs->ba", where, st) for st in role_st],
        F[:, _A_STATE_COL],
        np.clip(F[:, _A_PUT_DOOR] + (1 - _A_IS_PUT) + (_A_PUT_DOOR == _ZERO), 0, 1),  # put: door open/none
        np.broadcast_to(where.sum(2) == 0, (B, NA)).astype(np.float32),  # nowhere: held / absent
    ], axis=2)  # [B, NA, 7]
    held = F[:, _HOLD]  # [B, NO]
    hand = np.stack([1.0 - np.clip(held.sum(1), 0, 1)] +
                    [held[:, o] if o >= 0 else np.zeros(B, np.float32) for o in roles] +
                    [np.zeros(B, np.float32)] * 2, axis=1)  # [B, 6]: slots 4, 5 filled per action below
    # the action's own object: held? (pickup of a held thing, slice with...)
    own_held = np.where(_A_OBJ >= 0, F[:, _HOLD[_A_OBJ.clip(0)]], 0.0)  # [B, NA]
    hand_b = np.broadcast_to(hand[:, None, :], (B, NA, 6)).copy()
    hand_b[:, :, 4] = own_held
    own_exists = np.where(_A_OBJ >= 0, np.clip(F[:, _HOLD[_A_OBJ.clip(0)]] + where.sum(2), 0, 1), 0.0)
    hand_b[:, :, 5] = own_exists
    parts = [np.broadcast_to(_A_VERB, (B, NA, len(_VERBS)))]
    parts.append(np.broadcast_to(np.eye(NA, dtype=np.float32) if action_onehot else np.zeros((NA, NA), np.float32),
                                 (B, NA, NA)))
    # room: a put into a full receptacle, a pickup from a full one (what frees a full basin)
    full = (F[:, _LOC].sum(1) >= _CAP).astype(np.float32)  # [B, NR]
    room = np.zeros((B, NA, 2), np.float32)
    is_put = _A_IS_PUT > 0
    room[:, is_put, 0] = full[:, _A_REC[is_put]]
    has_obj = _A_OBJ >= 0
    obj_loc = F[:, _LOC[_A_OBJ[has_obj]]]  # [B, n, NR]: where each action's object lies
    room[:, has_obj, 1] = (obj_loc * full[:, None, :]).sum(2)
    # closing the target before the object to place is in it
    early = np.zeros((B, NA, 1), np.float32)
    placed = OBJECT_INDEX.get(spec.placed, -1) if spec.placed is not None else -1
    if tgt >= 0 and placed >= 0:
        not_there = 1.0 - F[:, _LOC[placed, tgt]]  # [B]
        early[:, :, 0] = not_there[:, None] * (rel[:, 3] * _A_IS_CLOSE)[None, :]
    parts += [np.broadcast_to(rel, (B, NA, 6)), dyn, hand_b, room, early]
    return np.ascontiguousarray(np.concatenate(parts, axis=2), dtype=np.float32)


__all__ = ["ACTION_DIM", "action_inputs", "state_dim", "state_inputs"]
