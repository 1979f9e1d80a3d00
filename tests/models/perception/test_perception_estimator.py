"""The state estimator on scripted percepts: survey, rules after a success, correction by what the
cameras show, and the search for what is hidden (a real kitchen for odometry; no network)."""

from __future__ import annotations

import numpy as np
import pytest

from uamcts.models.perception.estimator import StateEstimator
from uamcts.models.perception.model import Percept
from uamcts.models.perception.network import FEATURE_TARGETS
from uamcts.sim.cameras import Frames
from uamcts.sim.kitchen import Kitchen, KitchenConfig
from uamcts.domain.tasks import get_task
from uamcts.domain.vocabulary import FACT_INDEX, NUM_FACTS, action


def percept(facts: dict[str, float] | None = None) -> Percept:
    """Every fact unseen and undecided but those in ``facts`` (shown, with that probability)."""
    pf = np.full(NUM_FACTS, 0.5, dtype=np.float32)
    ps = np.zeros(NUM_FACTS, dtype=np.float32)
    pf[[FACT_INDEX[f"holding({o})"] for o in ("mug", "apple", "bread", "knife", "pan")]] = 0.02
    for k, p in (facts or {}).items():
        pf[FACT_INDEX[k]] = p
        ps[FACT_INDEX[k]] = 0.99
    return Percept(pf, ps, np.zeros(len(FEATURE_TARGETS), dtype=np.float32))


class FakeCameras:
    def capture(self, views=("head", "wrist"), head_pose=None, **_):
        return Frames({v: None for v in views}, {v: None for v in views})


class ScriptedModel:
    """Answers from a dict: survey station name (or "here") -> the Percept."""

    size = 32

    def __init__(self, kitchen, script):
        self.kitchen = kitchen
        self.script = script
        self.header = {"priors": {
            "location": {"apple": {"in(apple,fridge)": 0.7, "on(apple,counter_cabinet)": 0.3}},
            "memory": {"clean(apple)": 0.1, "hot(mug)": 0.0}}}

    def perceive(self, frames, proprio):
        if proprio[5] == 1.0:  # a survey frame: which station's pose?
            for name, p in self.script.items():
                if name == "here":
                    continue
                st = self.kitchen.layout.station(name)
                if abs(proprio[0] - st.x) < 1e-4 and abs(proprio[1] - st.y) < 1e-4:
                    return p
            return percept()
        return self.script.get("here", percept())


@pytest.fixture
def kitchen():
    k = Kitchen(KitchenConfig())
    k.reset_task(get_task("T1"), 0)
    k.set_base_pose(k.layout.station("sink"))
    return k


def test_the_survey_believes_what_it_saw_and_assumes_the_rest(kitchen):
    m = ScriptedModel(kitchen, {"sink": percept({"on(mug,counter_sink)": 0.97,
                                                 "is_on(faucet)": 0.03}),
                                "fridge": percept({"open(fridge)": 0.02})})
    est = StateEstimator(m, FakeCameras(), kitchen)
    s = est.reset()
    assert s.holds("at", "sink")  # odometry
    assert s.holds("on", "mug", "counter_sink")
    assert not s.holds("open", "fridge") and not s.holds("is_on", "faucet")
    assert s.holds("in", "apple", "fridge")  # never seen: the most probable place
    assert not s.holds("clean", "apple")  # memory prior
    assert est.confidence[FACT_INDEX["on(mug,counter_sink)"]] > 0.9
    # the counter beside the cabinet was in view and held no apple: the closed fridge is the one
    # place left of those the prior names
    assert "counter_cabinet" in est.ruled_out["apple"]
    assert est.uncertainty([FACT_INDEX["in(apple,fridge)"]]) == pytest.approx(0.0, abs=1e-6)


def test_a_searched_place_rules_out_what_was_not_seen_there(kitchen):
    # the fridge was seen open in the survey, and no apple in it
    m = ScriptedModel(kitchen, {"fridge": percept({"open(fridge)": 0.98})})
    est = StateEstimator(m, FakeCameras(), kitchen)
    s = est.reset()
    assert s.holds("open", "fridge")
    assert not s.holds("in", "apple", "fridge")
    # the counter beside the cabinet was searched too: the first container not looked into
    where = [k for k in s.true_facts() if k.startswith("in(apple,")]
    assert where and where[0] not in ("in(apple,fridge)", "in(apple,sink_basin)")


def test_a_success_applies_the_rules_and_a_failure_waits_for_the_cameras(kitchen):
    m = ScriptedModel(kitchen, {"sink": percept({"in(mug,sink_basin)": 0.97})})
    est = StateEstimator(m, FakeCameras(), kitchen)
    est.reset()
    # nothing new in view after the action: the rules say what happened
    s = est.update(action("toggle_on(faucet)").index, success=True)
    assert s.holds("is_on", "faucet") and s.holds("clean", "mug")
    s = est.update(action("toggle_off(faucet)").index, success=False)
    assert s.holds("is_on", "faucet")  # the skill failed: nothing assumed


def test_the_gripper_says_whether_something_is_held(kitchen, monkeypatch):
    m = ScriptedModel(kitchen, {"sink": percept({"on(mug,counter_sink)": 0.97})})
    est = StateEstimator(m, FakeCameras(), kitchen)
    est.reset()
    between = {"now": True}
    monkeypatch.setattr(est, "_something_between_fingers", lambda: between["now"])
    # the camera doubts it (0.02), the fingers are closed on something: the rules stand
    s = est.update(action("pickup(mug)").index, success=True)
    assert s.holds("holding", "mug") and not s.holds("on", "mug", "counter_sink")
    # the fingers closed on nothing: the mug is no longer believed held
    between["now"] = False
    s = est.update(action("navigate(sink)").index, success=False)
    assert not s.holds("holding", "mug")


def test_the_cameras_correct_the_belief_only_when_decisive(kitchen):
    m = ScriptedModel(kitchen, {"sink": percept({"on(mug,counter_sink)": 0.97})})
    est = StateEstimator(m, FakeCameras(), kitchen)
    est.reset()
    m.script["here"] = percept({"open(fridge)": 0.6})
    s = est.update(action("navigate(sink)").index, success=False)
    assert not s.holds("open", "fridge")  # 0.6 is no answer: the belief stays
    # where the frames show it, it is there
    m.script["here"] = percept({"in(mug,sink_basin)": 0.95, "on(mug,counter_sink)": 0.1})
    s = est.update(action("navigate(sink)").index, success=False)
    assert s.holds("in", "mug", "sink_basin") and not s.holds("on", "mug", "counter_sink")
