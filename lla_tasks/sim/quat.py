"""Batched quaternion and rotation helpers for the tracking environment (numpy).

Conventions (MuJoCo's): quaternions are ``(..., 4)`` arrays ordered ``w, x, y, z``, unit
norm, active rotations; ``quat_rotate(q, v)`` maps a vector from the body frame to the world
frame, ``quat_rotate_inv`` the other way. World is Z-up. Every function broadcasts over the
leading axes. The Hamilton product and the conjugate are the project's one implementation
in :mod:`lla_tasks.motion.rotations` (same convention), re-exported here.
"""

from __future__ import annotations

import numpy as np

from lla_tasks.motion.rotations import quat_conjugate as quat_conj
from lla_tasks.motion.rotations import quat_mul, quat_yaw

__all__ = [
    "cross",
    "quat_mul",
    "quat_conj",
    "quat_rotate",
    "quat_rotate_inv",
    "quat_to_mat",
    "quat_angle",
    "quat_error_angle",
    "quat_to_rot6d",
    "yaw_quat",
    "quat_from_axis_angle",
    "quat_log",
    "angular_velocity_fd",
]


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the last axis (size 3), broadcasting; faster than ``np.cross``."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors ``v (..., 3)`` by unit quaternions ``q (..., 4)`` (body → world)."""
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * cross(u, v)
    return v + w * t + cross(u, t)


def quat_rotate_inv(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors ``v (..., 3)`` by the inverse of ``q (..., 4)`` (world → body)."""
    return quat_rotate(quat_conj(q), v)


def quat_to_mat(q: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` of unit quaternions ``(..., 4)``."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=-2,
    )


def quat_angle(q: np.ndarray) -> np.ndarray:
    """Rotation angle in radians, in [0, π], of unit quaternions ``(..., 4)`` → ``(...)``."""
    vec = np.linalg.norm(q[..., 1:], axis=-1)
    return 2.0 * np.arctan2(vec, np.abs(q[..., 0]))


def quat_error_angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle in radians of the rotation taking ``b`` to ``a`` (the geodesic distance)."""
    return quat_angle(quat_mul(a, quat_conj(b)))


def quat_to_rot6d(q: np.ndarray) -> np.ndarray:
    """The first two columns of the rotation matrix, flattened: ``(..., 4)`` → ``(..., 6)``."""
    m = quat_to_mat(q)
    return m[..., :, :2].reshape(*q.shape[:-1], 6)


def yaw_quat(q: np.ndarray) -> np.ndarray:
    """The heading (rotation about world Z) part of ``q``: ``(..., 4)`` → ``(..., 4)``."""
    yaw = quat_yaw(q)
    out = np.zeros(q.shape)
    out[..., 0] = np.cos(0.5 * yaw)
    out[..., 3] = np.sin(0.5 * yaw)
    return out


def quat_from_axis_angle(axis: np.ndarray, angle: np.ndarray | float) -> np.ndarray:
    """Unit quaternion of a rotation by ``angle`` (rad) about unit ``axis (..., 3)``."""
    axis = np.asarray(axis, dtype=float)
    half = 0.5 * np.asarray(angle, dtype=float)[..., None]
    return np.concatenate([np.cos(half), np.sin(half) * axis], axis=-1)


def quat_log(q: np.ndarray) -> np.ndarray:
    """Rotation vector (axis × angle, rad) of unit quaternions ``(..., 4)`` → ``(..., 3)``.

    The quaternion is first put in the ``w >= 0`` hemisphere, so the angle is in [0, π].
    """
    q = np.where(q[..., :1] < 0.0, -q, q)
    vec = q[..., 1:]
    s = np.linalg.norm(vec, axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, q[..., :1])
    scale = np.where(s > 1e-9, angle / np.maximum(s, 1e-12), 2.0)
    return vec * scale


def angular_velocity_fd(quat: np.ndarray, dt: float) -> np.ndarray:
    """World-frame angular velocity (rad/s) of an orientation track by central differences.

    Args:
        quat: ``(T, ..., 4)`` orientations sampled every ``dt`` seconds, ``T >= 2``.
        dt: Sample period (s).

    Returns:
        ``(T, ..., 3)``: ``ω_t = log(q_{t+1} ⊗ q_{t-1}⁻¹) / (2 dt)``, one-sided at the ends.
    """
    nxt = np.concatenate([quat[1:], quat[-1:]], axis=0)
    prv = np.concatenate([quat[:1], quat[:-1]], axis=0)
    span = np.full(quat.shape[0], 2.0 * dt)
    span[0] = span[-1] = dt
    span = span.reshape(-1, *([1] * (quat.ndim - 1)))
    return quat_log(quat_mul(nxt, quat_conj(prv))) / span
