"""Per-clip retargeting quality, defined once here and reused by every later stage.

All figures are computed from a robot trajectory ``qpos (T, nq)`` sampled at ``fps`` and the
model (plus, where named, the targets it was meant to follow):

- ``key_body_error_mean_cm`` / ``key_body_error_p95_cm``: distance between each key body's
  origin and its target, mean and 95th percentile over frames × key bodies (cm).
- ``frames_outside_limits``: frames where any limited hinge/slide joint is outside its range
  by more than :data:`LIMIT_TOL` rad.
- ``max_foot_penetration_cm``: largest depth of a foot's lowest point below z = 0 (cm, >= 0).
- ``stance_foot_height_median_cm``: median height of a stance foot's lowest point (cm). Stance
  comes from the caller (e.g. the human contacts) or, if not given, :func:`stance_like`.
- ``foot_skating_cm_s``: mean horizontal speed of the foot bodies (``*_ankle_roll_link`` on
  the G1) over the intervals that start with that foot's lowest point under
  :data:`SKATING_HEIGHT_M` (cm/s).
- ``foot_target_error_cm``: mean distance between the foot bodies and their IK targets (cm).

"Lowest point" of a foot is the lowest point of its collision geoms (the soles), see
:class:`lla_tasks.robots.geometry.FootGeometry`. World frame Z-up, metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from lla_tasks.robots.geometry import FootGeometry, body_poses
from lla_tasks.robots.registry import RobotSpec

__all__ = [
    "SKATING_HEIGHT_M",
    "LIMIT_TOL",
    "QUALITY_KEYS",
    "FootTrack",
    "foot_track",
    "frames_outside_limits",
    "max_penetration_cm",
    "foot_skating_cm_s",
    "stance_like",
    "robot_foot_contacts",
    "stance_height_median_cm",
    "position_errors_cm",
    "clip_quality",
]

SKATING_HEIGHT_M = 0.03
"""A foot whose lowest point is below this height counts for skating (m)."""
LIMIT_TOL = 1e-6
"""Tolerance (rad or m) of the joint-range check."""
QUALITY_KEYS: tuple[str, ...] = (
    "key_body_error_mean_cm",
    "key_body_error_p95_cm",
    "frames_outside_limits",
    "max_foot_penetration_cm",
    "stance_foot_height_median_cm",
    "foot_skating_cm_s",
    "foot_target_error_cm",
)


@dataclass(frozen=True)
class FootTrack:
    """Foot bodies along a trajectory, world frame."""

    pos: np.ndarray
    """(T, 2, 3) foot body origins (m)."""
    lowest: np.ndarray
    """(T, 2) z of each foot's lowest sole point (m)."""


def foot_track(
    model: mujoco.MjModel, spec: RobotSpec, qpos: np.ndarray, geometry: FootGeometry | None = None
) -> FootTrack:
    """Forward kinematics of the feet: body positions and lowest sole points per frame."""
    geo = geometry or FootGeometry(model, spec.foot_bodies)
    pos, rot = body_poses(model, qpos, geo.body_ids)
    return FootTrack(pos=pos, lowest=geo.lowest_z_batch(pos, rot))


def frames_outside_limits(model: mujoco.MjModel, qpos: np.ndarray, tol: float = LIMIT_TOL) -> int:
    """Number of frames of ``qpos (T, nq)`` with a limited hinge/slide joint out of range."""
    kinds = {int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)}
    jnts = [
        j for j in range(model.njnt) if model.jnt_limited[j] and int(model.jnt_type[j]) in kinds
    ]
    if not jnts:
        return 0
    q = qpos[:, model.jnt_qposadr[jnts]]  # (T, J)
    lo, hi = model.jnt_range[jnts, 0], model.jnt_range[jnts, 1]
    return int(np.any((q < lo - tol) | (q > hi + tol), axis=1).sum())


def max_penetration_cm(lowest: np.ndarray) -> float:
    """Deepest foot point below z = 0 in cm (0 when nothing penetrates); ``lowest (T, F)`` m."""
    return float(max(0.0, -float(lowest.min())) * 100.0) if lowest.size else 0.0


def foot_skating_cm_s(
    foot_pos: np.ndarray, lowest: np.ndarray, fps: float, height: float = SKATING_HEIGHT_M
) -> float:
    """Mean horizontal foot speed (cm/s) over intervals starting with the foot below ``height``.

    Args:
        foot_pos: ``(T, F, 3)`` foot body positions (m).
        lowest: ``(T, F)`` lowest sole points (m).
        fps: Frame rate (Hz).
    """
    if len(foot_pos) < 2:
        return 0.0
    speed = np.linalg.norm(np.diff(foot_pos[..., :2], axis=0), axis=-1) * fps  # (T-1, F)
    low = lowest[:-1] < height
    return float(speed[low].mean() * 100.0) if low.any() else 0.0


def stance_like(foot_pos: np.ndarray, lowest: np.ndarray, fps: float) -> np.ndarray:
    """Fallback stance ``(T, F)`` bool: foot slower than 0.25 m/s (3-D) and lower than 0.15 m.

    Deliberately loose in height so a hovering stance foot is still counted (and measured).
    """
    vel = np.gradient(foot_pos, axis=0) * fps if len(foot_pos) > 1 else np.zeros_like(foot_pos)
    return (np.linalg.norm(vel, axis=-1) < 0.25) & (lowest < 0.15)


def robot_foot_contacts(
    foot_pos: np.ndarray,
    lowest: np.ndarray,
    fps: float,
    height: float = SKATING_HEIGHT_M,
    speed: float = 0.3,
) -> np.ndarray:
    """Foot contacts ``(T, F)`` bool: lowest point under ``height`` m and horizontal speed under
    ``speed`` m/s (central differences). The feature vector's contact flags."""
    vel = (
        np.gradient(foot_pos[..., :2], axis=0) * fps
        if len(foot_pos) > 1
        else np.zeros_like(foot_pos[..., :2])
    )
    return (lowest < height) & (np.linalg.norm(vel, axis=-1) < speed)


def stance_height_median_cm(lowest: np.ndarray, stance: np.ndarray) -> float:
    """Median lowest-point height (cm) over stance frames × feet (NaN if there is no stance)."""
    return float(np.median(lowest[stance]) * 100.0) if stance.any() else float("nan")


def position_errors_cm(pos: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Distances (cm) between ``pos`` and ``targets`` of the same shape ``(..., 3)`` (m)."""
    return np.linalg.norm(pos - targets, axis=-1) * 100.0


def clip_quality(
    model: mujoco.MjModel,
    spec: RobotSpec,
    qpos: np.ndarray,
    fps: float,
    key_targets: np.ndarray | None = None,
    stance: np.ndarray | None = None,
    geometry: FootGeometry | None = None,
) -> dict[str, float | int]:
    """All quality figures of one clip (see the module docstring).

    Args:
        model: Compiled robot model.
        spec: Robot spec (feet, key bodies).
        qpos: ``(T, nq)`` trajectory.
        fps: Its frame rate (Hz).
        key_targets: ``(T, K, 3)`` targets of ``spec.key_bodies`` (world, m); without them the
            key-body and foot-target errors are NaN.
        stance: ``(T, 2)`` stance flags of (left, right) foot; default :func:`stance_like`.
        geometry: Precomputed foot geometry (optional).

    Returns:
        ``{key: value}`` for every :data:`QUALITY_KEYS` entry plus ``frames`` and ``fps``.
    """
    feet = foot_track(model, spec, qpos, geometry)
    st = stance_like(feet.pos, feet.lowest, fps) if stance is None else np.asarray(stance, bool)
    out: dict[str, float | int] = {"frames": int(len(qpos)), "fps": float(fps)}
    nan = float("nan")
    if key_targets is not None:
        ids = [model.body(b).id for b in spec.key_bodies]
        kpos, _ = body_poses(model, qpos, ids)
        err = position_errors_cm(kpos, key_targets)
        foot_cols = [spec.key_bodies.index(b) for b in spec.foot_bodies]
        out["key_body_error_mean_cm"] = float(err.mean())
        out["key_body_error_p95_cm"] = float(np.percentile(err, 95))
        out["foot_target_error_cm"] = float(err[:, foot_cols].mean())
    else:
        out.update(key_body_error_mean_cm=nan, key_body_error_p95_cm=nan, foot_target_error_cm=nan)
    out["frames_outside_limits"] = frames_outside_limits(model, qpos)
    out["max_foot_penetration_cm"] = max_penetration_cm(feet.lowest)
    out["stance_foot_height_median_cm"] = stance_height_median_cm(feet.lowest, st)
    out["foot_skating_cm_s"] = foot_skating_cm_s(feet.pos, feet.lowest, fps)
    return out
