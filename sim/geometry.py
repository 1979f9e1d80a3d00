"""Small rigid-transform helpers shared by the scene builder, detectors and skills."""

from __future__ import annotations

import math

import numpy as np


def yaw_quat(yaw: float) -> np.ndarray:
    """Quaternion (w, x, y, z) of a rotation about +z."""
    return np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])


def rotate_z(vec, yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    x, y, z = vec
    return np.array([c * x - s * y, s * x + c * y, z])


def yaw_matrix(yaw: float) -> np.ndarray:
    """The 3x3 rotation about +z."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def wrap_angle(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


class Pose2D:
    """A planar pose (x, y, yaw): where a module or the robot base stands."""

    __slots__ = ("x", "y", "yaw")

    def __init__(self, x: float, y: float, yaw: float):
        self.x, self.y, self.yaw = float(x), float(y), float(yaw)

    def apply(self, local) -> np.ndarray:
        """Map a point from this pose's frame to the world."""
        p = rotate_z(local, self.yaw)
        return p + np.array([self.x, self.y, 0.0])

    def compose_yaw(self, local_yaw: float) -> float:
        return wrap_angle(self.yaw + local_yaw)

    def as_array(self) -> np.ndarray:
        return np.array([self.x, self.y, self.yaw])

    def __repr__(self) -> str:
        return f"Pose2D({self.x:.3f}, {self.y:.3f}, {self.yaw:.3f})"


def points_in_box(points: np.ndarray, center: np.ndarray, xmat: np.ndarray, half: np.ndarray):
    """Which points lie inside an oriented box (site frame: center, 3x3 rotation, half sizes)."""
    # called every few physics steps by the object-state rules: the method forms of the
    # reductions (numpy's function forms add a few microseconds of dispatch)
    if not (isinstance(points, np.ndarray) and points.ndim == 2):
        points = np.atleast_2d(points)
    local = (points - center) @ xmat.reshape(3, 3)
    return (np.abs(local) <= half).all(axis=-1)
