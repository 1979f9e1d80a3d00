"""The grounders' lexicon (``models/grounders/lexicon.py``): text normalisation, verb stems, and
mentions of the kitchen's things. Only its stated contracts: every phrase maps to a vocabulary
name, every vocabulary thing can be named by its own text, the longest phrase wins, a phrase
that names a receptacle and an appliance is read as the receptacle."""

from __future__ import annotations

import pytest

from uamcts.models.grounders import lexicon as L
from uamcts.models.grounders.lexicon import Mention, mentions, normalise, stem, verb_kind
from uamcts.domain.vocabulary import APPLIANCES, OBJECTS, RECEPTACLES

OBJECT_NAMES = {o.name for o in OBJECTS}
RECEPTACLE_NAMES = {r.name for r in RECEPTACLES}
APPLIANCE_NAMES = {a.name for a in APPLIANCES}


def read(text: str) -> list[tuple[str, str]]:
    return [(m.kind, m.name) for m in mentions(normalise(text))]


# -- normalise --------------------------------------------------------------------------------

@pytest.mark.parametrize("text, want", [
    ("Put  the MUG\tin the Fridge ", "put the mug in the fridge"),
    ("don\u2019t", "do not"),
    ("can't", "can not"),
    ("won't", "will not"),
    ("isn't", "is not"),
    ("the mug's handle", "the mug handle"),
    ("we'll, you're, I've, I'd, I'm", "we, you, i, i, i"),
    ("mug -> microwave", "mug into microwave"),
    ("mug=>fridge", "mug into fridge"),
    ("cup + apple & bowl", "cup and apple and bowl"),
    ("pls close it plz", "please close it please"),
    ("counter\u2014top and drawer\u2013unit", "counter top and drawer unit"),
    ("re-heat the half-cut loaf", "re heat the half cut loaf"),
    ("\u201cthe mug\u201d #1 @home", "the mug 1 home"),
    ("first: the mug; then (maybe) the cup!", "first: the mug; then (maybe) the cup!"),
])
def test_normalise(text, want):
    assert normalise(text) == want


@pytest.mark.parametrize("text", ["Don\u2019t put the mug\u2019s lid -> fridge + cup & bowl pls!",
                                  "Heat the apple, then chill it.", "  "])
def test_normalise_is_idempotent(text):
    once = normalise(text)
    assert normalise(once) == once


def test_normalise_accepts_anything_printable():
    assert normalise(42) == "42"
    assert normalise("") == ""


# -- stem, verb_kind ----------------------------------------------------------------------------

@pytest.mark.parametrize("word, want", [
    ("wiped", "wipe"), ("washing", "wash"), ("slicing", "slice"),
    ("puts", "put"), ("dropped", "drop"), ("heats", "heat"),
    ("threw", "throw"), ("thrown", "throw"), ("left", "leave"), ("brought", "bring"),
    ("placed", "place"), ("closing", "close"), ("opens", "open"), ("put", "put"),
    ("table", "table"), ("is", "is"),
])
def test_stem(word, want):
    assert stem(word) == want


@pytest.mark.parametrize("word, kind", [
    ("wiped", "clean"), ("rinsing", "clean"), ("threw", "discard"), ("tossed", "discard"),
    ("microwaving", "heat"), ("chills", "cool"), ("chopping", "slice"),
    ("shut", "close"), ("opened", "open"), ("turning", "switch"), ("grabbed", "pickup"),
    ("placing", "place"), ("walked", "goto"), ("emptying", "clear"),
    ("mug", None), ("banana", None),
])
def test_verb_kind(word, kind):
    assert verb_kind(word) == kind


def test_every_verb_of_the_tables_is_its_own_stem_and_kind():
    for kind, words in L.VERBS.items():
        for w in words:
            assert verb_kind(w) == kind, w


def test_adjectives_ask_for_the_states_the_vocabulary_has():
    assert set(L.ADJECTIVES.values()) == {"clean", "hot", "cold", "sliced"}
    assert L.ADJECTIVES["chilled"] == "cold" and L.ADJECTIVES["warmed"] == "hot"


def test_negations_and_stopwords():
    assert {"not", "never", "no", "without"} <= L.NEGATIONS
    # a stopword never names a kitchen thing or is a negation
    assert not L.STOPWORDS & L.NEGATIONS
    assert not {"mug", "fridge", "faucet", "bread", "knife"} & L.STOPWORDS


# -- the phrase tables --------------------------------------------------------------------------

def test_every_phrase_maps_to_a_vocabulary_name():
    assert set(L.OBJECT_PHRASES) <= OBJECT_NAMES
    assert set(L.RECEPTACLE_PHRASES) <= RECEPTACLE_NAMES
    assert set(L.APPLIANCE_PHRASES) <= APPLIANCE_NAMES
    for names in L.APPLIANCE_GROUPS.values():
        assert set(names) <= APPLIANCE_NAMES and len(names) >= 2


def test_every_vocabulary_thing_has_phrases():
    assert set(L.OBJECT_PHRASES) == OBJECT_NAMES
    assert set(L.RECEPTACLE_PHRASES) == RECEPTACLE_NAMES
    assert set(L.APPLIANCE_PHRASES) == APPLIANCE_NAMES


@pytest.mark.parametrize("spec", OBJECTS + RECEPTACLES + APPLIANCES, ids=lambda s: s.name)
def test_every_vocabulary_thing_is_read_from_its_own_text(spec):
    text = normalise(spec.text)
    found = mentions(text)
    names = [m.name for m in found]
    assert spec.name in names
    # its whole text without the article is one mention
    m = next(m for m in found if m.name == spec.name)
    assert text[m.start:m.end] == normalise(spec.text.removeprefix("the "))


@pytest.mark.parametrize("kind, table", [("object", L.OBJECT_PHRASES),
                                         ("receptacle", L.RECEPTACLE_PHRASES),
                                         ("appliance", L.APPLIANCE_PHRASES)])
def test_each_listed_phrase_alone_is_one_mention_of_its_name(kind, table):
    for name, phrases in table.items():
        for p in phrases:
            t = normalise(p)
            found = mentions(t)
            assert len(found) == 1, (p, found)
            assert (found[0].start, found[0].end, found[0].name) == (0, len(t), name), p


# -- mentions --------------------------------------------------------------------------------

def test_the_longest_phrase_wins():
    assert read("put it on the counter beside the sink") == [("pronoun", "it"), ("receptacle", "counter_sink")]
    assert read("the slice of bread") == [("object", "bread_slice")]
    assert read("the bread") == [("object", "bread")]
    assert read("the sink") == [("receptacle", "sink_basin")]


def test_a_receptacle_that_is_an_appliance_is_read_as_the_receptacle():
    assert read("the microwave") == [("receptacle", "microwave")]
    assert read("the left burner") == [("receptacle", "burner_left")]
    assert read("the faucet") == [("appliance", "faucet")]


def test_mentions_are_ordered_and_do_not_overlap():
    text = normalise("Put the mugs on the counter beside the sink, then turn on the stove; close its door")
    found = mentions(text)
    assert [(m.kind, m.name) for m in found] == [
        ("object", "mug"), ("receptacle", "counter_sink"), ("group", "stove"), ("door", "its door")]
    starts = [m.start for m in found]
    assert starts == sorted(starts)
    for a, b in zip(found, found[1:]):
        assert a.end <= b.start
    assert text[found[0].start:found[0].end] == "mugs"  # plurals are the thing
    assert all(isinstance(m, Mention) for m in found)


def test_pronouns_are_whole_words():
    assert ("pronoun", "it") not in read("its handle")
    assert ("pronoun", "it") in read("heat it")
    assert ("pronoun", "them") in read("put them away")


def test_groups_name_both_burners():
    assert L.APPLIANCE_GROUPS["stove"] == ("burner_left", "burner_right")
    assert read("turn off the stove") == [("group", "stove")]
    assert read("heat it on the cooker") == [("pronoun", "it"), ("group", "cooker")]


def test_nothing_is_read_from_text_without_kitchen_words():
    assert mentions(normalise("hello how are you")) == []
    assert read("the mugwort") == []  # a phrase is a whole word, not a prefix
