"""The cascade grounder: the rules and a second grounder, each checking the other."""

from __future__ import annotations

import pytest

from uamcts.errors import ConfigError
from uamcts.models.grounders import GoalGrounder, Grounding, make_grounder
from uamcts.models.grounders.cascade import CascadeGrounder
from uamcts.domain.goals import make_goal


class _Second(GoalGrounder):
    """A second grounder that reads every text as ``READS``, and counts what it is asked."""

    name = "second"
    READS = ["in(apple,fridge)"]
    CONFIDENCE = 0.9

    def __init__(self, **kw):
        super().__init__(**kw)
        self.texts = []

    def _ground(self, instruction, facts):
        self.texts.append(instruction)
        if self.READS is None:
            return Grounding(None, 0.0, self.name, reason="not a request")
        return Grounding(make_goal(self.READS, []), self.CONFIDENCE, self.name)


@pytest.fixture
def cascade(monkeypatch):
    import uamcts.models.grounders.base as base

    monkeypatch.setitem(base._REGISTRY, "second", f"{__name__}:_Second")
    return make_grounder("cascade", second="second")


def test_with_verify_off_a_sure_reading_of_the_rules_is_kept_without_asking(monkeypatch):
    import uamcts.models.grounders.base as base

    monkeypatch.setitem(base._REGISTRY, "second", f"{__name__}:_Second")
    cascade = make_grounder("cascade", second="second", verify=False)
    g = cascade.ground("Put the mug in the microwave")
    assert g.grounder == "cascade:rules" and g.confidence >= cascade.sure
    assert cascade._second is None and cascade.asked == 0  # never built: never needed
    assert "second" not in cascade.usage()


def test_a_sure_reading_of_the_rules_is_checked_by_the_second(cascade):
    text = "Put the mug in the microwave"
    rules = make_grounder("rules").ground(text)
    assert rules.confidence >= cascade.sure
    g = cascade.ground(text)  # the second reads another goal: the sure rules stand
    assert cascade.second.texts == [text] and g.grounder == "cascade:rules" and g.goal == rules.goal
    _Second.READS, _Second.CONFIDENCE = ["in(mug,microwave)"], 0.6
    try:
        g = cascade.ground(text + ".")  # both read it: taken at the higher confidence
        assert g.goal == rules.goal and g.confidence == rules.confidence
        assert g.details["confirmed_by"] == "second" and g.details["second_confidence"] == 0.6
        assert cascade.usage()["second_confirmed"] == 1
        _Second.READS, _Second.CONFIDENCE = ["in(mug,microwave)", "is_on(microwave)"], 0.8
        g = cascade.ground(text + "!")  # all the rules read and more: the second's
        assert g.grounder == "cascade:second" and set(g.goal.true) == {"in(mug,microwave)", "is_on(microwave)"}
        _Second.READS = ["in(mug,microwave)", "on(pan,burner_left)"]  # and more, of a thing never named
        assert cascade.ground(text + "?").goal == rules.goal
        _Second.READS = None  # no request at all: the sure reading stands
        assert cascade.ground(text + "!!").goal == rules.goal
    finally:
        _Second.CONFIDENCE, _Second.READS = 0.9, ["in(apple,fridge)"]


def test_what_the_rules_cannot_read_is_asked_of_the_second(cascade):
    text = "the apple, fridge wise, if you would be so kind as to sort it"
    g = cascade.ground(text)
    assert cascade.second.texts == [text] and cascade.asked == 1
    # the rules' unsure reading (0.28) is the second's (0.9): taken, at the higher confidence
    assert g.goal.true == ("in(apple,fridge)",) and g.confidence == 0.9 and g.details["confirmed_by"] == "second"
    assert cascade.usage()["second_asked"] == 1 and cascade.usage()["second_confirmed"] == 1
    _Second.READS = ["in(apple,fridge)", "is_on(faucet)"]
    try:
        g = cascade.ground(text + ", and the tap, running wise")  # the rules: the tap alone
    finally:
        _Second.READS = ["in(apple,fridge)"]
    assert g.grounder == "cascade:second" and set(g.goal.true) == {"in(apple,fridge)", "is_on(faucet)"}


def test_a_second_reading_of_an_object_the_text_never_names_is_not_taken(cascade):
    # a language model answering with vocabulary facts writes an apple into a request about a
    # thing the kitchen does not hold; the rules' lexicon sees no apple in the text
    text = "put the kettle in the fridge, if you would be so kind as to sort it"
    g = cascade.ground(text)
    assert cascade.second.texts == [text]
    assert not g.understood(cascade.threshold) and g.grounder == "cascade:rules"
    assert cascade.usage()["second_rejected"]["unnamed_object"] == 1


def test_a_text_that_names_nothing_in_the_kitchen_is_refused_without_asking(cascade):
    from uamcts.models.grounders.cascade import names_a_kitchen_thing

    g = cascade.ground("xyzzy plugh")
    assert not g.understood(cascade.threshold) and cascade._second is None
    assert not names_a_kitchen_thing("fly to the moon") and names_a_kitchen_thing("the frying pan")


def test_a_second_grounder_that_cannot_be_built_leaves_the_rules_answer(monkeypatch):
    import uamcts.models.grounders.base as base

    monkeypatch.setitem(base._REGISTRY, "second", f"{__name__}:_Missing")
    cascade = make_grounder("cascade", second="second")
    text = "the apple, fridge wise, if you would be so kind as to sort it"
    g = cascade.ground(text)
    assert g.grounder == "cascade:rules" and g.goal == make_grounder("rules").ground(text).goal
    assert cascade.ground(text + " now").grounder == "cascade:rules"
    missing = cascade.usage()["second_unavailable"]
    assert missing["count"] == 2 and "uamcts[hf-grounder]" in missing["reason"]


class _Missing(GoalGrounder):
    """A second grounder whose model is not installed."""

    name = "missing"

    def __init__(self, **kw):
        raise ConfigError("cannot load the model (pip install 'uamcts[hf-grounder]')")

    def _ground(self, instruction, facts):  # pragma: no cover - never built
        raise AssertionError


def test_a_second_reading_that_drops_what_the_rules_read_is_not_taken(cascade):
    # the rules read both object goals (unsure: "maybe"); the second writes one of them
    text = "Put the mug in the microwave and the apple somewhere cold maybe"
    first = make_grounder("rules").ground(text)
    assert 0 < first.confidence < cascade.sure and len(first.goal.true) == 3
    _Second.READS = ["in(mug,microwave)"]
    try:
        g = cascade.ground(text)
    finally:
        _Second.READS = ["in(apple,fridge)"]
    assert g.grounder == "cascade:rules" and g.goal == first.goal
    assert cascade.usage()["second_rejected"]["fewer_literals"] == 1


@pytest.mark.parametrize("goal, text, unnamed", [
    (["hot(mug)"], "heat the knife", ["mug"]),
    (["in(bread_slice,fridge)"], "cut a piece off the loaf n chill it", []),
    (["in(bread_slice,fridge)"], "put the thing you cut in the fridge", []),
    (["in(tomato_slice,fridge)"], "put a slice of bread in the fridge", ["tomato_slice"]),
    (["clean(mug)", "in(mug,microwave)", "on(pan,burner_left)"], "Pls wash teh mugs n nuke em", ["pan"]),
])
def test_objects_not_named(goal, text, unnamed):
    from uamcts.domain.goals import parse_goal
    from uamcts.models.grounders.cascade import objects_not_named

    assert objects_not_named(parse_goal(goal), text) == unnamed


def test_refusals_the_rules_read_clearly_stand(cascade):
    from uamcts.models.grounders.cascade import DEFINITE_REFUSALS

    for text in ("Slice the mug", "Open the fridge and keep the fridge closed",
                 "Keep holding the mug and the cup."):  # two things in one hand
        g = cascade.ground(text)
        assert not g.understood(cascade.threshold), text
        assert g.reason.startswith(DEFINITE_REFUSALS), g.reason
    # each is asked; the second reading (an apple in the fridge) names what the texts do not, or
    # (a mug that cannot be sliced) explains no impossibility: each refusal keeps its reason
    assert len(cascade.second.texts) == 3 and cascade.usage()["second_rejected"]["misread"] == 1
    assert cascade.usage()["second_rejected"]["unnamed_object"] == 2


def test_a_clear_refusal_is_overruled_only_by_a_sure_reading_and_never_for_a_state(monkeypatch):
    import uamcts.models.grounders.base as base

    monkeypatch.setitem(base._REGISTRY, "second", f"{__name__}:_Second")
    cascade = make_grounder("cascade", second="second", cache_size=0, second_options={"cache_size": 0})
    # the rules misread "the plate stays off" as both burners, a contradiction; a sure second
    # reading of what the text names overrules it, an unsure one does not
    text = "Ja, the frying pan must be clean and on the left stove plate, hey. But the plate stays off - everything off and all the doors closed, lekker."
    first = make_grounder("rules").ground(text)
    assert first.goal is None and "contradicts itself" in first.reason, first.reason
    _Second.READS = ["clean(pan)", "on(pan,burner_left)"]
    try:
        _Second.CONFIDENCE = 0.7
        assert not cascade.ground(text).understood() and cascade.ground(text).reason == first.reason
        _Second.CONFIDENCE = 0.9
        g = cascade.ground(text)
        assert g.understood() and g.grounder == "cascade:second"
        # a thing that cannot take a state: never overruled ("Apple sliced and put in the fridge")
        _Second.READS = ["in(apple,fridge)"]
        g = cascade.ground("Apple sliced and secured in the fridge.")
        assert not g.understood() and "cannot be sliced" in g.reason
        off = make_grounder("cascade", second="second", overrule_sure=1.0, cache_size=0)
        _Second.READS = ["clean(pan)", "on(pan,burner_left)"]
        assert not off.ground(text).understood()
    finally:
        _Second.CONFIDENCE, _Second.READS = 0.9, ["in(apple,fridge)"]


def test_an_unknown_word_after_on_is_asked_and_a_place_the_kitchen_lacks_is_refused(cascade):
    from uamcts.models.grounders.cascade import only_unknown_places

    text = "Base to Unit: apple in the fridge. Negative on ignition. Over."
    first = make_grounder("rules").ground(text)
    assert first.goal is None and only_unknown_places(first.reason), first.reason
    g = cascade.ground(text)
    assert cascade.second.texts == [text] and g.grounder == "cascade:second"
    for text in ("Put the apple in the dishwasher", "Pop the apple in the toaster"):
        g = cascade.ground(text)
        assert not g.understood(cascade.threshold) and not only_unknown_places(g.reason), g.reason
    # each asked; the second's fridge is named by neither text: refused with the rules' reason
    assert cascade.second.texts[0] == "Base to Unit: apple in the fridge. Negative on ignition. Over."
    assert "dishwasher" in cascade.ground("Put the apple in the dishwasher").reason
    assert not only_unknown_places("the kitchen cannot do this: there is no gunk in this kitchen; "
                                   "the knife cannot be heated")


def test_a_second_reading_of_a_place_the_text_never_names_is_not_taken(cascade):
    # "the gazebo" is no place of the kitchen: the second grounder's fridge is its own invention
    g = cascade.ground("Put the apple in the gazebo")
    assert cascade.second.texts == ["Put the apple in the gazebo"]
    assert not g.understood(cascade.threshold) and "fridge" in g.reason
    assert cascade.usage()["second_rejected"]["unnamed_place"] == 1


@pytest.mark.parametrize("goal, text, unnamed", [
    (["in(apple,fridge)"], "apple in the icebox", []),
    (["in(apple,fridge)"], "apple in the car", ["fridge"]),
    (["on(mug,counter_sink)"], "mug on the worktop", []),
    (["on(mug,counter_sink)"], "mug next to the sink", []),
    (["on(mug,counter_sink)"], "mug on the shelf", ["counter_sink"]),
    (["on(pan,burner_left)"], "pan on the hob", []),
    (["on(pan,burner_left)", "in(cup,cabinet)"], "pan on the stove and the cup away", ["cabinet"]),
    (["clean(mug)"], "wash the mug", []),
])
def test_places_not_named(goal, text, unnamed):
    from uamcts.domain.goals import parse_goal
    from uamcts.models.grounders.cascade import places_not_named

    assert places_not_named(parse_goal(goal), text) == unnamed


def test_one_thing_in_two_places_is_asked_and_taken_only_where_sure_of_one_of_them(cascade):
    text = "the apple in the fridge and also on the table"  # a contradiction, or an aside misread
    first = make_grounder("rules").ground(text)
    assert first.goal is None and "two places" in first.reason
    _Second.CONFIDENCE = 0.6  # below two_places_sure (0.7): the refusal stands
    try:
        g = cascade.ground(text)
        assert cascade.second.texts == [text]
        assert not g.understood(cascade.threshold) and g.reason == first.reason
        assert cascade.usage()["second_rejected"]["two_places"] == 1
        _Second.CONFIDENCE = 0.95
        _Second.READS = ["in(apple,cabinet)"]  # sure, but of neither place
        assert not cascade.ground(text + ".").understood(cascade.threshold)
        _Second.READS = ["in(apple,fridge)"]  # sure, and one of them
        g = cascade.ground(text + "!")
        assert g.grounder == "cascade:second" and g.goal.true == ("in(apple,fridge)",)
    finally:
        _Second.CONFIDENCE, _Second.READS = 0.9, ["in(apple,fridge)"]


def test_a_verb_the_rules_gave_the_wrong_thing_is_asked(cascade):
    from uamcts.models.grounders.cascade import may_be_misread, misread

    text = ("warm up the loaf of bread and put it on the dining table throw the apple in the bin wash the "
            "mug and put it on the table too then close all doors and turn every thing off")
    first = make_grounder("rules").ground(text)
    assert first.goal is None and "cannot be cleaned" in first.reason and may_be_misread(first.reason)
    read = ["hot(bread)", "on(bread,dining_table)", "in(apple,trash_can)", "clean(mug)", "on(mug,dining_table)"]
    _Second.READS = read
    try:
        _Second.CONFIDENCE = 0.6  # below misread_sure (0.7): the refusal stands
        assert not cascade.ground(text).understood(cascade.threshold)
        _Second.CONFIDENCE = 0.8
        g = cascade.ground(text + ".")
        assert g.grounder == "cascade:second" and set(g.goal.true) == set(read)
        # the knife really asked hot: the second reading gives no other thing the heat
        _Second.READS = ["on(knife,dining_table)"]
        g = cascade.ground("heat the knife and put it on the dining table")
        assert not g.understood(cascade.threshold) and "cannot be heated" in g.reason
    finally:
        _Second.CONFIDENCE, _Second.READS = 0.9, ["in(apple,fridge)"]
    from uamcts.domain.goals import parse_goal

    moved = "the kitchen cannot do this: the fridge is not something the robot can move"
    assert misread(moved, parse_goal(["in(cup,fridge)"])) and not misread(moved, parse_goal(["in(cup,cabinet)"]))
    assert not may_be_misread("the kitchen cannot do this: there is no dishwasher in this kitchen")
    assert not may_be_misread("the kitchen cannot do this: the bowl is not a place to put things")
    assert not may_be_misread("the goal contradicts itself: open(fridge) both true and false")


def test_options_are_checked():
    with pytest.raises(ConfigError, match="sure"):
        CascadeGrounder(sure=1.5, second="embedding")
    with pytest.raises(ConfigError, match="second"):
        CascadeGrounder(second="cascade")
    with pytest.raises(ConfigError, match="two_places_sure"):
        CascadeGrounder(two_places_sure=2, second="embedding")
    with pytest.raises(ConfigError, match="misread_sure"):
        CascadeGrounder(misread_sure=-1, second="embedding")
    with pytest.raises(ConfigError, match="overrule_sure"):
        CascadeGrounder(overrule_sure=1.2, second="embedding")
    with pytest.raises(ConfigError, match="agree_sure"):
        CascadeGrounder(agree_sure=True, second="embedding")
    with pytest.raises(ConfigError, match="verify"):
        CascadeGrounder(verify="yes", second="embedding")
    with pytest.raises(ConfigError, match="thresh"):  # the second's options, before it is built
        CascadeGrounder(second="embedding", second_options={"thresh": 0.5})


def test_two_readings_that_agree_are_taken_at_agree_sure_or_more(cascade):
    # the rules read it unsure (an unknown aside), the second the same goal plus a thing the text
    # never names: the two agree on what the text names, taken at agree_sure
    text = "Dispose of the apple in the trash can. Report when kitchen secure."
    rules = make_grounder("rules").ground(text)
    assert rules.goal is not None and rules.confidence < 0.5
    _Second.READS, _Second.CONFIDENCE = ["in(apple,trash_can)", "in(mug,trash_can)"], 0.2
    try:
        g = cascade.ground(text)
        assert g.goal == rules.goal and g.confidence == cascade.agree_sure and g.understood()
        assert g.details["confirmed_by"] == "second" and g.details["second_invented"] == ["mug"]
        _Second.READS = ["in(mug,trash_can)"]  # no agreement on what the text names: not taken
        assert not cascade.ground(text + ".").understood()
    finally:
        _Second.CONFIDENCE, _Second.READS = 0.9, ["in(apple,fridge)"]


def test_without_objects():
    from uamcts.models.grounders.cascade import _without_objects

    lits = frozenset({"in(mug,trash_can)", "clean(mug)", "in(apple,fridge)", "not open(fridge)"})
    assert _without_objects(lits, ["mug"]) == {"in(apple,fridge)", "not open(fridge)"}
    assert _without_objects(lits, []) == lits


def test_a_place_said_as_the_means_of_a_state_is_not_added(cascade):
    from uamcts.models.grounders.cascade import only_means

    # "heat the apple in the microwave": the rules read how it gets hot, not where it ends
    text = "please heat the apple in the microwave"
    _Second.READS = ["hot(apple)", "in(apple,microwave)"]
    try:
        g = cascade.ground(text)
        assert g.grounder == "cascade:rules" and list(g.goal.true) == ["hot(apple)"]
        assert cascade.usage()["second_rejected"]["means"] == 1
    finally:
        _Second.READS = ["in(apple,fridge)"]
    assert only_means({"in(apple,microwave)"}, {"hot(apple)"})
    assert not only_means({"in(apple,fridge)"}, {"hot(apple)"}) and not only_means(set(), {"hot(apple)"})
