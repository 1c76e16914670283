"""Canonical robot features: a root-centred vector per frame, like HumanML3D's for the human.

Layout of one frame (``feature_slices(spec)`` gives the slices; J joints, K key bodies)::

    root_height      1      root body z (m, world)
    root_velocity    3      root linear velocity in the heading frame (m/s)
    yaw_rate         1      heading rate (rad/s, about +z)
    gravity          3      gravity direction (0, 0, −1) in the root body frame (unit)
    joint_pos        J      joint angles (rad), spec.joint_names order
    joint_vel        J      joint velocities (rad/s)
    key_body_pos     3K     key body positions relative to the root, in the heading frame:
                            x, y horizontal offsets (m), z absolute height (m)
    foot_contacts    2      left, right contact flags (0/1), see
                            :func:`~lla_tasks.retarget.quality.robot_foot_contacts`

The *heading frame* at frame t is the world frame rotated about +z by the root's heading
(yaw of the root x axis projected on the floor) and centred under the root. Velocities are
forward differences ``(x[t+1] − x[t]) · fps`` (the last frame repeats the previous one), so
:func:`features_to_qpos` integrates them back exactly: the root path, the heading and the root
tilt (from gravity) are recovered up to the starting x, y and heading.
"""

from __future__ import annotations

import mujoco
import numpy as np

from lla_tasks.motion.rotations import quat_between, quat_from_axis_angle, quat_mul, quat_to_matrix
from lla_tasks.retarget.quality import robot_foot_contacts
from lla_tasks.robots.geometry import FootGeometry, body_poses
from lla_tasks.robots.registry import RobotSpec

__all__ = [
    "feature_slices",
    "feature_dim",
    "slerp",
    "resample_qpos",
    "heading_of",
    "robot_features",
    "features_to_qpos",
]


def feature_slices(spec: RobotSpec) -> dict[str, slice]:
    """Named slices of the feature vector of ``spec`` (see the module docstring)."""
    nj, nk = len(spec.joint_names), len(spec.key_bodies)
    sizes = [
        ("root_height", 1),
        ("root_velocity", 3),
        ("yaw_rate", 1),
        ("gravity", 3),
        ("joint_pos", nj),
        ("joint_vel", nj),
        ("key_body_pos", 3 * nk),
        ("foot_contacts", 2),
    ]
    out, start = {}, 0
    for name, size in sizes:
        out[name] = slice(start, start + size)
        start += size
    return out


def feature_dim(spec: RobotSpec) -> int:
    """Length of one feature vector (110 for the G1, 86 for the T1)."""
    return feature_slices(spec)["foot_contacts"].stop


def slerp(q0: np.ndarray, q1: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Spherical interpolation of unit quaternions ``(..., 4)`` (w, x, y, z), weights ``(...)``."""
    dot = np.sum(q0 * q1, axis=-1)
    q1 = np.where(dot[..., None] < 0, -q1, q1)
    dot = np.abs(dot)
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    small = theta < 1e-6
    s = np.where(small, 1.0, np.sin(theta))
    a = np.where(small, 1.0 - w, np.sin((1.0 - w) * theta) / s)
    b = np.where(small, w, np.sin(w * theta) / s)
    out = a[..., None] * q0 + b[..., None] * q1
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


def resample_qpos(qpos: np.ndarray, src_fps: float, dst_fps: float) -> np.ndarray:
    """Resample a free-root trajectory ``(T, nq)``: positions and joints linearly, the root
    quaternion (``qpos[:, 3:7]``) by slerp. Same time grid as
    :func:`lla_tasks.motion.clip.resample_joints` (first frame kept, none past the last)."""
    n = len(qpos)
    if n == 0 or abs(src_fps - dst_fps) < 1e-9:
        return np.array(qpos, dtype=np.float64, copy=True)
    n_dst = int(np.floor((n - 1) / src_fps * dst_fps + 1e-9)) + 1
    t = np.arange(n_dst) / dst_fps * src_fps
    i0 = np.clip(np.floor(t).astype(int), 0, n - 1)
    i1 = np.clip(i0 + 1, 0, n - 1)
    w = t - i0
    out = (1.0 - w)[:, None] * qpos[i0] + w[:, None] * qpos[i1]
    out[:, 3:7] = slerp(qpos[i0, 3:7], qpos[i1, 3:7], w)
    return out


def heading_of(rot: np.ndarray) -> np.ndarray:
    """Heading (rad) of rotations ``(..., 3, 3)``: yaw of the body x axis on the floor."""
    return np.arctan2(rot[..., 1, 0], rot[..., 0, 0])


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def _forward_diff(x: np.ndarray, fps: float) -> np.ndarray:
    if len(x) < 2:
        return np.zeros_like(x)
    d = np.diff(x, axis=0) * fps
    return np.concatenate([d, d[-1:]], axis=0)


def _to_heading(v: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Rotate world vectors ``(T, ..., 3)`` by −yaw ``(T,)`` about +z."""
    c, s = np.cos(yaw), np.sin(yaw)
    shape = (len(yaw),) + (1,) * (v.ndim - 2)
    c, s = c.reshape(shape), s.reshape(shape)
    out = v.copy()
    out[..., 0] = c * v[..., 0] + s * v[..., 1]
    out[..., 1] = -s * v[..., 0] + c * v[..., 1]
    return out


def robot_features(
    model: mujoco.MjModel,
    spec: RobotSpec,
    qpos: np.ndarray,
    fps: float,
    geometry: FootGeometry | None = None,
) -> np.ndarray:
    """Features ``(T, D)`` float32 of a trajectory ``qpos (T, nq)`` at ``fps`` (see module doc)."""
    root_rot = quat_to_matrix(qpos[:, 3:7])  # (T, 3, 3)
    yaw = heading_of(root_rot)
    root = qpos[:, :3]
    sl = feature_slices(spec)
    out = np.zeros((len(qpos), feature_dim(spec)))
    out[:, sl["root_height"]] = root[:, 2:3]
    out[:, sl["root_velocity"]] = _to_heading(_forward_diff(root, fps), yaw)
    yaw_next = np.concatenate([yaw[1:], yaw[-1:]]) if len(yaw) > 1 else yaw
    rate = _wrap(yaw_next - yaw) * fps
    if len(rate) > 1:
        rate[-1] = rate[-2]
    out[:, sl["yaw_rate"]] = rate[:, None]
    out[:, sl["gravity"]] = -root_rot[:, 2, :]  # R^T (0, 0, -1)
    joints = qpos[:, 7:]
    out[:, sl["joint_pos"]] = joints
    out[:, sl["joint_vel"]] = _forward_diff(joints, fps)
    ids = [model.body(b).id for b in spec.key_bodies]
    kpos, _ = body_poses(model, qpos, ids)
    rel = kpos - np.concatenate([root[:, None, :2], np.zeros((len(root), 1, 1))], axis=-1)
    out[:, sl["key_body_pos"]] = _to_heading(rel, yaw).reshape(len(qpos), -1)
    geo = geometry or FootGeometry(model, spec.foot_bodies)
    fpos, frot = body_poses(model, qpos, geo.body_ids)
    contacts = robot_foot_contacts(fpos, geo.lowest_z_batch(fpos, frot), fps)
    out[:, sl["foot_contacts"]] = contacts.astype(np.float64)
    return out.astype(np.float32)


def features_to_qpos(
    features: np.ndarray,
    spec: RobotSpec,
    fps: float,
    start_xy: tuple[float, float] = (0.0, 0.0),
    start_yaw: float = 0.0,
) -> np.ndarray:
    """Invert :func:`robot_features`: integrate the root path and heading from the velocities.

    Args:
        features: ``(T, D)`` features at ``fps``.
        spec: The robot spec (layout).
        fps: Feature frame rate (Hz).
        start_xy: Root x, y of the first frame (m, world).
        start_yaw: Heading of the first frame (rad).

    Returns:
        ``(T, nq)`` float64 qpos: root position, root quaternion (w, x, y, z), joint angles.
    """
    f = np.asarray(features, dtype=np.float64)
    sl = feature_slices(spec)
    n = len(f)
    yaw = start_yaw + np.concatenate([[0.0], np.cumsum(f[:-1, sl["yaw_rate"]][:, 0]) / fps])
    vel = f[:, sl["root_velocity"]]
    c, s = np.cos(yaw), np.sin(yaw)
    step = np.stack([c * vel[:, 0] - s * vel[:, 1], s * vel[:, 0] + c * vel[:, 1]], axis=-1) / fps
    xy = np.asarray(start_xy, dtype=np.float64) + np.concatenate(
        [np.zeros((1, 2)), np.cumsum(step[:-1], axis=0)]
    )
    up_in_body = -f[:, sl["gravity"]]
    tilt = quat_between(up_in_body, np.broadcast_to([0.0, 0.0, 1.0], up_in_body.shape))
    alpha = yaw - heading_of(quat_to_matrix(tilt))
    quat = quat_mul(quat_from_axis_angle(np.broadcast_to([0.0, 0.0, 1.0], (n, 3)), alpha), tilt)
    qpos = np.zeros((n, spec.nq))
    qpos[:, :2], qpos[:, 2] = xy, f[:, sl["root_height"]][:, 0]
    qpos[:, 3:7] = np.where(quat[:, :1] < 0, -quat, quat)
    qpos[:, 7:] = f[:, sl["joint_pos"]]
    return qpos
