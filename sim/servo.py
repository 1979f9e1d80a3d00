"""The robot's joint servo: the targets the skills move (arm, torso, base, gripper), turned into
actuator controls before each physics step."""

from __future__ import annotations

import math
from types import SimpleNamespace
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from uamcts.sim.kitchen import Kitchen


def _view_index(indices) -> slice | np.ndarray:
    """A slice where ``indices`` are consecutive (indexing with it gives a view), else them."""
    ix = np.asarray(indices, dtype=int)
    if len(ix) and np.all(np.diff(ix) == 1):
        return slice(int(ix[0]), int(ix[-1]) + 1)
    return ix


class JointServo:
    """Holds the robot at target joint values: arm PD + gravity compensation, base velocity
    servo, torso PD + bias, gripper position actuators. Skills move the targets."""

    # robosuite gives the arm heavy rotor armature (0.7-5 kg m^2): the gains are set for a damping
    # ratio of about 0.6 on each joint; the wrist joints are torque-limited to 12 N m, so their
    # feasible speed is about ctrl_limit / kd
    ARM_KP = np.array([600.0, 600.0, 500.0, 400.0, 200.0, 120.0, 100.0])
    ARM_KD = np.array([70.0, 50.0, 40.0, 30.0, 25.0, 15.0, 14.0])
    BASE_GAIN = 6.0  # commanded base velocity per metre (radian) of error

    def __init__(self, kitchen: Kitchen):
        self.k = kitchen
        r = kitchen.km.robot
        n = len(r.arm_qpos)
        self.kp = np.resize(self.ARM_KP, n)
        self.kd = np.resize(self.ARM_KD, n)
        self.arm_target = np.zeros(n)
        self.arm_velocity = np.zeros(n)  # feed-forward: the target's rate of change
        self.base_target = np.zeros(3)
        self.torso_target = 0.0
        self.gripper_closed = False
        # how far the open gripper opens: 1 fully, less a part of the way (a hand rolled beside a
        # wall comes down half open, or its lower finger scrapes the floor)
        self.gripper_opening = 1.0
        # the squeeze of a closed hand (see set_squeeze): None is robosuite's position target
        self.squeeze: float | None = None
        self._squeeze_ctrl = None
        m = kitchen.model
        self._grip_ctrlrange = m.actuator_ctrlrange[r.gripper_actuators].copy()
        self._grip_forcerange = m.actuator_forcerange[r.gripper_actuators].copy()
        self._grip_forcelimited = m.actuator_forcelimited[r.gripper_actuators].copy()
        # apply() runs before every physics step: look the limits up once
        ctrlrange = kitchen.model.actuator_ctrlrange
        self._arm_lo, self._arm_hi = ctrlrange[r.arm_actuators, 0].copy(), ctrlrange[r.arm_actuators, 1].copy()
        self._base_lo, self._base_hi = ctrlrange[r.base_actuators, 0].copy(), ctrlrange[r.base_actuators, 1].copy()
        self._ix = SimpleNamespace(
            arm_q=_view_index(r.arm_qpos), arm_v=_view_index(r.arm_dof), arm_u=_view_index(r.arm_actuators),
            base_q=_view_index(r.base_qpos), base_u=_view_index(r.base_actuators),
            grip_u=_view_index(r.gripper_actuators),
        )
        self._vel = np.empty(n)
        # apply() runs before every physics step: views of the data it reads and writes, taken
        # once (MjData's buffers live as long as the kitchen; an attribute lookup on MjData
        # builds a fresh array wrapper each time, a few microseconds a step)
        d = kitchen.data
        self._qpos, self._qvel, self._bias, self._ctrl = d.qpos, d.qvel, d.qfrc_bias, d.ctrl
        self._torso = (int(r.torso_qpos), int(r.torso_dof), int(r.torso_actuator))

    def hold_current(self) -> None:
        d, r = self.k.data, self.k.km.robot
        self.arm_target = d.qpos[r.arm_qpos].copy()
        self.arm_velocity = np.zeros_like(self.arm_target)
        self.base_target = d.qpos[r.base_qpos].copy()
        self.torso_target = float(d.qpos[r.torso_qpos])

    def apply(self) -> None:
        # runs before every physics step (about a tenth of an expert's wall time was spent here):
        # cached views of MjData, slices where the indices are consecutive (views, no copies),
        # the arm's torque computed in place in the control vector; the arithmetic, and so the
        # physics, is unchanged to the bit (checked by fingerprinting whole episodes)
        qpos, qvel, ctrl, ix = self._qpos, self._qvel, self._ctrl, self._ix
        if isinstance(ix.arm_u, slice):
            tau = ctrl[ix.arm_u]
        else:
            tau = np.empty(len(self.kp))
        np.subtract(self.arm_target, qpos[ix.arm_q], out=tau)
        tau *= self.kp
        vel = self._vel
        np.subtract(self.arm_velocity, qvel[ix.arm_v], out=vel)
        vel *= self.kd
        tau += vel
        tau += self._bias[ix.arm_v]
        np.maximum(tau, self._arm_lo, out=tau)
        np.minimum(tau, self._arm_hi, out=tau)
        if not isinstance(ix.arm_u, slice):
            ctrl[ix.arm_u] = tau
        err = self.base_target - qpos[ix.base_q]
        err[2] = (err[2] + math.pi) % (2 * math.pi) - math.pi
        err *= self.BASE_GAIN
        np.maximum(err, self._base_lo, out=err)
        np.minimum(err, self._base_hi, out=err)
        ctrl[ix.base_u] = err
        tq, tv, tu = self._torso
        t_err = self.torso_target - qpos[tq]
        ctrl[tu] = 4000.0 * t_err - 200.0 * qvel[tv] + self._bias[tv]
        r = self.k.km.robot
        if self.gripper_closed:
            ctrl[ix.grip_u] = r.gripper_ctrl_closed if self.squeeze is None else self._squeeze_ctrl
        elif self.gripper_opening >= 1.0:
            ctrl[ix.grip_u] = r.gripper_ctrl_open
        else:
            ctrl[ix.grip_u] = r.gripper_ctrl_closed + self.gripper_opening * (
                r.gripper_ctrl_open - r.gripper_ctrl_closed)

    def set_squeeze(self, newtons: float | None) -> None:
        """A closed hand presses each finger with ``newtons``, whatever the object's width.

        robosuite's finger actuators are position servos (1000 N/m) aimed at the closed position,
        so an object's width sets the force: a 2.4 cm knife handle got 12 N, a loaf the 20 N cap.
        A squeeze aims each finger ``newtons / kp`` beyond closed and caps its force at
        ``newtons``: the cap is what presses, on anything at least that far from closing. ``None``
        restores robosuite's actuator (what the assisted grasp was validated with)."""
        m, r = self.k.model, self.k.km.robot
        acts = np.asarray(r.gripper_actuators, dtype=int)
        if newtons is None:
            m.actuator_ctrlrange[acts] = self._grip_ctrlrange
            m.actuator_forcerange[acts] = self._grip_forcerange
            m.actuator_forcelimited[acts] = self._grip_forcelimited
            self.squeeze, self._squeeze_ctrl = None, None
            return
        newtons = float(newtons)
        closed = np.asarray(r.gripper_ctrl_closed, dtype=float)
        opened = np.asarray(r.gripper_ctrl_open, dtype=float)
        towards = -np.sign(opened - closed)  # the closing direction of each finger's control
        kp = m.actuator_gainprm[acts, 0]
        target = closed + towards * 1.5 * newtons / kp  # beyond closed: the force cap presses
        lo = np.minimum(self._grip_ctrlrange[:, 0], target)
        hi = np.maximum(self._grip_ctrlrange[:, 1], target)
        m.actuator_ctrlrange[acts] = np.stack([lo, hi], axis=1)
        m.actuator_forcerange[acts] = np.array([-newtons, newtons])
        m.actuator_forcelimited[acts] = 1
        self.squeeze, self._squeeze_ctrl = newtons, target
