"""The cameras a mobile manipulator carries: a head camera on the base and the eye-in-hand camera.

``RobotCameras.capture()`` renders both as RGB-D (uint8 RGB and metric depth in one pass per
view) at a size two CPU cores afford (96 px by default). The head camera is placed from the base
pose (odometry) as if it were bolted to the base: it is a camera the robot carries, not one in the
room. The wrist camera is robosuite's ``robot0_eye_in_hand``.

The cameras render a copy of the kitchen's model in which the robot's detailed visual meshes
(412 thousand vertices) are replaced by its own collision hulls, drawn grey: the robot sees its
arm as a plain shape, and a software-rendered capture of both cameras takes a sixth of the time
(30 ms against 176 ms, measured back to back on a 2-core machine). The copy never steps; the colours the simulation writes into the
live model (the mug's dirt, the water, a burner's glow, the episode's fixture colours) are copied
into it before every capture.

Domain randomisation (:class:`Randomisation`) acts on the rendered scene only: lights, colours
and camera poses are changed in the ``MjvScene`` after it is built from the model, so the physics
model, the object-state indicators it carries and every simulated outcome stay untouched.

``segmentation=True`` also returns, per view, each pixel's model geom id (-1 for none). It is
used to label training data (which entity is visible) and is a simulator fact: nothing the agent
runs on reads it.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import mujoco
import numpy as np

from uamcts.errors import ConfigError

VIEWS: tuple[str, ...] = ("head", "wrist")
WRIST_CAMERA = "robot0_eye_in_hand"
DEFAULT_SIZE = 96
#: the head camera on the base, in the base frame: (forward, left, up) of the lens, and the point
#: it looks at. 1.55 m is a mobile manipulator's head height; it looks down over the arm at the
#: counter and into the fixture in front of the station.
HEAD_MOUNT = (-0.25, 0.35, 1.75)
HEAD_TARGET = (0.90, -0.10, 0.80)
HEAD_FOVY = 75.0
#: depth beyond this (metres) is clipped: nothing the robot acts on is farther
MAX_DEPTH = 4.0
#: a robot visual mesh with more vertices than this is drawn as its collision hull instead
DETAILED_MESH_VERTICES = 1500
ROBOT_HULL_RGBA = (0.78, 0.78, 0.80, 1.0)


@dataclass(frozen=True)
class Randomisation:
    """How much the rendered scene varies (all zero: the nominal scene)."""

    light: float = 0.0  # relative change of light intensity (0.3: 70%..130%)
    colour: float = 0.0  # per-geom RGB jitter (absolute, 0..1 scale)
    camera_pos: float = 0.0  # metres of camera position jitter
    camera_angle: float = 0.0  # radians of camera direction jitter

    @classmethod
    def training(cls) -> "Randomisation":
        """The randomisation the shipped perception model was trained with."""
        return cls(light=0.35, colour=0.12, camera_pos=0.02, camera_angle=0.03)

    @property
    def active(self) -> bool:
        return any((self.light, self.colour, self.camera_pos, self.camera_angle))


@dataclass
class Frames:
    """One capture: per view, RGB (uint8[H, W, 3]), depth (float32[H, W], metres) and, when
    asked for, segmentation (int32[H, W], model geom id or -1)."""

    rgb: dict[str, np.ndarray]
    depth: dict[str, np.ndarray]
    segmentation: dict[str, np.ndarray] | None = None


def camera_model(model: mujoco.MjModel, robot_bodies) -> tuple[mujoco.MjModel, np.ndarray]:
    """A copy of ``model`` for the robot's cameras (the robot's detailed meshes drawn as its
    collision hulls), and the mask of the geoms whose colour follows the live model."""
    import copy

    m = copy.deepcopy(model)
    on_robot = np.isin(m.geom_bodyid, np.asarray(robot_bodies))
    mesh = m.geom_type == mujoco.mjtGeom.mjGEOM_MESH
    verts = np.where(mesh, m.mesh_vertnum[np.clip(m.geom_dataid, 0, None)], 0)
    detailed = on_robot & mesh & (m.geom_group != 0) & (verts > DETAILED_MESH_VERTICES)
    hull_bodies = np.unique(m.geom_bodyid[detailed])
    hulls = np.isin(m.geom_bodyid, hull_bodies) & (m.geom_group == 0)
    m.geom_rgba[detailed, 3] = 0.0  # a geom of alpha 0 is not drawn
    m.geom_group[hulls] = 1
    m.geom_rgba[hulls] = ROBOT_HULL_RGBA
    return m, ~(detailed | hulls)


def _rotate(v: np.ndarray, axis: np.ndarray, angle: float) -> np.ndarray:
    axis = axis / (np.linalg.norm(axis) + 1e-12)
    return (v * math.cos(angle) + np.cross(axis, v) * math.sin(angle)
            + axis * np.dot(axis, v) * (1 - math.cos(angle)))


class RobotCameras:
    """Offscreen RGB-D rendering of the robot's cameras in one kitchen (keeps its GL context)."""

    def __init__(self, kitchen, size: int = DEFAULT_SIZE):
        if not 16 <= int(size) <= 512:
            raise ConfigError(f"camera size must be between 16 and 512 pixels, got {size}")
        os.environ.setdefault("MUJOCO_GL", "egl")
        self.kitchen = kitchen
        self.size = int(size)
        m, self._kept = camera_model(kitchen.model, kitchen.km.robot.robot_bodies)
        self._model = m
        m.vis.global_.offwidth = max(m.vis.global_.offwidth, self.size)
        m.vis.global_.offheight = max(m.vis.global_.offheight, self.size)
        self._gl = mujoco.GLContext(self.size, self.size)
        self._gl.make_current()
        self._ctx = mujoco.MjrContext(m, mujoco.mjtFontScale.mjFONTSCALE_150)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._ctx)
        self._scene = mujoco.MjvScene(m, maxgeom=10000)
        self._option = mujoco.MjvOption()
        self._option.geomgroup[0] = 0  # robosuite's collision duplicates
        self._option.sitegroup[:] = 0
        self._rect = mujoco.MjrRect(0, 0, self.size, self.size)
        self._wrist = m.camera(WRIST_CAMERA).id
        extent = m.stat.extent
        self._near = m.vis.map.znear * extent
        self._far = m.vis.map.zfar * extent
        self._rgb = np.zeros((self.size, self.size, 3), dtype=np.uint8)
        self._zbuf = np.zeros((self.size, self.size), dtype=np.float32)

    # -- cameras ----------------------------------------------------------------------------
    def _head_camera(self, base=None) -> mujoco.MjvCamera:
        base = base if base is not None else self.kitchen.base_pose()
        c, s = math.cos(base.yaw), math.sin(base.yaw)

        def world(local):
            f, l, u = local
            return np.array([base.x + c * f - s * l, base.y + s * f + c * l, u])

        eye, target = world(HEAD_MOUNT), world(HEAD_TARGET)
        d = target - eye
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        cam.lookat[:] = target
        cam.distance = float(np.linalg.norm(d))
        cam.azimuth = math.degrees(math.atan2(d[1], d[0]))
        cam.elevation = math.degrees(math.atan2(d[2], math.hypot(d[0], d[1])))
        return cam

    def _update(self, view: str, rng: np.random.Generator | None, rand: Randomisation,
                segmentation: bool, head_pose=None) -> None:
        m, data = self._model, self.kitchen.data
        if view == "head":
            cam = self._head_camera(head_pose)
        elif view == "wrist":
            cam = mujoco.MjvCamera()
            cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
            cam.fixedcamid = self._wrist
        else:
            raise ConfigError(f"unknown view {view!r}; valid: {', '.join(VIEWS)}")
        scn = self._scene
        mujoco.mjv_updateScene(m, data, self._option, None, cam, mujoco.mjtCatBit.mjCAT_ALL, scn)
        scn.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        scn.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        scn.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = segmentation
        scn.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = segmentation
        if view == "head":
            # a wider lens than the model's global field of view: the frustum is set directly
            top = self._near * math.tan(math.radians(HEAD_FOVY) / 2)
            for i in range(2):
                gc = scn.camera[i]
                gc.frustum_near, gc.frustum_far = self._near, self._far
                gc.frustum_top, gc.frustum_bottom = top, -top
                gc.frustum_width, gc.frustum_center = top, 0.0
        if rng is not None and rand.active:
            self._randomise(rng, rand)

    def _randomise(self, rng: np.random.Generator, rand: Randomisation) -> None:
        scn = self._scene
        if rand.camera_pos or rand.camera_angle:
            dp = rng.normal(0.0, rand.camera_pos, 3)
            axis = rng.normal(size=3)
            angle = float(rng.normal(0.0, rand.camera_angle))
            for i in range(2):
                gc = scn.camera[i]
                gc.pos[:] = np.asarray(gc.pos) + dp
                gc.forward[:] = _rotate(np.asarray(gc.forward), axis, angle)
                gc.up[:] = _rotate(np.asarray(gc.up), axis, angle)
        if rand.light:
            gain = float(np.clip(1.0 + rng.uniform(-rand.light, rand.light), 0.2, 2.0))
            for i in range(scn.nlight):
                light = scn.lights[i]
                light.diffuse[:] = np.clip(np.asarray(light.diffuse) * gain, 0, 1)
                light.ambient[:] = np.clip(np.asarray(light.ambient) * gain, 0, 1)
        if rand.colour:
            n = scn.ngeom
            jitter = rng.uniform(-rand.colour, rand.colour, (n, 3)).astype(np.float32)
            for i in range(n):
                g = scn.geoms[i]
                rgba = np.asarray(g.rgba)
                if rgba[3] <= 0.0:
                    continue  # invisible indicators stay invisible: their alpha is the state
                g.rgba[:3] = np.clip(rgba[:3] + jitter[i], 0.0, 1.0)

    def _render(self) -> tuple[np.ndarray, np.ndarray]:
        mujoco.mjr_render(self._rect, self._scene, self._ctx)
        mujoco.mjr_readPixels(self._rgb, self._zbuf, self._rect, self._ctx)
        rgb = np.flipud(self._rgb).copy()
        z = np.flipud(self._zbuf)
        near, far = self._near, self._far
        depth = near / (1.0 - z * (1.0 - near / far))
        return rgb, np.minimum(depth, MAX_DEPTH).astype(np.float32)

    def _segment(self) -> np.ndarray:
        mujoco.mjr_render(self._rect, self._scene, self._ctx)
        mujoco.mjr_readPixels(self._rgb, None, self._rect, self._ctx)
        ids = np.flipud(self._rgb).astype(np.int32)
        seg = ids[..., 0] + (ids[..., 1] << 8) + (ids[..., 2] << 16) - 1
        scn = self._scene
        lookup = np.full(scn.ngeom + 1, -1, dtype=np.int32)
        for i in range(scn.ngeom):
            g = scn.geoms[i]
            if g.objtype == mujoco.mjtObj.mjOBJ_GEOM:
                lookup[i] = g.objid
        seg = np.where((seg >= 0) & (seg < scn.ngeom), seg, scn.ngeom)
        return lookup[seg]

    def capture(self, views: tuple[str, ...] = VIEWS, rng: np.random.Generator | None = None,
                randomisation: Randomisation = Randomisation(), segmentation: bool = False,
                head_pose=None) -> Frames:
        """Render ``views`` now. ``rng`` and ``randomisation``: a randomised rendering (one draw
        per view); ``segmentation``: also each pixel's geom id (training labels only);
        ``head_pose``: the base pose the head camera is placed from (default: where the base
        is; a station's pose for the survey before an episode)."""
        self._gl.make_current()
        live = self.kitchen.model.geom_rgba
        self._model.geom_rgba[self._kept] = live[self._kept]
        rgb, depth, seg = {}, {}, {} if segmentation else None
        for v in views:
            if segmentation:
                state = None if rng is None else rng.bit_generator.state
                self._update(v, rng, randomisation, True, head_pose)
                seg[v] = self._segment()
                if state is not None:  # the same camera draw for the image as for its labels
                    rng.bit_generator.state = state
            self._update(v, rng, randomisation, False, head_pose)
            rgb[v], depth[v] = self._render()
        return Frames(rgb, depth, seg)

    def close(self) -> None:
        if self._gl is not None:
            self._gl.make_current()
            self._ctx.free()
            self._gl.free()
            self._gl = None

    def __enter__(self) -> "RobotCameras":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


__all__ = ["DEFAULT_SIZE", "Frames", "Randomisation", "RobotCameras", "VIEWS"]
