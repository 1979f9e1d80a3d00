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


@pytest.mark.parametrize("text, goal", [
    # the switch's word as its verb, at a clause's start
    ("Bin the apple, then shut every door and off everything.", "in(apple,trash_can), tidy"),
    ("On the tap and leave it running.", "is_on(faucet)"),
    # "on" before a burner after a comma is a place, not a switch
    ("Wash the pan, on the left ring.", "clean(pan), on(pan,burner_left)"),
    # "cut off" and "cut on" said of switches; a slice cut off stays a slice
    ("Put the mug in the sink and cut off the water.", "in(mug,sink_basin), not is_on(faucet)"),
    ("Set the pan on the right burner and cut it on.", "on(pan,burner_right), is_on(burner_right)"),
    ("Put the cup in the sink, then everything's cut off and every door shut.", "in(cup,sink_basin), tidy"),
    ("Cut a slice off the loaf and put it in the fridge.", "in(bread_slice,fridge)"),
    # a wish's "were" and an aside after "including"
    ("Mug in the cupboard; it'd be nice if all the doors were closed and every appliance turned off.",
     "in(mug,cabinet), tidy"),
    ("Apple in the fridge, all doors closed and all appliances, including both burners, off.",
     "in(apple,fridge), tidy"),
    # the burners as a cook and a sailor call them, and a thing called "her"
    ("Put the pan on the left eye of the stove.", "on(pan,burner_left)"),
    ("Pan on the starboard ring, and leave her lit.", "on(pan,burner_right), is_on(burner_right)"),
])
def test_switch_words_and_burner_names_of_more_voices(text, goal):
    from uamcts.domain.goals import goal_key, parse_goal
    from uamcts.models.grounders import make_grounder

    r = make_grounder("rules").ground(text)
    assert r.understood() and goal_key(r.goal) == goal_key(parse_goal(goal)), (r.goal, r.reason)


@pytest.mark.parametrize("text, goal", [
    # a switch with no door is closed by switching it off and opened by switching it on
    ("Close the tap and the stove.", "not is_on(faucet), not is_on(burner_left), not is_on(burner_right)"),
    ("Open the faucet and leave it open.", "is_on(faucet)"),
    ("Put the mug in the sink and leave the tap open.", "in(mug,sink_basin), is_on(faucet)"),
    # the doors listed after "all the doors" are those doors, not places for the thing
    ("Put the mug in the sink, then shut all the doors: fridge, drawer, microwave, cabinet.",
     "in(mug,sink_basin), not open(fridge), not open(drawer), not open(microwave), not open(cabinet)"),
    # chat fillers and politeness particles carry no request
    ("lowkey need a slice of bread in the fridge, doors all shut and everything off no cap",
     "in(bread_slice,fridge), tidy"),
    ("Pls put the pan po on the right fire, the bread in the ref po.", "on(pan,burner_right), in(bread,fridge)"),
])
def test_doorless_switches_listed_doors_and_fillers(text, goal):
    from uamcts.domain.goals import goal_key, parse_goal
    from uamcts.models.grounders import make_grounder

    r = make_grounder("rules").ground(text)
    assert r.understood() and goal_key(r.goal) == goal_key(parse_goal(goal)), (r.goal, r.reason)


def test_switching_on_the_fridge_is_refused_however_it_is_said():
    from uamcts.models.grounders import make_grounder

    r = make_grounder("rules").ground("Pls on the ref po, I think it's off, the apple inside might spoil.")
    assert not r.understood() and "does not switch on" in r.reason


@pytest.mark.parametrize("text, goal", [
    # an operation order: its SITUATION is how things are now; MISSION and EXECUTION are headings
    ("SITUATION: Apple cold. MISSION: Heated apple on dining table; bread loaf secured in cabinet. "
     "EXECUTION: Refrigerator door CLOSED.", "hot(apple), on(apple,dining_table), in(bread,cabinet), not open(fridge)"),
    # "the rest" is everything but what was asked on
    ("Put the pan on the left burner and leave it on. The rest switched off.",
     "on(pan,burner_left), is_on(burner_left), not is_on(faucet), not is_on(microwave), not is_on(burner_right)"),
    # a list of switches with its own state, after "must" and after "make sure"
    ("Every door is to be closed, and the faucet, the microwave and the right-hand burner must all be off.",
     "not is_on(faucet), not is_on(microwave), not is_on(burner_right), not open(fridge), not open(drawer), "
     "not open(microwave), not open(cabinet)"),
    ("Make sure the tap, the microwave and both rings are off.",
     "not is_on(faucet), not is_on(microwave), not is_on(burner_left), not is_on(burner_right)"),
    # the doors and switches listed after the words for all of them
    ("Wash the mug and put it in the microwave. All doors (fridge, drawer, microwave, cabinet) closed. "
     "All appliances (faucet, microwave, left and right burners) off.", "clean(mug), in(mug,microwave), tidy"),
    ("Apple in the fridge, then shut the lot - fridge, drawer, microwave, cupboard.",
     "in(apple,fridge), not open(fridge), not open(drawer), not open(microwave), not open(cabinet)"),
])
def test_orders_lists_and_the_rest(text, goal):
    from uamcts.domain.goals import goal_key, parse_goal
    from uamcts.models.grounders import make_grounder

    r = make_grounder("rules").ground(text)
    assert r.understood() and goal_key(r.goal) == goal_key(parse_goal(goal)), (r.goal, r.reason)
