"""PickUp: a grasp chosen for the object's shape and the room around it, approach, two-pad grasp,
lift and retreat."""

from __future__ import annotations

import math

import numpy as np

from uamcts.domain.outcome import Violation
from uamcts.sim.predicates import object_location
from uamcts.domain.vocabulary import receptacle_spec
from uamcts.skills import grasp as g
from uamcts.skills.config import GraspMode
from uamcts.skills.motion import Motion, MotionFailure
from uamcts.skills.primitives.hand import (
    HAND_HALF_SPAN, HAND_HALF_WIDTH, axis_rotation, base_axes, down_rotation, grasp_rotation,
    tilted_approach,
)
from uamcts.skills.primitives.paths import (
    ROOFED, leave, plan_via, reach_waypoints, run_via, support_geoms, support_height,
)
from uamcts.skills.primitives.stations import NO_BACKOFF, WORK_BACKOFF, at_station_pose, back_off

ROOFED_PITCHES = (80, 70, 60, 50)  # degrees below the horizontal, tried in this order
ROOFED_YAWS = (0.3, 0.6)  # radians towards the object's side, tried after the straight pitches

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


# objects the fingers may close across in any horizontal direction (round, or square in plan
# and narrower than the open fingers every way)
ROUND_OBJECTS = ("apple", "tomato", "cup", "bowl", "bread_slice", "tomato_slice")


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
    _, left = base_axes(ctx)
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


def pickup(ctx: Motion, obj: str) -> MotionFailure | None:
    """PickUp(obj): plan a grasp for the object's shape and surroundings, approach, close until
    both finger pads touch it, lift and leave; the hand ends at home with the object held."""
    k = ctx.k
    where = object_location(k, obj)
    station = receptacle_spec(where).station if where else None
    oi = k.km.objects[obj]
    fail = back_off(ctx, WORK_BACKOFF.get(where, NO_BACKOFF))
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
        f, left = base_axes(ctx)
        rotations = [grasp_rotation(ctx, tilted_approach(f, math.radians(t)), closing) for t in ROOFED_PITCHES]
        # then the hand turned towards the object's side (the fingers still closing across it):
        # a UR5e's wrist is bulkier than the Panda's, and straight in to an object on the far
        # side of the fridge from its station its wrist met the roof or its forearm its hand
        # (5 of 100 galley expert episodes, every one such a pickup); turned 0.3 rad it reaches
        b = k.base_pose()
        side = 1.0 if (k.data.site_xpos[oi.grasp_site] - np.array([b.x, b.y, 0.0])) @ left > 0 else -1.0
        for yaw in ROOFED_YAWS:
            towards = axis_rotation((0.0, 0.0, 1.0), side * yaw) @ f
            rotations += [grasp_rotation(ctx, tilted_approach(towards, math.radians(t)), closing) for t in ROOFED_PITCHES]
        openings = [1.0] * len(rotations)
    else:
        rotations = [down_rotation(ctx, closing)]
        openings = [1.0]
        if where in ("sink_basin", "drawer") and obj in ("knife", "pan", "bread"):
            # the fingers must close across the long axis: beside a wall the 22 cm open hand is
            # leant away from it instead, rolled about the object's long axis
            long_axis = np.cross(closing, [0.0, 0.0, 1.0])
            for roll in (0.35, -0.35, 0.6, -0.6):
                Rr = axis_rotation(long_axis, roll)
                rotations.append(grasp_rotation(ctx, Rr @ np.array([0.0, 0.0, -1.0]), Rr @ closing))
                openings.append(ROLLED_OPENING.get(obj, 1.0))
        if obj in ROUND_OBJECTS:
            # as good a grasp turned by a right angle (or half of one): the open hand spans 22 cm
            # along its closing axis, which may not fit beside a wall one way round. A box (the
            # slice) only by the right angle: turned by half of one the fingers close across its
            # diagonal and land on its top (measured, once the square grasp was refused beside
            # the loaf)
            turns = (math.pi / 2,) if obj in BOX_OBJECTS else (math.pi / 2, math.pi / 4, -math.pi / 4)
            for turn in turns:
                rotations.append(down_rotation(ctx, axis_rotation((0, 0, 1), turn) @ closing))
                openings.append(1.0)
    grasp_point = k.data.site_xpos[oi.grasp_site].copy()
    if obj == "bread" and where in ROOFED:
        # the loaf points at the robot: a pitched hand takes it near its end, or the palm lands
        # on the loaf's near half; the point is moved along the loaf's own axis (it lies turned
        # up to 17 degrees off the reach: a point off that axis puts a finger on its top)
        f, _ = base_axes(ctx)
        along = k.data.xmat[oi.body].reshape(3, 3)[:, 0].copy()
        along[2] = 0.0
        along /= np.linalg.norm(along) + 1e-9
        grasp_point -= (along if along @ f > 0 else -along) * 0.055
    support = support_height(ctx, where)
    if support is not None:  # fingertips stay clear of the support under the object
        grasp_point[2] = max(grasp_point[2], support + 0.018)
    # fingertips may brush the surface the object rests on
    ctx.allowed_geoms = support_geoms(ctx, where)

    def plan_grasp():
        # every grasp the direct way with room to spare first, then the direct way, then detours
        plan = None
        for objects, roomy, detour in PLAN_PASSES:
            with ctx.clear_of_objects(objects, touchable=(obj,)), ctx.roomy(roomy):
                for R, opening in zip(rotations, openings):
                    plan = plan_via(ctx, reach_waypoints(ctx, where, grasp_point, R, ctx.cfg.approach_height), detour)
                    if not isinstance(plan, MotionFailure):
                        return plan, R, opening
        return plan

    found = plan_grasp()
    if isinstance(found, MotionFailure):
        return found
    plan, R, opening = found
    # a friction grasp closes where the object meets the palm if it meets it before the grasp
    # point (grasp.palm_touch); a weld holds wherever the hand closed
    until = g.palm_touch(k, obj) if ctx.cfg.grasp_mode is GraspMode.PHYSICAL else None
    fail = ctx.gripper(False, 0.15, opening) or run_via(ctx, plan, grasp_point, until=until)
    if fail:
        return fail
    fail = ctx.gripper(True, 0.45)
    if fail:
        return fail
    if not g.both_pads_touch(k, oi.body):
        ctx.gripper(False, 0.2)
        leave(ctx, where, R, 0.08)
        return MotionFailure(Violation.UNREACHABLE, f"fingers did not close on the {obj}")
    g.attach(k, obj, oi.body, ctx.cfg.grasp_mode)
    k.grasped = obj  # what the hand holds, welded or squeezed: the planner carries it in its checks
    ctx.carrying = obj
    fail = leave(ctx, where, R, ctx.cfg.lift_height + 0.06)
    if fail:
        return fail
    return at_station_pose(ctx, station)
