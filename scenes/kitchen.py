"""The physics kitchen: built with robosuite's modelling API, compiled to a plain mujoco.MjModel.

Two objects with two lifecycles:

* :class:`KitchenModel` — built once per (layout, robot): the compiled MjModel and every index
  the detectors and skills need (bodies, joints, sites, regions). Built models are cached per
  process; a cold build takes about 2-3 s, a warm one is a copy.
* :class:`Kitchen` — one live simulation (its own MjModel copy, MjData and object states). An
  episode starts with :meth:`Kitchen.reset`, which applies the seed's layout jitter and colours,
  places the objects, and lets physics settle.

Fixture jitter and colours are written into the model arrays at reset (body_pos, geom_rgba), so
a new seed never recompiles.
"""

from __future__ import annotations

import copy
import functools
import math
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from types import SimpleNamespace

import mujoco
import numpy as np

import uamcts.scenes._robosuite  # noqa: F401  (quiet import first)
from robosuite.models import MujocoWorldBase
from robosuite.utils.mjcf_utils import new_element, new_geom

from uamcts.errors import SceneError
from uamcts.scenes.fixtures import (
    PACKED_INTO_CORNERS,
    PLACEMENT_WALL_MARGIN,
    Style,
    placement_depth,
    sample_style,
)
from uamcts.scenes.geometry import Pose2D, yaw_matrix, yaw_quat
from uamcts.scenes.layouts import DEFAULT_LAYOUT, Layout, resolve_layout
from uamcts.scenes.object_states import ObjectStates
from uamcts.scenes.objects import ObjectGeometry, build_object_part, footprint_circles
from uamcts.scenes.parts import PlacedPart
from uamcts.scenes.robots import DEFAULT_ROBOT, build_robot_model, robot_spec
from uamcts.scenes.vocabulary import (
    APPLIANCES,
    OBJECTS,
    OPENABLES,
    RECEPTACLES,
    STATIONS,
    ReceptacleKind,
)

TIMESTEP = 0.002
# draws of a task's initial conditions tried before a reset gives up: T5 puts the pan in the
# cabinet, where a mug and a sponge drawn beside it often leave it no room. Measured over seeds
# 0-299 of every task on the galley: 6 draws left 26 T5 seeds and 11 T1 seeds without a scene (a
# crash of the 1,000-episode sweep at T5 seed 111, which needs 8); none needed more than 23
INITIAL_REDRAWS = 32
# Objects that do not exist yet (slices before their loaf is cut) rest on the floor out here,
# far outside every region: they take part in physics but in no fact.
PARKING = np.array([12.0, 12.0, 0.0])
PARK_WELD_PREFIX = "park_"
PARKING_LIFT = 0.03  # m between a parked object and the floor
SETTLE_SECONDS = 0.4


@dataclass(frozen=True)
class KitchenConfig:
    layout: str = DEFAULT_LAYOUT
    robot: str = DEFAULT_ROBOT
    jitter_pos: float = 0.02  # metres: per-module position noise from the seed
    jitter_yaw: float = 0.015  # radians
    randomise_colours: bool = True


# --------------------------------------------------------------------------------------------
# Model building
# --------------------------------------------------------------------------------------------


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


# --------------------------------------------------------------------------------------------
# The live simulation
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Placement:
    """A hand-written initial condition for :meth:`Kitchen.reset` (tests, scripts).

    Tasks use ``uamcts.scenes.initial.InitialConditions`` instead; both offer the attributes
    read by the reset: ``robot_station``, ``placement`` (object -> receptacle; objects absent at
    the start are omitted), ``clean``, ``open``, ``on``, ``hot`` and ``cold``.
    """

    robot_station: str
    locations: dict[str, str]
    clean: frozenset[str] = frozenset()
    open: frozenset[str] = frozenset()
    on: frozenset[str] = frozenset()
    hot: frozenset[str] = frozenset()
    cold: frozenset[str] = frozenset()

    @property
    def placement(self) -> dict[str, str]:
        return self.locations


class Kitchen:
    """One live physics kitchen: MjModel copy, MjData, object states, and the robot's servo."""

    def __init__(self, config: KitchenConfig | None = None):
        self.config = config or KitchenConfig()
        self.km = build_kitchen_model(self.config.layout, self.config.robot)
        self.model = copy.deepcopy(self.km.model)
        self.data = mujoco.MjData(self.model)
        self.robot_spec = robot_spec(self.config.robot)
        self.layout: Layout = resolve_layout(self.config.layout, station_offset=self.robot_spec.station_offset)
        self.states = ObjectStates()
        self._base_rgba = self.model.geom_rgba.copy()
        self._base_body_pos = self.model.body_pos.copy()
        self._base_body_quat = self.model.body_quat.copy()
        self.placement: Placement | None = None
        # the object welded to the hand in "assisted" grasp mode (set by the skills), else None
        self.grasped: str | None = None
        # robosuite gives the Omron base joints 250 N of friction, tuned for its own controller;
        # our velocity servo tapers its command near the goal and would stall against it
        self.model.dof_frictionloss[self.km.robot.base_dof] = 0.0
        yaw_joint = self.model.jnt_qposadr.tolist().index(int(self.km.robot.base_qpos[2]))
        self._yaw_pivot = self.model.jnt_pos[yaw_joint][:2].copy()
        self.servo = JointServo(self)

    # -- episode lifecycle -----------------------------------------------------------------
    def reset(self, placement, seed: int, max_attempts: int = 8) -> int:
        """Start an episode: jitter, colours, placement, settle. Returns the attempt used.

        A placement that does not fit or does not stay put is resampled deterministically from
        ``(seed, attempt)``; after ``max_attempts`` a :class:`SceneError` names the culprit.
        """
        last = ""
        for attempt in range(max_attempts):
            rng = np.random.default_rng([seed, attempt])
            self._apply_episode_variation(rng)
            ok, last = self._place(placement, rng)
            if ok:
                self.placement = placement
                return attempt
        raise SceneError(f"no valid placement for seed {seed} after {max_attempts} tries: {last}")

    def reset_task(self, task, seed: int):
        """Start an episode of ``task``: sample its initial conditions from ``seed``, realise
        them in physics, and return the InitialConditions used."""
        from uamcts.scenes.initial import sample_initial

        # A symbolic draw that does not fit geometrically (capacities are counted, sizes are not)
        # is redrawn from (seed, k): deterministic, and never a crash (see INITIAL_REDRAWS).
        err: SceneError | None = None
        for k in range(INITIAL_REDRAWS):
            rng = np.random.default_rng(seed if k == 0 else [seed, 1000 + k])
            initial = sample_initial(task, self.config.layout, rng)
            try:
                self.reset(initial, seed, max_attempts=4)
                return initial
            except SceneError as e:
                err = e
        raise SceneError(f"task {task.id}, seed {seed}: {err}")

    def _apply_episode_variation(self, rng: np.random.Generator) -> None:
        cfg = self.config
        n = len(self.layout.fixtures)
        jitter = np.zeros((n, 3))
        jitter[:, :2] = rng.uniform(-cfg.jitter_pos, cfg.jitter_pos, (n, 2))
        jitter[:, 2] = rng.uniform(-cfg.jitter_yaw, cfg.jitter_yaw, n)
        try:
            self.layout = resolve_layout(cfg.layout, jitter=jitter, station_offset=self.robot_spec.station_offset)
        except SceneError:  # a jitter that breaks clearance: fall back to the nominal layout
            self.layout = resolve_layout(cfg.layout, station_offset=self.robot_spec.station_offset)
        m = self.model
        m.body_pos[:] = self._base_body_pos
        m.body_quat[:] = self._base_body_quat
        for fname, parts in self.km.fixture_bodies.items():
            frame = self.layout.fixtures[fname].frame
            for body, local, yaw in parts:
                m.body_pos[body] = frame.apply(local)
                m.body_quat[body] = yaw_quat(frame.compose_yaw(yaw))
        m.geom_rgba[:] = self._base_rgba
        if cfg.randomise_colours:
            style = sample_style(rng)
            for slot, geoms in self.km.colour_groups.items():
                if geoms.size:
                    m.geom_rgba[geoms] = getattr(style, slot)

    def _place(self, placement, rng: np.random.Generator) -> tuple[bool, str]:
        m, d, km = self.model, self.data, self.km
        mujoco.mj_resetData(m, d)
        self.states = ObjectStates()
        self.grasped = None
        self.servo.gripper_closed = False
        self.servo.gripper_opening = 1.0
        # robot at its start station, arm at home
        st = self.layout.station(placement.robot_station)
        self.set_base_pose(st)
        d.qpos[km.robot.torso_qpos] = self.robot_spec.torso_height
        d.qpos[km.robot.arm_qpos] = self.robot_spec.home
        d.qpos[km.robot.gripper_qpos] = 0.0
        # fixture joints: doors and drawers that start open, controls of appliances that start on
        for feat, j in km.joints.items():
            name, kind = feat.split(".")
            start_on = (kind == "joint" and name in placement.open) or (
                kind == "control" and name in placement.on and name != "microwave"
            )
            d.qpos[j.qpos] = 0.9 * j.open_value if start_on else 0.0
        self.states.microwave_on = "microwave" in placement.on
        for o in OBJECTS:
            if o.cleanable:
                self.states.clean[o.name] = o.name in placement.clean
            if o.heatable:
                self.states.hot[o.name] = o.name in placement.hot
            if o.coolable:
                self.states.cold[o.name] = o.name in placement.cold
        mujoco.mj_forward(m, d)
        # objects: sample in their receptacle regions, non-overlapping
        taken: dict[str, list[tuple[np.ndarray, float]]] = {}
        for i, o in enumerate(OBJECTS):
            oi = km.objects[o.name]
            rec = placement.placement.get(o.name)
            if rec is None:
                self._park(o.name, i)
                continue
            pose = self._sample_pose_in_region(o.name, rec, rng, taken.setdefault(rec, []))
            if pose is None:
                return False, f"{o.name} does not fit in {rec}"
            pos, yaw = pose
            self._set_object_pose(o.name, pos, yaw)
        mujoco.mj_forward(m, d)
        self.servo.hold_current()
        self.step(int(SETTLE_SECONDS / TIMESTEP))
        from uamcts.scenes.predicates import object_location

        for o, rec in placement.placement.items():
            where = object_location(self, o)
            if where != rec:
                return False, f"{o} settled in {where}, not {rec}"
        if not np.all(np.isfinite(d.qpos)):
            return False, "simulation unstable while settling"
        return True, ""

    # -- helpers used by reset, detectors and skills ---------------------------------------
    @staticmethod
    def receptacle_station(receptacle: str) -> str:
        return next(r.station for r in RECEPTACLES if r.name == receptacle)

    def region_frame(self, receptacle: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        reg = self.km.regions[receptacle]
        return self.data.site_xpos[reg.site], self.data.site_xmat[reg.site].reshape(3, 3), reg.half

    def _placement_bounds(self, obj: str, rec: str, by_grasp: bool = False):
        """Where ``obj``'s origin (``by_grasp``: its grasp) may go in region ``rec``: (centre, R,
        hx, hy, y_hi, floor z of the origin), local x in [-hx, hx] and y in [-hy, y_hi] (the
        region's local -y faces the robot: regions live in module frames)."""
        centre, R, half = self.region_frame(rec)
        geo = self.km.objects[obj].geometry
        margin = 0.0 if by_grasp else geo.footprint_radius * (0.6 if obj in ("knife", "pan") else 1.0)
        wall_x, wall_y = PLACEMENT_WALL_MARGIN.get(rec, (0.0, 0.0))
        hx, hy = half[0] - max(margin, wall_x), half[1] - max(margin, wall_y)
        y_hi = min(hy, -hy + placement_depth(rec))
        # container regions start at the interior floor, surface regions at the support
        floor = centre[2] - half[2] + geo.bottom_offset + 0.003
        return centre, R, hx, hy, y_hi, floor

    @staticmethod
    def _clear_of(world: np.ndarray, radius: float, taken) -> bool:
        return all(np.linalg.norm(world[:2] - p[:2]) > radius + r for p, r in taken)

    # Objects set down facing the robot (radians, added to the station's heading): the pan's and
    # knife's handles towards it, the mug's away from it (a hand reaching into a cupboard closes
    # across the mug's body, not on its handle), the loaf pointing at it (fingers closing
    # sideways span its width); within FACING_JITTER either way: a handle turned further sideways
    # puts the hand's span into a cupboard's wall
    FACING = {"pan": math.pi, "knife": 0.0, "mug": 0.0, "bread": 0.0}
    FACING_JITTER = 0.3
    # An object whose grasp is this far from its origin is placed in a walled receptacle by its
    # grasp: the hand point keeps the walls' margins and the reachable depth, and the whole
    # footprint (for every heading within the jitter) stays inside the region. Measured: the
    # pan's centre placed by the cabinet's rules left its handle through the closed door, which
    # dragged it round when it opened (T5 seeds 5, 9, 17, 19 of 0-19: the hand then met the
    # cabinet's side)
    GRASP_PLACED_OFFSET = 0.1  # metres: the pan's grasp is 14.5 cm out, the knife's 4.5 cm
    FOOTPRINT_EDGE = 0.01  # metres the footprint of such an object keeps inside the region
    # ...and the hand's way in to its grasp from the region's front stays free of other objects
    # (circles this far apart, this wide: the hand's half width; measured, a sponge set down in
    # front of the pan's handle)
    WAY_IN_STEP = 0.04
    WAY_IN_RADIUS = 0.04

    def _facing_yaw(self, obj: str, rec: str) -> float | None:
        if obj not in self.FACING:
            return None
        return self.layout.station(self.receptacle_station(rec)).yaw + self.FACING[obj]

    def _grasp_offset(self, obj: str) -> np.ndarray:
        """The grasp site's offset from the object's origin in its own frame."""
        return self.model.site_pos[self.km.objects[obj].grasp_site].copy()

    def _sample_pose_in_region(self, obj: str, rec: str, rng, taken) -> tuple[np.ndarray, float] | None:
        """An origin and a heading for ``obj`` in region ``rec`` clear of ``taken`` (appended
        to), or None. The point is drawn as in :meth:`_sample_in_region`; an object placed by
        its grasp (``GRASP_PLACED_OFFSET``) has that point as its grasp and is turned about it."""
        facing = self._facing_yaw(obj, rec)
        offset = self._grasp_offset(obj)
        by_grasp = (facing is not None and rec in PLACEMENT_WALL_MARGIN
                    and float(np.linalg.norm(offset[:2])) > self.GRASP_PLACED_OFFSET)
        if not by_grasp:
            pos = self._sample_in_region(obj, rec, rng, taken)
            return None if pos is None else (pos, self._draw_yaw(rng, facing))
        oi = self.km.objects[obj]
        centre, R, half = self.region_frame(rec)

        def origin(hand: np.ndarray, yaw: float) -> np.ndarray:
            return hand - yaw_matrix(yaw) @ offset

        def way_in(hand: np.ndarray) -> list[tuple[np.ndarray, float]]:
            # the hand's way in to the grasp from the region's front: kept free of other objects
            front = float((R.T @ (hand - centre))[1] + half[1])
            steps = np.arange(0.0, front + 1e-9, self.WAY_IN_STEP)
            return [(hand - R[:, 1] * d, self.WAY_IN_RADIUS) for d in steps]

        def footprint(hand: np.ndarray, yaw: float) -> list[tuple[np.ndarray, float]]:
            o = origin(hand, yaw)
            return [(o + np.array([off[0], off[1], 0.0]), r)
                    for off, r in footprint_circles(self.model, oi.geoms, yaw_matrix(yaw))]

        def fits(hand: np.ndarray) -> bool:
            for yaw in (facing - self.FACING_JITTER, facing, facing + self.FACING_JITTER):
                for p, r in footprint(hand, yaw):
                    local = R.T @ (p - centre)
                    if (abs(local[0]) > half[0] - r - self.FOOTPRINT_EDGE
                            or abs(local[1]) > half[1] - r - self.FOOTPRINT_EDGE):
                        return False
                    if not self._clear_of(p, r, taken):
                        return False
            return all(self._clear_of(p, r, taken) for p, r in way_in(hand))

        hand = self._sample_in_region(obj, rec, rng, taken, body_of=lambda p: origin(p, facing), accept=fits)
        if hand is None:
            return None
        yaw = self._draw_yaw(rng, facing)
        pos = origin(hand, yaw)
        pos[2] = hand[2]
        taken[-1] = (pos, taken[-1][1])
        # what is placed later keeps clear of the handle and of the hand's way in to it
        taken.extend(footprint(hand, yaw) + way_in(hand))
        return pos, yaw

    def _draw_yaw(self, rng, facing: float | None) -> float:
        # the uniform draw is made for every object, facing or not: one random stream for all
        yaw = float(rng.uniform(-math.pi, math.pi))
        if facing is not None:
            yaw = facing + float(rng.uniform(-self.FACING_JITTER, self.FACING_JITTER))
        return yaw

    def _sample_in_region(self, obj: str, rec: str, rng, taken, body_of=None, accept=None) -> np.ndarray | None:
        """A point of region ``rec`` for ``obj``'s origin, clear of ``taken`` (appended to), or
        None. With ``body_of`` (point -> origin) the point is the object's grasp, kept within
        the walls' margins only; ``accept(point)`` is a further test it must pass."""
        centre, R, hx, hy, y_hi, floor = self._placement_bounds(obj, rec, by_grasp=body_of is not None)
        hx, hy = max(hx, 0.0), max(hy, 0.0)
        y_hi = min(hy, y_hi)
        radius = self.km.objects[obj].geometry.footprint_radius
        wanted = PACKED_INTO_CORNERS.get(rec, 1)
        fits: list[tuple[float, np.ndarray, np.ndarray]] = []
        for _ in range(40):
            local = np.array([rng.uniform(-hx, hx), rng.uniform(-hy, max(-hy, y_hi)), 0.0])
            world = centre + R @ local
            body = world if body_of is None else body_of(world)
            if self._clear_of(body, radius, taken) and (accept is None or accept(world)):
                # into a corner: near a wall along both axes (normalised distances from the middle)
                fits.append((min(abs(local[0]) / max(hx, 1e-6), abs(local[1]) / max(hy, 1e-6)), world, body))
                if len(fits) == wanted:
                    break
        if not fits:
            return None
        _, world, body = max(fits, key=lambda t: t[0])
        world[2] = floor
        taken.append((body, radius))
        return world

    # directions round an object tried for what is put beside it
    BESIDE_DIRECTIONS = 16
    BESIDE_GAP = 0.005  # metres between the footprint circles of an object and what lies beside it

    def _beside(self, obj: str, neighbour: str, rec: str, taken) -> np.ndarray | None:
        """A point of region ``rec`` for ``obj`` touching-close beside ``neighbour`` (footprint
        circles ``BESIDE_GAP`` apart) and clear of ``taken``; of those, the one nearest the
        region's walls, or None. A cut slice lies by its loaf: dropped anywhere on the counter
        (it was, at random) it took the room the knife is put down in next (T2: "no room for
        the knife")."""
        centre, R, hx, hy, y_hi, floor = self._placement_bounds(obj, rec)
        if hx <= 0 or hy <= 0:
            return None
        radius = self.km.objects[obj].geometry.footprint_radius
        at = self.object_position(neighbour)
        reach = self.km.objects[neighbour].geometry.footprint_radius + radius + self.BESIDE_GAP
        best, best_score = None, -np.inf
        for ang in np.linspace(0, 2 * math.pi, self.BESIDE_DIRECTIONS, endpoint=False):
            world = at + reach * np.array([math.cos(ang), math.sin(ang), 0.0])
            local = R.T @ (world - centre)
            if abs(local[0]) > hx or not -hy <= local[1] <= y_hi or not self._clear_of(world, radius, taken):
                continue
            score = max(abs(local[0]) / hx, abs(local[1]) / hy)
            if score > best_score:
                best, best_score = world, score
        if best is None:
            return None
        best[2] = floor
        taken.append((best, radius))
        return best

    def _set_object_pose(self, obj: str, pos, yaw: float) -> None:
        """Put ``obj`` at rest at ``pos`` turned by ``yaw`` (into the scene: no longer parked)."""
        oi = self.km.objects[obj]
        self.data.qpos[oi.qpos : oi.qpos + 3] = pos
        self.data.qpos[oi.qpos + 3 : oi.qpos + 7] = yaw_quat(yaw)
        self.data.qvel[oi.qvel : oi.qvel + 6] = 0.0
        self.data.eq_active[self.km.park_welds[obj]] = 0

    def _park(self, obj: str, index: int) -> None:
        """Take ``obj`` out of the scene: to its parking position, held there by its weld."""
        self._set_object_pose(obj, parking_position(index, self.km.objects[obj].geometry), 0.0)
        self.data.eq_active[self.km.park_welds[obj]] = 1

    # The base pose is the arm base's planar pose in the world. robosuite's Omron base turns
    # about a hinge 0.21 m behind the arm base, so joint values and pose differ by that lever.
    def pose_to_base_qpos(self, pose: Pose2D) -> np.ndarray:
        p = self._yaw_pivot
        c, s = math.cos(pose.yaw), math.sin(pose.yaw)
        rp = np.array([c * p[0] - s * p[1], s * p[0] + c * p[1]])
        return np.array([pose.x - p[0] + rp[0], pose.y - p[1] + rp[1], pose.yaw])

    def base_qpos_to_pose(self, q) -> Pose2D:
        p = self._yaw_pivot
        c, s = math.cos(q[2]), math.sin(q[2])
        rp = np.array([c * p[0] - s * p[1], s * p[0] + c * p[1]])
        return Pose2D(q[0] + p[0] - rp[0], q[1] + p[1] - rp[1], q[2])

    def set_base_pose(self, pose: Pose2D) -> None:
        self.data.qpos[self.km.robot.base_qpos] = self.pose_to_base_qpos(pose)

    def base_pose(self) -> Pose2D:
        return self.base_qpos_to_pose(self.data.qpos[self.km.robot.base_qpos])

    def joint_normalised(self, feature: str) -> float:
        j = self.km.joints[feature]
        # plain floats: this runs several times every tenth physics step (object-state rules)
        return min(max(float(self.data.qpos[j.qpos]) / j.open_value, 0.0), 1.0)

    def object_position(self, obj: str) -> np.ndarray:
        return self.data.xpos[self.km.objects[obj].body].copy()

    def slice(self, loaf: str) -> bool:
        """Cut ``loaf``: it becomes sliced and its pre-made slice appears beside it.

        Called by the Slice primitive once the knife has gone through; returns False (and
        changes nothing) if the loaf is not resting in a receptacle or is already sliced.
        """
        from uamcts.scenes.predicates import object_location

        piece = next((o.name for o in OBJECTS if o.slice_of == loaf), None)
        where = object_location(self, loaf)
        if piece is None or where is None or self.states.sliced.get(loaf, False):
            return False
        taken = [
            (self.object_position(o.name), self.km.objects[o.name].geometry.footprint_radius)
            for o in OBJECTS
            if o.name != piece and object_location(self, o.name) == where
        ]
        rng = np.random.default_rng(int(self.data.time * 1000))
        pos = self._beside(piece, loaf, where, taken)
        if pos is None:
            pos = self._sample_in_region(piece, where, rng, taken)
        if pos is None:  # no room: the slice lies on top of the loaf
            pos = self.object_position(loaf) + np.array([0, 0, 0.08])
        self._set_object_pose(piece, pos, float(rng.uniform(-math.pi, math.pi)))
        self.states.sliced[loaf] = True
        # the slice has the loaf's temperature (a slice of cold bread is cold)
        for temp in (self.states.hot, self.states.cold):
            if piece in temp:
                temp[piece] = temp.get(loaf, False)
        mujoco.mj_forward(self.model, self.data)
        return True

    # -- snapshots: imagined states are rendered and replayed from these -------------------
    def snapshot(self) -> "KitchenSnapshot":
        d = self.data
        welds = np.array(list(self.km.grasp_welds.values()), dtype=int)
        return KitchenSnapshot(
            d.time, d.qpos.copy(), d.qvel.copy(), d.act.copy(), d.ctrl.copy(),
            d.eq_active.copy(), self.model.eq_data[welds].copy(),
            self.states.copy(), getattr(self, "grasped", None),
            (self.servo.arm_target.copy(), self.servo.base_target.copy(), self.servo.torso_target,
             self.servo.gripper_closed),
        )

    def restore(self, snap: "KitchenSnapshot") -> None:
        d = self.data
        d.time = snap.time
        d.qpos[:] = snap.qpos
        d.qvel[:] = snap.qvel
        d.act[:] = snap.act
        d.ctrl[:] = snap.ctrl
        d.eq_active[:] = snap.eq_active
        self.model.eq_data[np.array(list(self.km.grasp_welds.values()), dtype=int)] = snap.weld_data
        self.states = snap.states.copy()
        self.grasped = snap.grasped
        a, b, t, g = snap.servo
        self.servo.arm_target, self.servo.base_target = a.copy(), b.copy()
        self.servo.torso_target, self.servo.gripper_closed = t, g
        self.servo.gripper_opening = 1.0  # every skill ends fully open or closed
        mujoco.mj_forward(self.model, d)
        self.states._show(self, self.states.appliance_on(self, "faucet"),
                          {b: self.states.appliance_on(self, b) for b in ("burner_left", "burner_right")})

    # -- stepping --------------------------------------------------------------------------
    def step(self, n: int = 1) -> None:
        """Advance physics ``n`` steps under the servo; object-state rules run every 10 steps."""
        m, d = self.model, self.data
        for i in range(n):
            self.servo.apply()
            mujoco.mj_step(m, d)
            if (i % 10) == 9:
                self.states.update(self)
        self.states.update(self)

    def sim_time(self) -> float:
        return float(self.data.time)


@dataclass(frozen=True)
class KitchenSnapshot:
    time: float
    qpos: np.ndarray
    qvel: np.ndarray
    act: np.ndarray
    ctrl: np.ndarray
    eq_active: np.ndarray  # grasp welds switched on
    weld_data: np.ndarray  # their relative poses
    states: ObjectStates
    grasped: str | None
    servo: tuple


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
        # apply() runs before every physics step: look the limits up once
        ctrlrange = kitchen.model.actuator_ctrlrange
        self._arm_lo, self._arm_hi = ctrlrange[r.arm_actuators, 0].copy(), ctrlrange[r.arm_actuators, 1].copy()
        self._base_lo, self._base_hi = ctrlrange[r.base_actuators, 0].copy(), ctrlrange[r.base_actuators, 1].copy()
        self._ix = SimpleNamespace(
            arm_q=_view_index(r.arm_qpos), arm_v=_view_index(r.arm_dof), arm_u=_view_index(r.arm_actuators),
            base_q=_view_index(r.base_qpos), base_u=_view_index(r.base_actuators),
            grip_u=_view_index(r.gripper_actuators),
        )
        self._tau, self._vel = np.empty(n), np.empty(n)

    def hold_current(self) -> None:
        d, r = self.k.data, self.k.km.robot
        self.arm_target = d.qpos[r.arm_qpos].copy()
        self.arm_velocity = np.zeros_like(self.arm_target)
        self.base_target = d.qpos[r.base_qpos].copy()
        self.torso_target = float(d.qpos[r.torso_qpos])

    def apply(self) -> None:
        # runs before every physics step (about a tenth of an expert's wall time was spent here):
        # slices instead of index arrays where the indices are consecutive (views, no copies),
        # preallocated buffers, np.minimum/np.maximum for clipping; the arithmetic is unchanged
        d, r = self.k.data, self.k.km.robot
        ix = self._ix
        tau, vel = self._tau, self._vel
        np.subtract(self.arm_target, d.qpos[ix.arm_q], out=tau)
        tau *= self.kp
        np.subtract(self.arm_velocity, d.qvel[ix.arm_v], out=vel)
        vel *= self.kd
        tau += vel
        tau += d.qfrc_bias[ix.arm_v]
        np.maximum(tau, self._arm_lo, out=tau)
        np.minimum(tau, self._arm_hi, out=tau)
        d.ctrl[ix.arm_u] = tau
        err = self.base_target - d.qpos[ix.base_q]
        err[2] = (err[2] + math.pi) % (2 * math.pi) - math.pi
        err *= self.BASE_GAIN
        np.maximum(err, self._base_lo, out=err)
        np.minimum(err, self._base_hi, out=err)
        d.ctrl[ix.base_u] = err
        t_err = self.torso_target - d.qpos[r.torso_qpos]
        d.ctrl[r.torso_actuator] = 4000.0 * t_err - 200.0 * d.qvel[r.torso_dof] + d.qfrc_bias[r.torso_dof]
        if self.gripper_closed:
            d.ctrl[ix.grip_u] = r.gripper_ctrl_closed
        elif self.gripper_opening >= 1.0:
            d.ctrl[ix.grip_u] = r.gripper_ctrl_open
        else:
            d.ctrl[ix.grip_u] = r.gripper_ctrl_closed + self.gripper_opening * (
                r.gripper_ctrl_open - r.gripper_ctrl_closed)
