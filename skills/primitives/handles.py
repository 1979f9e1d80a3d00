"""Fixture parts the hand works (door and drawer handles, knobs, levers, buttons): their geoms,
the grasp closed on them, and the arcs they turn along."""

from __future__ import annotations

import numpy as np

from uamcts.domain.outcome import Violation
from uamcts.skills import grasp as g
from uamcts.skills.motion import Motion, MotionFailure
from uamcts.skills.primitives.hand import axis_rotation


def part_of(feature: str) -> str:
    """The fixture part a joint moves (``"fridge.joint"`` -> ``"fridge_door"``)."""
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


def part_geoms(ctx: Motion, part: str) -> set[int]:
    """The geom ids of a part's root body: the contact the hand is allowed to make."""
    m = ctx.k.model
    body = m.body(f"{part}_root").id
    return {gid for gid in range(m.ngeom) if m.geom_bodyid[gid] == body}


def close_on_part(ctx: Motion, part: str) -> MotionFailure | None:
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


def hinge_arc(ctx: Motion, feature: str, target: float, handle_site: int, R0: np.ndarray):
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
        Rq = axis_rotation(axis, (target - q0) * i / n)
        out.append((pivot + Rq @ (handle - pivot), Rq @ R0))
    return out
