"""The motion loop's inner pieces: the servo's control law, the collision monitor, the time
budget. They were rewritten for speed (cached views, the torque computed in place, the budget as
a step count); these tests pin down what they compute, independently of how."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from uamcts.sim.geometry import Pose2D
from uamcts.domain.outcome import Violation
from uamcts.domain.tasks import get_task


def test_the_servo_applies_pd_with_gravity_compensation_and_the_base_velocity_law(kitchen):
    kitchen.reset_task(get_task("T1"), 0)
    servo, d, r = kitchen.servo, kitchen.data, kitchen.km.robot
    rng = np.random.default_rng(0)
    servo.arm_target = d.qpos[r.arm_qpos] + rng.uniform(-0.05, 0.05, len(r.arm_qpos))
    servo.arm_velocity = rng.uniform(-0.5, 0.5, len(r.arm_qpos))
    # a yaw target a full turn away from the present yaw: the servo takes the short way round
    servo.base_target = d.qpos[r.base_qpos] + np.array([0.02, -0.01, 2 * math.pi + 0.03])
    servo.torso_target = float(d.qpos[r.torso_qpos]) + 0.01
    servo.gripper_closed = True
    servo.apply()

    lo, hi = kitchen.model.actuator_ctrlrange[r.arm_actuators].T
    tau = (servo.kp * (servo.arm_target - d.qpos[r.arm_qpos]) + servo.kd * (servo.arm_velocity - d.qvel[r.arm_dof])
           + d.qfrc_bias[r.arm_dof])
    np.testing.assert_allclose(d.ctrl[r.arm_actuators], np.clip(tau, lo, hi), rtol=1e-12, atol=1e-12)
    blo, bhi = kitchen.model.actuator_ctrlrange[r.base_actuators].T
    expected_base = np.clip(servo.BASE_GAIN * np.array([0.02, -0.01, 0.03]), blo, bhi)
    np.testing.assert_allclose(d.ctrl[r.base_actuators], expected_base, atol=1e-9)
    torso = 4000.0 * 0.01 - 200.0 * d.qvel[r.torso_dof] + d.qfrc_bias[r.torso_dof]
    assert d.ctrl[r.torso_actuator] == pytest.approx(torso, abs=1e-6)
    np.testing.assert_array_equal(d.ctrl[r.gripper_actuators], r.gripper_ctrl_closed)
    servo.gripper_closed = False
    servo.gripper_opening = 0.5
    servo.apply()
    np.testing.assert_allclose(d.ctrl[r.gripper_actuators], (r.gripper_ctrl_open + r.gripper_ctrl_closed) / 2)
    servo.gripper_opening = 1.0
    kitchen.reset_task(get_task("T1"), 0)


@pytest.mark.parametrize("budget", [40.0, 7.3, 1.0, 0.05, 0.004])
def test_the_time_budget_is_the_first_step_past_it(ex, budget):
    motion = ex.motion
    saved = motion.cfg
    motion.cfg = dataclasses.replace(saved, max_primitive_seconds=budget)
    try:
        s = motion._timeout_step()
    finally:
        motion.cfg = saved
    assert s * motion.dt > budget
    assert not (s - 1) * motion.dt > budget


def test_the_monitor_reports_the_base_driven_into_a_fixture(kitchen, ex):
    kitchen.reset_task(get_task("T1"), 0)
    motion = ex.motion
    b = kitchen.base_pose()
    motion.steps = 0
    # 0.8 m straight ahead of a station is inside the counter run
    fail = motion.move_base([Pose2D(b.x + 0.8 * math.cos(b.yaw), b.y + 0.8 * math.sin(b.yaw), b.yaw)])
    assert fail is not None and fail.violation == Violation.COLLISION
    assert "mobilebase0" in fail.detail and " hit " in fail.detail
    # the knock is caught on its way in, not after the base has been pushed through
    assert motion.steps * motion.dt < 1.0
    kitchen.reset_task(get_task("T1"), 0)


def test_every_geom_is_the_robot_s_a_fixture_s_or_neither(ex):
    kinds = ex.motion._geom_kind
    robot, fixture = ex.motion._robot, ex.motion._fixture
    assert np.all(kinds[robot] == 1) and np.all(kinds[fixture] == 2)
    assert np.all(kinds[~(robot | fixture)] == 0)


def test_base_joint_values_and_pose_are_inverse(kitchen):
    for x, y, yaw in ((0.3, -1.2, 0.0), (1.0, 2.0, 3.1), (-0.5, 0.4, -2.0)):
        p = kitchen.base_qpos_to_pose(kitchen.base_qpos(x, y, yaw))
        assert (p.x, p.y, p.yaw) == pytest.approx((x, y, yaw), abs=1e-12)
        np.testing.assert_array_equal(kitchen.pose_to_base_qpos(Pose2D(x, y, yaw)), kitchen.base_qpos(x, y, yaw))
