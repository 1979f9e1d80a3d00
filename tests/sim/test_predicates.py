"""The contact readers behind holding(o) and on(o, s), checked against a plain loop over the
contact list (what they compute, written the obvious way) along a real episode."""

from __future__ import annotations

import pytest

from uamcts.sim import predicates
from uamcts.skills.env import KitchenEnv
from uamcts.domain.astar import search


def _reference_finger_contacts(kitchen):
    km, m, d = kitchen.km, kitchen.model, kitchen.data
    left_pads, right_pads = set(km.robot.finger_geoms[0].tolist()), set(km.robot.finger_geoms[1].tolist())
    body_to_obj = {oi.body: name for name, oi in km.objects.items()}
    left, right = set(), set()
    for i in range(d.ncon):
        c = d.contact[i]
        for a, b in ((int(c.geom1), int(c.geom2)), (int(c.geom2), int(c.geom1))):
            obj = body_to_obj.get(int(m.geom_bodyid[b]))
            if obj is None:
                continue
            if a in left_pads:
                left.add(obj)
            elif a in right_pads:
                right.add(obj)
    return left, right


def _reference_supported(kitchen):
    km, m, d = kitchen.km, kitchen.model, kitchen.data
    robot = set(km.robot.robot_geoms.tolist())
    body_to_obj = {oi.body: name for name, oi in km.objects.items()}
    out = set()
    for i in range(d.ncon):
        c = d.contact[i]
        g1, g2 = int(c.geom1), int(c.geom2)
        o1, o2 = body_to_obj.get(int(m.geom_bodyid[g1])), body_to_obj.get(int(m.geom_bodyid[g2]))
        if o1 and g2 not in robot:
            out.add(o1)
        if o2 and g1 not in robot:
            out.add(o2)
    return out


@pytest.mark.slow
def test_contact_readers_agree_with_a_loop_over_the_contacts_along_an_episode():
    env = KitchenEnv("T1")
    _, info = env.reset(seed=0)
    held_seen = False
    # the expert's first steps: the mug is taken, carried and set down in the basin
    for action in search(info["initial"].facts(), env.task.goal).plan[:6]:
        env.step(action.index)
        k = env.kitchen
        assert predicates._finger_contacts(k) == _reference_finger_contacts(k), action
        assert predicates._supported(k) == _reference_supported(k), action
        held_seen |= bool(_reference_finger_contacts(k)[0])
        # read_facts passes its one reading of the held object to every object_location
        for name in k.km.object_names:
            assert predicates.object_location(k, name) == predicates.object_location(
                k, name, predicates._supported(k), predicates.held_object(k))
    assert held_seen, "the episode never touched an object with a finger pad: the test saw nothing"
    env.close()
