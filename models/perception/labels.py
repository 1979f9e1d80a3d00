"""What a camera can tell about each fact, and the training labels that say when it can.

Facts fall in four kinds:

* ``proprio``: ``at(station)``, from the base's odometry against the kitchen's map;
* ``visual``: facts with something to see (where an object is, whether it is held, a door's
  opening, an appliance's light, water or glow, a cut loaf, the mug's dirt);
* ``memory``: facts no camera shows (hot, cold, and clean for objects without visible dirt):
  they follow from what the robot did, never from looks;

A visual fact is *observable* in a frame when the entities it is about are in view: an object's
location facts when the object is seen (or held), a door's when its fixture is seen. The
labels of what is in view come from segmentation renders at training time only.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from uamcts.domain.vocabulary import FACTS, NUM_FACTS, OBJECTS, STATIONS

#: pixels of an entity, in either view, from which it counts as seen
MIN_PIXELS = 6
#: cleanable objects whose dirt is drawn (``indicators["mug_dirt"]``); the others look the same
#: clean or dirty
VISIBLY_DIRTY = ("mug",)


def entity_names() -> tuple[str, ...]:
    """Objects, then fixtures (one per station: the fridge, the stove with both burners, ...):
    the columns of the pixel counts."""
    return (tuple(f"object:{o.name}" for o in OBJECTS)
            + tuple(f"fixture:{s.name}" for s in STATIONS))


ENTITIES = entity_names()
ENTITY_INDEX = {n: i for i, n in enumerate(ENTITIES)}


def fact_kind(i: int) -> str:
    f = FACTS[i]
    if f.predicate == "at":
        return "proprio"
    if f.predicate in ("hot", "cold"):
        return "memory"
    if f.predicate == "clean" and f.args[0] not in VISIBLY_DIRTY:
        return "memory"
    return "visual"


FACT_KINDS: tuple[str, ...] = tuple(fact_kind(i) for i in range(NUM_FACTS))
VISUAL = np.array([k == "visual" for k in FACT_KINDS])
PROPRIO = np.array([k == "proprio" for k in FACT_KINDS])
MEMORY = np.array([k == "memory" for k in FACT_KINDS])


_ENTITY_GEOMS: dict[tuple[str, str], np.ndarray] = {}


def _entity_geoms(km) -> np.ndarray:
    """Per model geom, the entity it belongs to (index in ENTITIES) or -1."""
    from uamcts.sim.kitchen_model import _geoms_of_body_tree

    model = km.model
    out = np.full(model.ngeom, -1, dtype=np.int32)
    # fixtures first, objects last: an object resting in a fixture is its own entity
    for fixture, parts in km.fixture_bodies.items():
        if f"fixture:{fixture}" not in ENTITY_INDEX:
            continue
        for body, _, _ in parts:
            out[_geoms_of_body_tree(model, body)] = ENTITY_INDEX[f"fixture:{fixture}"]
    for o in OBJECTS:
        out[_geoms_of_body_tree(model, km.objects[o.name].body)] = ENTITY_INDEX[f"object:{o.name}"]
    return out


def entity_of_geom(km) -> np.ndarray:
    """Per model geom of the kitchen ``km``, its entity's index in ENTITIES, or -1 (cached per
    layout and robot: the model of one build never changes)."""
    key = (km.layout_name, km.robot_name)
    if key not in _ENTITY_GEOMS:
        _ENTITY_GEOMS[key] = _entity_geoms(km)
    return _ENTITY_GEOMS[key]


def pixel_counts(segmentation: np.ndarray, geom_entity: np.ndarray) -> np.ndarray:
    """int32[len(ENTITIES)]: pixels of each entity in one segmentation image."""
    ids = segmentation.reshape(-1)
    ent = np.where(ids >= 0, geom_entity[np.clip(ids, 0, None)], -1)
    return np.bincount(ent[ent >= 0], minlength=len(ENTITIES)).astype(np.int32)


def _fixture_of_joints() -> dict[str, str]:
    """Joint feature -> the fixture it belongs to (the same in every layout)."""
    from uamcts.sim.kitchen_model import build_kitchen_model

    return {f: j.fixture for f, j in build_kitchen_model().joints.items()}


@lru_cache(maxsize=1)
def fact_entities() -> tuple[tuple[int, ...], ...]:
    """Per fact, the entities whose sight makes it observable (empty: never visual). Built on
    first use: it reads the fixtures of the compiled kitchen."""
    fixture_of = _fixture_of_joints()
    obj = {o.name: ENTITY_INDEX[f"object:{o.name}"] for o in OBJECTS}
    slices = {o.slice_of: obj[o.name] for o in OBJECTS if o.slice_of}
    out: list[tuple[int, ...]] = []
    for i, f in enumerate(FACTS):
        if FACT_KINDS[i] != "visual":
            out.append(())
        elif f.predicate in ("in", "on", "holding", "clean"):
            out.append((obj[f.args[0]],))
        elif f.predicate == "sliced":
            out.append((obj[f.args[0]], slices[f.args[0]]))
        elif f.predicate == "open":
            out.append((ENTITY_INDEX[f"fixture:{fixture_of[f'{f.args[0]}.joint']}"],))
        elif f.predicate == "is_on":
            out.append((ENTITY_INDEX[f"fixture:{fixture_of[f'{f.args[0]}.control']}"],))
        else:
            out.append(())
    return tuple(out)
HOLDING = np.array([f.predicate == "holding" for f in FACTS])


def observable(counts: np.ndarray, facts: np.ndarray) -> np.ndarray:
    """bool[..., NUM_FACTS]: which visual facts the frames show. ``counts``: int[..., views,
    entities] pixel counts; ``facts``: the true facts (a held object's location is seen in the
    hand, and whether anything is held is always seen by the wrist camera)."""
    seen = (counts >= MIN_PIXELS).any(axis=-2)  # [..., entities]
    out = np.zeros(seen.shape[:-1] + (NUM_FACTS,), dtype=bool)
    for i, ents in enumerate(fact_entities()):
        if ents:
            out[..., i] = seen[..., list(ents)].any(axis=-1)
    out[..., HOLDING] = True
    # a held object is seen where it is: in the hand, so none of its location facts holds
    held = facts[..., HOLDING]
    for k, o in enumerate(OBJECTS):
        for i, f in enumerate(FACTS):
            if f.predicate in ("in", "on") and f.args[0] == o.name:
                out[..., i] |= held[..., k]
    return out


def shown_from_entities(p_seen: np.ndarray, p_hold: np.ndarray | None = None) -> np.ndarray:
    """P(shown) per fact from P(in view) per entity (float[..., ENTITIES]): the most visible of
    the entities a fact is about; whether anything is held is always shown."""
    out = np.zeros(p_seen.shape[:-1] + (NUM_FACTS,), dtype=np.float32)
    for i, ents in enumerate(fact_entities()):
        if ents:
            out[..., i] = p_seen[..., list(ents)].max(axis=-1)
    out[..., HOLDING] = 1.0
    return out


__all__ = ["shown_from_entities", "ENTITIES", "FACT_KINDS", "MEMORY", "MIN_PIXELS", "PROPRIO", "VISUAL",
           "entity_of_geom", "observable", "pixel_counts"]
