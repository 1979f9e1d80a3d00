"""Fact kinds, entity pixel counts and which facts a frame shows."""

from __future__ import annotations

import numpy as np

from uamcts.models.perception.labels import (ENTITIES, ENTITY_INDEX, FACT_KINDS, MIN_PIXELS,
                                             entity_of_geom, fact_entities, observable,
                                             pixel_counts)
from uamcts.sim.kitchen_model import build_kitchen_model
from uamcts.domain.vocabulary import FACT_INDEX, NUM_FACTS


def test_fact_kinds():
    kind = dict(zip([k for k in FACT_INDEX], FACT_KINDS))
    assert kind["at(sink)"] == "proprio"
    assert kind["hot(mug)"] == kind["cold(apple)"] == "memory"
    assert kind["clean(mug)"] == "visual"  # its dirt is drawn
    assert kind["clean(apple)"] == "memory"  # clean or dirty, it looks the same
    assert kind["in(mug,cabinet)"] == kind["open(fridge)"] == kind["is_on(faucet)"] == "visual"


def test_every_entity_has_geoms_and_both_burners_belong_to_the_stove():
    km = build_kitchen_model()
    e = entity_of_geom(km)
    for i, name in enumerate(ENTITIES):
        assert (e == i).any(), name
    fe = fact_entities()
    stove = ENTITY_INDEX["fixture:stove"]
    assert fe[FACT_INDEX["is_on(burner_left)"]] == fe[FACT_INDEX["is_on(burner_right)"]] == (stove,)
    assert fe[FACT_INDEX["sliced(bread)"]] == (ENTITY_INDEX["object:bread"],
                                               ENTITY_INDEX["object:bread_slice"])
    assert fe[FACT_INDEX["hot(mug)"]] == ()


def test_pixel_counts_and_what_a_frame_shows():
    km = build_kitchen_model()
    e = entity_of_geom(km)
    mug_geom = int(np.flatnonzero(e == ENTITY_INDEX["object:mug"])[0])
    seg = np.full((10, 10), -1, dtype=np.int32)
    seg[:2, :5] = mug_geom  # 10 pixels of the mug
    counts = pixel_counts(seg, e)
    assert counts[ENTITY_INDEX["object:mug"]] == 10 and counts.sum() == 10
    facts = np.zeros(NUM_FACTS, dtype=bool)
    shown = observable(np.stack([counts, np.zeros_like(counts)]), facts)
    assert shown[FACT_INDEX["in(mug,cabinet)"]] and shown[FACT_INDEX["on(mug,dining_table)"]]
    assert not shown[FACT_INDEX["in(apple,fridge)"]]
    assert shown[FACT_INDEX["holding(apple)"]]  # the hand is always in the wrist's view
    assert not shown[FACT_INDEX["open(fridge)"]]
    # too few pixels is not seen
    few = np.zeros_like(counts)
    few[ENTITY_INDEX["object:mug"]] = MIN_PIXELS - 1
    assert not observable(np.stack([few, few]), facts)[FACT_INDEX["in(mug,cabinet)"]]
    # a held object's place is known: in the hand
    facts[FACT_INDEX["holding(apple)"]] = True
    assert observable(np.stack([few, few]), facts)[FACT_INDEX["in(apple,fridge)"]]
