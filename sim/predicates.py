"""Facts read from physics, and the State the planner sees.

Every threshold that turns a continuous reading into a fact is defined here, next to its meaning:

* at(s): the base within ``AT_POS_TOL`` metres and ``AT_YAW_TOL`` radians of station s's pose.
* holding(o): the grasp is welded (assisted mode), or both finger pads touch o.
* in(o, r): o's body origin lies inside r's region box (a box site that moves with drawers) and
  o is not held.
* on(o, s): o's origin lies inside the box above surface s, o is not held, and o touches
  something that is not the robot (it is supported, not hovering).
* open(r): the door or drawer joint beyond ``OPEN_THRESHOLD`` of its travel.
* is_on(a): the faucet lever / burner knob beyond half its travel; the microwave's latch.
* clean, hot, cold, sliced: the object states (see ``object_states``).

Objects that do not exist yet (a slice before its loaf is cut) have no location facts.
"""

from __future__ import annotations

import numpy as np

from uamcts.sim.geometry import points_in_box, wrap_angle
from uamcts.domain.state import FEATURE_INDEX, NUM_FEATURES, State
from uamcts.domain.vocabulary import (
    APPLIANCES,
    CONTAINERS,
    FACT_INDEX,
    NUM_FACTS,
    OBJECTS,
    OPENABLES,
    RECEPTACLES,
    STATIONS,
    SURFACES,
    Fact,
    ReceptacleKind,
)

AT_POS_TOL = 0.08
AT_YAW_TOL = 0.15
# A door or drawer is open beyond this fraction of its travel (about 45 degrees for the doors).
OPEN_THRESHOLD = 0.3


def _fi(pred: str, *args: str) -> int:
    return FACT_INDEX[Fact(pred, tuple(args)).key]


def current_station(kitchen) -> str | None:
    base = kitchen.base_pose()
    for s in STATIONS:
        p = kitchen.layout.station(s.name)
        if (
            abs(base.x - p.x) < AT_POS_TOL
            and abs(base.y - p.y) < AT_POS_TOL
            and abs(wrap_angle(base.yaw - p.yaw)) < AT_YAW_TOL
        ):
            return s.name
    return None


def exists(kitchen, obj: str) -> bool:
    spec = OBJECTS[[o.name for o in OBJECTS].index(obj)]
    return spec.slice_of is None or kitchen.states.sliced.get(spec.slice_of, False)


# metres between the fingers beyond their closed stop that mean something is between them (the
# thinnest hold, a knife's handle, leaves 2.4 cm)
HELD_APERTURE = 0.005


def finger_aperture(kitchen) -> float:
    """How far the fingers stand from their closed stop, summed (metres): what a real gripper
    reads from its own joints."""
    r = kitchen.km.robot
    return float(np.abs(kitchen.data.qpos[r.gripper_qpos] - r.gripper_ctrl_closed).sum())


def held_object(kitchen) -> str | None:
    """The object in the hand: the welded one (an assisted grasp: the simulator's bookkeeping);
    the one a friction grasp closed on while it still touches a finger with the fingers held
    apart by it (a pad's contact flickers as a box edge rolls on a handle: measured on the
    pan's handle being lowered onto a burner, one pad's contact gone for a step with the pan
    0.9 mm from where it was taken); else the one both finger pads touch."""
    grasp = getattr(kitchen, "grasped", None)
    left = right = None
    if grasp:
        eq = kitchen.km.grasp_welds.get(grasp)
        if eq is None or kitchen.data.eq_active[eq]:
            return grasp
        left, right = _finger_contacts(kitchen)
        if (grasp in left or grasp in right) and finger_aperture(kitchen) > HELD_APERTURE:
            return grasp
    if left is None:
        left, right = _finger_contacts(kitchen)
    both = left & right
    return next(iter(sorted(both))) if both else None


def _contact_geoms(kitchen) -> tuple[np.ndarray, np.ndarray]:
    """The two geoms of every active contact, as arrays."""
    d = kitchen.data
    if not d.ncon:
        empty = np.zeros(0, dtype=int)
        return empty, empty
    contact = d.contact
    return contact.geom1, contact.geom2


def _finger_contacts(kitchen) -> tuple[set[str], set[str]]:
    """The objects each finger pad touches (left, right)."""
    km = kitchen.km
    names, side = km.object_names, km.finger_side
    left, right = set(), set()
    g1, g2 = _contact_geoms(kitchen)
    for a, b in ((g1, g2), (g2, g1)):
        obj = km.geom_object[b]
        touched = obj >= 0
        left.update(names[i] for i in obj[touched & (side[a] == 1)])
        right.update(names[i] for i in obj[touched & (side[a] == 2)])
    return left, right


def _supported(kitchen) -> set[str]:
    """Objects touching something other than the robot."""
    km = kitchen.km
    names, robot = km.object_names, km.robot_geom_mask
    out = set()
    g1, g2 = _contact_geoms(kitchen)
    for a, b in ((g1, g2), (g2, g1)):
        obj = km.geom_object[a]
        out.update(names[i] for i in obj[(obj >= 0) & ~robot[b]])
    return out


_NOT_READ = object()  # object_location's ``held`` when the caller has not read it


def object_location(kitchen, obj: str, supported: set[str] | None = None, held=_NOT_READ) -> str | None:
    """The receptacle whose region holds ``obj`` (containers first), or None. ``supported`` and
    ``held`` (``_supported`` and ``held_object`` of the same state) save reading them again."""
    if held is _NOT_READ:
        held = held_object(kitchen)
    if not exists(kitchen, obj) or held == obj:
        return None
    pos = kitchen.object_position(obj)
    for r in CONTAINERS:
        c, R, half = kitchen.region_frame(r.name)
        if points_in_box(pos, c, R, half)[0]:
            return r.name
    for r in SURFACES:
        c, R, half = kitchen.region_frame(r.name)
        if points_in_box(pos, c, R, half)[0]:
            if supported is None:
                supported = _supported(kitchen)
            return r.name if obj in supported else None
    return None


def read_facts(kitchen) -> np.ndarray:
    facts = np.zeros(NUM_FACTS, dtype=bool)
    st = current_station(kitchen)
    if st is not None:
        facts[_fi("at", st)] = True
    held = held_object(kitchen)
    if held is not None:
        facts[_fi("holding", held)] = True
    supported = _supported(kitchen)
    for o in OBJECTS:
        if o.name == held:
            continue
        where = object_location(kitchen, o.name, supported, held)
        if where is None:
            continue
        kind = next(r.kind for r in RECEPTACLES if r.name == where)
        facts[_fi("in" if kind is ReceptacleKind.CONTAINER else "on", o.name, where)] = True
    for r in OPENABLES:
        if kitchen.joint_normalised(f"{r.name}.joint") > OPEN_THRESHOLD:
            facts[_fi("open", r.name)] = True
    for a in APPLIANCES:
        if kitchen.states.appliance_on(kitchen, a.name):
            facts[_fi("is_on", a.name)] = True
    s = kitchen.states
    for o in OBJECTS:
        if o.cleanable and s.clean.get(o.name, False):
            facts[_fi("clean", o.name)] = True
        if o.sliceable and s.sliced.get(o.name, False):
            facts[_fi("sliced", o.name)] = True
        if o.heatable and s.hot.get(o.name, False):
            facts[_fi("hot", o.name)] = True
        if o.coolable and s.cold.get(o.name, False):
            facts[_fi("cold", o.name)] = True
    return facts


def read_features(kitchen) -> np.ndarray:
    d, km = kitchen.data, kitchen.km
    f = np.zeros(NUM_FEATURES, dtype=np.float32)
    for o in OBJECTS:
        oi = km.objects[o.name]
        i = FEATURE_INDEX[f"{o.name}.x"]
        f[i : i + 3] = d.xpos[oi.body]
        f[i + 3 : i + 7] = d.xquat[oi.body]
    for r in OPENABLES:
        f[FEATURE_INDEX[f"{r.name}.joint"]] = kitchen.joint_normalised(f"{r.name}.joint")
    for a in APPLIANCES:
        if a.name == "microwave":
            value = 1.0 if kitchen.states.microwave_on else 0.0
        else:
            value = kitchen.joint_normalised(f"{a.name}.control")
        f[FEATURE_INDEX[f"{a.name}.control"]] = value
    f[FEATURE_INDEX["gripper.opening"]] = gripper_opening(kitchen)
    base = kitchen.base_pose()
    i = FEATURE_INDEX["base.x"]
    f[i : i + 4] = (base.x, base.y, np.sin(base.yaw), np.cos(base.yaw))
    return f


def gripper_opening(kitchen) -> float:
    """The fingers' opening, 0 closed .. 1 open: proprioception (the finger joints' encoders)."""
    r = kitchen.km.robot
    opening = np.abs(kitchen.data.qpos[r.gripper_qpos]).sum()
    full = np.abs(r.gripper_ctrl_open - r.gripper_ctrl_closed).sum()
    return float(np.clip(opening / max(full, 1e-6), 0, 1))


def read_state(kitchen) -> State:
    """The State of the live kitchen: facts and features, read from physics."""
    return State(read_facts(kitchen), read_features(kitchen))
