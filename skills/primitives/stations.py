"""Where the base stands: NavigateTo, and the work offsets some fixtures need (the base backs off
from its station for the primitive and returns after)."""

from __future__ import annotations

import math

from uamcts.scenes.geometry import Pose2D, wrap_angle
from uamcts.scenes.outcome import Violation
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
    return return_to_station(ctx, station)


# --------------------------------------------------------------------------------------------


def navigate(ctx: Motion, station: str) -> MotionFailure | None:
    """NavigateTo(station): the arm tucked, the base along the layout's collision-free path."""
    from uamcts.scenes.predicates import current_station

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
    return ctx.move_base(path)
