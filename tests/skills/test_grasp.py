"""The friction grasp (skills/grasp.py): the squeeze, the slip watch, the physics options it
needs, and what the hand believes it holds."""

from __future__ import annotations

import numpy as np
import pytest

from uamcts.sim.kitchen import Placement
from uamcts.domain.outcome import Violation
from uamcts.sim.predicates import HELD_APERTURE, finger_aperture, held_object
from uamcts.skills import grasp as g
from uamcts.skills.config import GraspMode, SkillConfig
from uamcts.skills.executor import Executor

TABLE = Placement("dining_table", {"apple": "dining_table", "knife": "dining_table", "bread": "dining_table"})


def _grip(kitchen):
    acts = np.asarray(kitchen.km.robot.gripper_actuators, int)
    return (kitchen.model.actuator_ctrlrange[acts].copy(), kitchen.model.actuator_forcerange[acts].copy())


def test_squeeze_presses_with_its_force_and_none_restores_robosuites_actuator(kitchen):
    kitchen.reset(TABLE, seed=0)
    before = _grip(kitchen)
    kitchen.servo.set_squeeze(45.0)
    ctrl, force = _grip(kitchen)
    assert np.allclose(force, [[-45.0, 45.0]] * 2)
    # each finger is aimed beyond its closed stop, so the force cap is what presses
    target = kitchen.servo._squeeze_ctrl
    closed = np.asarray(kitchen.km.robot.gripper_ctrl_closed, float)
    opened = np.asarray(kitchen.km.robot.gripper_ctrl_open, float)
    assert np.all(np.sign(target - closed) == -np.sign(opened - closed))
    assert np.all((ctrl[:, 0] <= target) & (target <= ctrl[:, 1]))
    kitchen.servo.gripper_closed = True
    kitchen.step(200)  # closing on nothing: each finger pushes on its stop with the squeeze
    acts = np.asarray(kitchen.km.robot.gripper_actuators, int)
    assert np.allclose(np.abs(kitchen.data.actuator_force[acts]), 45.0, atol=0.5)
    kitchen.servo.set_squeeze(None)
    after = _grip(kitchen)
    assert all(np.array_equal(a, b) for a, b in zip(before, after))
    kitchen.servo.gripper_closed = False


def test_squeeze_grows_with_weight_and_lever_within_the_hands_limits(kitchen):
    # a 72 g mug held at its centre: the lightest squeeze; a 0.3 kg pan by its handle 15 cm
    # from its centre of mass: the weight's torque on the pads' torsional friction sets it
    assert g.squeeze_force(0.072 * 9.81, 1.0, 0.02, 0.0) == g.MIN_SQUEEZE
    pan = g.squeeze_force(0.304 * 9.81, 1.0, 0.02, 0.15)
    assert pan == pytest.approx(g.SQUEEZE_MARGIN * 0.304 * 9.81 * 0.15 / 0.04)
    assert g.MIN_SQUEEZE < pan < g.MAX_SQUEEZE
    assert g.squeeze_force(3.0 * 9.81, 1.0, 0.02, 0.2) == g.MAX_SQUEEZE
    kitchen.reset(TABLE, seed=0)
    for name in ("apple", "knife", "bread"):
        f = g.squeeze_for(kitchen, kitchen.km.objects[name].body)
        assert g.MIN_SQUEEZE <= f <= g.MAX_SQUEEZE


def test_the_physical_mode_turns_the_noslip_solver_on_and_assisted_off(kitchen):
    Executor(kitchen, SkillConfig(grasp_mode=GraspMode.PHYSICAL))
    assert kitchen.model.opt.noslip_iterations == g.NOSLIP_ITERATIONS
    Executor(kitchen, SkillConfig(grasp_mode=GraspMode.ASSISTED))
    assert kitchen.model.opt.noslip_iterations == 0


@pytest.fixture
def physical_pick(kitchen):
    kitchen.reset(TABLE, seed=0)
    kitchen.servo.gripper_closed = False
    ex = Executor(kitchen, SkillConfig(grasp_mode="physical"))
    o = ex.execute("pickup(apple)")
    assert o.success, o.detail
    yield kitchen, ex
    Executor(kitchen, SkillConfig(grasp_mode=GraspMode.ASSISTED))  # the module's kitchen back to the weld's options


def test_a_friction_hold_is_watched_and_a_slip_is_its_own_violation(physical_pick):
    kitchen, ex = physical_pick
    motion = ex.motion
    motion.carrying = "apple"  # the watch measures from the hold it has now
    assert motion._slip is not None and motion._slip.check() is None
    # the apple moved 3 cm in the hand (as a knock would move it): the next check is a slip
    oi = kitchen.km.objects["apple"]
    kitchen.data.qpos[oi.qpos + 2] += 0.03
    import mujoco

    mujoco.mj_kinematics(kitchen.model, kitchen.data)
    fail = motion._check()
    assert fail is not None and fail.violation in (Violation.SLIP, Violation.DROP)
    if fail.violation is Violation.SLIP:
        assert "slipped" in fail.detail and "apple" in fail.detail


def test_a_creep_raises_the_squeeze(physical_pick):
    kitchen, ex = physical_pick
    motion = ex.motion
    motion.carrying = "apple"
    start = kitchen.servo.squeeze
    watch = motion._slip
    watch.ref_pos = watch.ref_pos + np.array([0.0, 0.0, 0.007])  # as if it had crept 7 mm
    assert watch.check() is None
    assert kitchen.servo.squeeze == pytest.approx(max(start, 0.8 * g.MAX_SQUEEZE))


def test_the_hand_believes_what_it_squeezes_and_knows_when_it_is_gone(physical_pick):
    kitchen, ex = physical_pick
    assert kitchen.grasped == "apple" and not g.weld_active(kitchen, "apple")
    assert held_object(kitchen) == "apple" and finger_aperture(kitchen) > HELD_APERTURE
    # the planner's collision check carries the apple at its hold, recorded in the weld's data
    eq = kitchen.km.grasp_welds["apple"]
    rel_pos, _ = g.hand_relative(kitchen, kitchen.km.objects["apple"].body)
    assert np.allclose(kitchen.model.eq_data[eq, 3:6], rel_pos, atol=0.01)
    # fingers opened under it: the next action finds an empty hand and the belief follows
    kitchen.servo.gripper_closed = False
    kitchen.step(300)
    assert held_object(kitchen) is None
    o = ex.execute("navigate(sink)")
    assert kitchen.grasped is None and o.violation is not Violation.DROP


def test_touchdown_holds_once_the_object_presses_on_something_but_the_robot(kitchen):
    kitchen.reset(TABLE, seed=0)
    kitchen.step(100)
    # the loaf rests on the table with its 3.8 N; the apple's 0.7 N is under the threshold
    assert g.touchdown(kitchen, "bread")()
    assert not g.touchdown(kitchen, "apple")()


def test_the_held_objects_way_is_checked_against_the_fixtures(physical_pick):
    from uamcts.sim.geometry import Pose2D

    kitchen, ex = physical_pick
    motion = ex.motion
    q = kitchen.data.qpos[kitchen.km.robot.arm_qpos].copy()
    here = kitchen.base_pose()
    assert not motion.held_collides(q, here)
    # the base at the fridge's station and on forward into it: the apple in the hand meets it
    import math

    st = kitchen.layout.station("fridge")
    hits = [motion.held_collides(q, Pose2D(st.x + t * math.cos(st.yaw), st.y + t * math.sin(st.yaw), st.yaw))
            for t in np.linspace(0, 0.8, 17)]
    assert not hits[0] and any(hits) and motion.last_blocker_kind == "a fixture"
    assert "fridge" in motion.last_blocker


def test_the_bases_way_is_cut_every_5_cm_and_a_tenth_of_a_radian():
    from uamcts.sim.geometry import Pose2D
    from uamcts.skills.primitives.stations import _way

    way = _way([Pose2D(0, 0, 0), Pose2D(1.0, 0, 0), Pose2D(1.0, 0, 1.0)])
    assert (way[0].x, way[0].y, way[0].yaw) == (0, 0, 0)
    assert (way[-1].x, way[-1].y, way[-1].yaw) == pytest.approx((1.0, 0.0, 1.0))
    steps = [np.hypot(b.x - a.x, b.y - a.y) for a, b in zip(way, way[1:])]
    turns = [abs(b.yaw - a.yaw) for a, b in zip(way, way[1:])]
    assert max(steps) <= 0.05 + 1e-9 and max(turns) <= 0.1 + 1e-9


@pytest.mark.slow
@pytest.mark.parametrize("task,robot", [("T1", "Panda"), ("T2", "Panda"), ("T4", "Panda"), ("T5", "Panda"),
                                        ("T2", "Sawyer"), ("T2", "UR5e")])
def test_the_expert_succeeds_by_friction(task, robot):
    """Seed 0, galley: the mug taken from the basin where it meets the palm, the loaf from the
    fridge (turned clear on the way back), the drawer pressed shut, the pan set down on the
    burner, the loaf set down slowly on the Sawyer's counter, the knife carried by the UR5e
    into the fridge's station."""
    from uamcts.skills.expert import run_expert

    r = run_expert(task, 0, "galley", robot, skill_config=SkillConfig(grasp_mode="physical"))
    assert r.success, (r.stopped_at, r.trace[-1] if r.trace else None)
    assert r.violations == 0 and r.facts_match_steps == r.steps


def test_the_agents_grasp_names_are_the_skills_modes():
    from uamcts.agent.config import GRASP_MODES

    assert set(GRASP_MODES) == {m.value for m in GraspMode}
