"""The hand's frames and sizes: grasp rotations, tilted approaches, the base's forward and left
axes, and the clearances the hand needs under a roof."""

from __future__ import annotations

import math

import numpy as np

from uamcts.skills.motion import Motion

HAND_HEIGHT = 0.21  # grip site to the top of the wrist (top-down hand), for roof clearance
HAND_HEIGHT_TILTED = 0.30  # the same for a hand pitched 60 degrees down (measured with the planner's check)


def hand_height(R: np.ndarray) -> float:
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


def tilted_approach(inward: np.ndarray, tilt: float = FRONTAL_TILT) -> np.ndarray:
    """The approach direction along horizontal ``inward``, pitched ``tilt`` below the horizontal."""
    h = np.array([inward[0], inward[1], 0.0])
    h /= np.linalg.norm(h)
    a = h * math.cos(tilt) - np.array([0, 0, 1.0]) * math.sin(tilt)
    return a / np.linalg.norm(a)


def base_axes(ctx: Motion) -> tuple[np.ndarray, np.ndarray]:
    """The base's forward and left directions (horizontal unit vectors) in the world frame."""
    yaw = ctx.k.base_pose().yaw
    return np.array([math.cos(yaw), math.sin(yaw), 0.0]), np.array([-math.sin(yaw), math.cos(yaw), 0.0])


def down_rotation(ctx: Motion, closing) -> np.ndarray:
    """A top-down grasp rotation with the fingers closing along ``closing``."""
    return grasp_rotation(ctx, (0, 0, -1), closing)


def grasp_rotation(ctx: Motion, approach, closing) -> np.ndarray:
    """Grasp rotation; of the two finger orders (a parallel gripper is symmetric) the one with
    less wrist roll from the hand's present orientation."""
    closing = np.asarray(closing, float)
    _, now = ctx.hand_pose()
    a = ctx.ik.grasp_rotation(approach, closing)
    b = ctx.ik.grasp_rotation(approach, -closing)
    return a if np.trace(now.T @ a) >= np.trace(now.T @ b) else b


HAND_HALF_SPAN = 0.11  # the open hand's half length along its closing axis
HAND_HALF_WIDTH = 0.035


def axis_rotation(axis, angle: float) -> np.ndarray:
    """The rotation matrix of ``angle`` radians about ``axis`` (Rodrigues)."""
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K
