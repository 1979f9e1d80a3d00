"""Grasps: close, verify contact on both finger pads, squeeze (physical mode) or weld (assisted
mode); watch the object in the hand; release.

A grasp is verified physically in both modes: each finger pad must touch the target body. Then:

- ``physical``: the fingers press with a force worked out from the object's weight and where the
  hand holds it (:func:`squeeze_for`), and friction alone holds it. The monitor watches the object
  in the hand (:func:`hand_relative`): a creep raises the squeeze (:data:`SQUEEZE_STEPS`), and
  a slip beyond :data:`SLIP_TOLERANCE` ends the primitive as a ``slip``.
- ``assisted``: a weld between hand and target is switched on at the relative pose the two have
  at that moment (nothing jumps): a simulator assist, named so in every result.
"""

from __future__ import annotations

import mujoco
import numpy as np

from uamcts.skills.config import GraspMode


def pad_contacts(kitchen) -> tuple[set[int], set[int]]:
    """Bodies touched by the left and by the right finger pads."""
    d, m = kitchen.data, kitchen.model
    left, right = kitchen.km.robot.finger_geoms
    lset, rset = set(left.tolist()), set(right.tolist())
    lb, rb = set(), set()
    n = d.ncon
    g1, g2 = d.contact.geom1[:n], d.contact.geom2[:n]
    for a, b in zip(g1.tolist(), g2.tolist()):
        for x, y in ((a, b), (b, a)):
            if x in lset:
                lb.add(int(m.geom_bodyid[y]))
            elif x in rset:
                rb.add(int(m.geom_bodyid[y]))
    return lb, rb


def both_pads_touch(kitchen, body: int) -> bool:
    left, right = pad_contacts(kitchen)
    return body in left and body in right


def hand_body(kitchen) -> int:
    """The body every grasp weld holds objects to (the hand)."""
    eq = next(iter(kitchen.km.grasp_welds.values()))
    return int(kitchen.model.eq_obj1id[eq])


def hand_relative(kitchen, body: int) -> tuple[np.ndarray, np.ndarray]:
    """The pose of ``body`` in the hand's frame: (position, quaternion)."""
    d = kitchen.data
    hand = hand_body(kitchen)
    neg = np.zeros(4)
    mujoco.mju_negQuat(neg, d.xquat[hand])
    rel_pos = np.zeros(3)
    mujoco.mju_rotVecQuat(rel_pos, d.xpos[body] - d.xpos[hand], neg)
    rel_quat = np.zeros(4)
    mujoco.mju_mulQuat(rel_quat, neg, d.xquat[body])
    return rel_pos, rel_quat


def weld_active(kitchen, name: str) -> bool:
    eq = kitchen.km.grasp_welds.get(name)
    return eq is not None and bool(kitchen.data.eq_active[eq])


def record_hold(kitchen, name: str, body: int) -> None:
    """Write the hand-to-object pose into the weld's data, switched on or not: the planner's
    collision check carries the held object at that pose (``Motion._scratch_contacts``)."""
    m = kitchen.model
    eq = kitchen.km.grasp_welds[name]
    rel_pos, rel_quat = hand_relative(kitchen, body)
    m.eq_data[eq, 0:3] = 0.0
    m.eq_data[eq, 3:6] = rel_pos
    m.eq_data[eq, 6:10] = rel_quat
    m.eq_data[eq, 10] = 1.0


def attach(kitchen, name: str, body: int, mode: GraspMode) -> None:
    """Hold ``name``: record the hold, then weld it (assisted mode) or squeeze it (physical)."""
    record_hold(kitchen, name, body)
    if mode is GraspMode.ASSISTED:
        kitchen.data.eq_active[kitchen.km.grasp_welds[name]] = 1
    elif name in kitchen.km.objects:
        kitchen.servo.set_squeeze(squeeze_for(kitchen, body))
    else:  # a handle, knob or lever: what resists is the door's or knob's joint, not a weight
        kitchen.servo.set_squeeze(MAX_SQUEEZE)


# -- the squeeze (physical mode) ---------------------------------------------------------------

GRAVITY = 9.81
# the Franka hand's continuous grasping force (its datasheet: 70 N, 140 N peak); every arm here
# carries the Panda's hand
MAX_SQUEEZE = 70.0  # N per finger
# robosuite's finger actuators press a wide object with 20 N: no squeeze is lighter than that
MIN_SQUEEZE = 20.0  # N per finger
# times the force that holds the object still against gravity by friction alone: the carry's
# accelerations, a door arc's jerk and a tilted hold come on top of the static load
SQUEEZE_MARGIN = 3.0
# per slip level reached (metres of creep in the hand within a primitive), the squeeze is raised
# to this fraction of MAX_SQUEEZE: a creep is the slip's warning, as a real hand's reflex feels it
SQUEEZE_STEPS = ((0.003, 0.6), (0.006, 0.8), (0.010, 1.0))
# beyond this creep (or turn) within one primitive the object has slipped: the hold is no longer
# the one the motion was planned for (its collision check carries the object where it was)
SLIP_TOLERANCE = 0.02  # m
SLIP_ANGLE = 0.35  # rad


# MuJoCo's frictional contacts are soft: a contact pressed to hold a load yields a little, as a
# creep whose speed grows with the load. Measured on a 72 g mug held by a hand pitched 80 degrees
# inside the cabinet: it crept 2 cm out of the fingers within 2 s, at 20 N per finger and at the
# hand's full 70 N alike (no other contact). The noslip post-solver removes that creep from the
# frictional forces (MuJoCo's documented remedy); 3 iterations held the mug still, 5 leaves room.
# Only friction grasps need it: a weld is no contact.
NOSLIP_ITERATIONS = 5


def configure(kitchen, mode: GraspMode) -> None:
    """The physics options a grasp mode needs, on this kitchen's model."""
    kitchen.model.opt.noslip_iterations = NOSLIP_ITERATIONS if mode is GraspMode.PHYSICAL else 0


def _object_friction(kitchen, body: int) -> tuple[float, float]:
    """(sliding, torsional) friction of the object's collision geoms, the smallest of them:
    MuJoCo takes the larger of the two geoms' coefficients, so the pads give at least this."""
    m = kitchen.model
    geoms = np.flatnonzero((m.geom_bodyid == body) & ((m.geom_contype != 0) | (m.geom_conaffinity != 0)))
    if not len(geoms):
        return 1.0, 0.01
    fr = m.geom_friction[geoms]
    return float(fr[:, 0].min()), float(max(fr[:, 1].min(), 1e-3))


def squeeze_for(kitchen, body: int) -> float:
    """The force each finger presses ``body`` with, from its weight and the hold.

    Friction must carry the weight W on two pads (W / (2 mu) each) and, where the hand holds the
    object off its centre of mass, the weight's torque about the fingers' axis on the pads'
    torsional friction (W * lever / (2 * torsional) each, the lever being the horizontal distance
    from the pads' midpoint to the centre of mass: a pan held by its handle, a loaf by its end).
    The larger of the two, times SQUEEZE_MARGIN, within [MIN_SQUEEZE, MAX_SQUEEZE]."""
    m, d = kitchen.model, kitchen.data
    weight = float(m.body_subtreemass[body]) * GRAVITY
    mu, torsional = _object_friction(kitchen, body)
    left, right = kitchen.km.robot.finger_geoms
    mid = 0.5 * (d.geom_xpos[np.asarray(left, int)].mean(axis=0) + d.geom_xpos[np.asarray(right, int)].mean(axis=0))
    lever = float(np.linalg.norm((d.xipos[body] - mid)[:2]))
    return squeeze_force(weight, mu, torsional, lever)


def squeeze_force(weight: float, mu: float, torsional: float, lever: float) -> float:
    """Newtons per finger that hold ``weight`` (N) on two pads of sliding friction ``mu`` and
    torsional friction ``torsional`` (m), held ``lever`` metres off its centre of mass."""
    need = max(weight / (2 * mu), weight * lever / (2 * torsional))
    return float(np.clip(SQUEEZE_MARGIN * need, MIN_SQUEEZE, MAX_SQUEEZE))


def _quat_angle(q1: np.ndarray, q2: np.ndarray) -> float:
    return 2.0 * float(np.arccos(min(1.0, abs(float(np.dot(q1, q2))))))


class SlipWatch:
    """The object in the hand, watched against the hold a primitive started with."""

    def __init__(self, kitchen, body: int):
        self.kitchen, self.body = kitchen, body
        self.ref_pos, self.ref_quat = hand_relative(kitchen, body)
        self.level = 0
        self.peak = 0.0

    def check(self) -> tuple[float, float] | None:
        """None while the hold keeps; else (creep in metres, turn in radians) of the slip. A
        creep short of a slip raises the squeeze by a step."""
        pos, quat = hand_relative(self.kitchen, self.body)
        creep = float(np.linalg.norm(pos - self.ref_pos))
        turn = _quat_angle(quat, self.ref_quat)
        self.peak = max(self.peak, creep)
        if creep > SLIP_TOLERANCE or turn > SLIP_ANGLE:
            return creep, turn
        servo = self.kitchen.servo
        while self.level < len(SQUEEZE_STEPS) and creep > SQUEEZE_STEPS[self.level][0]:
            want = SQUEEZE_STEPS[self.level][1] * MAX_SQUEEZE
            if servo.squeeze is not None and want > servo.squeeze:
                servo.set_squeeze(want)
            self.level += 1
        return None


def detach_all(kitchen) -> None:
    """Let go: welds off, the squeeze back to robosuite's actuator."""
    d = kitchen.data
    for eq in kitchen.km.grasp_welds.values():
        d.eq_active[eq] = 0
    if kitchen.servo.squeeze is not None:
        kitchen.servo.set_squeeze(None)


# newtons an object held by friction presses on what it is set down on before the hand stops
# lowering it (a loaf weighs 3.8 N, a knife 0.4)
TOUCHDOWN_FORCE = 1.0


def _pressing(kitchen, body: int, others: np.ndarray):
    """A check: do the contacts of ``body`` with the geoms marked in ``others`` press with more
    than TOUCHDOWN_FORCE in all (a box rests on several contacts: their sum presses)?"""
    m, d = kitchen.model, kitchen.data
    force = np.zeros(6)

    def pressed() -> bool:
        n = d.ncon
        if not n:
            return False
        g1, g2 = d.contact.geom1[:n], d.contact.geom2[:n]
        b1, b2 = m.geom_bodyid[g1], m.geom_bodyid[g2]
        mine = ((b1 == body) & others[g2]) | ((b2 == body) & others[g1])
        total = 0.0
        for i in np.flatnonzero(mine):
            mujoco.mj_contactForce(m, d, int(i), force)
            total += force[0]
        return total > TOUCHDOWN_FORCE

    return pressed


def palm_touch(kitchen, name: str):
    """A check that holds once the object ``name`` presses on the hand anywhere but the finger
    pads (the palm, a finger's back) with more than TOUCHDOWN_FORCE: a friction grasp's approach
    stops there. Closed on an object pressed into the palm (measured: a mug taken from the basin
    at 35 N on the palm, 6.7 mm into it), the palm's contact pushes it along the pads while it
    is carried, and it crept out of the fingers; a weld holds it wherever it is."""
    left, right = kitchen.km.robot.finger_geoms
    hand = kitchen.km.robot_geom_mask.copy()
    hand[np.asarray(left, int)] = False
    hand[np.asarray(right, int)] = False
    return _pressing(kitchen, kitchen.km.objects[name].body, hand)


def touchdown(kitchen, name: str):
    """A check that holds once the object ``name``, held by friction, presses on anything but
    the robot: the put's descent stops there. The plan lowers the object to where it should rest,
    from its hold as taken; a hold a little lower (the loaf carried by the Sawyer's hand: it met
    the counter top 2 cm early) pressed on, and the fingers slid up it until they lost it. A
    weld pushes through (the object sinks into the soft contact); fingers cannot."""
    return _pressing(kitchen, kitchen.km.objects[name].body, ~kitchen.km.robot_geom_mask)
