"""mink's frame-task arithmetic on plain arrays, without its Lie-group objects.

An IK iteration asks mink for a frame task's error and Jacobian: a dozen ``SO3``/``SE3``
objects built and dropped, each operation dispatched through ``isinstance`` checks. That
bookkeeping, not the arithmetic, was most of an IK solve (and an IK solve about a third of a
manipulation primitive's wall time). These functions do mink 0.0.5's arithmetic in the same
order, on quaternions (w, x, y, z) and translations: the same numbers to the bit, so the robot
moves exactly as before (``tests/skills/test_ik_kernels.py`` compares them with mink's own on
random poses, both Taylor branches included; a mink whose arithmetic differs fails there).
"""

from __future__ import annotations

import mujoco
import numpy as np

_EPS = 1e-10  # mink's get_epsilon(float64)
_INVERT = np.array([1.0, -1.0, -1.0, -1.0])
_EYE3 = np.eye(3)  # every use below makes a new array of it
_EYE3.setflags(write=False)


def _blocks(top_left, top_right, bottom_right) -> np.ndarray:
    """np.block([[a, b], [0, d]]) for 3x3 blocks (a copy of each: the same numbers, without
    np.block's shape checks)."""
    out = np.zeros((6, 6))
    out[:3, :3] = top_left
    out[:3, 3:] = top_right
    out[3:, 3:] = bottom_right
    return out


def skew(x: np.ndarray) -> np.ndarray:
    wx, wy, wz = x
    return np.array([[0.0, -wz, wy], [wz, 0.0, -wx], [-wy, wx, 0.0]], dtype=x.dtype)


def quat_from_matrix(matrix: np.ndarray) -> np.ndarray:
    wxyz = np.zeros(4, dtype=np.float64)
    mujoco.mju_mat2Quat(wxyz, matrix.ravel())
    return wxyz


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    res = np.empty(4, dtype=np.float64)
    mujoco.mju_mulQuat(res, a, b)
    return res


def quat_apply(wxyz: np.ndarray, v: np.ndarray) -> np.ndarray:
    """SO3.apply: the vector as a pure quaternion, conjugated."""
    padded = np.concatenate([np.zeros(1, dtype=np.float64), v])
    return quat_multiply(quat_multiply(wxyz, padded), wxyz * _INVERT)[1:]


def pose_inverse(wxyz: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    r_inv = wxyz * _INVERT
    return r_inv, -quat_apply(r_inv, t)


def pose_multiply(qa, ta, qb, tb) -> tuple[np.ndarray, np.ndarray]:
    return quat_multiply(qa, qb), quat_apply(qa, tb) + ta


def so3_log(wxyz: np.ndarray) -> np.ndarray:
    w = wxyz[0]
    norm_sq = wxyz[1:] @ wxyz[1:]
    use_taylor = norm_sq < _EPS
    norm_safe = 1.0 if use_taylor else np.sqrt(norm_sq)
    w_safe = w if use_taylor else 1.0
    atan_n_over_w = np.arctan2(-norm_safe if w < 0 else norm_safe, abs(w))
    if use_taylor:
        atan_factor = 2.0 / w_safe - 2.0 / 3.0 * norm_sq / w_safe**3
    elif abs(w) < _EPS:
        scl = 1.0 if w > 0.0 else -1.0
        atan_factor = scl * np.pi / norm_safe
    else:
        atan_factor = 2.0 * atan_n_over_w / norm_safe
    return atan_factor * wxyz[1:]


def se3_log(wxyz: np.ndarray, t: np.ndarray) -> np.ndarray:
    omega = so3_log(wxyz)
    theta_squared = omega @ omega
    use_taylor = theta_squared < _EPS
    skew_omega = skew(omega)
    theta_squared_safe = 1.0 if use_taylor else theta_squared
    theta_safe = np.sqrt(theta_squared_safe)
    half_theta_safe = 0.5 * theta_safe
    skew_omega_norm = skew_omega @ skew_omega
    if use_taylor:
        v_inv = _EYE3 - 0.5 * skew_omega + skew_omega_norm / 12.0
    else:
        v_inv = (_EYE3 - 0.5 * skew_omega
                 + (1.0 - theta_safe * np.cos(half_theta_safe) / (2.0 * np.sin(half_theta_safe)))
                 / theta_squared_safe * skew_omega_norm)
    return np.concatenate([v_inv @ t, omega])


def _so3_ljacinv(other: np.ndarray) -> np.ndarray:
    theta = np.sqrt(other @ other)
    if theta < _EPS:
        t2 = theta**2
        a = (1.0 / 12.0) * (1.0 + t2 / 60.0 * (1.0 + t2 / 42.0 * (1.0 + t2 / 40.0)))
    else:
        a = (1.0 / theta**2) * (1.0 - (theta * np.sin(theta) / (2.0 * (1.0 - np.cos(theta)))))
    skew_other = skew(other)
    return _EYE3 - 0.5 * skew_other + a * (skew_other @ skew_other)


def _get_q(c: np.ndarray) -> np.ndarray:
    theta_sq = c[3:] @ c[3:]
    a = 0.5
    if theta_sq < _EPS:
        b = (1.0 / 6.0) + (1.0 / 120.0) * theta_sq
        cc = -(1.0 / 24.0) + (1.0 / 720.0) * theta_sq
        d = -(1.0 / 60.0)
    else:
        theta = np.sqrt(theta_sq)
        sin_theta, cos_theta = np.sin(theta), np.cos(theta)
        b = (theta - sin_theta) / (theta_sq * theta)
        cc = (1.0 - theta_sq / 2.0 - cos_theta) / (theta_sq * theta_sq)
        d = ((2) * theta - (3) * sin_theta + theta * cos_theta) / ((2) * theta_sq * theta_sq * theta)
    v, w = skew(c[:3]), skew(c[3:])
    vw = v @ w
    wv = vw.T
    wvw = wv @ w
    vww = vw @ w
    return +a * v + b * (wv + vw + wvw) - cc * (vww - vww.T - 3 * wvw) + d * (wvw @ w + w @ wvw)


def se3_ljacinv(other: np.ndarray) -> np.ndarray:
    theta = other[3:]
    if theta @ theta < _EPS:
        return np.eye(6)
    q = _get_q(other)
    j_inv = _so3_ljacinv(theta)
    return _blocks(j_inv, -j_inv @ q @ j_inv, j_inv)


def se3_jlog(wxyz: np.ndarray, t: np.ndarray) -> np.ndarray:
    """MatrixLieGroup.jlog: the right Jacobian inverse at the pose's log."""
    return se3_ljacinv(-se3_log(wxyz, t))


def body_jacobian_adjoint(xmat: np.ndarray) -> np.ndarray:
    """Configuration.get_frame_jacobian's A[T_fw]: the adjoint of the frame's inverse rotation."""
    r_inv = quat_from_matrix(xmat.reshape(3, 3)) * _INVERT
    mat = np.zeros(9, dtype=np.float64)
    mujoco.mju_quat2Mat(mat, r_inv)
    r = mat.reshape(3, 3)
    return _blocks(r, skew(np.zeros(3)) @ r, r)


__all__ = ["body_jacobian_adjoint", "pose_inverse", "pose_multiply", "quat_from_matrix",
           "se3_jlog", "se3_log"]
