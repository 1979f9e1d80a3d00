"""The physics kitchen: built with robosuite's modelling API, compiled to a plain mujoco.MjModel.

Two objects with two lifecycles:

* :class:`~uamcts.sim.kitchen_model.KitchenModel` — built once per (layout, robot): the
  compiled MjModel and every index the detectors and skills need (bodies, joints, sites,
  regions); see :mod:`uamcts.sim.kitchen_model`.
* :class:`Kitchen` (here) — one live simulation (its own MjModel copy, MjData and object states). An
  episode starts with :meth:`Kitchen.reset`, which applies the seed's layout jitter and colours,
  places the objects, and lets physics settle. Its robot is driven through a
  :class:`~uamcts.sim.servo.JointServo`.

Fixture jitter and colours are written into the model arrays at reset (body_pos, geom_rgba), so
a new seed never recompiles.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import mujoco
import numpy as np

from uamcts.errors import SceneError
from uamcts.sim.fixtures import (
    PACKED_INTO_CORNERS, PLACEMENT_WALL_MARGIN, placement_depth, sample_style,
)
from uamcts.sim.geometry import Pose2D, yaw_matrix, yaw_quat
from uamcts.sim.kitchen_model import TIMESTEP, build_kitchen_model, parking_position
from uamcts.sim.layouts import DEFAULT_LAYOUT, Layout, resolve_layout
from uamcts.sim.object_states import ObjectStates
from uamcts.sim.objects import footprint_circles
from uamcts.sim.robots import DEFAULT_ROBOT, robot_spec
from uamcts.sim.servo import JointServo
from uamcts.domain.vocabulary import OBJECTS, RECEPTACLES

# draws of a task's initial conditions tried before a reset gives up: T5 puts the pan in the
# cabinet, where a mug and a sponge drawn beside it often leave it no room. Measured over seeds
# 0-299 of every task on the galley: 6 draws left 26 T5 seeds and 11 T1 seeds without a scene (a
# crash of the 1,000-episode sweep at T5 seed 111, which needs 8); none needed more than 23
INITIAL_REDRAWS = 32
SETTLE_SECONDS = 0.4
# the physics steps a kitchen accepts (s): below 0.5 ms nothing here needs it; above 10 ms the
# stiff servo and the contacts go unstable
MIN_TIMESTEP, MAX_TIMESTEP = 0.0005, 0.01


def timestep_problem(dt) -> str | None:
    """What is wrong with ``dt`` as a physics step (None: nothing); the kitchen and the agent's
    configuration both ask here."""
    if isinstance(dt, (int, float)) and MIN_TIMESTEP <= dt <= MAX_TIMESTEP:
        return None
    return f"timestep must be between {MIN_TIMESTEP} and {MAX_TIMESTEP} s, got {dt!r}"


@dataclass(frozen=True)
class KitchenConfig:
    layout: str = DEFAULT_LAYOUT
    robot: str = DEFAULT_ROBOT
    jitter_pos: float = 0.02  # metres: per-module position noise from the seed
    jitter_yaw: float = 0.015  # radians
    randomise_colours: bool = True
    # physics step (s). The skills are validated at the default; a longer step is faster and
    # coarser (the 4 ms probe: docs/skills.md). The motions count steps from it.
    timestep: float = TIMESTEP


@dataclass(frozen=True)
class Placement:
    """A hand-written initial condition for :meth:`Kitchen.reset` (tests, scripts).

    Tasks use ``uamcts.domain.initial.InitialConditions`` instead; both offer the attributes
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
        problem = timestep_problem(self.config.timestep)
        if problem:
            raise SceneError(problem)
        self.km = build_kitchen_model(self.config.layout, self.config.robot)
        self.model = copy.deepcopy(self.km.model)
        self.model.opt.timestep = float(self.config.timestep)
        self.data = mujoco.MjData(self.model)
        self._qpos = self.data.qpos  # MjData's buffer: a view for the per-step readers
        self.robot_spec = robot_spec(self.config.robot)
        self.layout: Layout = self._resolve_layout()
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
        self._yaw_pivot_xy = (float(self._yaw_pivot[0]), float(self._yaw_pivot[1]))
        self.servo = JointServo(self)

    # -- episode lifecycle -----------------------------------------------------------------
    def _resolve_layout(self, jitter=None) -> Layout:
        """The layout with this arm's station offsets (``jitter``: see ``resolve_layout``)."""
        return resolve_layout(self.config.layout, jitter=jitter, station_offset=self.robot_spec.station_offset,
                              station_offsets=self.robot_spec.station_offsets_by_name())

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
        from uamcts.domain.initial import sample_initial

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
            self.layout = self._resolve_layout(jitter)
        except SceneError:  # a jitter that breaks clearance: fall back to the nominal layout
            self.layout = self._resolve_layout()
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
        if self.servo.squeeze is not None:
            self.servo.set_squeeze(None)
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
        self.step(int(SETTLE_SECONDS / self.model.opt.timestep))
        from uamcts.sim.predicates import object_location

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
        return self.base_qpos(pose.x, pose.y, pose.yaw)

    def base_qpos(self, x: float, y: float, yaw: float) -> np.ndarray:
        """The base's joint values for the arm base at planar pose (x, y, yaw); plain floats, since
        a drive sets a new target every physics step."""
        p0, p1 = self._yaw_pivot_xy
        c, s = math.cos(yaw), math.sin(yaw)
        return np.array([x - p0 + (c * p0 - s * p1), y - p1 + (s * p0 + c * p1), yaw])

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
        # plain floats, and a view of qpos taken once: this runs several times every few physics
        # steps (the object-state rules)
        return min(max(float(self._qpos[j.qpos]) / j.open_value, 0.0), 1.0)

    def object_position(self, obj: str) -> np.ndarray:
        return self.data.xpos[self.km.objects[obj].body].copy()

    def slice(self, loaf: str) -> bool:
        """Cut ``loaf``: it becomes sliced and its pre-made slice appears beside it.

        Called by the Slice primitive once the knife has gone through; returns False (and
        changes nothing) if the loaf is not resting in a receptacle or is already sliced.
        """
        from uamcts.sim.predicates import object_location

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
             self.servo.gripper_closed, self.servo.squeeze),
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
        a, b, t, g, squeeze = snap.servo
        self.servo.arm_target, self.servo.base_target = a.copy(), b.copy()
        self.servo.torso_target, self.servo.gripper_closed = t, g
        if squeeze != self.servo.squeeze:
            self.servo.set_squeeze(squeeze)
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
