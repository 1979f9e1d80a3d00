"""Each primitive alone, in physics, from a hand-written initial condition that makes its
preconditions true; and the precondition violations when they do not hold.

One Kitchen + Executor per module (a kitchen build and the IK model cost seconds); each test
starts with its own ``Kitchen.reset(placement, seed)``. The placements were chosen where the
primitives are known to work (the dining table is the roomiest surface; see the sweep notes in
the report for where they do not).
"""

from __future__ import annotations

import numpy as np
import pytest

from uamcts.errors import ConfigError
from uamcts.sim.kitchen import Placement
from uamcts.domain.outcome import Outcome, Violation
from uamcts.sim.predicates import held_object, read_state
from uamcts.domain.vocabulary import NUM_ACTIONS
from uamcts.skills.executor import resolve_action

TABLE = Placement("dining_table", {"apple": "dining_table", "knife": "dining_table", "bread": "dining_table"})
SINK = Placement("sink", {"apple": "dining_table"})
STOVE = Placement("stove", {"apple": "dining_table"})
MICROWAVE = Placement("microwave", {"apple": "dining_table"})
FAR = Placement("fridge", {"apple": "dining_table"})


def start(kitchen, placement, seed=0):
    kitchen.reset(placement, seed=seed)
    kitchen.servo.gripper_closed = False  # see test_reset_opens_the_gripper
    return read_state(kitchen)


def ok(outcome: Outcome) -> None:
    assert isinstance(outcome, Outcome)
    assert outcome.success, f"{outcome.violation}: {outcome.detail}"
    assert outcome.violation is None
    assert outcome.physics_steps > 0 and outcome.wall_time_s > 0


def test_navigate_between_two_stations(kitchen, ex):
    s0 = start(kitchen, SINK)
    assert s0.holds("at", "sink")
    ok(ex.execute("navigate(stove)"))
    s1 = read_state(kitchen)
    assert s1.holds("at", "stove") and not s1.holds("at", "sink")
    # to where it already is: a no-op that succeeds without moving
    o = ex.execute("navigate(stove)")
    assert o.success and o.physics_steps == 0


def test_a_navigation_after_a_navigation_does_not_hold_the_tucked_arm(kitchen, ex, monkeypatch):
    """The arm is tucked and still after a navigation: the next one drives at once instead of
    holding it at home for a second. After the arm has moved, navigation tucks it first."""
    start(kitchen, SINK)
    ok(ex.execute("navigate(stove)"))
    assert ex.motion.tucked()
    homes = []
    real_home = ex.motion.home
    monkeypatch.setattr(ex.motion, "home", lambda: homes.append(1) or real_home())
    ok(ex.execute("navigate(microwave)"))
    assert homes == []
    kitchen.servo.arm_target = kitchen.servo.arm_target + 0.1
    assert not ex.motion.tucked()
    ok(ex.execute("navigate(sink)"))
    assert homes == [1] and ex.motion.tucked()


def test_pickup_then_put_on_a_counter(kitchen, ex):
    start(kitchen, TABLE)
    ok(ex.execute("pickup(apple)"))
    s = read_state(kitchen)
    assert s.holds("holding", "apple") and not s.holds("on", "apple", "dining_table")
    assert held_object(kitchen) == "apple"
    ok(ex.execute("put(dining_table)"))
    s = read_state(kitchen)
    assert s.holds("on", "apple", "dining_table") and not s.holds("holding", "apple")
    assert held_object(kitchen) is None


def test_slice_bread_with_the_knife_in_hand(kitchen, ex):
    start(kitchen, TABLE)
    ok(ex.execute("pickup(knife)"))
    ok(ex.execute("slice(bread)"))
    s = read_state(kitchen)
    assert s.holds("sliced", "bread") and s.holds("holding", "knife")
    assert s.holds("on", "bread_slice", "dining_table")
    # a loaf is cut once
    o = ex.execute("slice(bread)")
    assert o.violation is Violation.PRECONDITION and o.physics_steps == 0


def test_open_and_close_the_microwave(kitchen, ex):
    start(kitchen, MICROWAVE)
    ok(ex.execute("open(microwave)"))
    s = read_state(kitchen)
    assert s.holds("open", "microwave") and s.holds("at", "microwave")
    ok(ex.execute("close(microwave)"))
    s = read_state(kitchen)
    assert not s.holds("open", "microwave") and s.holds("at", "microwave")


FRIDGE_LEFT_OPEN = Placement("fridge", {"apple": "dining_table"}, open=frozenset({"fridge"}))


def test_close_a_fridge_an_episode_left_wide_open(kitchen, ex):
    """Episodes start with doors at 90% of their travel (the fridge at 90 degrees; the robot's own
    open stops at 63): from its usual spot the handle is out of reach, from the wide-door spot
    it is not."""
    start(kitchen, FRIDGE_LEFT_OPEN)
    assert kitchen.data.qpos[kitchen.km.joints["fridge.joint"].qpos] > 1.5
    ok(ex.execute("close(fridge)"))
    s = read_state(kitchen)
    assert not s.holds("open", "fridge") and s.holds("at", "fridge")


def test_a_failed_primitive_brings_the_base_back_to_its_station(kitchen, ex, monkeypatch):
    """The door is worked from 0.4 m back: a failure there used to leave the robot at no
    station, so that every retry was refused until it navigated again."""
    from uamcts.skills.primitives import doors

    monkeypatch.setattr(doors, "WIDE_DOOR_BACKOFFS", {})
    start(kitchen, FRIDGE_LEFT_OPEN)
    out = ex.execute("close(fridge)")
    assert not out.success and out.violation is Violation.UNREACHABLE
    s = read_state(kitchen)
    assert s.holds("at", "fridge") and s.holds("open", "fridge")


@pytest.mark.parametrize("appliance, placement", [("burner_left", STOVE), ("faucet", SINK), ("microwave", MICROWAVE)])
def test_toggle_on_and_off(kitchen, ex, appliance, placement):
    start(kitchen, placement)
    ok(ex.execute(f"toggle_on({appliance})"))
    assert read_state(kitchen).holds("is_on", appliance)
    ok(ex.execute(f"toggle_off({appliance})"))
    assert not read_state(kitchen).holds("is_on", appliance)


# -- violations ---------------------------------------------------------------------------


def _unchanged(before, kitchen):
    after = read_state(kitchen)
    assert np.array_equal(before.facts, after.facts)
    # nothing moved: the base and the objects stay where they were
    assert np.allclose(before.features, after.features, atol=1e-6)


def test_pickup_from_another_station_is_a_precondition_violation(kitchen, ex):
    s0 = start(kitchen, FAR)
    o = ex.execute("pickup(apple)")
    assert o.violation is Violation.PRECONDITION and not o.success
    assert "dining_table" in o.detail and o.physics_steps == 0
    _unchanged(s0, kitchen)


def test_holding_something_put_into_closed_microwave_and_open_fail(kitchen, ex):
    start(kitchen, TABLE)
    ok(ex.execute("pickup(apple)"))
    ok(ex.execute("navigate(microwave)"))
    s0 = read_state(kitchen)
    assert s0.holds("at", "microwave") and s0.holds("holding", "apple")
    o = ex.execute("put(microwave)")
    assert o.violation is Violation.PRECONDITION and "closed" in o.detail and o.physics_steps == 0
    o = ex.execute("open(microwave)")
    assert o.violation is Violation.PRECONDITION and o.physics_steps == 0
    assert "hand" in o.detail or "holding" in o.detail
    _unchanged(s0, kitchen)


def test_slice_without_a_knife_is_a_precondition_violation(kitchen, ex):
    s0 = start(kitchen, TABLE)
    o = ex.execute("slice(bread)")
    assert o.violation is Violation.PRECONDITION and "knife" in o.detail
    _unchanged(s0, kitchen)


@pytest.mark.parametrize("index", [-1, NUM_ACTIONS, 10_000])
def test_action_index_out_of_range(ex, index):
    with pytest.raises(ConfigError, match=f"0..{NUM_ACTIONS - 1}"):
        ex.execute(index)
    with pytest.raises(ConfigError, match=f"0..{NUM_ACTIONS - 1}"):
        resolve_action(np.int64(index))


def test_actions_by_index_name_and_object_agree():
    a = resolve_action("open(microwave)")
    assert resolve_action(a.index) is a and resolve_action(a) is a


def test_reset_opens_the_gripper(kitchen, ex):
    """A reset starts the hand open and empty, whatever the episode before it did."""
    start(kitchen, TABLE)
    ok(ex.execute("pickup(apple)"))
    assert kitchen.servo.gripper_closed
    kitchen.reset(TABLE, seed=0)
    s = read_state(kitchen)
    assert held_object(kitchen) is None and s.holds("on", "apple", "dining_table")
    assert not kitchen.data.eq_active[list(kitchen.km.grasp_welds.values())].any()
    assert not kitchen.servo.gripper_closed  # a new episode starts with the hand open


def test_pickup_from_the_counter_beside_the_basin(kitchen, ex):
    # the sink's counter top lies in pieces round the basin: the fingertips reaching down to a
    # knife lying flat on it brush the piece under it, which is the support, not a collision
    start(kitchen, Placement("dining_table", {"knife": "dining_table", "apple": "dining_table"}))
    for action in ("pickup(knife)", "navigate(sink)", "put(counter_sink)", "pickup(knife)"):
        ok(ex.execute(action))
    assert read_state(kitchen).holds("holding", "knife")


def test_navigate_away_with_a_pan_that_rests_on_the_fridge_when_tucked(kitchen, ex):
    # picked up from the counter beside the fridge, the pan tucked at home rests on the
    # fridge's side and holds the arm short of its posture: navigation backs out to the aisle
    # first (before, every navigation from there timed out and the robot was stuck)
    start(kitchen, Placement("fridge", {"pan": "counter_fridge", "apple": "dining_table"}))
    ok(ex.execute("pickup(pan)"))
    assert ex.motion.home().violation is Violation.TIMEOUT
    ok(ex.execute("navigate(sink)"))
    ok(ex.execute("put(sink_basin)"))
    assert read_state(kitchen).holds("in", "pan", "sink_basin")


def test_the_loaf_goes_into_the_cabinet_level(kitchen, ex, monkeypatch):
    """Taken across its middle from the counter in front of the cabinet, the loaf lies along
    the way in; tilted to go under the roof with it, its far end rose into the roof, and the
    cabinet refused it on every layout. The hand turns it a quarter first: it goes in level,
    and comes out again. With only the first way of tilting it is refused, before it moves."""
    from uamcts.skills.primitives import place

    placement = Placement("cabinet", {"bread": "counter_cabinet"}, open=frozenset({"cabinet"}))
    start(kitchen, placement)
    ok(ex.execute("pickup(bread)"))
    ok(ex.execute("put(cabinet)"))
    s = read_state(kitchen)
    assert s.holds("in", "bread", "cabinet") and held_object(kitchen) is None
    loaf = kitchen.km.objects["bread"].geoms[0]
    long_axis = kitchen.data.geom_xmat[loaf].reshape(3, 3)[:, int(np.argmax(kitchen.model.geom_size[loaf]))]
    assert abs(long_axis[2]) < 0.2  # level (under 12 degrees)
    ok(ex.execute("pickup(bread)"))

    start(kitchen, placement)
    ok(ex.execute("pickup(bread)"))
    first_only = place._roofed_holds
    monkeypatch.setattr(place, "_roofed_holds", lambda *a: first_only(*a)[:1])
    o = ex.execute("put(cabinet)")
    assert not o.success and o.violation == Violation.COLLISION and "bread" in o.detail
    assert held_object(kitchen) == "bread"


def test_an_ik_program_without_solution_is_unreachable_and_the_world_is_not_rolled_back(kitchen, ex, monkeypatch):
    """quadprog finding no step within the joint limits is a target out of reach, not a broken
    simulation: the action is an ``unreachable`` violation (the episode goes on), and the world
    is not restored to its snapshot as it is after ``sim_unstable``."""
    from uamcts.domain.vocabulary import Verb
    from uamcts.skills import executor
    from uamcts.skills.ik import IKInfeasible

    restored = []
    real_restore = kitchen.restore
    monkeypatch.setattr(kitchen, "restore", lambda snap: restored.append(1) or real_restore(snap))
    real = executor.PRIMITIVES[Verb.NAVIGATE]

    def drive_then(error):
        def primitive(ctx, target):
            real(ctx, target)  # the base really drives to the stove, then the arm's IK fails
            raise error
        return primitive

    start(kitchen, SINK)
    monkeypatch.setitem(executor.PRIMITIVES, Verb.NAVIGATE,
                        drive_then(IKInfeasible("the IK quadratic program has no solution")))
    out = ex.execute("navigate(stove)")
    assert not out.success and out.violation is Violation.UNREACHABLE
    assert "no IK step within the joint limits" in out.detail and out.physics_steps > 0
    assert restored == []

    start(kitchen, SINK)
    monkeypatch.setitem(executor.PRIMITIVES, Verb.NAVIGATE, drive_then(np.linalg.LinAlgError("singular")))
    out = ex.execute("navigate(stove)")
    assert out.violation is Violation.SIM_UNSTABLE and "numerical failure" in out.detail
    assert restored == [1]
