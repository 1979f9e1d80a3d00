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
])
def test_plain_request_says_it_plainly(text, plain):
    assert plain_request(normalise(text)) == plain


def test_a_typo_one_edit_from_one_thing_is_read_as_it():
    assert correct_typos("put the apple in the frdge") == ("put the apple in the fridge", 1)
    assert correct_typos("put the apple in the garage") == ("put the apple in the garage", 0)
