"""Rotation maths on numpy arrays: unit quaternions, rotation matrices and the 6D representation.

Conventions used throughout:

- Quaternions are ``(..., 4)`` arrays ordered **(w, x, y, z)** (scalar first), Hamilton product,
  acting on column vectors: ``quat_rotate(q, v) = q v q*``. ``quat_mul(q, r)`` is the rotation
  "first ``r``, then ``q``", the same as ``quat_to_matrix(q) @ quat_to_matrix(r)``.
- Rotation matrices are ``(..., 3, 3)`` and act on column vectors, ``v' = R @ v``.
- The 6D ("continuous 6D", Zhou et al. 2019) representation of a matrix is its first two
  **columns** concatenated, ``(R[:, 0], R[:, 1])`` → ``(..., 6)``, the layout HumanML3D stores.
- Angles are radians. All functions broadcast over leading dimensions and return float64 unless
  stated; none of them mutates its inputs.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "quat_identity",
    "quat_mul",
    "quat_conjugate",
    "quat_inv",
    "quat_normalize",
    "quat_rotate",
    "quat_from_axis_angle",
    "quat_between",
    "quat_yaw",
    "quat_fix",
    "quat_to_matrix",
    "matrix_to_quat",
    "matrix_to_rot6d",
    "rot6d_to_matrix",
    "quat_to_rot6d",
    "rot6d_to_quat",
]

_EPS = 1e-12


def quat_identity(shape: tuple[int, ...] = ()) -> np.ndarray:
    """Identity quaternions ``(*shape, 4)`` = (1, 0, 0, 0)."""
    q = np.zeros((*shape, 4))
    q[..., 0] = 1.0
    return q


def quat_mul(q: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Hamilton product ``q r`` of ``(..., 4)`` quaternions (broadcasting): ``r``, then ``q``."""
    q = np.asarray(q, dtype=np.float64)
    r = np.asarray(r, dtype=np.float64)
    w1, x1, y1, z1 = np.moveaxis(q, -1, 0)
    w2, x2, y2, z2 = np.moveaxis(r, -1, 0)
    return np.stack(
        (
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ),
        axis=-1,
    )


def quat_conjugate(q: np.ndarray) -> np.ndarray:
    """Conjugate ``(w, -x, -y, -z)`` of ``(..., 4)`` quaternions (inverse of a unit quaternion)."""
    out = np.array(q, dtype=np.float64, copy=True)
    out[..., 1:] *= -1.0
    return out


def quat_inv(q: np.ndarray) -> np.ndarray:
    """Multiplicative inverse ``q* / |q|²`` of ``(..., 4)`` non-zero quaternions."""
    q = np.asarray(q, dtype=np.float64)
    return quat_conjugate(q) / np.sum(q * q, axis=-1, keepdims=True)


def quat_normalize(q: np.ndarray) -> np.ndarray:
    """Scale ``(..., 4)`` quaternions to unit norm."""
    q = np.asarray(q, dtype=np.float64)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate ``(..., 3)`` vectors by ``(..., 4)`` unit quaternions (broadcasting): ``q v q*``.

    Returns:
        ``(..., 3)`` rotated vectors.
    """
    q = np.asarray(q, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    qv = q[..., 1:]  # (..., 3)
    uv = np.cross(qv, v)
    uuv = np.cross(qv, uv)
    return v + 2.0 * (q[..., :1] * uv + uuv)


def quat_from_axis_angle(axis: np.ndarray, angle: np.ndarray | float) -> np.ndarray:
    """Quaternions ``(..., 4)`` rotating by ``angle`` (radians, right-hand rule) about ``axis``.

    Args:
        axis: ``(..., 3)`` rotation axes (normalised here; must be non-zero).
        angle: ``(...)`` angles in radians.
    """
    axis = np.asarray(axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    half = 0.5 * np.asarray(angle, dtype=np.float64)[..., None]  # (..., 1)
    xyz = np.sin(half) * axis  # (..., 3)
    return np.concatenate((np.broadcast_to(np.cos(half), (*xyz.shape[:-1], 1)), xyz), axis=-1)


def quat_between(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The smallest rotation taking direction ``u`` to direction ``v``, as unit ``(..., 4)``.

    Equal to HumanML3D's ``qbetween`` (``w = |u||v| + dot(u, v)``, ``xyz = cross(u, v)``,
    normalised; so ``w >= 0``) wherever that is defined. For antiparallel ``u``, ``v`` (where
    ``qbetween`` gives NaN) it returns a half turn about an axis perpendicular to ``u``.

    Args:
        u: ``(..., 3)`` non-zero source directions (need not be unit length).
        v: ``(..., 3)`` non-zero target directions.
    """
    u = np.asarray(u, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    u, v = np.broadcast_arrays(u, v)
    w = np.sqrt(np.sum(u * u, axis=-1) * np.sum(v * v, axis=-1)) + np.sum(u * v, axis=-1)
    q = np.concatenate((w[..., None], np.cross(u, v)), axis=-1)  # (..., 4)
    norm = np.linalg.norm(q, axis=-1)
    scale = np.sqrt(np.sum(u * u, axis=-1) * np.sum(v * v, axis=-1))
    degenerate = norm <= 1e-9 * np.maximum(scale, _EPS)
    if np.any(degenerate):
        ud = u[degenerate]  # (k, 3)
        # Cross with the basis axis least aligned with u gives a perpendicular axis.
        basis = np.eye(3)[np.argmin(np.abs(ud), axis=-1)]
        perp = np.cross(ud, basis)
        q[degenerate] = np.concatenate((np.zeros((len(ud), 1)), perp), axis=-1)
        norm = np.linalg.norm(q, axis=-1)
    return q / norm[..., None]


def quat_yaw(q: np.ndarray) -> np.ndarray:
    """Heading (rad, about world Z) of unit quaternions ``(..., 4)`` → ``(...)``: the yaw of
    the rotated x axis in ZYX Euler angles, in (−π, π]."""
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def quat_fix(q: np.ndarray) -> np.ndarray:
    """Flip signs along axis 0 so consecutive quaternions have a non-negative dot product.

    Args:
        q: ``(T, ..., 4)`` quaternion sequences (time first).

    Returns:
        ``(T, ..., 4)`` the same rotations, sign-continuous in time (``q[0]`` unchanged).
    """
    q = np.asarray(q, dtype=np.float64)
    flips = np.sum(q[1:] * q[:-1], axis=-1) < 0  # (T-1, ...)
    sign = np.where(np.cumsum(flips, axis=0) % 2 == 1, -1.0, 1.0)
    out = q.copy()
    out[1:] *= sign[..., None]
    return out


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` of ``(..., 4)`` quaternions (normalised here)."""
    q = np.asarray(q, dtype=np.float64)
    w, x, y, z = np.moveaxis(q, -1, 0)
    s = 2.0 / np.sum(q * q, axis=-1)
    rows = (
        (1 - s * (y * y + z * z), s * (x * y - z * w), s * (x * z + y * w)),
        (s * (x * y + z * w), 1 - s * (x * x + z * z), s * (y * z - x * w)),
        (s * (x * z - y * w), s * (y * z + x * w), 1 - s * (x * x + y * y)),
    )
    return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)


def matrix_to_quat(m: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(..., 4)`` with ``w >= 0`` of ``(..., 3, 3)`` rotation matrices.

    Uses the numerically stable branch (largest of ``w, x, y, z``) per matrix.
    """
    m = np.asarray(m, dtype=np.float64)
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    # 4 * (w², x², y², z²), clipped against round-off.
    sq = np.stack(
        (1 + m00 + m11 + m22, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22),
        axis=-1,
    )
    sq = np.sqrt(np.clip(sq, 0.0, None))  # (..., 4) = 2|w|, 2|x|, 2|y|, 2|z|
    d21, d02, d10 = (
        m[..., 2, 1] - m[..., 1, 2],
        m[..., 0, 2] - m[..., 2, 0],
        m[..., 1, 0] - m[..., 0, 1],
    )
    s01, s02, s12 = (
        m[..., 0, 1] + m[..., 1, 0],
        m[..., 0, 2] + m[..., 2, 0],
        m[..., 1, 2] + m[..., 2, 1],
    )
    # Candidate quaternion from each branch (each scaled by 4 * its pivot component).
    cands = np.stack(
        (
            np.stack((sq[..., 0] ** 2, d21, d02, d10), axis=-1),
            np.stack((d21, sq[..., 1] ** 2, s01, s02), axis=-1),
            np.stack((d02, s01, sq[..., 2] ** 2, s12), axis=-1),
            np.stack((d10, s02, s12, sq[..., 3] ** 2), axis=-1),
        ),
        axis=-2,
    )  # (..., 4 branches, 4)
    best = np.argmax(sq, axis=-1)[..., None, None]  # (..., 1, 1)
    q = np.take_along_axis(cands, np.broadcast_to(best, (*best.shape[:-1], 4)), axis=-2)[..., 0, :]
    q = quat_normalize(q)
    return np.where(q[..., :1] < 0, -q, q)


def matrix_to_rot6d(m: np.ndarray) -> np.ndarray:
    """The 6D representation ``(..., 6) = (R[:, 0], R[:, 1])`` of ``(..., 3, 3)`` matrices."""
    m = np.asarray(m, dtype=np.float64)
    return np.concatenate((m[..., :, 0], m[..., :, 1]), axis=-1)


def rot6d_to_matrix(d6: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` from ``(..., 6)`` 6D vectors by Gram-Schmidt.

    As HumanML3D's ``cont6d_to_matrix``: ``x = a / |a|``, ``z = cross(x, b)`` normalised,
    ``y = cross(z, x)``, with ``a = d6[..., :3]``, ``b = d6[..., 3:]``; the columns are
    ``(x, y, z)``. Any 6D vector with ``a`` and ``b`` not parallel maps to a proper rotation.
    """
    d6 = np.asarray(d6, dtype=np.float64)
    a, b = d6[..., :3], d6[..., 3:]
    x = a / np.linalg.norm(a, axis=-1, keepdims=True)
    z = np.cross(x, b)
    z = z / np.linalg.norm(z, axis=-1, keepdims=True)
    y = np.cross(z, x)
    return np.stack((x, y, z), axis=-1)


def quat_to_rot6d(q: np.ndarray) -> np.ndarray:
    """The 6D representation ``(..., 6)`` of ``(..., 4)`` quaternions (HumanML3D's cont6d)."""
    return matrix_to_rot6d(quat_to_matrix(q))


def rot6d_to_quat(d6: np.ndarray) -> np.ndarray:
    """Unit quaternions ``(..., 4)`` with ``w >= 0`` from ``(..., 6)`` 6D vectors."""
    return matrix_to_quat(rot6d_to_matrix(d6))
