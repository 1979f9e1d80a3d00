"""The hand's ways in and out of receptacles: planned free-space moves with straight segments
after them, down from above or in below a roof, and back out with what it holds."""

from __future__ import annotations

import numpy as np

from uamcts.domain.outcome import Violation
from uamcts.domain.vocabulary import ReceptacleKind
from uamcts.skills.motion import Motion, MotionFailure
from uamcts.skills.primitives.hand import base_axes, hand_height
from uamcts.skills.primitives.stations import back_off

# roofed containers: a hand enters them horizontally below the roof
ROOFED = {"fridge", "microwave", "cabinet"}


def plan_via(ctx: Motion, waypoints, detour: bool = True):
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


def run_via(ctx: Motion, plan, final_pos, speed: float | None = None, until=None) -> MotionFailure | None:
    """Execute a :func:`plan_via` plan: joint-space to its first pose, then its straight path
    (ended early where ``until()`` holds, see :meth:`Motion.follow`)."""
    q, qs = plan
    fail = ctx.move_joints(q, 0.6)
    if fail or not qs:
        return fail
    return ctx.follow(qs, speed, until=until) or ctx.settle(final_pos)


def move_via(ctx: Motion, waypoints, speed: float | None = None) -> MotionFailure | None:
    """Free-space move to the first waypoint, then straight Cartesian segments through the rest."""
    fail = ctx.move_to_pose(*waypoints[0])
    if fail or len(waypoints) == 1:
        return fail
    return ctx.move_hand(waypoints[1:], speed)


def _roof_z(ctx: Motion, receptacle: str) -> float | None:
    if receptacle not in ROOFED:
        return None
    c, R, half = ctx.k.region_frame(receptacle)
    return float(c[2] + half[2])


def _entry_point(ctx: Motion, receptacle: str, point: np.ndarray, height: float, out: float = 0.10) -> np.ndarray:
    """``out`` metres outside the front of a roofed container, in line with ``point``, at ``height``."""
    c, R, half = ctx.k.region_frame(receptacle)
    f, _ = base_axes(ctx)
    # the region's front face along the robot's forward direction
    depth = abs(R.T @ f) @ half
    front = c - f * (depth + out)
    lateral = point - c
    lateral -= f * (lateral @ f)
    out = front + lateral
    out[2] = height
    return out


def reach_waypoints(ctx: Motion, receptacle: str | None, point: np.ndarray, R: np.ndarray, hover: float):
    """Waypoints to ``point`` inside/on ``receptacle``: down from above, or in below a roof."""
    roof = _roof_z(ctx, receptacle) if receptacle else None
    if roof is None:
        above = point + np.array([0, 0, hover])
        return [(above, R), (point, R)]
    h = min(point[2] + hover, roof - hand_height(R))
    h = max(h, point[2])
    # the free-space move ends well outside, so the arm never swings through the roof's edge
    outside = _entry_point(ctx, receptacle, point, h, out=0.18)
    entry = _entry_point(ctx, receptacle, point, h)
    above = point.copy()
    above[2] = h
    return [(outside, R), (entry, R), (above, R), (point, R)]


def leave(ctx: Motion, receptacle: str | None, R: np.ndarray, lift: float) -> MotionFailure | None:
    """Lift (or slide out below the roof) and go home."""
    pos, _ = ctx.hand_pose()
    roof = _roof_z(ctx, receptacle) if receptacle else None
    if roof is None:
        up = pos + np.array([0, 0, lift])
        fail = ctx.move_hand([(up, R)])
    else:
        h = min(pos[2] + 0.03, roof - hand_height(R))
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
            f, _ = base_axes(ctx)
            c, Rr, half = ctx.k.region_frame(receptacle)
            front = float((c - ctx.hand_pose()[0]) @ f - abs(Rr.T @ f) @ half)  # hand to front face
            inside = _held_reach(ctx, ctx.hand_pose()[0], f) - front
            if inside > -0.05:
                fail = back_off(ctx, (inside + 0.08, 0.0))
    if fail:
        return fail
    return ctx.home()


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


def support_geoms(ctx: Motion, receptacle: str | None) -> set[int]:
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


def support_height(ctx: Motion, receptacle: str | None) -> float | None:
    """The height of ``receptacle``'s support surface (its region's floor), or None."""
    if receptacle is None:
        return None
    c, R, half = ctx.k.region_frame(receptacle)
    return float(c[2] - half[2])
