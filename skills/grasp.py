"""Grasps: close, verify contact on both finger pads, and (assisted mode) weld; release.

A grasp is verified physically in both modes: each finger pad must touch the target body. Only
then, in ``assisted`` mode, the weld between hand and target is switched on, at the relative
pose the two have at that moment (nothing jumps).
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


def attach(kitchen, name: str, body: int, mode: GraspMode) -> None:
    """Switch the grasp weld for ``name`` on at the current relative pose (assisted mode)."""
    if mode is not GraspMode.ASSISTED:
        return
    m, d = kitchen.model, kitchen.data
    eq = kitchen.km.grasp_welds[name]
    hand = int(m.eq_obj1id[eq])
    p1, p2 = d.xpos[hand], d.xpos[body]
    q1, q2 = d.xquat[hand], d.xquat[body]
    # weld relpose: pose of body2 in body1's frame
    neg = np.zeros(4)
    mujoco.mju_negQuat(neg, q1)
    rel_pos = np.zeros(3)
    mujoco.mju_rotVecQuat(rel_pos, p2 - p1, neg)
    rel_quat = np.zeros(4)
    mujoco.mju_mulQuat(rel_quat, neg, q2)
    m.eq_data[eq, 0:3] = 0.0
    m.eq_data[eq, 3:6] = rel_pos
    m.eq_data[eq, 6:10] = rel_quat
    m.eq_data[eq, 10] = 1.0
    d.eq_active[eq] = 1


def detach_all(kitchen) -> None:
    d = kitchen.data
    for eq in kitchen.km.grasp_welds.values():
        d.eq_active[eq] = 0
