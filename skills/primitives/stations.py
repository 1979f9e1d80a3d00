"""Where the base stands: NavigateTo, and the work offsets some fixtures need (the base backs off
from its station for the primitive and returns after)."""

from __future__ import annotations

import math

import numpy as np

from uamcts.sim.geometry import Pose2D, wrap_angle
from uamcts.domain.outcome import Violation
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


def _offset_pose(b: Pose2D, offset: tuple[float, float]) -> Pose2D:
    """``b`` moved back and left by ``offset`` (metres, in its own frame)."""
    back, left = offset
    c, s = math.cos(b.yaw), math.sin(b.yaw)
    return Pose2D(b.x - back * c - left * s, b.y - back * s + left * c, b.yaw)


def back_off(ctx: Motion, offset: tuple[float, float]) -> MotionFailure | None:
    """Move the base ``offset`` = (back, left) metres from where it stands (none for (0, 0))."""
    if offset[0] == 0 and offset[1] == 0:
        return None
    return ctx.move_base([_offset_pose(ctx.k.base_pose(), offset)])


def station_offset(ctx: Motion, station: str, offset: tuple[float, float]) -> MotionFailure | None:
    """Drive to ``station``'s pose moved by ``offset`` (as :func:`back_off` does from wherever
    the base stands)."""
    return ctx.move_base([_offset_pose(ctx.k.layout.station(station), offset)])


def return_to_station(ctx: Motion, station: str) -> MotionFailure | None:
    """Drive the base back onto ``station``'s pose."""
    return ctx.move_base([ctx.k.layout.station(station)])


def at_station_pose(ctx: Motion, station: str | None) -> MotionFailure | None:
    """Back to the station's pose if a primitive moved the base off it."""
    if station is None:
        return None
    b, s = ctx.k.base_pose(), ctx.k.layout.station(station)
    if math.hypot(b.x - s.x, b.y - s.y) < 0.02 and abs(wrap_angle(b.yaw - s.yaw)) < 0.05:
        return None
    turned = _turn_held_clear(ctx, [b, s])
    if isinstance(turned, MotionFailure):
        return turned
    return return_to_station(ctx, station)


# metres a held object keeps from the fixtures on the base's way: near misses are left alone
# (a turned hold changes every plan after it: a knife carried turned a quarter into the fridge's
# station, with the Panda's 6 mm plan clearance asked of it, sent the forearm into the fridge's
# wall slicing the loaf)
HELD_DRIVE_CLEARANCE = 0.003
# wrist turns (radians of the last arm joint) tried to carry a held object clear of the fixture
# the base drives back to, the smaller first
HELD_TURNS = (math.pi / 2, -math.pi / 2, math.pi / 4, -math.pi / 4, math.pi, -math.pi)


def _way(poses: list[Pose2D]) -> list[Pose2D]:
    """The base's poses along straight pieces between ``poses``, every 5 cm and 0.1 rad."""
    out = [poses[0]]
    for a, b in zip(poses, poses[1:]):
        turn = wrap_angle(b.yaw - a.yaw)
        n = max(1, int(max(math.hypot(b.x - a.x, b.y - a.y) / 0.05, abs(turn) / 0.1)) + 1)
        out += [Pose2D(a.x + (b.x - a.x) * t, a.y + (b.y - a.y) * t, a.yaw + turn * t)
                for t in np.linspace(0, 1, n + 1)[1:]]
    return out


def _turn_held_clear(ctx: Motion, poses: list[Pose2D]) -> MotionFailure | float | None:
    """Held by friction, an object the arm carries at home may stick out into a fixture on the
    base's way (measured: a loaf taken by its end from the fridge met the fridge's side wall on
    the way back to the station; a knife carried by the UR5e met the fridge driving in to its
    station; the fingers lost both). A weld pushes the object through (its contact is not a
    robot's, so no monitor sees it); fingers cannot. If the way is not clear, the wrist turns
    the object to where it is. Returns the turn made (radians), None for no turn, or the
    failure of the turn's motion."""
    k = ctx.k
    held = k.grasped
    if held is None or g.weld_active(k, held):
        return None
    way = _way(poses)
    q = k.data.qpos[k.km.robot.arm_qpos].copy()

    def clear(qq):
        return not any(ctx.held_collides(qq, p, HELD_DRIVE_CLEARANCE) for p in way)

    if clear(q):
        return None
    lo, hi = ctx.joint_limits
    for turn in HELD_TURNS:
        qq = q.copy()
        qq[-1] += turn
        if not lo[-1] <= qq[-1] <= hi[-1]:
            continue
        if ctx.pose_collides(qq) or not clear(qq):
            continue
        ctx.held_turn += turn
        return ctx.move_joints(qq, seconds=1.0) or turn
    return None  # no turn clears it: the way as before


# --------------------------------------------------------------------------------------------


def navigate(ctx: Motion, station: str) -> MotionFailure | None:
    """NavigateTo(station): the arm tucked, the base along the layout's collision-free path."""
    from uamcts.sim.predicates import current_station

    here = current_station(ctx.k)
    if here == station:
        return None
    path = ctx.k.layout.path(here, station, start_pose=None if here else ctx.k.base_pose())
    # an arm already tucked and at rest (most primitives end by moving it home) is not held at
    # home for another second: the base drives at once
    fail = None if ctx.tucked() else ctx.home()
    if fail and fail.violation is Violation.TIMEOUT and here and ctx.k.grasped is not None:
        # an object wider than the hand (the pan picked up beside the fridge) can come to rest
        # on the fixture beside the station when tucked, and hold the arm short of home: every
        # navigation then timed out and the robot was stuck there. Backing out to the aisle
        # lifts it off; the arm tucks there
        fail = ctx.move_base(path[:1]) or ctx.home()
        path = path[1:]
    if fail:
        return fail
    turned = _turn_held_clear(ctx, [ctx.k.base_pose(), *path])
    if isinstance(turned, MotionFailure):
        return turned
    return ctx.move_base(path) or untwist(ctx)


def untwist(ctx: Motion) -> MotionFailure | None:
    """Undo a wrist turn made for the base's way (``Motion.held_turn``) where the turn back is
    clear of the fixtures: the primitives plan from the posture they were made for (a knife left
    turned a quarter sent the Panda's forearm into the fridge's wall slicing the loaf). At the
    station the turn may have to stay (there the knife's blade would be in the fridge's wall);
    the next primitive tries again after its back-off."""
    if not ctx.held_turn:
        return None
    k = ctx.k
    q = k.data.qpos[k.km.robot.arm_qpos].copy()
    q[-1] -= ctx.held_turn
    if ctx.pose_collides(q) or ctx.held_collides(q, k.base_pose(), HELD_DRIVE_CLEARANCE):
        return None
    ctx.held_turn = 0.0
    return ctx.move_joints(q, seconds=1.0)
