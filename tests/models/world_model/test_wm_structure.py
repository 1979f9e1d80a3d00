"""The fact structure: categorical groups plus free bits, encoded and decoded losslessly."""

from __future__ import annotations

import numpy as np

from uamcts.models.world_model.structure import STRUCTURE, build_structure
from uamcts.domain.vocabulary import FACTS, NUM_FACTS


def test_every_fact_is_in_exactly_one_head():
    st = STRUCTURE
    in_groups = st.table[st.table >= 0].tolist()
    assert sorted(in_groups + st.bits.tolist()) == list(range(NUM_FACTS))
    assert st.group_names[:2] == ("at", "holding")
    assert all(FACTS[i].predicate not in ("at", "holding", "in", "on") for i in st.bits)


def test_roundtrip_on_real_states(tiny_data):
    for facts in (tiny_data.facts, tiny_data.next_facts):
        cls, bits, conflicts = STRUCTURE.encode(facts)
        assert conflicts == 0
        assert (STRUCTURE.decode(cls, bits > 0.5) == facts).all()


def test_conflicts_are_canonicalised_first_wins():
    facts = np.zeros((1, NUM_FACTS), bool)
    at = STRUCTURE.table[0]
    facts[0, at[1]] = facts[0, at[3]] = True
    cls, _, conflicts = STRUCTURE.encode(facts)
    assert conflicts == 1 and cls[0, 0] == 1
    canon = STRUCTURE.canonical(facts)
    assert canon[0, at[1]] and not canon[0, at[3]]


def test_bernoulli_structure_has_no_groups():
    st = build_structure(categorical=False)
    assert st.num_groups == 0 and st.num_bits == NUM_FACTS
    facts = np.random.default_rng(0).random((5, NUM_FACTS)) < 0.2
    cls, bits, _ = st.encode(facts)
    assert (st.decode(cls, bits > 0.5) == facts).all()
