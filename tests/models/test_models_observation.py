"""Observation, describe(), and the call cache."""

from __future__ import annotations

import numpy as np
import pytest

from uamcts.models import CallCache, Observation, call_key, describe
from uamcts.models.observation import action_text, as_observation, observation_key, task_instruction
from uamcts.domain.state import State
from uamcts.domain.vocabulary import ACTIONS, action


def test_describe_reads_like_the_brief():
    s = State.from_facts(["at(sink)", "in(mug,cabinet)"])
    text = describe(s)
    assert text.startswith("The robot is at the sink. The robot's hand is empty. The mug is in the cabinet.")
    assert "The cabinet is closed." in text
    assert "are switched off." in text


def test_describe_holding_open_on_and_properties():
    s = State.from_facts(
        ["at(microwave)", "holding(mug)", "open(microwave)", "is_on(faucet)", "clean(mug)",
         "on(apple,dining_table)", "sliced(bread)", "hot(apple)"]
    )
    text = describe(s)
    for part in ("The robot is holding the mug.", "The microwave is open.", "The faucet is switched on.",
                 "The mug is clean.", "The apple is on the dining table.", "The bread loaf is sliced.",
                 "The apple is hot.", "The fridge is closed."):
        assert part in text
    assert "hand is empty" not in text


def test_observation_validation_and_text_override(state):
    with pytest.raises(ValueError):
        Observation(state, rgb=np.zeros((4, 4), np.uint8))
    with pytest.raises(ValueError):
        Observation(state, rgb=np.zeros((4, 4, 3), np.float32))
    o = Observation(state, rgb=np.zeros((4, 4, 3), np.uint8), text="custom")
    assert o.description == "custom"
    assert Observation(state).description == describe(state)
    assert as_observation(state).state is state
    with pytest.raises(TypeError):
        as_observation("nope")
    assert observation_key(o) != observation_key(Observation(state))


def test_task_and_action_duck_typing():
    class T:
        instruction = "do it"

    assert task_instruction(T()) == "do it" == task_instruction("do it")
    with pytest.raises(TypeError):
        task_instruction(object())
    assert action_text(action("open(microwave)")) == "open the microwave"
    assert action_text("free text") == "free text"


def test_cache_lru_and_keys():
    k1 = call_key(b"s", "task", [a.text for a in ACTIONS[:3]])
    assert k1 == call_key(b"s", "task", [a.text for a in ACTIONS[:3]])
    assert k1 != call_key(b"s", "task", [a.text for a in ACTIONS[:4]])
    assert k1 != call_key(b"s", "other", [a.text for a in ACTIONS[:3]])
    assert call_key(b"ab", "c") != call_key(b"a", "bc")
    c = CallCache(2)
    c.put("a", 1)
    c.put("b", 2)
    assert c.get("a") == 1
    c.put("c", 3)  # evicts b, the least recently used
    assert c.get("b") is None and c.get("c") == 3 and len(c) == 2
    off = CallCache(0)
    off.put("a", 1)
    assert off.get("a") is None
