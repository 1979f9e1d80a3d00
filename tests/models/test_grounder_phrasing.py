"""Saying a request plainly (uamcts.models.grounders.phrasing): what the rules grounder reads
after framing, paraphrase and self-correction."""

from __future__ import annotations

import pytest

from uamcts.models.grounders.lexicon import normalise
from uamcts.models.grounders.phrasing import correct_typos, plain_request


@pytest.mark.parametrize("text, plain", [
    ("Mum says the mug needs a good wash", "the mug needs wash"),
    ("Work order: the cup is to be placed in the sink.", "the cup should be placed in the sink."),
    ("put it in the drawer, no wait, I mean the fridge", "put it in the fridge"),
    ("the bowl shouldn't be anywhere but the cabinet", "the bowl should in the cabinet"),
    ("neither the cup nor the mug should be dirty", "the cup and the mug should clean"),
    ("give the pan a proper scrub", "scrub the pan"),
    ("a cup piping hot and ice cold at the same time", "a cup hot and cold"),
    ("I want the mug clean and hot both", "i want the mug both clean and hot"),
])
def test_plain_request_says_it_plainly(text, plain):
    assert plain_request(normalise(text)) == plain


def test_a_typo_one_edit_from_one_thing_is_read_as_it():
    assert correct_typos("put the apple in the frdge") == ("put the apple in the fridge", 1)
    assert correct_typos("put the apple in the garage") == ("put the apple in the garage", 0)


def test_two_states_with_both_after_them_are_both_asked():
    from uamcts.domain.goals import format_goal
    from uamcts.models.grounders import make_grounder

    g = make_grounder("rules")
    r = g.ground("I want the mug clean and hot both, on the table please.")
    assert r.understood() and format_goal(r.goal) == "clean(mug), hot(mug), on(mug,dining_table)"
    r = g.ground("Get the cup cold and warm both, then onto the table.")
    assert not r.understood() and "contradicts itself" in r.reason
