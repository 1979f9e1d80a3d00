"""Open and Close: grasp a door's or drawer's handle, follow its hinge arc or slide axis, let go
and back away from the door's swing."""

from __future__ import annotations

import math

import numpy as np

from uamcts.sim.geometry import Pose2D
from uamcts.domain.outcome import Violation
from uamcts.domain.vocabulary import receptacle_spec
from uamcts.skills import grasp as g
from uamcts.skills.motion import Motion, MotionFailure
from uamcts.skills.primitives.hand import (
    DRAWER_TILT, FRONTAL_TILT, axis_rotation, grasp_rotation, tilted_approach,
)
from uamcts.skills.primitives.handles import close_on_part, hinge_arc, part_geoms, part_of
from uamcts.skills.primitives.stations import (
    NO_BACKOFF, WORK_BACKOFF, back_off, return_to_station, station_offset,
)

# where a door is worked from when its handle cannot be planned for from WORK_BACKOFF, tried in
# this order: a fridge door left wide open (at 90 degrees, as an episode may start; the robot's
# own open leaves it at 63) has its handle 6 cm out of reach from there; from 0.5-0.55 m back
# and 0.2-0.25 m left the close was planned and done on all three layouts
WIDE_DOOR_BACKOFFS: dict[str, tuple[tuple[float, float], ...]] = {
    "fridge_door": ((0.55, 0.25),),
}
OPEN_TARGET = {"fridge": 1.1, "microwave": 1.6, "cabinet": 1.6, "drawer": 0.32}  # doors swung flat aside
CLOSED_TARGET = 0.0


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
    first = grasp_rotation(ctx, approach, closing)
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
            Rd = axis_rotation(k.data.xaxis[j.joint], (target - q0) * frac) @ R_door0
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
        R = grasp_rotation(ctx, approach, closing)
    p = k.data.site_xpos[site].copy()
    a = np.asarray(approach, float)
    ctx.allowed_geoms = part_geoms(ctx, part)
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
    return fail or close_on_part(ctx, part)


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


def _articulate(ctx: Motion, receptacle: str, target: float) -> MotionFailure | None:
    """Open or close a door or the drawer: grasp its handle, carry it along its joint, release."""
    k = ctx.k
    feature = f"{receptacle}.joint"
    part = part_of(feature)
    j = k.km.joints[feature]
    station = receptacle_spec(receptacle).station
    backoffs = (WORK_BACKOFF.get(part, NO_BACKOFF),) + WIDE_DOOR_BACKOFFS.get(part, ())
    fail = ctx.home()
    if fail:
        return fail
    m = k.model
    part_R = k.data.xmat[m.jnt_bodyid[j.joint]].reshape(3, 3)
    inward = part_R @ np.array([0.0, 1.0, 0.0])  # into the fixture, through its front face
    approach = tilted_approach(inward, DRAWER_TILT if receptacle == "drawer" else FRONTAL_TILT)
    bar = part_R @ np.array([1.0, 0.0, 0.0])
    closing = bar  # across a vertical bar (doors and the drawer's pull)
    handle = k.data.site_xpos[j.handle_site].copy()

    def arc(R0):
        if receptacle == "drawer":
            q0 = float(k.data.qpos[j.qpos])
            pull = -(target - q0) * inward  # opening moves the tray towards the robot
            pull[2] = 0.0
            return [(handle + pull, R0)]
        return hinge_arc(ctx, feature, target, j.handle_site, R0)

    for i, backoff in enumerate(backoffs):
        # the first from where the robot stands, the others from the station
        fail = back_off(ctx, backoff) if i == 0 else station_offset(ctx, station, backoff)
        if fail:
            return fail
        ctx.allowed_geoms = part_geoms(ctx, part)  # the hand is meant to touch the handle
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
    if fail is not None and fail.violation is Violation.TIMEOUT and _pressed_shut(ctx, part, j, target):
        fail = None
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
        return return_to_station(ctx, station)
    return None


# how near its closed stop a door or drawer counts as pressed shut (radians or metres)
SHUT_TOLERANCE = 0.005


def _pressed_shut(ctx: Motion, part: str, j, target: float) -> bool:
    """A close's arc ends 2 cm past the stop (CLOSED_TARGET beyond 0), so that the door is
    pressed shut. A weld gives that last bit and the hand settles; fingers holding the handle by
    friction do not, and the hand stands at the stop. There the close is done."""
    if target > CLOSED_TARGET or g.weld_active(ctx.k, part):
        return False
    return float(ctx.k.data.qpos[j.qpos]) <= CLOSED_TARGET + SHUT_TOLERANCE


def _door_detours(ctx: Motion, feature: str, handle: np.ndarray):
    """Hand positions from which the pre-grasp of a door's handle is reached in a straight line
    when the direct way is blocked: once the door has swung past its front, its handle faces away
    from the robot and the hand must come round the free edge (the way ``_release_door`` leaves)."""
    k = ctx.k
    j = k.km.joints[feature]
    body = k.model.jnt_bodyid[j.joint]
    Rd = k.data.xmat[body].reshape(3, 3)
    along = Rd[:, 0]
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
    """Open ``receptacle``'s door or drawer to its OPEN_TARGET (doors swung flat aside)."""
    j = ctx.k.km.joints[f"{receptacle}.joint"]
    return _articulate(ctx, receptacle, OPEN_TARGET[receptacle] if receptacle != "drawer" else j.open_value * 0.94)


def close_fixture(ctx: Motion, receptacle: str) -> MotionFailure | None:
    """Close ``receptacle``'s door or drawer (CLOSED_TARGET)."""
    return _articulate(ctx, receptacle, -0.02)
