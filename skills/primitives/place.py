"""Put: a free spot on or in the receptacle that fits the held object's footprint, the way there
with the object held level, release and retreat."""

from __future__ import annotations

import math

import numpy as np

from uamcts.sim.fixtures import PLACEMENT_WALL_MARGIN, placement_depth
from uamcts.sim.objects import footprint_circles
from uamcts.domain.outcome import Violation
from uamcts.sim.predicates import held_object, object_location
from uamcts.domain.vocabulary import receptacle_spec
from uamcts.skills import grasp as g
from uamcts.skills.motion import Motion, MotionFailure
from uamcts.skills.primitives.hand import (
    HAND_HALF_SPAN, HAND_HALF_WIDTH, ROOFED_TILT, axis_rotation, base_axes, grasp_rotation,
    tilted_approach,
)
from uamcts.skills.primitives.paths import (
    ROOFED, leave, plan_via, reach_waypoints, run_via, support_geoms,
)
from uamcts.skills.primitives.stations import NO_BACKOFF, WORK_BACKOFF, at_station_pose, back_off, untwist

# (clear of objects, detour) passes of a put's planning over its spots; on the direct ways each
# spot is tried with room to spare, then tight
PUT_PASSES = ((True, False), (False, False), (False, True))


def _footprint_circles(ctx: Motion, obj: str, turn: np.ndarray | None = None) -> list[tuple[np.ndarray, float]]:
    """The object's footprint as it is held now, turned by ``turn`` about its origin (see
    :func:`uamcts.sim.objects.footprint_circles`)."""
    k = ctx.k
    oi = k.km.objects[obj]
    R = k.data.xmat[oi.body].reshape(3, 3)
    return footprint_circles(k.model, oi.geoms, R if turn is None else turn @ R)


# m/s of the hand setting down an object held by friction (_set_down), and over the way's last
# 5 cm: at the weld's 0.28 the loaf bounced out of the Sawyer's fingers; at 0.08 all the way a
# mug pressed on the palm crept for longer and slipped 2 cm descending into the microwave (T1
# seeds 0 and 2); at 0.15 all the way the Panda's loaf bounced out on the fridge's counter (T2
# seeds 1 and 4)
FRICTION_SET_DOWN_SPEED = 0.15
FRICTION_TOUCHDOWN_SPEED = 0.06
LEVEL_TOLERANCE = math.radians(8)  # a held object tilted less than this is set down as it is


def _levelling(ctx: Motion, obj: str) -> np.ndarray:
    """The smallest rotation that stands the held object upright (its z axis up), or the
    identity when it is within ``LEVEL_TOLERANCE`` of upright."""
    z = ctx.k.data.xmat[ctx.k.km.objects[obj].body].reshape(3, 3)[:, 2]
    tilt = math.acos(max(-1.0, min(1.0, float(z[2]))))
    if tilt < LEVEL_TOLERANCE:
        return np.eye(3)
    axis = np.cross(z, np.array([0.0, 0.0, 1.0]))
    return axis_rotation(axis, tilt)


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
            Rz = axis_rotation((0, 0, 1), yaw)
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
        Rz = axis_rotation((0, 0, 1), yaw)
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


def _set_down(ctx: Motion, obj: str, plan, final_pos) -> MotionFailure | None:
    """Lower an object held by friction along the put's planned way: slower than a welded one,
    slowest over the last two pieces (5 cm), and only until it presses on what is below it
    (:func:`grasp.touchdown`). At the welded grasp's 0.28 m/s the loaf met the counter top at
    30 N and bounced out of the Sawyer's fingers within two steps."""
    q, qs = plan
    fail = ctx.move_joints(q, 0.6)
    if fail or not qs:
        return fail
    pressed = g.touchdown(ctx.k, obj)
    landed = []

    def until() -> bool:
        if pressed():
            landed.append(True)
            return True
        return False

    fail = ctx.follow(qs[:-2], FRICTION_SET_DOWN_SPEED, until=until)
    if not fail and not landed:
        fail = ctx.follow(qs[-2:], FRICTION_TOUCHDOWN_SPEED, until=until)
    return fail or ctx.settle(final_pos)


def put(ctx: Motion, receptacle: str) -> MotionFailure | None:
    """Put(receptacle): set the held object down on a free spot of the receptacle's region,
    upright, release it and leave; the object must then be found there (else ``drop``)."""
    k = ctx.k
    obj = held_object(k)
    spec = receptacle_spec(receptacle)
    fail = back_off(ctx, WORK_BACKOFF.get(receptacle, NO_BACKOFF)) or untwist(ctx)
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
    if g.weld_active(k, obj):
        fail = run_via(ctx, plan, waypoints[-1][0], speed=ctx.cfg.hand_speed * 0.8)
    else:
        fail = _set_down(ctx, obj, plan, waypoints[-1][0])
    if fail:
        return fail
    g.detach_all(k)
    k.grasped = None
    ctx.carrying = None
    ctx.held_turn = 0.0
    fail = ctx.gripper(False, 0.35)
    if fail:
        return fail
    fail = leave(ctx, receptacle, R, 0.1)
    if fail:
        return fail
    fail = ctx.wait(0.2)
    if fail:
        return fail
    if object_location(k, obj) != receptacle:
        where = object_location(k, obj)
        return MotionFailure(Violation.DROP, f"the {obj} ended up {'in ' + where if where else 'elsewhere'}, not in {receptacle}")
    return at_station_pose(ctx, spec.station)


def _roofed_holds(ctx: Motion, R: np.ndarray, offset: np.ndarray, turn: np.ndarray):
    """A top-down hold does not fit under a roof: the hand (and what it holds) is tilted to the
    frontal approach, the object's offset from the hand turning with it. Returned as
    ``(R, offset, turn)`` for each way of tilting, in the order they are tried: first with the
    fingers closing across the way in (the hand turns least), then closing along it, the hand
    turned a quarter about the vertical first. An elongated object held along the way in (the
    loaf, taken across its middle from the counter in front of it) pitches by the tilt, one end
    into the roof: on every layout the cabinet refused it so; turned a quarter first, it lies
    across the way in and stays level."""
    f, _ = base_axes(ctx)
    across, along = (R[:, 0], R[:, 1]) if abs(R[:, 0] @ f) < 0.5 else (R[:, 1], R[:, 0])
    out = []
    for closing in (across, along):
        R_new = grasp_rotation(ctx, tilted_approach(f, ROOFED_TILT), closing)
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
    ctx.allowed_geoms = support_geoms(ctx, receptacle)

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
                waypoints = reach_waypoints(ctx, receptacle, spot + offset, R, ctx.cfg.approach_height)
            with ctx.clear_of_objects(objects), ctx.roomy(roomy):
                plan = plan_via(ctx, waypoints, detour)
            if not isinstance(plan, MotionFailure):
                return plan, waypoints, R
            last = plan
        return last

    return plan_spot()
