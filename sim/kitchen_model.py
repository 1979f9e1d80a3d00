"""The kitchen's MuJoCo model, built with robosuite's modelling API and compiled to a plain
mujoco.MjModel, with every index the detectors and skills need (bodies, joints, sites, regions).

Built once per (layout, robot) and cached per process: a cold build takes about 2-3 s, a warm
one is a copy. A live simulation of it is a :class:`uamcts.sim.kitchen.Kitchen`.
"""

from __future__ import annotations

import functools
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import mujoco
import numpy as np

import uamcts.sim._robosuite  # noqa: F401  (quiet import first)
from robosuite.models import MujocoWorldBase
from robosuite.utils.mjcf_utils import new_element, new_geom

from uamcts.errors import SceneError
from uamcts.sim.fixtures import Style
from uamcts.sim.layouts import DEFAULT_LAYOUT, Layout, resolve_layout
from uamcts.sim.objects import ObjectGeometry, build_object_part
from uamcts.sim.parts import PlacedPart
from uamcts.sim.robots import DEFAULT_ROBOT, build_robot_model, robot_spec
from uamcts.domain.vocabulary import APPLIANCES, OBJECTS, OPENABLES, RECEPTACLES, ReceptacleKind

# The physics step, 4 ms: half the steps of a 2 ms step for every motion (the physics is most of
# an evaluation's time), validated over three arms x three layouts x T1-T5 with the expert
# (docs/skills.md, "The physics step"). ``KitchenConfig(timestep=0.002)`` / ``--timestep 0.002``
# give the 2 ms physics the results before commit ee7c9c0 ran at (CHANGELOG.md)
TIMESTEP = 0.004
# Objects that do not exist yet (slices before their loaf is cut) rest on the floor out here,
# far outside every region: they take part in physics but in no fact.
PARKING = np.array([12.0, 12.0, 0.0])
PARK_WELD_PREFIX = "park_"
PARKING_LIFT = 0.03  # m between a parked object and the floor


@dataclass
class ObjectIndex:
    name: str
    body: int
    qpos: int  # address of the free joint's 7 qpos
    qvel: int
    geoms: np.ndarray  # collision geom ids
    grasp_site: int
    geometry: ObjectGeometry


@dataclass
class RegionIndex:
    receptacle: str
    kind: ReceptacleKind
    site: int
    half: np.ndarray


@dataclass
class JointIndex:
    feature: str
    joint: int
    qpos: int
    dof: int
    open_value: float
    handle_site: int
    fixture: str


@dataclass
class RobotIndex:
    arm_joints: np.ndarray  # joint ids
    arm_qpos: np.ndarray
    arm_dof: np.ndarray
    arm_actuators: np.ndarray
    base_qpos: np.ndarray  # x, y, yaw
    base_dof: np.ndarray
    base_actuators: np.ndarray
    torso_qpos: int
    torso_dof: int
    torso_actuator: int
    gripper_actuators: np.ndarray
    gripper_qpos: np.ndarray
    gripper_ctrl_open: np.ndarray
    gripper_ctrl_closed: np.ndarray
    finger_geoms: tuple[np.ndarray, np.ndarray]  # left pad geoms, right pad geoms
    robot_geoms: np.ndarray  # every collision geom of the robot
    grip_site: int
    robot_bodies: np.ndarray


@dataclass
class KitchenModel:
    """The compiled kitchen and its indices. Treat ``model`` as a template: copy before use."""

    layout_name: str
    robot_name: str
    model: mujoco.MjModel
    objects: dict[str, ObjectIndex]
    regions: dict[str, RegionIndex]
    joints: dict[str, JointIndex]  # by State feature name, e.g. "fridge.joint"
    robot: RobotIndex
    fixture_bodies: dict[str, list[tuple[int, np.ndarray, float]]]  # fixture -> (body, local pos, yaw)
    fixture_geoms: np.ndarray
    indicators: dict[str, int]  # appliance / "mug_dirt" / "<obj>_cut" -> geom id
    colour_groups: dict[str, np.ndarray]  # style slot -> geom ids
    grasp_welds: dict[str, int]  # part or object name -> inactive weld equality id
    park_welds: dict[str, int]  # object name -> weld holding it at its parking position
    build_seconds: float = 0.0
    xml: str = field(default="", repr=False)
    # per geom: its loose object's index in ``object_names``, or -1 (readers of the contact list
    # map every contact to its objects with one lookup instead of a Python loop)
    object_names: tuple[str, ...] = field(init=False, repr=False)
    geom_object: np.ndarray = field(init=False, repr=False)
    robot_geom_mask: np.ndarray = field(init=False, repr=False)
    finger_side: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        self.object_names = tuple(self.objects)
        body_object = np.full(self.model.nbody, -1, dtype=int)
        for i, oi in enumerate(self.objects.values()):
            body_object[oi.body] = i
        self.geom_object = body_object[self.model.geom_bodyid]
        # the robot's collision geoms, and the finger pads (1 left, 2 right), as masks per geom
        self.robot_geom_mask = np.zeros(self.model.ngeom, dtype=bool)
        self.robot_geom_mask[self.robot.robot_geoms] = True
        self.finger_side = np.zeros(self.model.ngeom, dtype=np.int8)
        self.finger_side[self.robot.finger_geoms[1]] = 2
        self.finger_side[self.robot.finger_geoms[0]] = 1  # a pad listed on both sides counts as left


def _world_xml(layout: Layout, robot_name: str, rng: np.random.Generator) -> tuple[str, dict]:
    world = MujocoWorldBase()
    option = world.root.find("option")
    option.set("timestep", str(TIMESTEP))
    option.set("integrator", "implicitfast")
    option.set("cone", "elliptic")
    option.set("impratio", "5")
    # no air: robosuite's world sets air's density and viscosity, and MuJoCo's inertia-box fluid
    # model then drags each body as the box of its inertia. robosuite's placeholder inertias make
    # those boxes 0.6-2.5 m wide (a fingertip of 10 g with 0.01 kg m^2), so "air" held the Panda's
    # wrist back with 11 N m at 2 rad/s, nearly all of its 12 N m; the implicit integrator's
    # fluid derivatives were also a third of every step's cost (126 -> 78 us per mj_step)
    option.set("density", "0")
    option.set("viscosity", "0")
    world.root.find("compiler").set("angle", "radian")
    visual = world.root.find("visual") or ET.SubElement(world.root, "visual")
    quality = visual.find("quality") or ET.SubElement(visual, "quality")
    quality.set("shadowsize", "1024")
    wb = world.worldbody
    wb.append(new_geom("floor", "plane", size=(8, 8, 0.1), rgba=(0.62, 0.58, 0.52, 1), group=1,
                       contype=1, conaffinity=1))
    wb.append(new_element("light", "sun", directional="true", pos="0 -1 4", dir="0.2 0.4 -1",
                          diffuse="0.75 0.75 0.72", specular="0.1 0.1 0.1", castshadow="false"))
    wb.append(new_element("light", "fill", directional="true", pos="0 -3 3", dir="0 0.6 -0.6",
                          diffuse="0.35 0.35 0.38", specular="0 0 0", castshadow="false"))
    wb.append(new_element("camera", "overview", pos="0 -3.7 2.5", xyaxes="1 0 0 0 0.436 0.9",
                          fovy="62", mode="fixed"))
    wb.append(new_element("camera", "topdown", pos="0 -1.4 7.0", xyaxes="1 0 0 0 1 0",
                          fovy="60", mode="fixed"))

    parts_meta: dict[str, list] = {}
    contact = world.root.find("contact")
    for fname, placed in layout.fixtures.items():
        parts_meta[fname] = []
        # jointed parts are held in place by their joint limits: skip their contacts with the
        # static parts of their own fixture (a closed door resting on its frame costs contacts
        # every step and adds nothing)
        static = [p.name for p, _, _ in placed.fixture.parts if p.joint is None]
        for p, _, _ in placed.fixture.parts:
            if p.joint is not None:
                for s in static:
                    contact.append(new_element("exclude", None, body1=f"{p.name}_root", body2=f"{s}_root"))
        for part, local, yaw in placed.fixture.parts:
            pp = PlacedPart(part, placed.frame.apply(local), placed.frame.compose_yaw(yaw))
            obj = pp.build()
            world.merge_assets(obj)
            wb.append(obj.get_obj())
            parts_meta[fname].append((part.name, np.array(local), yaw))

    geometries: dict[str, ObjectGeometry] = {}
    for i, spec in enumerate(OBJECTS):
        part, geo = build_object_part(spec.name, rng)
        geometries[spec.name] = geo
        pp = PlacedPart(part, parking_position(i, geo), 0.0)
        obj = pp.build()
        world.merge_assets(obj)
        wb.append(obj.get_obj())

    robot = build_robot_model(robot_name)
    world.merge(robot)
    # "assisted" grasps: one weld per graspable body (objects, handles, knobs, the faucet lever),
    # inactive until a skill verifies a two-pad grasp and switches it on
    hand = _hand_body_name(world)
    equality = world.root.find("equality")
    grasp_bodies = [f"{o.name}_root" for o in OBJECTS] + [
        f"{p.name}_root"
        for placed in layout.fixtures.values()
        for p, _, _ in placed.fixture.parts
        if p.joint is not None
    ]
    for body in grasp_bodies:
        equality.append(new_element("weld", f"grasp_{body[:-5]}", body1=hand, body2=body,
                                    active="false", solref="0.01 1", solimp="0.95 0.99 0.001"))
    # parked objects (a slice before its loaf is cut, whatever a task leaves out) are held where
    # they were compiled, 3 cm clear of the floor: resting there they cost 3-4 floor contacts each in
    # every step (a tenth of a step's time with two slices parked); the weld's relative pose is
    # the compiled one (MuJoCo takes it from qpos0). The object is body2: the weld's anchor is
    # body2's origin, and anchored at the world's origin 17 m away the weld had held nothing (a
    # translation there is met by a tiny turn of a light object)
    for o in OBJECTS:
        equality.append(new_element("weld", f"{PARK_WELD_PREFIX}{o.name}", body1="world",
                                    body2=f"{o.name}_root", active="false", solref="0.004 1",
                                    solimp="0.99 0.999 0.001"))
    return world.get_xml(), {"parts": parts_meta, "geometries": geometries}


def parking_position(index: int, geometry: ObjectGeometry) -> np.ndarray:
    """Where the ``index``-th object waits while it is not in the scene: in a row far from the
    kitchen, 3 cm above the floor (held there by its park weld, which sags a millimetre)."""
    return PARKING + np.array([0.3 * index, 0.0, geometry.bottom_offset + PARKING_LIFT])


def _hand_body_name(world) -> str:
    """The gripper body that carries the grip site (robosuite names differ between grippers)."""
    for body in world.worldbody.iter("body"):
        for site in body.findall("site"):
            name = site.get("name", "")
            if name.startswith("gripper0") and name.endswith("grip_site"):
                return body.get("name")
    raise SceneError("the robot model has no gripper grip site")


def _geoms_of_body_tree(model: mujoco.MjModel, root: int) -> np.ndarray:
    bodies = [b for b in range(model.nbody) if _is_descendant(model, b, root)]
    return np.array([g for g in range(model.ngeom) if model.geom_bodyid[g] in bodies], dtype=int)


def _is_descendant(model, body: int, root: int) -> bool:
    while body != 0:
        if body == root:
            return True
        body = model.body_parentid[body]
    return root == 0


def _collision(model, geoms) -> np.ndarray:
    return np.array([g for g in geoms if model.geom_contype[g] or model.geom_conaffinity[g]], dtype=int)


def _index_robot(model: mujoco.MjModel, robot_name: str) -> RobotIndex:
    spec = robot_spec(robot_name)
    names = [model.joint(j).name for j in range(model.njnt)]
    # every joint of the arm is "robot0_*" (base joints are "mobilebase0_*", fingers "gripper0_*")
    arm = [j for j, n in enumerate(names) if n.startswith("robot0_")]
    if len(arm) != len(spec.home):
        raise SceneError(f"robot {robot_name}: {len(arm)} arm joints, home has {len(spec.home)}")
    act_names = [model.actuator(a).name for a in range(model.nu)]
    arm_act = [a for j in arm for a in range(model.nu)
               if model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT and model.actuator_trnid[a, 0] == j]
    base_j = [names.index(f"mobilebase0_joint_mobile_{k}") for k in ("forward", "side", "yaw")]
    base_a = [act_names.index(f"mobilebase0_actuator_mobile_{k}") for k in ("forward", "side", "yaw")]
    torso_j = names.index("mobilebase0_joint_torso_height")
    grip_a = [a for a, n in enumerate(act_names) if n.startswith("gripper0_")]
    grip_j = [j for j, n in enumerate(names) if n.startswith("gripper0_")]
    lo = np.array([model.actuator_ctrlrange[a][0] for a in grip_a])
    hi = np.array([model.actuator_ctrlrange[a][1] for a in grip_a])
    # For the Panda the finger actuators open towards +/-; read which end is "open" from the
    # gripper's joint ranges: open = far from zero.
    open_ctrl = np.where(np.abs(hi) >= np.abs(lo), hi, lo)
    closed_ctrl = np.where(np.abs(hi) >= np.abs(lo), lo, hi)
    site_names = [model.site(s).name for s in range(model.nsite)]
    grip = [s for s, n in enumerate(site_names) if n.startswith("gripper0") and n.endswith("grip_site")]
    if not grip:
        raise SceneError(f"robot {robot_name}: no grip site")
    root = model.body("robot0_base").id
    robot_geoms = _collision(model, _geoms_of_body_tree(model, root))
    bodies = np.array([b for b in range(model.nbody) if _is_descendant(model, b, root)])
    gnames = {g: model.geom(g).name for g in robot_geoms}
    left = np.array([g for g, n in gnames.items() if "finger" in n and ("left" in n or "finger1" in n)])
    right = np.array([g for g, n in gnames.items() if "finger" in n and ("right" in n or "finger2" in n)])
    if left.size == 0 or right.size == 0:  # generic fallback: split finger geoms by body
        fingers = [g for g in robot_geoms if "finger" in model.body(model.geom_bodyid[g]).name]
        half = len(fingers) // 2
        left, right = np.array(fingers[:half]), np.array(fingers[half:])
    return RobotIndex(
        arm_joints=np.array(arm),
        arm_qpos=np.array([model.jnt_qposadr[j] for j in arm]),
        arm_dof=np.array([model.jnt_dofadr[j] for j in arm]),
        arm_actuators=np.array(arm_act),
        base_qpos=np.array([model.jnt_qposadr[j] for j in base_j]),
        base_dof=np.array([model.jnt_dofadr[j] for j in base_j]),
        base_actuators=np.array(base_a),
        torso_qpos=int(model.jnt_qposadr[torso_j]),
        torso_dof=int(model.jnt_dofadr[torso_j]),
        torso_actuator=act_names.index("mobilebase0_actuator_torso_height"),
        gripper_actuators=np.array(grip_a),
        gripper_qpos=np.array([model.jnt_qposadr[j] for j in grip_j]),
        gripper_ctrl_open=open_ctrl,
        gripper_ctrl_closed=closed_ctrl,
        finger_geoms=(left, right),
        robot_geoms=robot_geoms,
        grip_site=grip[0],
        robot_bodies=bodies,
    )


@functools.lru_cache(maxsize=8)
def _cached_build(layout_name: str, robot_name: str) -> KitchenModel:
    t0 = time.perf_counter()
    layout = resolve_layout(layout_name, Style())
    xml, meta = _world_xml(layout, robot_name, np.random.default_rng(0))
    model = mujoco.MjModel.from_xml_string(xml)

    objects = {}
    for spec in OBJECTS:
        body = model.body(f"{spec.name}_root").id
        jnt = model.joint(f"{spec.name}_free").id
        geoms = _collision(model, _geoms_of_body_tree(model, body))
        objects[spec.name] = ObjectIndex(
            spec.name, body, int(model.jnt_qposadr[jnt]), int(model.jnt_dofadr[jnt]), geoms,
            model.site(f"{spec.name}_grasp").id, meta["geometries"][spec.name],
        )
    regions = {}
    site_names = [model.site(i).name for i in range(model.nsite)]
    for r in RECEPTACLES:
        # region sites are "<part>_region_<receptacle>"
        sid = next(i for i, n in enumerate(site_names) if n.endswith(f"_region_{r.name}"))
        regions[r.name] = RegionIndex(r.name, r.kind, sid, model.site_size[sid].copy())
    joints = {}
    for fname, placed in layout.fixtures.items():
        for art in placed.fixture.articulations:
            jid = model.joint(art.joint_name).id
            joints[art.feature] = JointIndex(
                art.feature, jid, int(model.jnt_qposadr[jid]), int(model.jnt_dofadr[jid]),
                art.joint.open_value, model.site(art.handle_site).id, fname,
            )
    expected = {f"{r.name}.joint" for r in OPENABLES} | {f"{a.name}.control" for a in APPLIANCES}
    if set(joints) != expected:
        raise SceneError(f"fixture joints {sorted(joints)} do not match the vocabulary")

    fixture_bodies = {
        fname: [(model.body(f"{pname}_root").id, local, yaw) for pname, local, yaw in parts]
        for fname, parts in meta["parts"].items()
    }
    fixture_geoms = np.array(
        [g for parts in fixture_bodies.values() for b, _, _ in parts for g in range(model.ngeom)
         if model.geom_bodyid[g] == b and (model.geom_contype[g] or model.geom_conaffinity[g])]
    )
    indicators = {}
    for fname, placed in layout.fixtures.items():
        for appliance, gname in placed.fixture.indicators.items():
            indicators[appliance] = model.geom(gname + "_vis").id
    indicators["mug_dirt"] = model.geom("mug_dirt_vis").id
    for o in ("bread", "tomato"):
        indicators[f"{o}_cut"] = model.geom(f"{o}_cut_vis").id

    grasp_welds = {
        model.eq(e).name[len("grasp_"):]: e for e in range(model.neq) if model.eq(e).name.startswith("grasp_")
    }
    park_welds = {o.name: model.eq(f"{PARK_WELD_PREFIX}{o.name}").id for o in OBJECTS}
    colour_groups = _colour_groups(model)
    robot = _index_robot(model, robot_name)
    km = KitchenModel(
        layout_name, robot_name, model, objects, regions, joints, robot, fixture_bodies,
        fixture_geoms, indicators, colour_groups, grasp_welds, park_welds, time.perf_counter() - t0,
        xml,
    )
    return km


def _colour_groups(model: mujoco.MjModel) -> dict[str, np.ndarray]:
    """Visual geoms by style slot, found by their default colours (set from ``Style()``)."""
    default = Style()
    groups: dict[str, list[int]] = {"carcass": [], "top": [], "wood": []}
    for g in range(model.ngeom):
        if model.geom_contype[g] or model.geom_conaffinity[g]:
            continue
        rgba = model.geom_rgba[g]
        for slot in groups:
            if np.allclose(rgba, getattr(default, slot), atol=1e-4):
                groups[slot].append(g)
    return {k: np.array(v, dtype=int) for k, v in groups.items()}


def build_kitchen_model(layout: str = DEFAULT_LAYOUT, robot: str = DEFAULT_ROBOT) -> KitchenModel:
    """The compiled kitchen for a layout and robot (cached per process; validates the names)."""
    resolve_layout(layout)  # raises UnknownNameError with the valid names
    robot_spec(robot)
    return _cached_build(layout, robot)
