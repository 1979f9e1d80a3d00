"""The robot's joint servo (``sim/servo.py``): the controls ``JointServo.apply`` writes from
its targets (arm PD + gravity compensation, base velocity servo with a wrapped yaw error, torso
PD + bias, gripper positions), and that the physics then reaches the targets within the
tolerances the skills wait for (``Motion.settle``: 0.03 rad a joint; ``move_base``: the
``base_settle_tol``)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from uamcts.sim.kitchen import Kitchen, KitchenConfig, Placement
from uamcts.sim.servo import JointServo
from uamcts.skills.config import SkillConfig

OPEN_FLOOR = Placement("dining_table", {"apple": "counter_sink"})
ARM_SETTLE_TOL = 0.03  # rad: Motion.settle's test on every arm joint


@pytest.fixture(scope="module")
def kitchen_and_start():
    k = Kitchen(KitchenConfig())
    k.reset(OPEN_FLOOR, seed=0)
    return k, k.snapshot()


@pytest.fixture
def k(kitchen_and_start):
    kitchen, snap = kitchen_and_start
    kitchen.restore(snap)
    yield kitchen
    kitchen.restore(snap)


def _still(k):
    """At rest where it stands: velocities zero, forward dynamics (the bias forces) computed."""
    k.data.qvel[:] = 0.0
    mujoco.mj_forward(k.model, k.data)


def _ranges(k, actuators):
    cr = k.model.actuator_ctrlrange[actuators]
    return cr[:, 0], cr[:, 1]


def test_the_kitchen_servo_is_a_joint_servo_sized_for_its_arm(k):
    s = k.servo
    assert isinstance(s, JointServo)
    n = len(k.km.robot.arm_qpos)
    assert s.kp.shape == s.kd.shape == s.arm_target.shape == (n,)
    assert np.all(s.kp > 0) and np.all(s.kd > 0)


def test_hold_current_takes_the_pose_it_is_in(k):
    r, s = k.km.robot, k.servo
    k.data.qpos[r.arm_qpos] += 0.05
    k.data.qpos[r.torso_qpos] += 0.01
    s.arm_velocity[:] = 0.3
    s.hold_current()
    assert np.array_equal(s.arm_target, k.data.qpos[r.arm_qpos])
    assert np.array_equal(s.base_target, k.data.qpos[r.base_qpos])
    assert s.torso_target == float(k.data.qpos[r.torso_qpos])
    assert np.all(s.arm_velocity == 0.0)
    # copies, not views: the targets stay put while the joints move
    k.data.qpos[r.arm_qpos] += 0.1
    assert not np.allclose(s.arm_target, k.data.qpos[r.arm_qpos])


def test_on_target_and_at_rest_the_arm_gets_only_its_gravity_compensation(k):
    r, s = k.km.robot, k.servo
    s.hold_current()
    _still(k)
    s.apply()
    lo, hi = _ranges(k, r.arm_actuators)
    expected = np.clip(k.data.qfrc_bias[r.arm_dof], lo, hi)
    assert np.allclose(k.data.ctrl[r.arm_actuators], expected, rtol=0, atol=1e-9)
    assert np.any(np.abs(expected) > 0.1)  # gravity does act on the arm here


def test_the_arm_torque_is_kp_error_plus_kd_velocity_error_plus_bias_clipped(k):
    r, s = k.km.robot, k.servo
    s.hold_current()
    _still(k)
    err = np.array([0.01, -0.02, 0.015, -0.01, 0.02, -0.01, 0.01])[: len(s.kp)]
    s.arm_target = k.data.qpos[r.arm_qpos] + err
    s.arm_velocity = np.full(len(s.kp), 0.05)
    s.apply()
    lo, hi = _ranges(k, r.arm_actuators)
    expected = np.clip(s.kp * err + s.kd * 0.05 + k.data.qfrc_bias[r.arm_dof], lo, hi)
    assert np.allclose(k.data.ctrl[r.arm_actuators], expected, rtol=0, atol=1e-9)
    # a far target saturates at the actuator limits
    s.arm_target = k.data.qpos[r.arm_qpos] + np.sign(err) * 3.0
    s.apply()
    u = k.data.ctrl[r.arm_actuators]
    assert np.all(u >= lo - 1e-12) and np.all(u <= hi + 1e-12)
    assert np.allclose(np.abs(u), np.where(np.sign(err) > 0, hi, -lo))


def test_the_base_command_is_its_gain_times_the_error_with_yaw_wrapped(k):
    r, s = k.km.robot, k.servo
    s.hold_current()
    _still(k)
    q = k.data.qpos[r.base_qpos].copy()
    # a small error in x and y, and a yaw target a whole turn away less 0.05 rad: the shorter way
    # round is -0.05 rad, not 2 pi - 0.05
    s.base_target = q + np.array([0.05, -0.03, 2 * math.pi - 0.05])
    s.apply()
    u = k.data.ctrl[r.base_actuators]
    assert u == pytest.approx(JointServo.BASE_GAIN * np.array([0.05, -0.03, -0.05]), abs=1e-9)
    # beyond the velocity limits the command saturates
    s.base_target = q + np.array([2.0, -2.0, 1.0])
    s.apply()
    lo, hi = _ranges(k, r.base_actuators)
    assert k.data.ctrl[r.base_actuators] == pytest.approx([hi[0], lo[1], hi[2]])


def test_the_torso_force_is_pd_plus_bias(k):
    r, s = k.km.robot, k.servo
    s.hold_current()
    _still(k)
    s.torso_target = float(k.data.qpos[r.torso_qpos]) + 0.002
    k.data.qvel[r.torso_dof] = 0.01
    s.apply()
    expected = 4000.0 * 0.002 - 200.0 * 0.01 + k.data.qfrc_bias[r.torso_dof]
    assert k.data.ctrl[r.torso_actuator] == pytest.approx(expected, abs=1e-9)


@pytest.mark.parametrize("closed, opening, fraction", [(True, 1.0, 0.0), (True, 0.3, 0.0),
                                                       (False, 1.0, 1.0), (False, 0.5, 0.5),
                                                       (False, 0.0, 0.0)])
def test_gripper_controls_between_closed_and_open(k, closed, opening, fraction):
    r, s = k.km.robot, k.servo
    s.gripper_closed, s.gripper_opening = closed, opening
    s.apply()
    want = r.gripper_ctrl_closed + fraction * (r.gripper_ctrl_open - r.gripper_ctrl_closed)
    assert k.data.ctrl[r.gripper_actuators] == pytest.approx(want)


def test_the_arm_holds_still_on_its_target(k):
    r, s = k.km.robot, k.servo
    s.hold_current()
    q0 = k.data.qpos[r.arm_qpos].copy()
    k.step(int(1.0 / k.model.opt.timestep))
    assert np.max(np.abs(k.data.qpos[r.arm_qpos] - q0)) < 1e-3


def test_the_arm_reaches_a_moved_target_within_the_settle_tolerance(k):
    r, s = k.km.robot, k.servo
    s.hold_current()
    q0 = k.data.qpos[r.arm_qpos].copy()
    step = np.array([0.15, -0.1, 0.1, 0.15, -0.15, 0.1, 0.2])[: len(q0)]
    lo, hi = k.model.jnt_range[[k.model.jnt_qposadr.tolist().index(int(a)) for a in r.arm_qpos]].T
    target = np.clip(q0 + step, lo + 0.05, hi - 0.05)
    s.arm_target = target
    k.step(int(SkillConfig().settle_timeout / k.model.opt.timestep))
    err = np.abs(k.data.qpos[r.arm_qpos] - target)
    assert err.max() < ARM_SETTLE_TOL, err
    assert np.abs(q0 - target).max() > 0.1  # it did have somewhere to go


def test_the_base_drives_to_a_moved_target_within_base_settle_tol(k):
    r, s = k.km.robot, k.servo
    s.hold_current()
    p0 = k.base_pose()
    # back from the table and a little sideways, turning a little
    gx = p0.x - 0.1 * math.cos(p0.yaw) - 0.05 * math.sin(p0.yaw)
    gy = p0.y - 0.1 * math.sin(p0.yaw) + 0.05 * math.cos(p0.yaw)
    gyaw = p0.yaw + 0.2
    s.base_target = k.base_qpos(gx, gy, gyaw)
    k.step(int(2.0 / k.model.opt.timestep))
    p = k.base_pose()
    tol = SkillConfig().base_settle_tol
    assert math.hypot(p.x - gx, p.y - gy) < tol
    assert abs(math.remainder(p.yaw - gyaw, 2 * math.pi)) < 3 * tol
    assert math.hypot(p.x - p0.x, p.y - p0.y) > 0.1  # it did move
