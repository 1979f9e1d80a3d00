"""Headless rendering of the kitchen (MUJOCO_GL=egl or osmesa; see the README).

Cameras: ``overview`` (the whole kitchen from the aisle side), ``topdown`` (plan view), and the
robot's own ``robotview`` and ``eye_in_hand`` from robosuite's robot model.
"""

from __future__ import annotations

import os

import mujoco
import numpy as np

from uamcts.errors import ConfigError, UnknownNameError

CAMERAS: dict[str, str] = {
    "overview": "overview",
    "follow": "",  # a free camera behind the robot's shoulder, looking at its workspace
    "topdown": "topdown",
    "robotview": "robot0_robotview",
    "eye_in_hand": "robot0_eye_in_hand",
}
DEFAULT_CAMERA = "overview"
MAX_SIZE = 2048


def camera_id(model: mujoco.MjModel, camera: str) -> int:
    if camera not in CAMERAS:
        raise UnknownNameError("camera", camera, CAMERAS)
    if not CAMERAS[camera]:
        return -1
    return model.camera(CAMERAS[camera]).id


def follow_camera(kitchen) -> mujoco.MjvCamera:
    import math

    base = kitchen.base_pose()
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    ahead = 0.45
    cam.lookat[:] = (base.x + ahead * math.cos(base.yaw), base.y + ahead * math.sin(base.yaw), 1.0)
    cam.distance = 2.0
    cam.azimuth = math.degrees(base.yaw) - 35  # the camera looks along the robot, from behind
    cam.elevation = -28
    return cam


class KitchenRenderer:
    """Reusable offscreen renderer for one Kitchen; keeps its GL context between frames."""

    def __init__(self, kitchen, width: int = 128, height: int | None = None, shadows: bool = False):
        height = height or width
        if not (8 <= width <= MAX_SIZE and 8 <= height <= MAX_SIZE):
            raise ConfigError(f"image size must be between 8 and {MAX_SIZE} pixels, got {width}x{height}")
        os.environ.setdefault("MUJOCO_GL", "egl")
        self.kitchen = kitchen
        m = kitchen.model
        m.vis.global_.offwidth = max(m.vis.global_.offwidth, width)
        m.vis.global_.offheight = max(m.vis.global_.offheight, height)
        self._renderer = mujoco.Renderer(m, height=height, width=width)
        self._option = mujoco.MjvOption()
        self._option.geomgroup[0] = 0  # robosuite puts collision duplicates in group 0
        self._option.sitegroup[:] = 0
        self.shadows = shadows

    def render(self, camera: str = DEFAULT_CAMERA) -> np.ndarray:
        cam = camera_id(self.kitchen.model, camera)
        if cam < 0:
            cam = follow_camera(self.kitchen)
        self._renderer.update_scene(self.kitchen.data, camera=cam, scene_option=self._option)
        scn = self._renderer.scene
        scn.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = self.shadows
        scn.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        return self._renderer.render().copy()

    def close(self) -> None:
        self._renderer.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def save_png(image: np.ndarray, path) -> None:
    import imageio.v3 as iio

    iio.imwrite(path, image)
