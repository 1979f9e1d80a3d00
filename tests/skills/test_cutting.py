"""Slice (``skills/primitives/cutting.py``): the held knife's blade is brought 8 cm over the loaf's
top, cut down at the slow speed to 2 cm below it, the loaf is sliced only then, and the hand
comes back up over the loaf.

Runs the primitive in physics through the executor (with the knife picked up once, from the
dining table, where the slice primitive is known to work) and watches the hand targets it asks
``Motion.move_hand`` for.
"""

from __future__ import annotations

import numpy as np
import pytest

from uamcts.sim.kitchen import Placement
from uamcts.domain.outcome import Violation
from uamcts.sim.predicates import held_object, read_state

TABLE = Placement("dining_table", {"apple": "dining_table", "knife": "dining_table", "bread": "dining_table"})
BLADE = np.array([0.055, 0.0, 0.0])  # the blade's centre in the knife's frame


@pytest.fixture(scope="module")
def knife_in_hand(kitchen, ex):
    kitchen.reset(TABLE, seed=0)
    kitchen.servo.gripper_closed = False
    out = ex.execute("pickup(knife)")
    assert out.success, out.detail
    return kitchen.snapshot()


@pytest.fixture
def k(kitchen, knife_in_hand):
    kitchen.restore(knife_in_hand)
    yield kitchen
    kitchen.restore(knife_in_hand)


def _blade_centre(k):
    kb = k.km.objects["knife"].body
    return k.data.xpos[kb] + k.data.xmat[kb].reshape(3, 3) @ BLADE


def _loaf_top(k, loaf="bread"):
    return k.object_position(loaf) + np.array([0, 0, k.km.objects[loaf].geometry.height / 2])


@pytest.fixture
def calls(k, ex, monkeypatch):
    """Every move_hand call: its targets, speed, and the world when it was asked for."""
    seen = []
    real = ex.motion.move_hand

    def spy(waypoints, speed=None):
        hand, R = ex.motion.hand_pose()
        seen.append(dict(waypoints=[(p.copy(), Rw.copy()) for p, Rw in waypoints], speed=speed,
                         hand=hand, R=R, blade=_blade_centre(k), top=_loaf_top(k),
                         sliced=k.states.sliced["bread"]))
        return real(waypoints, speed)

    monkeypatch.setattr(ex.motion, "move_hand", spy)
    return seen


def _the_cut(calls):
    i = next(i for i, c in enumerate(calls) if c["speed"] == 0.1)
    assert i >= 1 and i + 1 < len(calls)
    return calls[i - 1], calls[i], calls[i + 1]


def test_the_blade_goes_over_the_loaf_cuts_through_its_top_and_comes_back_up(k, ex, calls):
    assert held_object(k) == "knife" and not k.states.sliced["bread"]
    out = ex.execute("slice(bread)")
    assert out.success, out.detail
    s = read_state(k)
    assert s.holds("sliced", "bread") and s.holds("holding", "knife")

    above, cut, back = _the_cut(calls)
    (p_above, R_above), = above["waypoints"]
    (p_cut, R_cut), = cut["waypoints"]
    (p_back, R_back), = back["waypoints"]
    # the hand target keeps the hand-to-blade offset: the blade's centre 8 cm over the loaf's top
    offset = above["hand"] - above["blade"]
    assert p_above - offset == pytest.approx(above["top"] + [0, 0, 0.08], abs=1e-9)
    # straight down to 2 cm under the top, slowly, then straight back up to the same point
    assert p_cut - p_above == pytest.approx([0, 0, -0.10], abs=1e-9)
    assert p_back == pytest.approx(p_above, abs=1e-12)
    # the hand keeps the orientation it had: the blade stays as it was held
    assert np.allclose(R_above, above["R"]) and np.allclose(R_cut, R_above) and np.allclose(R_back, R_above)
    assert above["speed"] is None and back["speed"] is None
    # the loaf is sliced after the descent, not before
    assert not above["sliced"] and not cut["sliced"] and back["sliced"]
    # the cut started from over the loaf and the blade came down onto it (its centre within
    # 2 cm of the top: the edge is below the centre, and the cut may end where it meets the loaf)
    assert cut["blade"][2] > cut["top"][2] + 0.06
    assert back["blade"][2] < back["top"][2] + 0.02
    assert cut["blade"][2] - back["blade"][2] > 0.05
    assert np.linalg.norm(back["blade"][:2] - back["top"][:2]) < 0.03


def test_a_loaf_that_will_not_be_cut_is_a_precondition_failure(k, ex, calls, monkeypatch):
    attempts = []
    monkeypatch.setattr(k, "slice", lambda loaf: attempts.append(loaf) or False)
    out = ex.execute("slice(bread)")
    assert not out.success and out.violation is Violation.PRECONDITION
    assert out.detail == "the bread cannot be sliced where it is"
    assert attempts == ["bread"]
    assert not k.states.sliced["bread"] and held_object(k) == "knife"
    # it got as far as the cut: the blade went down before the loaf was asked to be sliced
    assert any(c["speed"] == 0.1 for c in calls)
