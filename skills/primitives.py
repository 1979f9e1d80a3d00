"""The discrete primitives as motions in physics.

Each primitive is a function ``(ctx, target) -> MotionFailure | None`` that moves the robot
through the kitchen. Preconditions are checked by the executor before a primitive runs; the
primitives themselves fail only physically (collision, drop, unreachable, timeout, unstable).

Frames used below: at a station the robot faces ``f`` (the base's forward direction) with
``left`` to its left. Grasps are top-down (approach -z) for objects and levers, and frontal
(approach along the fixture's inward normal) for door and drawer handles, knobs and buttons.

Work offsets: some fixtures are too close to the arm at the station for the motion they need (a
door handle swinging towards the robot, a drawer pulled out, a knob on the front panel); there
the base backs off by ``WORK_BACKOFF`` metres for the primitive and returns to the station after.
"""

from __future__ import annotations

import math

import numpy as np

from uamcts.scenes.fixtures import PLACEMENT_WALL_MARGIN, placement_depth
from uamcts.scenes.geometry import Pose2D, rotate_z, wrap_angle
from uamcts.scenes.objects import footprint_circles
from uamcts.scenes.outcome import Violation
from uamcts.scenes.predicates import held_object, object_location
from uamcts.scenes.vocabulary import ReceptacleKind, receptacle_spec
from uamcts.skills import grasp as g
from uamcts.skills.motion import Motion, MotionFailure

# (back, left) metres the base moves away from its station while working at these targets;
# chosen by checking that IK reaches every waypoint of the door arcs and the drawer pull
WORK_BACKOFF: dict[str, tuple[float, float]] = {
    "fridge_door": (0.40, 0.10),
    "microwave_door": (0.20, 0.10),
    "cabinet_door": (0.20, 0.10),
    "drawer_tray": (0.32, -0.10),
    "drawer": (0.16, 0.0),  # reaching into the pulled-out drawer
    # square in front of a cupboard's opening, just clear of its open door (the station itself
    # is off to the right, out of the door's swing)
    "microwave": (0.0, 0.12),
    "cabinet": (0.0, 0.12),
    "fridge": (0.12, 0.10),
    # the fridge's station stands in front of the fridge's right wall: the forearm reaching to
    # the side counter's near half would cross that wall's edge
    "counter_fridge": (0.0, -0.25),
}
NO_BACKOFF = (0.0, 0.0)
# where a door is worked from when its handle cannot be planned for from WORK_BACKOFF, tried in
# this order: a fridge door left wide open (at 90 degrees, as an episode may start; the robot's
# own open leaves it at 63) has its handle 6 cm out of reach from there; from 0.5-0.55 m back
# and 0.2-0.25 m left the close was planned and done on all three layouts
WIDE_DOOR_BACKOFFS: dict[str, tuple[tuple[float, float], ...]] = {
    "fridge_door": ((0.55, 0.25),),
}
# roofed containers: a hand enters them horizontally below the roof
ROOFED = {"fridge", "microwave", "cabinet"}
HAND_HEIGHT = 0.21  # grip site to the top of the wrist (top-down hand), for roof clearance
HAND_HEIGHT_TILTED = 0.30  # the same for a hand pitched 60 degrees down (measured with the planner's check)


def _hand_height(R: np.ndarray) -> float:
    """Grip site to wrist top, by the hand's pitch (measured: 0.21 m top-down, 0.30 m at 60 deg)."""
    return HAND_HEIGHT if R[2, 2] < -0.97 else HAND_HEIGHT_TILTED
# Frontal grasps (handles, the button) come in tilted this far below the horizontal: a Panda
# cannot hold its hand level at counter height within half a metre of its base (the wrist pitch
# joint would pass its limit), a 45-degree approach it reaches everywhere here.
FRONTAL_TILT = math.radians(45)
# Inside roofed containers objects are taken with the hand pitched 60 degrees down: the wrist
# stays under the roof and the arm in a relaxed posture (45 degrees drives it into joint limits).
ROOFED_TILT = math.radians(60)
DRAWER_TILT = math.radians(45)
ROOFED_PITCHES = (80, 70, 60, 50)  # degrees below the horizontal, tried in this order
ROOFED_YAWS = (0.3, 0.6)  # radians towards the object's side, tried after the straight pitches
OPEN_TARGET = {"fridge": 1.1, "microwave": 1.6, "cabinet": 1.6, "drawer": 0.32}  # doors swung flat aside
CLOSED_TARGET = 0.0
KNOB_TURN = 1.35  # radians turned for on / off
LEVER_TURN = 0.75
BUTTON_APPROACH_YAW = 0.4  # radians the hand turns away from the microwave's door to press its button


def _tilted(inward: np.ndarray, tilt: float = FRONTAL_TILT) -> np.ndarray:
    h = np.array([inward[0], inward[1], 0.0])
    h /= np.linalg.norm(h)
    a = h * math.cos(tilt) - np.array([0, 0, 1.0]) * math.sin(tilt)
    return a / np.linalg.norm(a)


def _plan_via(ctx: Motion, waypoints, detour: bool = True):
    """Plan (without moving) a free-space move to the first waypoint and straight segments
    through the rest, every pose checked against the fixtures: (q_first, path) or a failure."""
    start = ctx.k.servo.arm_target.copy()
    candidates = ctx.ik.solve_all(*waypoints[0], ctx.seeds(), max_iters=ctx.cfg.ik_max_iters)
    if not candidates:
        q = ctx.solve_pose(*waypoints[0], check_path=False)
        return q if isinstance(q, MotionFailure) else MotionFailure(Violation.UNREACHABLE, "no IK solution")
    fail: MotionFailure | None = None
    blocked = []

    def first_clear(candidates):
        # each IK branch in turn (nearest first): the branch fixes where the elbow goes
        nonlocal fail
        for cand in candidates:
            q = cand.q
            if ctx.joint_path_collides(start, q):
                fail = MotionFailure(Violation.COLLISION, f"the way to the approach pose meets {ctx.last_blocker_kind} ({ctx.last_blocker})")
                blocked.append(q)
                continue
            qs = ctx.plan_path(waypoints[1:], start_q=q, check=True) if len(waypoints) > 1 else []
            if isinstance(qs, MotionFailure):
                fail = qs
                continue
            return q, qs
        return None

    plan = first_clear(candidates)
    if plan is not None:
        return plan
    if not detour:
        return fail
    # the joint-space way sweeps through a fixture (a faucet behind a basin): come to a pose
    # higher above the first waypoint, in the same branch, and straight down to it
    pos0, R0 = waypoints[0]
    for q in blocked:
        for lift in VIA_LIFTS:
            ctx.ik.sync(q)
            res = ctx.ik.solve(pos0 + np.array([0.0, 0.0, lift]), R0, max_iters=ctx.cfg.ik_max_iters)
            if res.position_error > ctx.cfg.ik_position_tol or res.orientation_error > ctx.cfg.ik_orientation_tol:
                continue
            if ctx.pose_collides(res.q) or ctx.joint_path_collides(start, res.q):
                continue
            qs = ctx.plan_path(list(waypoints), start_q=res.q, check=True)
            if isinstance(qs, MotionFailure):
                fail = qs
                continue
            return res.q, qs
    if blocked:
        # ...or straight from where the hand is (a joint-space way bulges; a line does not)
        qs = ctx.plan_path(list(waypoints), start_q=start, check=True)
        if not isinstance(qs, MotionFailure):
            return start, qs
        # ...or another IK branch, from random restarts: the posture seeds were chosen for the
        # Panda, and another arm's elbow may need a branch none of them lands in. (The Sawyer's
        # elbow met the open fridge door on every branch, seeded or not: what fixed that was its
        # station offset, RobotSpec.station_offset)
        restarts = [c for c in ctx.ik.solve_all(*waypoints[0], [start] + ctx.restart_seeds(),
                                                max_iters=ctx.cfg.ik_max_iters)
                    if all(np.abs(c.q - k.q).max() > 0.05 for k in candidates)]
        plan = first_clear(restarts)
        if plan is not None:
            return plan
    return fail


VIA_LIFTS = (0.12, 0.22)  # metres above an approach pose the arm may come to first

# how far the gripper opens for a hand rolled about a knife's thin handle (2.4 cm wide) beside a
# wall: open fully, the lower finger of a hand rolled 0.6 rad hangs 2.3 cm below the grasp and
# scrapes the floor (measured: it dragged the drawer's tray 5 mm onto the wrist); a bit over half
# open it clears the handle by a centimetre each side and hangs 1 cm higher. Not for the pan: its
# grasp half open in the basin left the heavy dish hanging where the 12 N m wrist sagged 0.5 rad
# (T5 in the agent's table, 7 of 10 against 9)
ROLLED_OPENING = {"knife": 0.55}

# (clear of objects, roomy, detour) passes of a pick's planning over its grasps, in order: the
# direct way clear of the other loose objects too (Motion.clear_of_objects), with
# Motion.ROOMY_CLEARANCE then Motion.PLAN_CLEARANCE; the same minding fixtures only; then detours
PLAN_PASSES = ((True, True, False), (True, False, False), (False, True, False), (False, False, False),
               (False, False, True))
# (clear of objects, detour) passes of a put's planning over its spots; on the direct ways each
# spot is tried with room to spare, then tight
PUT_PASSES = ((True, False), (False, False), (False, True))


def _run_via(ctx: Motion, plan, final_pos, speed: float | None = None) -> MotionFailure | None:
    q, qs = plan
    fail = ctx.move_joints(q, 0.6)
    if fail or not qs:
        return fail
    return ctx.follow(qs, speed) or ctx.settle(final_pos)


def _via(ctx: Motion, waypoints, speed: float | None = None) -> MotionFailure | None:
    """Free-space move to the first waypoint, then straight Cartesian segments through the rest."""
    fail = ctx.move_to_pose(*waypoints[0])
    if fail or len(waypoints) == 1:
        return fail
    return ctx.move_hand(waypoints[1:], speed)


def _f(ctx: Motion) -> tuple[np.ndarray, np.ndarray]:
    yaw = ctx.k.base_pose().yaw
    return np.array([math.cos(yaw), math.sin(yaw), 0.0]), np.array([-math.sin(yaw), math.cos(yaw), 0.0])


def _down_rotation(ctx: Motion, closing) -> np.ndarray:
    return _rotation(ctx, (0, 0, -1), closing)


def _rotation(ctx: Motion, approach, closing) -> np.ndarray:
    """Grasp rotation; of the two finger orders (a parallel gripper is symmetric) the one with
    less wrist roll from the hand's present orientation."""
    closing = np.asarray(closing, float)
    _, now = ctx.hand_pose()
    a = ctx.ik.grasp_rotation(approach, closing)
    b = ctx.ik.grasp_rotation(approach, -closing)
    return a if np.trace(now.T @ a) >= np.trace(now.T @ b) else b


def _offset_pose(b: Pose2D, offset: tuple[float, float]) -> Pose2D:
    """``b`` moved back and left by ``offset`` (metres, in its own frame)."""
    back, left = offset
    c, s = math.cos(b.yaw), math.sin(b.yaw)
    return Pose2D(b.x - back * c - left * s, b.y - back * s + left * c, b.yaw)


def _backoff(ctx: Motion, offset: tuple[float, float]) -> MotionFailure | None:
    if offset[0] == 0 and offset[1] == 0:
        return None
    return ctx.move_base([_offset_pose(ctx.k.base_pose(), offset)])


def _station_offset(ctx: Motion, station: str, offset: tuple[float, float]) -> MotionFailure | None:
    """Drive to ``station``'s pose moved by ``offset`` (as :func:`_backoff` does from wherever
    the base stands)."""
    return ctx.move_base([_offset_pose(ctx.k.layout.station(station), offset)])


def _return_to_station(ctx: Motion, station: str) -> MotionFailure | None:
    return ctx.move_base([ctx.k.layout.station(station)])


def _roof_z(ctx: Motion, receptacle: str) -> float | None:
    if receptacle not in ROOFED:
        return None
    c, R, half = ctx.k.region_frame(receptacle)
    return float(c[2] + half[2])


def _entry_point(ctx: Motion, receptacle: str, point: np.ndarray, height: float, out: float = 0.10) -> np.ndarray:
    """``out`` metres outside the front of a roofed container, in line with ``point``, at ``height``."""
    c, R, half = ctx.k.region_frame(receptacle)
    f, _ = _f(ctx)
    # the region's front face along the robot's forward direction
    depth = abs(R.T @ f) @ half
    front = c - f * (depth + out)
    lateral = point - c
    lateral -= f * (lateral @ f)
    out = front + lateral
    out[2] = height
    return out


def _reach(ctx: Motion, receptacle: str | None, point: np.ndarray, R: np.ndarray, hover: float):
    """Waypoints to ``point`` inside/on ``receptacle``: down from above, or in below a roof."""
    roof = _roof_z(ctx, receptacle) if receptacle else None
    if roof is None:
        above = point + np.array([0, 0, hover])
        return [(above, R), (point, R)]
    h = min(point[2] + hover, roof - _hand_height(R))
    h = max(h, point[2])
    # the free-space move ends well outside, so the arm never swings through the roof's edge
    outside = _entry_point(ctx, receptacle, point, h, out=0.18)
    entry = _entry_point(ctx, receptacle, point, h)
    above = point.copy()
    above[2] = h
    return [(outside, R), (entry, R), (above, R), (point, R)]


def _leave(ctx: Motion, receptacle: str | None, R: np.ndarray, lift: float) -> MotionFailure | None:
    """Lift (or slide out below the roof) and go home."""
    pos, _ = ctx.hand_pose()
    roof = _roof_z(ctx, receptacle) if receptacle else None
    if roof is None:
        up = pos + np.array([0, 0, lift])
        fail = ctx.move_hand([(up, R)])
    else:
        h = min(pos[2] + 0.03, roof - _hand_height(R))
        h = max(h, pos[2])
        up = pos.copy()
        up[2] = h
        out = _entry_point(ctx, receptacle, pos, h)
        outside = _entry_point(ctx, receptacle, pos, h, out=0.18)
        fail = ctx.move_hand([(up, R), (out, R), (outside, R)])
        if not fail:
            # what the hand holds must be clear of the front too before the arm turns home (a
            # pan's dish reaches 22 cm beyond its handle: turning with it still inside sweeps it
            # into a wall); beyond the arm's reach the base backs away, the arm held still
            f, _ = _f(ctx)
            c, Rr, half = ctx.k.region_frame(receptacle)
            front = float((c - ctx.hand_pose()[0]) @ f - abs(Rr.T @ f) @ half)  # hand to front face
            inside = _held_reach(ctx, ctx.hand_pose()[0], f) - front
            if inside > -0.05:
                fail = _backoff(ctx, (inside + 0.08, 0.0))
    if fail:
        return fail
    return ctx.home()


def _at_station_pose(ctx: Motion, station: str | None) -> MotionFailure | None:
    """Back to the station's pose if a primitive moved the base off it."""
    if station is None:
        return None
    b, s = ctx.k.base_pose(), ctx.k.layout.station(station)
    if math.hypot(b.x - s.x, b.y - s.y) < 0.02 and abs(wrap_angle(b.yaw - s.yaw)) < 0.05:
        return None
    return _return_to_station(ctx, station)


def _held_reach(ctx: Motion, pos: np.ndarray, direction: np.ndarray) -> float:
    """How far the held object reaches beyond the hand position ``pos`` along ``direction``
    (bounding spheres of its collision geoms; 0 with nothing in the hand)."""
    k = ctx.k
    held = ctx.carrying
    if held is None:
        return 0.0
    geoms = k.km.objects[held].geoms
    reach = (k.data.geom_xpos[geoms] - pos) @ direction + k.model.geom_rbound[geoms]
    return float(max(0.0, reach.max()))


# objects the fingers may close across in any horizontal direction (round, or square in plan
# and narrower than the open fingers every way)
ROUND_OBJECTS = ("apple", "tomato", "cup", "bowl", "bread_slice", "tomato_slice")
HAND_HALF_SPAN = 0.11  # the open hand's half length along its closing axis
HAND_HALF_WIDTH = 0.035


def _roomiest_closing(ctx: Motion, receptacle: str, point: np.ndarray, avoid=None) -> np.ndarray:
    """In a walled receptacle (basin, drawer, bin), the closing direction whose open-hand
    footprint stays furthest inside the walls (and, given ``avoid``, at least 50 degrees from
    that direction: a mug's handle)."""
    c, R, half = ctx.k.region_frame(receptacle)
    best, best_margin = None, -np.inf
    for ang in np.linspace(0, np.pi, 12, endpoint=False):
        u = np.array([math.cos(ang), math.sin(ang), 0.0])
        if avoid is not None:
            a = np.array([avoid[0], avoid[1], 0.0])
            if abs(u @ a) / (np.linalg.norm(a) + 1e-9) > math.cos(math.radians(50)):
                continue
        w = np.array([-u[1], u[0], 0.0])
        margin = np.inf
        for su in (-1, 1):
            for sw in (-1, 1):
                corner = point + su * HAND_HALF_SPAN * u + sw * HAND_HALF_WIDTH * w
                local = R.T @ (corner - c)
                margin = min(margin, half[0] - abs(local[0]), half[1] - abs(local[1]))
        if margin > best_margin:
            best, best_margin = u, margin
    return best


def _object_closing_axis(ctx: Motion, obj: str) -> np.ndarray:
    """Fingers close across the long axis of elongated objects (and across the mug's handle
    direction, so a finger never lands on the handle), else across the reach."""
    _, left = _f(ctx)
    if obj in ("knife", "pan", "bread", "mug"):  # the mug: fingers either side of its handle
        R = ctx.k.data.xmat[ctx.k.km.objects[obj].body].reshape(3, 3)
        long_axis = R[:, 0].copy()
        long_axis[2] = 0
        across = np.array([-long_axis[1], long_axis[0], 0.0])
        return across / (np.linalg.norm(across) + 1e-9)
    if obj in BOX_OBJECTS:
        return _box_closing_axis(ctx, obj, left)
    return left


# objects that are boxes in plan: the fingers close across two opposite faces (a slice lies at
# any turn; across its diagonal, 8.6 cm, the 8 cm open fingers land on its top)
BOX_OBJECTS = ("bread_slice", "sponge")
SQUARE_TOLERANCE = 0.005  # metres: a box whose sides differ by less is square in plan


def _box_closing_axis(ctx: Motion, obj: str, preferred: np.ndarray) -> np.ndarray:
    """Across the narrower side of a box-shaped object; across a square one, the face normal
    nearer ``preferred``."""
    k = ctx.k
    gid = int(np.asarray(k.km.objects[obj].geoms)[0])
    Rg = k.data.geom_xmat[gid].reshape(3, 3)
    size = k.model.geom_size[gid]
    (a, ua), (b, ub) = ((float(size[i]), Rg[:, i].copy()) for i in (0, 1))
    if abs(a - b) < SQUARE_TOLERANCE:
        axis = ua if abs(ua @ preferred) >= abs(ub @ preferred) else ub
    else:
        axis = ua if a < b else ub
    axis[2] = 0.0
    return axis / (np.linalg.norm(axis) + 1e-9)


# --------------------------------------------------------------------------------------------


def navigate(ctx: Motion, station: str) -> MotionFailure | None:
    from uamcts.scenes.predicates import current_station

    here = current_station(ctx.k)
    if here == station:
        return None
    path = ctx.k.layout.path(here, station, start_pose=None if here else ctx.k.base_pose())
    fail = ctx.home()
    if fail and fail.violation is Violation.TIMEOUT and here and ctx.k.grasped is not None:
        # an object wider than the hand (the pan picked up beside the fridge) can come to rest
        # on the fixture beside the station when tucked, and hold the arm short of home: every
        # navigation then timed out and the robot was stuck there. Backing out to the aisle
        # lifts it off; the arm tucks there
        fail = ctx.move_base(path[:1]) or ctx.home()
        path = path[1:]
    if fail:
        return fail
    return ctx.move_base(path)


def pickup(ctx: Motion, obj: str) -> MotionFailure | None:
    k = ctx.k
    where = object_location(k, obj)
    station = receptacle_spec(where).station if where else None
    oi = k.km.objects[obj]
    fail = _backoff(ctx, WORK_BACKOFF.get(where, NO_BACKOFF))
    if fail:
        return fail
    closing = _object_closing_axis(ctx, obj)
    if where in ("sink_basin", "drawer", "trash_can") and obj not in ("knife", "pan", "bread"):
        avoid = None
        if obj == "mug":  # not along the handle
            avoid = k.data.xmat[oi.body].reshape(3, 3)[:, 0].copy()
        closing = _roomiest_closing(ctx, where, k.data.site_xpos[oi.grasp_site], avoid)
    if where in ROOFED:
        # below a roof the forearm cannot stand above a top-down hand: come in pitched down,
        # with the fingers closing horizontally; several pitches are tried, the first whose whole
        # approach plans clear of the cupboard wins. The fingers close across the object as it
        # lies (a loaf lies turned up to 17 degrees off the reach: fingers closing square to the
        # reach land on its top)
        f, left = _f(ctx)
        rotations = [_rotation(ctx, _tilted(f, math.radians(t)), closing) for t in ROOFED_PITCHES]
        # then the hand turned towards the object's side (the fingers still closing across it):
        # a UR5e's wrist is bulkier than the Panda's, and straight in to an object on the far
        # side of the fridge from its station its wrist met the roof or its forearm its hand
        # (5 of 100 galley expert episodes, every one such a pickup); turned 0.3 rad it reaches
        b = k.base_pose()
        side = 1.0 if (k.data.site_xpos[oi.grasp_site] - np.array([b.x, b.y, 0.0])) @ left > 0 else -1.0
        for yaw in ROOFED_YAWS:
            towards = _axis_rotation((0.0, 0.0, 1.0), side * yaw) @ f
            rotations += [_rotation(ctx, _tilted(towards, math.radians(t)), closing) for t in ROOFED_PITCHES]
        openings = [1.0] * len(rotations)
    else:
        rotations = [_down_rotation(ctx, closing)]
        openings = [1.0]
        if where in ("sink_basin", "drawer") and obj in ("knife", "pan", "bread"):
            # the fingers must close across the long axis: beside a wall the 22 cm open hand is
            # leant away from it instead, rolled about the object's long axis
            long_axis = np.cross(closing, [0.0, 0.0, 1.0])
            for roll in (0.35, -0.35, 0.6, -0.6):
                Rr = _axis_rotation(long_axis, roll)
                rotations.append(_rotation(ctx, Rr @ np.array([0.0, 0.0, -1.0]), Rr @ closing))
                openings.append(ROLLED_OPENING.get(obj, 1.0))
        if obj in ROUND_OBJECTS:
            # as good a grasp turned by a right angle (or half of one): the open hand spans 22 cm
            # along its closing axis, which may not fit beside a wall one way round. A box (the
            # slice) only by the right angle: turned by half of one the fingers close across its
            # diagonal and land on its top (measured, once the square grasp was refused beside
            # the loaf)
            turns = (math.pi / 2,) if obj in BOX_OBJECTS else (math.pi / 2, math.pi / 4, -math.pi / 4)
            for turn in turns:
                rotations.append(_down_rotation(ctx, _axis_rotation((0, 0, 1), turn) @ closing))
                openings.append(1.0)
    grasp_point = k.data.site_xpos[oi.grasp_site].copy()
    if obj == "bread" and where in ROOFED:
        # the loaf points at the robot: a pitched hand takes it near its end, or the palm lands
        # on the loaf's near half; the point is moved along the loaf's own axis (it lies turned
        # up to 17 degrees off the reach: a point off that axis puts a finger on its top)
        f, _ = _f(ctx)
        along = k.data.xmat[oi.body].reshape(3, 3)[:, 0].copy()
        along[2] = 0.0
        along /= np.linalg.norm(along) + 1e-9
        grasp_point -= (along if along @ f > 0 else -along) * 0.055
    support = _support_height(ctx, where)
    if support is not None:  # fingertips stay clear of the support under the object
        grasp_point[2] = max(grasp_point[2], support + 0.018)
    # fingertips may brush the surface the object rests on
    ctx.allowed_geoms = _support_geoms(ctx, where)

    def plan_grasp():
        # every grasp the direct way with room to spare first, then the direct way, then detours
        plan = None
        for objects, roomy, detour in PLAN_PASSES:
            with ctx.clear_of_objects(objects, touchable=(obj,)), ctx.roomy(roomy):
                for R, opening in zip(rotations, openings):
                    plan = _plan_via(ctx, _reach(ctx, where, grasp_point, R, ctx.cfg.approach_height), detour)
                    if not isinstance(plan, MotionFailure):
                        return plan, R, opening
        return plan

    found = plan_grasp()
    if isinstance(found, MotionFailure):
        return found
    plan, R, opening = found
    fail = ctx.gripper(False, 0.15, opening) or _run_via(ctx, plan, grasp_point)
    if fail:
        return fail
    fail = ctx.gripper(True, 0.45)
    if fail:
        return fail
    if not g.both_pads_touch(k, oi.body):
        ctx.gripper(False, 0.2)
        _leave(ctx, where, R, 0.08)
        return MotionFailure(Violation.UNREACHABLE, f"fingers did not close on the {obj}")
    g.attach(k, obj, oi.body, ctx.cfg.grasp_mode)
    k.grasped = obj if ctx.cfg.grasp_mode.value == "assisted" else None
    ctx.carrying = obj
    fail = _leave(ctx, where, R, ctx.cfg.lift_height + 0.06)
    if fail:
        return fail
    return _at_station_pose(ctx, station)


def _support_geoms(ctx: Motion, receptacle: str | None) -> set[int]:
    """Geoms of the part that carries ``receptacle``'s region (its floor or top), except walls
    and roofs: only the support itself may be touched."""
    if receptacle is None:
        return set()
    m = ctx.k.model
    region = ctx.k.km.regions[receptacle]
    body = m.site_bodyid[region.site]
    names = ("floor", "top", "bottom", "block", "basin_floor")
    # a counter beside a basin has its top in pieces round the hole (sink_carcass_top_right):
    # on a surface every piece of the top carries the region; in the basin they are its rim
    split_top = region.kind is ReceptacleKind.SURFACE
    out = set()
    for gid in range(m.ngeom):
        if m.geom_bodyid[gid] == body:
            n = m.geom(gid).name
            if any(n.endswith("_" + x) for x in names) or (split_top and "_top_" in n and not n.endswith("_vis")):
                out.add(gid)
    return out


def _support_height(ctx: Motion, receptacle: str | None) -> float | None:
    if receptacle is None:
        return None
    c, R, half = ctx.k.region_frame(receptacle)
    return float(c[2] - half[2])


def _footprint_circles(ctx: Motion, obj: str, turn: np.ndarray | None = None) -> list[tuple[np.ndarray, float]]:
    """The object's footprint as it is held now, turned by ``turn`` about its origin (see
    :func:`uamcts.scenes.objects.footprint_circles`)."""
    k = ctx.k
    oi = k.km.objects[obj]
    R = k.data.xmat[oi.body].reshape(3, 3)
    return footprint_circles(k.model, oi.geoms, R if turn is None else turn @ R)


LEVEL_TOLERANCE = math.radians(8)  # a held object tilted less than this is set down as it is


def _levelling(ctx: Motion, obj: str) -> np.ndarray:
    """The smallest rotation that stands the held object upright (its z axis up), or the
    identity when it is within ``LEVEL_TOLERANCE`` of upright."""
    z = ctx.k.data.xmat[ctx.k.km.objects[obj].body].reshape(3, 3)[:, 2]
    tilt = math.acos(max(-1.0, min(1.0, float(z[2]))))
    if tilt < LEVEL_TOLERANCE:
        return np.eye(3)
    axis = np.cross(z, np.array([0.0, 0.0, 1.0]))
    return _axis_rotation(axis, tilt)


def _free_spots(ctx: Motion, receptacle: str, obj: str, hand_offset: np.ndarray | None = None,
                turn: np.ndarray | None = None) -> list[np.ndarray]:
    """Points in the region clear of the objects already there, best first (the middle of the
    arm's reach). ``hand_offset``: the hand's position relative to the object's; for an object
    held well off its centre (a pan by its handle's end) in a walled receptacle it is the hand
    that must keep the walls' margin, and the object's own footprint, as held, the region."""
    k = ctx.k
    c, R, half = k.region_frame(receptacle)
    geo = k.km.objects[obj].geometry
    others = [
        (k.object_position(o), k.km.objects[o].geometry.footprint_radius)
        for o in k.km.objects
        if o != obj and object_location(k, o) == receptacle
    ]
    if (hand_offset is not None and np.linalg.norm(hand_offset[:2]) > 0.03
            and receptacle in PLACEMENT_WALL_MARGIN):
        return _free_spots_off_centre(ctx, receptacle, obj, hand_offset, others, turn)
    base = k.base_pose()
    found: list[tuple[float, np.ndarray]] = []
    margin = geo.footprint_radius * (0.6 if obj in ("knife", "pan") else 1.0)
    wall_x, wall_y = PLACEMENT_WALL_MARGIN.get(receptacle, (0.0, 0.0))
    hx, hy = max(half[0] - max(margin, wall_x), 0.0), max(half[1] - max(margin, wall_y), 0.0)
    y_hi = max(-hy, min(hy, -hy + placement_depth(receptacle)))
    for u in np.linspace(-1, 1, 9):
        for v in np.linspace(-hy, y_hi, 7):
            p = c + R @ np.array([u * hx, v, 0.0])
            if all(np.linalg.norm(p[:2] - q[:2]) > r + geo.footprint_radius for q, r in others):
                d = math.hypot(p[0] - base.x, p[1] - base.y)
                # prefer the middle band of reach: 0.55 m ahead
                q = p.copy()
                q[2] = c[2] - half[2] + geo.bottom_offset + 0.012
                found.append((abs(d - 0.55), q))
    found.sort(key=lambda t: t[0])
    if hand_offset is not None and np.linalg.norm(hand_offset[:2]) > 0.03:
        # held off its centre (a knife by its handle), the object may also be set down turned
        # about the hand: the open hand spans 22 cm along its closing axis, too wide to come down
        # beside a fridge's wall one way round and not the other; the turn is the hand's. Its
        # origin is not its middle (a knife's blade reaches 11 cm beyond it), so each turned
        # spot is checked with the real footprint as held: the spots with it inside the region
        # and clear of the objects there come first, then the rest (a pan on a burner always
        # overhangs it; a full counter may have no such spot)
        out = []
        for yaw in SURFACE_YAWS:
            Rz = _axis_rotation((0, 0, 1), yaw)
            circles = (_footprint_circles(ctx, obj, Rz @ (np.eye(3) if turn is None else turn))
                       if obj in FOOTPRINT_CHECKED else None)
            for cost, q in found:
                inside = circles is None or _footprint_fits(q, circles, c, R, half, others)
                out.append((not inside, cost + 0.1 * abs(yaw), q, Rz))
        out.sort(key=lambda t: t[:2])
        return [(q, Rz) for _, _, q, Rz in out]
    return [(q, np.eye(3)) for _, q in found]


# metres a footprint circle of an object set down off its centre keeps inside an open surface's
# region: the region of a counter ends at the next fixture's wall (the fridge beside its counter),
# and a held knife hangs a centimetre or two off its planned pose (measured: a blade planned 1.2 cm
# from the fridge's wall met it, and the arm stalled above the counter)
SURFACE_EDGE = 0.02
# objects whose spots on an open surface are ordered by that check: the knife, whose blade
# reaches well beyond its footprint radius (a loaf does not; checked on the pan, whose handle
# overhangs by design, it lowered T5 in the agent's table)
FOOTPRINT_CHECKED = ("knife",)


def _footprint_fits(p: np.ndarray, circles, c: np.ndarray, R: np.ndarray, half: np.ndarray, others) -> bool:
    """Do the footprint ``circles`` (offsets from the object's origin) with the origin at ``p``
    lie inside the region (centre ``c``, frame ``R``, half sizes ``half``), ``SURFACE_EDGE``
    from its sides, and clear of ``others`` (centre, radius)?"""
    for off, r in circles:
        q = p[:2] + off
        lq = R.T @ np.array([q[0] - c[0], q[1] - c[1], 0.0])
        if abs(lq[0]) > half[0] - r - SURFACE_EDGE or abs(lq[1]) > half[1] - r - SURFACE_EDGE:
            return False
        if any(np.linalg.norm(q - o[:2]) <= r + ro for o, ro in others):
            return False
    return True


SURFACE_YAWS = (0.0, math.pi / 2, -math.pi / 2)


OFF_CENTRE_EDGE = 0.01  # metres an off-centre held object keeps inside a walled region's box
# the hand's width beyond HAND_HALF_WIDTH that a later top-down pick needs from a wall: about
# the planner's clearance (Motion.PLAN_CLEARANCE + its 1 cm geom margin); measured: a hand 5.9 cm
# from the basin's front wall plans into it
OFF_CENTRE_HAND_CLEARANCE = 0.02


def _to_rectangle(p: np.ndarray, u: np.ndarray, w: np.ndarray, hu: float, hw: float) -> float:
    """Distance from ``p`` to the rectangle centred at the origin with half sizes ``hu`` along
    ``u`` and ``hw`` along ``w`` (unit vectors, the plane of the first two coordinates)."""
    a, b = abs(float(p[:2] @ u[:2])) - hu, abs(float(p[:2] @ w[:2])) - hw
    return math.hypot(max(a, 0.0), max(b, 0.0))


# an object held off its centre may be set down turned about the vertical by these angles (the
# hand turning with it) when it does not fit as it is held: a pan beside a cup in the basin. All
# the way round: the pan's handle turned back towards the robot (+-105 to 180 degrees) is the one
# way a pan fits behind a cup at the basin's front wall without the hand under the faucet (T5 seed
# 4 of 0-19); the smaller turns stay first (the cost grows with the angle)
OFF_CENTRE_YAWS = (0.0,) + tuple(math.radians(s * a) for a in range(15, 181, 15) for s in (1, -1))[:-1]


def _free_spots_off_centre(ctx: Motion, receptacle: str, obj: str, hand_offset, others, turn=None) -> list:
    turn = np.eye(3) if turn is None else turn
    found = []
    for yaw in OFF_CENTRE_YAWS:
        Rz = _axis_rotation((0, 0, 1), yaw)
        for cost, q in _off_centre_spots(ctx, receptacle, obj, Rz @ hand_offset, others, Rz @ turn):
            found.append((cost + 0.1 * abs(yaw), q, Rz))
    found.sort(key=lambda t: t[0])
    return [(q, Rz) for _, q, Rz in found]


def _off_centre_spots(ctx: Motion, receptacle: str, obj: str, hand_offset, others, turn) -> list:
    k = ctx.k
    c, R, half = k.region_frame(receptacle)
    geo = k.km.objects[obj].geometry
    circles = _footprint_circles(ctx, obj, turn)
    wall_x, wall_y = PLACEMENT_WALL_MARGIN[receptacle]
    depth = placement_depth(receptacle)
    base = k.base_pose()
    # the open hand seen from above, which must later come straight down on the object again
    # with its fingers across the handle (no choice of direction, unlike a centred object): its
    # span along the closing axis (the wall margin, measured for hands between these walls), its
    # width across with the planner's clearance
    hand_R = turn @ ctx.hand_pose()[1]
    span = hand_R @ ctx.ik.closing_axis_site
    span = R.T @ np.array([span[0], span[1], 0.0])
    span /= np.linalg.norm(span) + 1e-9
    across = np.array([-span[1], span[0], 0.0])
    half_span = max(wall_x, wall_y)
    width = HAND_HALF_WIDTH + OFF_CENTRE_HAND_CLEARANCE
    need = [half_span * abs(span[i]) + width * abs(across[i]) for i in (0, 1)]
    found: list[tuple[float, np.ndarray]] = []
    for u in np.linspace(-1, 1, 25):
        for v in np.linspace(-1, 1, 21):
            p = c + R @ np.array([u * half[0], v * half[1], 0.0])
            hand = p + hand_offset
            lh = R.T @ (hand - c)
            # the open hand between the walls, no deeper than the arm reaches
            if abs(lh[0]) > half[0] - need[0] or abs(lh[1]) > half[1] - need[1] or lh[1] > -half[1] + depth:
                continue
            inside = True
            for off, r in circles:
                q = p[:2] + off
                lq = R.T @ np.array([q[0] - c[0], q[1] - c[1], 0.0])
                if abs(lq[0]) > half[0] - r - OFF_CENTRE_EDGE or abs(lq[1]) > half[1] - r - OFF_CENTRE_EDGE:
                    inside = False
                    break
                if any(np.linalg.norm(q - o[:2]) <= r + ro for o, ro in others):
                    inside = False
                    break
            if not inside:
                continue
            if any(_to_rectangle(R.T @ np.array([o[0] - hand[0], o[1] - hand[1], 0.0]), span, across,
                                 HAND_HALF_SPAN, width) <= ro for o, ro in others):
                continue
            d = math.hypot(hand[0] - base.x, hand[1] - base.y)
            q = p.copy()
            q[2] = c[2] - half[2] + geo.bottom_offset + 0.012
            found.append((abs(d - 0.55), q))
    return found


def put(ctx: Motion, receptacle: str) -> MotionFailure | None:
    k = ctx.k
    obj = held_object(k)
    spec = receptacle_spec(receptacle)
    fail = _backoff(ctx, WORK_BACKOFF.get(receptacle, NO_BACKOFF))
    if fail:
        return fail
    hand, R = ctx.hand_pose()
    offset = hand - k.object_position(obj)
    # an object taken with a pitched hand (from under a cupboard's roof) hangs tilted in the
    # home posture's top-down hand: it is set down upright, the hand turning with it
    turn = _levelling(ctx, obj)
    R, offset = turn @ R, turn @ offset
    holds = [(R, offset, turn)]
    if receptacle in ROOFED and R[2, 2] < -0.9:
        holds = _roofed_holds(ctx, R, offset, turn)
    failures = []
    for R_hold, offset_hold, turn in holds:
        found = _plan_put(ctx, receptacle, obj, R_hold, offset_hold, turn)
        if not isinstance(found, MotionFailure):
            break
        failures.append(found)
    else:
        return failures[0]  # the first hold's reason: the others are fallbacks
    plan, waypoints, R = found
    fail = _run_via(ctx, plan, waypoints[-1][0], speed=ctx.cfg.hand_speed * 0.8)
    if fail:
        return fail
    g.detach_all(k)
    k.grasped = None
    ctx.carrying = None
    fail = ctx.gripper(False, 0.35)
    if fail:
        return fail
    fail = _leave(ctx, receptacle, R, 0.1)
    if fail:
        return fail
    fail = ctx.wait(0.2)
    if fail:
        return fail
    if object_location(k, obj) != receptacle:
        where = object_location(k, obj)
        return MotionFailure(Violation.DROP, f"the {obj} ended up {'in ' + where if where else 'elsewhere'}, not in {receptacle}")
    return _at_station_pose(ctx, spec.station)


def _roofed_holds(ctx: Motion, R: np.ndarray, offset: np.ndarray, turn: np.ndarray):
    """A top-down hold does not fit under a roof: the hand (and what it holds) is tilted to the
    frontal approach, the object's offset from the hand turning with it. Returned as
    ``(R, offset, turn)`` for each way of tilting, in the order they are tried: first with the
    fingers closing across the way in (the hand turns least), then closing along it, the hand
    turned a quarter about the vertical first. An elongated object held along the way in (the
    loaf, taken across its middle from the counter in front of it) pitches by the tilt, one end
    into the roof: on every layout the cabinet refused it so; turned a quarter first, it lies
    across the way in and stays level."""
    f, _ = _f(ctx)
    across, along = (R[:, 0], R[:, 1]) if abs(R[:, 0] @ f) < 0.5 else (R[:, 1], R[:, 0])
    out = []
    for closing in (across, along):
        R_new = _rotation(ctx, _tilted(f, ROOFED_TILT), closing)
        out.append((R_new, R_new @ R.T @ offset, R_new @ R.T @ turn))
    return out


def _plan_put(ctx: Motion, receptacle: str, obj: str, R_hold: np.ndarray, offset_hold: np.ndarray, turn: np.ndarray):
    """The spot, the waypoints and the hold to put ``obj`` into ``receptacle`` with, planned:
    ``(plan, waypoints, R)``, or a failure."""
    k = ctx.k
    spots = _free_spots(ctx, receptacle, obj, offset_hold, turn)  # (point, hand turn about z)
    if not spots:
        return MotionFailure(Violation.PRECONDITION, f"no room for the {obj} in {receptacle}")
    if receptacle == "trash_can":  # drop it in from above the opening
        c, _, half = k.region_frame(receptacle)
        spot = c.copy()
        spot[2] = c[2] + half[2] + 0.12
        spots = [(spot, np.eye(3))]
    ctx.allowed_geoms = _support_geoms(ctx, receptacle)

    def attempts():
        # (clear of objects, detour, roomy, spot) in the order they are planned. PUT_PASSES: of
        # the other objects too first, since fingers carrying the knife over a spot pressed on
        # the loaf and stalled; the direct way first. On an open surface the spots keep their
        # order (a spot further down, taken for more room, would crowd what is put there later:
        # a loaf in the counter's middle left no room for the knife), each approached with room
        # to spare where it can be. Between walls every spot is tried with room to spare before
        # any tight one: the servo lags a centimetre on the way down, and the pan put into the
        # basin on a plan 6 mm clear of its rim, with a roomy spot further down the list,
        # knocked the rim with the forearm (T5 seeds 0, 1 of 0-19)
        walled = receptacle in PLACEMENT_WALL_MARGIN
        for objects, detour in PUT_PASSES:
            levels = (False,) if detour else (True, False)
            if walled:
                for roomy in levels:
                    for spot in spots[:20]:
                        yield objects, detour, roomy, spot
            else:
                for spot in spots[:20]:
                    for roomy in levels:
                        yield objects, detour, roomy, spot

    def plan_spot():
        last = None
        for objects, detour, roomy, (spot, yaw) in attempts():
            R, offset = yaw @ R_hold, yaw @ offset_hold
            if receptacle == "trash_can":
                waypoints = [(spot + offset + np.array([0, 0, 0.08]), R), (spot + offset, R)]
            else:
                waypoints = _reach(ctx, receptacle, spot + offset, R, ctx.cfg.approach_height)
            with ctx.clear_of_objects(objects), ctx.roomy(roomy):
                plan = _plan_via(ctx, waypoints, detour)
            if not isinstance(plan, MotionFailure):
                return plan, waypoints, R
            last = plan
        return last

    return plan_spot()


# -- articulated fixtures ---------------------------------------------------------------------


def _part_of(feature: str) -> str:
    return {
        "fridge.joint": "fridge_door",
        "microwave.joint": "microwave_door",
        "cabinet.joint": "cabinet_door",
        "drawer.joint": "drawer_tray",
        "faucet.control": "faucet_lever",
        "burner_left.control": "knob_left",
        "burner_right.control": "knob_right",
        "microwave.control": "microwave_button",
    }[feature]


def _part_geoms(ctx: Motion, part: str) -> set[int]:
    m = ctx.k.model
    body = m.body(f"{part}_root").id
    return {gid for gid in range(m.ngeom) if m.geom_bodyid[gid] == body}


def _plan_manipulation(ctx: Motion, grasp_point, approach, closing, arc, clearance=None, detours=None):
    """Choose the finger order for which the grasp AND the motion after it (``arc(R) ->
    waypoints``) are reachable, and (given ``clearance(R, qs) -> metres``) which keeps the arm
    furthest from the part it moves; returns (R, q_grasp, joint path, approach) or a failure
    (``approach``: see :func:`_plan_approach`; ``detours(R)``: hand positions from which the
    pre-grasp may be reached in a straight line when the direct way to it is blocked). A handle
    turned through a right angle can run the wrist into its roll limit one way round and not
    the other, or wrap the forearm round the door, which the grasp alone cannot tell.

    The IK starts from the posture seeds; when none of their solutions keeps the arm clear of
    the door, from the random restart seeds too (``Motion.restart_seeds``). The Panda's posture
    seeds suffice wherever it has been measured; a UR5e in robosuite's own branch (its upper arm
    on the left) has its forearm on the microwave's and the cabinet's doors' inner side in every
    posture-seed branch, and a restart finds one with the forearm clear (docs/skills.md,
    "Robots")."""
    first = _rotation(ctx, approach, closing)
    other = ctx.ik.grasp_rotation(approach, -np.asarray(closing, float))
    if np.allclose(first, other):
        other = ctx.ik.grasp_rotation(approach, np.asarray(closing, float))
    start = ctx.k.servo.arm_target.copy()
    caches: dict = {}  # the Cartesian detours of each R, kept across the two rounds of seeds

    def search(seeds):
        fail, best, best_clear = None, None, -np.inf
        for key, R in enumerate((first, other)):
            candidates = ctx.ik.solve_all(grasp_point, R, seeds, max_iters=ctx.cfg.ik_max_iters)
            if not candidates:
                fail = MotionFailure(Violation.UNREACHABLE, f"no IK solution at {np.round(grasp_point, 3).tolist()}")
            cache = caches.setdefault(key, {})
            for cand in candidates:
                q = cand.q
                # the way there: a joint-space move to the pre-grasp (or to a detour point and
                # straight on to it), then straight in (as executed)
                way = _plan_approach(ctx, start, q, grasp_point, R, detours(R) if detours else (), cache)
                if isinstance(way, MotionFailure):
                    fail = way
                    continue
                q = way[2]  # the grasp as the approach reaches it
                qs = ctx.plan_path(arc(R), start_q=q)
                if isinstance(qs, MotionFailure):
                    fail = qs
                    continue
                c = clearance(R, [q] + qs) if clearance else 1.0
                if c > best_clear:
                    best, best_clear = (R, q, qs, way), c
                if c >= 2 * ARM_DOOR_CLEARANCE:
                    break  # clear enough with this finger order: on to the other
        return fail, best, best_clear

    fail, best, best_clear = search(ctx.seeds())
    if clearance is not None and best_clear < ARM_DOOR_CLEARANCE:
        more_fail, more, more_clear = search([start] + ctx.restart_seeds())
        if more_clear > best_clear:
            best, best_clear = more, more_clear
        fail = fail or more_fail
    if best is None:
        return fail
    if best_clear < ARM_DOOR_CLEARANCE:
        return MotionFailure(Violation.UNREACHABLE, f"no grasp keeps the arm clear of the door ({best_clear * 100:.0f} cm)")
    return best


ARM_DOOR_CLEARANCE = 0.05  # metres between the arm axis (elbow, forearm) and a swinging door


def _door_clearance(ctx: Motion, feature: str, target: float):
    """Clearance of the arm from the door's plane along a planned arc (link origins by FK)."""
    k = ctx.k
    j = k.km.joints[feature]
    body = k.model.jnt_bodyid[j.joint]
    pivot = k.data.xpos[body].copy()
    R_door0 = k.data.xmat[body].reshape(3, 3).copy()
    q0 = float(k.data.qpos[j.qpos])
    # the panel reaches from the hinge to just past its handle
    width = float((k.data.site_xpos[j.handle_site] - pivot) @ R_door0[:, 0]) + 0.06
    ik = ctx.ik
    # the elbow and forearm, by joint (RobotSpec.elbow_joints), since every arm names its links
    # its own way (the IIWA's "link_3")
    link_ids = [int(ik.arm_bodies[i]) for i in k.robot_spec.elbow_joints if i < len(ik.arm_bodies)]

    def clearance(R, qs) -> float:
        worst = np.inf
        n = len(qs)
        for i, q in enumerate(qs):
            frac = i / max(n - 1, 1)
            Rd = _axis_rotation(k.data.xaxis[j.joint], (target - q0) * frac) @ R_door0
            outward = -Rd[:, 1]  # the handle side of the door
            along = Rd[:, 0]  # hinge to free edge
            ik.sync(q)
            pts = ik.config.data.xpos[link_ids]
            # points along the arm's segments (the forearm is 0.4 m long: origins alone miss it)
            samples = [pts[a] + t * (pts[a + 1] - pts[a]) for a in range(len(pts) - 1) for t in (0, 0.25, 0.5, 0.75)]
            samples.append(pts[-1])
            for point in samples:
                p = point - pivot
                x = p @ along
                if -0.05 <= x <= width:  # beside the panel, not beyond its free edge
                    worst = min(worst, p @ outward)
        return float(worst)

    return clearance


PRE_GRASP = 0.10  # metres before a handle along the approach


def _plan_approach(ctx: Motion, start, q_grasp, grasp_point, R, detours=(), cache=None):
    """The way from the arm's joint target ``start`` to the pre-grasp of a handle (``PRE_GRASP``
    before it along the approach): a joint-space move straight there (in the IK branch of
    ``q_grasp``), or, when that sweeps through a fixture (the part's own door panel included: an
    open door swings away at a touch, which no force monitor tells), by one of the ``detours``
    (a hand position beside the part): a joint-space move to it, or a straight Cartesian segment
    from the hand's present pose, and straight on to the pre-grasp. Only the handle itself may
    be near the hand. Returns ``(q_first, qs, q_in)``: the joint-space move's target (None: no
    joint-space move), the Cartesian joint path after it, and the configuration at the grasp
    point after the straight approach (the motion after the grasp is planned from it); or a
    failure. ``cache`` (a dict, one per ``R``) keeps the Cartesian detours, which do not
    depend on ``q_grasp``."""
    m = ctx.k.model
    cfg = ctx.cfg
    cache = {} if cache is None else cache
    saved = ctx.allowed_geoms
    ctx.allowed_geoms = {gid for gid in saved if "handle" in m.geom(gid).name}

    def ok(res) -> bool:
        return res.position_error <= cfg.ik_position_tol and res.orientation_error <= cfg.ik_orientation_tol

    def into(q_pre):
        qs = ctx.plan_path([(grasp_point, R)], start_q=q_pre)
        return None if isinstance(qs, MotionFailure) else qs[-1]

    try:
        a = R[:, 2]
        ctx.ik.sync(q_grasp)
        pre_pos = grasp_point - a * PRE_GRASP
        pre = ctx.ik.solve(pre_pos, R, max_iters=cfg.ik_max_iters)
        if not ok(pre):
            return MotionFailure(Violation.UNREACHABLE, f"the pre-grasp before the handle is out of reach "
                                                        f"(IK residual {pre.position_error * 100:.1f} cm)")
        if ctx.pose_collides(pre.q):
            return MotionFailure(Violation.COLLISION, f"the pre-grasp before the handle meets "
                                                      f"{ctx.last_blocker_kind} ({ctx.last_blocker})")
        if not ctx.joint_path_collides(start, pre.q):
            q_in = into(pre.q)
            if q_in is not None:
                return pre.q, [], q_in
        for via in detours:
            ctx.ik.sync(pre.q)
            v = ctx.ik.solve(via, R, max_iters=cfg.ik_max_iters)
            if ok(v) and not ctx.pose_collides(v.q) and not ctx.joint_path_collides(start, v.q):
                qs = ctx.plan_path([(pre_pos, R)], start_q=v.q, check=True)
                if not isinstance(qs, MotionFailure) and (q_in := into(qs[-1])) is not None:
                    return v.q, qs, q_in
            # straight from where the hand is (the joint-space way bulges into the panel)
            key = tuple(np.round(via, 4))
            if key not in cache:
                qs = ctx.plan_path([(via, R), (pre_pos, R)], start_q=start, check=True)
                q_in = None if isinstance(qs, MotionFailure) else into(qs[-1])
                cache[key] = None if q_in is None else (None, qs, q_in)
            if cache[key] is not None:
                return cache[key]
        return MotionFailure(Violation.COLLISION, "every way to the handle passes through a fixture")
    finally:
        ctx.allowed_geoms = saved


def _grasp_part(ctx: Motion, part: str, site: int, approach, closing, standoff=PRE_GRASP, R=None,
                way=None) -> MotionFailure | None:
    k = ctx.k
    if R is None:
        R = _rotation(ctx, approach, closing)
    p = k.data.site_xpos[site].copy()
    a = np.asarray(approach, float)
    ctx.allowed_geoms = _part_geoms(ctx, part)
    if way is not None:
        # the planned way to the pre-grasp (in the IK branch of the planned grasp)
        q_first, qs, _ = way
        fail = ctx.gripper(False, 0.1)
        if not fail and q_first is not None:
            fail = ctx.move_joints(q_first, 0.6)
        if not fail and qs:
            fail = ctx.follow(qs, ctx.cfg.hand_speed * 0.7)
        if fail:
            return fail
        qs = ctx.plan_path([(p, R)])
        if isinstance(qs, MotionFailure):
            return qs
        fail = ctx.follow(qs, ctx.cfg.hand_speed * 0.7) or ctx.settle(p)
    else:
        fail = ctx.gripper(False, 0.1) or ctx.move_to_pose(p - a * standoff, R)
        if fail:
            return fail
        fail = ctx.move_hand([(p, R)], speed=ctx.cfg.hand_speed * 0.7)
    return fail or _close_on_part(ctx, part)


def _close_on_part(ctx: Motion, part: str) -> MotionFailure | None:
    """Close the fingers on a fixture part, verify both pads touch it, then (assisted) weld."""
    k = ctx.k
    fail = ctx.gripper(True, 0.4)
    if fail:
        return fail
    body = k.model.body(f"{part}_root").id
    if not g.both_pads_touch(k, body):
        ctx.gripper(False, 0.2)
        return MotionFailure(Violation.UNREACHABLE, f"fingers did not close on the {part.replace('_', ' ')}")
    g.attach(k, part, body, ctx.cfg.grasp_mode)
    return None


def _release_part(ctx: Motion, approach) -> MotionFailure | None:
    k = ctx.k
    g.detach_all(k)
    fail = ctx.gripper(False, 0.3)
    if fail:
        return fail
    pos, R = ctx.hand_pose()
    # back off towards the robot (not along the hand: after a door's swing it points sideways)
    b = ctx.k.base_pose()
    towards = np.array([b.x - pos[0], b.y - pos[1], 0.0])
    towards /= np.linalg.norm(towards) + 1e-9
    fail = ctx.move_hand([(pos + towards * 0.08 + np.array([0, 0, 0.03]), R)])
    ctx.allowed_geoms = set()
    return fail or ctx.home()


def _hinge_arc(ctx: Motion, feature: str, target: float, handle_site: int, R0: np.ndarray):
    """Hand waypoints that carry a hinged part (door, lever) from its angle to ``target``: the
    hand turns with the part about the joint's own axis, through the joint's anchor."""
    k = ctx.k
    j = k.km.joints[feature]
    pivot = k.data.xanchor[j.joint].copy()
    axis = k.data.xaxis[j.joint].copy()
    q0 = float(k.data.qpos[j.qpos])
    handle = k.data.site_xpos[handle_site].copy()
    n = max(2, int(abs(target - q0) / 0.08))
    out = []
    for i in range(1, n + 1):
        Rq = _axis_rotation(axis, (target - q0) * i / n)
        out.append((pivot + Rq @ (handle - pivot), Rq @ R0))
    return out


def _articulate(ctx: Motion, receptacle: str, target: float) -> MotionFailure | None:
    """Open or close a door or the drawer: grasp its handle, carry it along its joint, release."""
    k = ctx.k
    feature = f"{receptacle}.joint"
    part = _part_of(feature)
    j = k.km.joints[feature]
    station = receptacle_spec(receptacle).station
    backoffs = (WORK_BACKOFF.get(part, NO_BACKOFF),) + WIDE_DOOR_BACKOFFS.get(part, ())
    fail = ctx.home()
    if fail:
        return fail
    m = k.model
    part_R = k.data.xmat[m.jnt_bodyid[j.joint]].reshape(3, 3)
    inward = part_R @ np.array([0.0, 1.0, 0.0])  # into the fixture, through its front face
    approach = _tilted(inward, DRAWER_TILT if receptacle == "drawer" else FRONTAL_TILT)
    bar = part_R @ np.array([1.0, 0.0, 0.0])
    closing = bar  # across a vertical bar (doors and the drawer's pull)
    handle = k.data.site_xpos[j.handle_site].copy()

    def arc(R0):
        if receptacle == "drawer":
            q0 = float(k.data.qpos[j.qpos])
            pull = -(target - q0) * inward  # opening moves the tray towards the robot
            pull[2] = 0.0
            return [(handle + pull, R0)]
        return _hinge_arc(ctx, feature, target, j.handle_site, R0)

    for i, backoff in enumerate(backoffs):
        # the first from where the robot stands, the others from the station
        fail = _backoff(ctx, backoff) if i == 0 else _station_offset(ctx, station, backoff)
        if fail:
            return fail
        ctx.allowed_geoms = _part_geoms(ctx, part)  # the hand is meant to touch the handle
        clearance = None
        if receptacle != "drawer":
            clearance = _door_clearance(ctx, feature, target)
        detours = None
        if receptacle != "drawer":
            detours = _door_detours(ctx, feature, handle)
        plan = _plan_manipulation(ctx, handle, approach, closing, arc, clearance, detours)
        if not isinstance(plan, MotionFailure):
            break
        ctx.allowed_geoms = set()
    if isinstance(plan, MotionFailure):
        return plan
    R0, q_grasp, arc_path, way = plan
    fail = _grasp_part(ctx, part, j.handle_site, approach, closing, R=R0, way=way)
    if fail:
        return fail
    waypoints = arc(R0)
    # follow the joint path planned (and checked) above, from where the grasp really ended
    fail = ctx.follow(arc_path, speed=ctx.cfg.hand_speed * 0.6) or ctx.settle(waypoints[-1][0])
    if fail:
        g.detach_all(k)
        ctx.gripper(False, 0.2)
        return fail
    if receptacle == "drawer":
        _, Rend = ctx.hand_pose()
        fail = _release_part(ctx, Rend[:, 2])
    else:
        fail = _release_door(ctx, feature)
    if fail:
        return fail
    if backoff != NO_BACKOFF:
        return _return_to_station(ctx, station)
    return None


def _door_detours(ctx: Motion, feature: str, handle: np.ndarray):
    """Hand positions from which the pre-grasp of a door's handle is reached in a straight line
    when the direct way is blocked: once the door has swung past its front, its handle faces away
    from the robot and the hand must come round the free edge (the way ``_release_door`` leaves)."""
    k = ctx.k
    j = k.km.joints[feature]
    body = k.model.jnt_bodyid[j.joint]
    Rd = k.data.xmat[body].reshape(3, 3)
    outward, along = -Rd[:, 1], Rd[:, 0]
    pivot = k.data.xanchor[j.joint]
    width = float((handle - pivot) @ along) + 0.05  # the handle sits 5 cm from the free edge

    def detours(R):
        pre = handle - R[:, 2] * PRE_GRASP
        past = max(0.0, width - float((pre - pivot) @ along))
        up = np.array([0, 0, 1.0])
        out = []
        for extra in (0.12, 0.18, 0.25):
            for lift in (0.0, 0.08):
                out.append(pre + along * (past + extra) + up * lift)
        # straight back along the approach and up (the reverse of the release)
        out.append(pre - R[:, 2] * 0.08 + up * 0.06)
        return out

    return detours


def _release_door(ctx: Motion, feature: str) -> MotionFailure | None:
    """Let go of a door handle and come away round the door's free edge: once a door has swung
    past a right angle the hand is on its far side, and straight back would go through it."""
    k = ctx.k
    g.detach_all(k)
    fail = ctx.gripper(False, 0.3)
    if fail:
        return fail
    j = k.km.joints[feature]
    body = k.model.jnt_bodyid[j.joint]
    Rd = k.data.xmat[body].reshape(3, 3)
    outward, along = -Rd[:, 1], Rd[:, 0]  # off the handle face; hinge towards free edge
    pos, R = ctx.hand_pose()
    # planning the way out, only the handle the fingers are still around may be touched
    m = k.model
    ctx.allowed_geoms = {gid for gid in ctx.allowed_geoms if "handle" in m.geom(gid).name}
    pivot = k.data.xanchor[j.joint]
    width = float((k.data.site_xpos[j.handle_site] - pivot) @ along)
    rest = max(0.0, width - float((pos - pivot) @ along)) + 0.12
    out = pos + outward * 0.07
    # straight back off the handle, or along the face past the free edge, if the arm reaches...
    back = pos - R[:, 2] * 0.10
    for way in ([(back, R), (back - R[:, 2] * 0.08 + np.array([0, 0, 0.06]), R)],
                [(pos - R[:, 2] * 0.10, R)],
                [(out, R), (out + along * rest, R)]):
        qs = ctx.plan_path(way, check=True)
        if not isinstance(qs, MotionFailure):
            fail = ctx.follow(qs)
            ctx.allowed_geoms = set()
            return fail or ctx.home()
    # ...else off the handle and the whole robot backs away, arm held still, the hand sliding
    # along the face past the edge
    qs = ctx.plan_path([(out, R)])
    if not isinstance(qs, MotionFailure):
        fail = ctx.follow(qs)
        if fail:
            return fail
    b = k.base_pose()
    c, s = math.cos(b.yaw), math.sin(b.yaw)
    fail = ctx.move_base([Pose2D(b.x - rest * c, b.y - rest * s, b.yaw)])
    ctx.allowed_geoms = set()
    return fail or ctx.home()


def open_fixture(ctx: Motion, receptacle: str) -> MotionFailure | None:
    j = ctx.k.km.joints[f"{receptacle}.joint"]
    return _articulate(ctx, receptacle, OPEN_TARGET[receptacle] if receptacle != "drawer" else j.open_value * 0.94)


def close_fixture(ctx: Motion, receptacle: str) -> MotionFailure | None:
    return _articulate(ctx, receptacle, -0.02)


def _turn(ctx: Motion, appliance: str, on: bool) -> MotionFailure | None:
    k = ctx.k
    feature = f"{appliance}.control"
    j = k.km.joints[feature]
    part = _part_of(feature)
    m = k.model
    part_R = k.data.xmat[m.jnt_bodyid[j.joint]].reshape(3, 3)
    if appliance == "microwave":  # press the button with closed fingers
        inward = part_R @ np.array([0.0, 1.0, 0.0])
        # the hand comes at the button turned BUTTON_APPROACH_YAW away from the door: square on,
        # its 20 cm width reached over the door's handle beside the panel and met it (164 N),
        # and the microwave never started
        approach = rotate_z(inward, BUTTON_APPROACH_YAW)
        R = _rotation(ctx, _tilted(approach), np.cross(np.array([0.0, 0.0, 1.0]), approach))
        face = k.data.site_xpos[j.handle_site].copy()
        ctx.allowed_geoms = _part_geoms(ctx, part)
        fail = ctx.gripper(True, 0.15) or _via(ctx, [(face - inward * 0.08, R), (face - inward * 0.01, R)])
        if fail:
            return fail
        fail = ctx.move_hand([(face + inward * 0.014, R)], speed=0.05)
        if fail and fail.violation is not Violation.TIMEOUT:  # pressing against the stop is fine
            return fail
        fail = ctx.wait(0.1) or ctx.move_hand([(face - inward * 0.08, R)])
        ctx.allowed_geoms = set()
        return fail or ctx.home()
    backoff = WORK_BACKOFF.get(part, NO_BACKOFF)
    fail = ctx.home() or _backoff(ctx, backoff)
    if fail:
        return fail
    target = KNOB_TURN if appliance.startswith("burner") else LEVER_TURN
    target = target if on else -0.02
    if appliance.startswith("burner"):
        # the knob: grasp the fin from above, turn the wrist about the knob's vertical axis
        R = _down_rotation(ctx, part_R @ np.array([0.0, 1.0, 0.0]))
        q0 = float(k.data.qpos[j.qpos])

        def turn(pos, R0):
            n = max(2, int(abs(target - q0) / 0.1))
            return [(pos, _axis_rotation((0, 0, 1), (target - q0) * i / n) @ R0) for i in range(1, n + 1)]

        fail = _grasp_turn_release(ctx, part, j.handle_site, R, turn, ctx.cfg.hand_speed * 0.6)
    else:
        # the faucet lever: grasp its tip from above and lift it about its hinge
        lever_dir = part_R @ np.array([0.0, -1.0, 0.0])
        R = _down_rotation(ctx, np.array([-lever_dir[1], lever_dir[0], 0.0]))

        def turn(pos, R0):
            return _hinge_arc(ctx, feature, target, j.handle_site, R0)

        fail = _grasp_turn_release(ctx, part, j.handle_site, R, turn, 0.2)
    if fail:
        return fail
    if backoff != NO_BACKOFF:
        return _return_to_station(ctx, next(a.station for a in _appliances() if a.name == appliance))
    return None


def _grasp_turn_release(ctx: Motion, part: str, site: int, R, turn, speed) -> MotionFailure | None:
    """Grasp a control from above at ``site``, move it through ``turn(pos, R) -> waypoints``,
    let go and lift off: the knobs and the faucet lever."""
    k = ctx.k
    tip = k.data.site_xpos[site].copy()
    ctx.allowed_geoms = _part_geoms(ctx, part)
    fail = ctx.gripper(False, 0.1) or _via(ctx, [(tip + np.array([0, 0, 0.08]), R), (tip, R)], speed=0.2)
    fail = fail or _close_on_part(ctx, part)
    if fail:
        return fail
    pos, R0 = ctx.hand_pose()
    fail = ctx.move_hand(turn(pos, R0), speed=speed)
    g.detach_all(k)
    if fail:
        ctx.gripper(False, 0.2)
        return fail
    fail = ctx.gripper(False, 0.3)
    if fail:
        return fail
    pos, Rn = ctx.hand_pose()
    fail = ctx.move_hand([(pos + np.array([0, 0, 0.08]), Rn)])
    ctx.allowed_geoms = set()
    return fail or ctx.home()


def _appliances():
    from uamcts.scenes.vocabulary import APPLIANCES

    return APPLIANCES


def _axis_rotation(axis, angle: float) -> np.ndarray:
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def toggle_on(ctx: Motion, appliance: str) -> MotionFailure | None:
    return _turn(ctx, appliance, True)


def toggle_off(ctx: Motion, appliance: str) -> MotionFailure | None:
    return _turn(ctx, appliance, False)


def slice_object(ctx: Motion, loaf: str) -> MotionFailure | None:
    """Bring the held knife's blade over the loaf, cut down until it meets it, and slice."""
    k = ctx.k
    knife = held_object(k)
    kb = k.km.objects[knife].body
    where = object_location(k, loaf)
    station = receptacle_spec(where).station if where else None
    # the cut is made from where the arm works on the loaf's support (the side counter beside
    # the fridge: from the fridge's station the hand would be at the fridge's wall)
    fail = _backoff(ctx, WORK_BACKOFF.get(where, NO_BACKOFF))
    if fail:
        return fail
    hand, R = ctx.hand_pose()
    kR = k.data.xmat[kb].reshape(3, 3)
    blade_centre = k.data.xpos[kb] + kR @ np.array([0.055, 0.0, 0.0])
    offset = hand - blade_centre
    top = k.object_position(loaf) + np.array([0, 0, k.km.objects[loaf].geometry.height / 2])
    above = top + np.array([0, 0, 0.08]) + offset
    fail = ctx.move_hand([(above, R)])
    if fail:
        return fail
    # disable knife-loaf contact for the cut: the blade goes through instead of pushing it
    cut_to = top + np.array([0, 0, -0.02]) + offset
    fail = ctx.move_hand([(cut_to, R)], speed=0.1)
    if fail and fail.violation is not Violation.TIMEOUT:
        return fail
    if not k.slice(loaf):
        return MotionFailure(Violation.PRECONDITION, f"the {loaf} cannot be sliced where it is")
    fail = ctx.move_hand([(above, R)])
    return fail or ctx.home() or _at_station_pose(ctx, station)
