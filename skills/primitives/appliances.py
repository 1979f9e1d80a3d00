"""ToggleOn and ToggleOff: press a button, or turn a knob or a faucet's lever."""

from __future__ import annotations

import numpy as np

from uamcts.sim.geometry import rotate_z
from uamcts.domain.outcome import Violation
from uamcts.skills import grasp as g
from uamcts.skills.motion import Motion, MotionFailure
from uamcts.skills.primitives.hand import (
    axis_rotation, down_rotation, grasp_rotation, tilted_approach,
)
from uamcts.skills.primitives.handles import close_on_part, hinge_arc, part_geoms, part_of
from uamcts.skills.primitives.paths import move_via
from uamcts.skills.primitives.stations import NO_BACKOFF, WORK_BACKOFF, back_off, return_to_station

KNOB_TURN = 1.35  # radians turned for on / off
LEVER_TURN = 0.75
BUTTON_APPROACH_YAW = 0.4  # radians the hand turns away from the microwave's door to press its button


def _turn(ctx: Motion, appliance: str, on: bool) -> MotionFailure | None:
    k = ctx.k
    feature = f"{appliance}.control"
    j = k.km.joints[feature]
    part = part_of(feature)
    m = k.model
    part_R = k.data.xmat[m.jnt_bodyid[j.joint]].reshape(3, 3)
    if appliance == "microwave":  # press the button with closed fingers
        inward = part_R @ np.array([0.0, 1.0, 0.0])
        # the hand comes at the button turned BUTTON_APPROACH_YAW away from the door: square on,
        # its 20 cm width reached over the door's handle beside the panel and met it (164 N),
        # and the microwave never started
        approach = rotate_z(inward, BUTTON_APPROACH_YAW)
        R = grasp_rotation(ctx, tilted_approach(approach), np.cross(np.array([0.0, 0.0, 1.0]), approach))
        face = k.data.site_xpos[j.handle_site].copy()
        ctx.allowed_geoms = part_geoms(ctx, part)
        fail = ctx.gripper(True, 0.15) or move_via(ctx, [(face - inward * 0.08, R), (face - inward * 0.01, R)])
        if fail:
            return fail
        fail = ctx.move_hand([(face + inward * 0.014, R)], speed=0.05)
        if fail and fail.violation is not Violation.TIMEOUT:  # pressing against the stop is fine
            return fail
        fail = ctx.wait(0.1) or ctx.move_hand([(face - inward * 0.08, R)])
        ctx.allowed_geoms = set()
        return fail or ctx.home()
    backoff = WORK_BACKOFF.get(part, NO_BACKOFF)
    fail = ctx.home() or back_off(ctx, backoff)
    if fail:
        return fail
    target = KNOB_TURN if appliance.startswith("burner") else LEVER_TURN
    target = target if on else -0.02
    if appliance.startswith("burner"):
        # the knob: grasp the fin from above, turn the wrist about the knob's vertical axis
        R = down_rotation(ctx, part_R @ np.array([0.0, 1.0, 0.0]))
        q0 = float(k.data.qpos[j.qpos])

        def turn(pos, R0):
            n = max(2, int(abs(target - q0) / 0.1))
            return [(pos, axis_rotation((0, 0, 1), (target - q0) * i / n) @ R0) for i in range(1, n + 1)]

        fail = _grasp_turn_release(ctx, part, j.handle_site, R, turn, ctx.cfg.hand_speed * 0.6)
    else:
        # the faucet lever: grasp its tip from above and lift it about its hinge
        lever_dir = part_R @ np.array([0.0, -1.0, 0.0])
        R = down_rotation(ctx, np.array([-lever_dir[1], lever_dir[0], 0.0]))

        def turn(pos, R0):
            return hinge_arc(ctx, feature, target, j.handle_site, R0)

        fail = _grasp_turn_release(ctx, part, j.handle_site, R, turn, 0.2)
    if fail:
        return fail
    if backoff != NO_BACKOFF:
        return return_to_station(ctx, next(a.station for a in _appliances() if a.name == appliance))
    return None


def _grasp_turn_release(ctx: Motion, part: str, site: int, R, turn, speed) -> MotionFailure | None:
    """Grasp a control from above at ``site``, move it through ``turn(pos, R) -> waypoints``,
    let go and lift off: the knobs and the faucet lever."""
    k = ctx.k
    tip = k.data.site_xpos[site].copy()
    ctx.allowed_geoms = part_geoms(ctx, part)
    fail = ctx.gripper(False, 0.1) or move_via(ctx, [(tip + np.array([0, 0, 0.08]), R), (tip, R)], speed=0.2)
    fail = fail or close_on_part(ctx, part)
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
    from uamcts.domain.vocabulary import APPLIANCES

    return APPLIANCES


def toggle_on(ctx: Motion, appliance: str) -> MotionFailure | None:
    """Switch ``appliance`` on: press its button, or turn its knob or lever."""
    return _turn(ctx, appliance, True)


def toggle_off(ctx: Motion, appliance: str) -> MotionFailure | None:
    """Switch ``appliance`` off: press its button, or turn its knob or lever back."""
    return _turn(ctx, appliance, False)
