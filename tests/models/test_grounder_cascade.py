"""The cascade grounder: the rules first, the second grounder only where the rules are unsure."""

from __future__ import annotations

import pytest

from uamcts.errors import ConfigError
from uamcts.models.grounders import GoalGrounder, Grounding, make_grounder
from uamcts.models.grounders.cascade import CascadeGrounder
from uamcts.domain.goals import make_goal


class _Second(GoalGrounder):
    """A second grounder that reads every text as one goal, and counts what it is asked."""

    name = "second"

    def __init__(self, **kw):
        super().__init__(**kw)
        self.texts = []

    def _ground(self, instruction, facts):
        self.texts.append(instruction)
        return Grounding(make_goal(["in(apple,fridge)"], []), 0.9, self.name)


@pytest.fixture
def cascade(monkeypatch):
    import uamcts.models.grounders.base as base

    monkeypatch.setitem(base._REGISTRY, "second", f"{__name__}:_Second")
    return make_grounder("cascade", second="second")


def test_a_sure_reading_of_the_rules_is_kept_without_asking(cascade):
    g = cascade.ground("Put the mug in the microwave")
    assert g.grounder == "cascade:rules" and g.confidence >= cascade.sure
    assert cascade._second is None and cascade.asked == 0  # never built: never needed
    assert "second" not in cascade.usage()


def test_what_the_rules_cannot_read_is_asked_of_the_second(cascade):
    g = cascade.ground("xyzzy plugh")
    assert cascade.second.texts == ["xyzzy plugh"] and cascade.asked == 1
    assert g.grounder == "cascade:second" and g.goal.true == ("in(apple,fridge)",)
    assert cascade.usage()["second_asked"] == 1


def test_refusals_the_rules_read_clearly_stand(cascade):
    for text in ("Slice the mug", "Open the fridge and keep the fridge closed"):
        g = cascade.ground(text)
        assert not g.understood(cascade.threshold), text
        assert g.reason.startswith(("the kitchen cannot do this", "the goal contradicts itself")), g.reason
    assert cascade.second.texts == []


def test_options_are_checked():
    with pytest.raises(ConfigError, match="sure"):
        CascadeGrounder(sure=1.5, second="embedding")
    with pytest.raises(ConfigError, match="second"):
        CascadeGrounder(second="cascade")
    with pytest.raises(ConfigError, match="thresh"):  # the second's options, before it is built
        CascadeGrounder(second="embedding", second_options={"thresh": 0.5})
