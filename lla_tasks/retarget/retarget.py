"""Retarget one human clip to one robot: targets → mink IK → 50 Hz qpos, 20 fps features, quality.

:func:`retarget_motion` is the whole per-clip computation:

1. :func:`build_targets`: scale the human to the robot (:mod:`~lla_tasks.retarget.scaling`),
   detect stance and place the feet on the floor (:mod:`~lla_tasks.retarget.ground`), and
   produce a world-frame target pose for every body-map entry at the input frame rate.
2. IK on every input frame (:class:`~lla_tasks.retarget.ik.ClipIK`), starting from the nominal
   pose turned to the human's first heading (the pre-rotation for clips facing away).
3. Resample qpos to ``output_fps`` (slerp for the root orientation) and lift any frame whose
   lowest sole point is below z = 0 by that depth (IK tracks the soles to a few millimetres).
4. Quality (:func:`~lla_tasks.retarget.quality.clip_quality`) at ``output_fps`` against the
   resampled targets and the human stance, and features from the IK solution resampled (and
   lifted) to ``feature_fps`` directly, on the same time grid as the human features.

Everything is deterministic: no random numbers, a fixed operation order, one thread of Python.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import mujoco
import numpy as np

from lla_tasks.errors import BadClipError
from lla_tasks.motion.clip import resample_joints, validate_joints
from lla_tasks.motion.rotations import (
    matrix_to_quat,
    quat_fix,
    quat_from_axis_angle,
    quat_mul,
    quat_yaw,
)
from lla_tasks.retarget import ground
from lla_tasks.retarget.config import RetargetConfig
from lla_tasks.retarget.features import resample_qpos, robot_features
from lla_tasks.retarget.ik import ClipIK
from lla_tasks.retarget.quality import clip_quality, foot_track
from lla_tasks.retarget.scaling import RobotSkeleton, robot_skeleton, scale_human
from lla_tasks.robots.registry import RobotSpec, load_robot_model, nominal_qpos

__all__ = [
    "RobotContext",
    "Targets",
    "RetargetResult",
    "robot_context",
    "build_targets",
    "retarget_motion",
]

_SIDES = ("left", "right")


@dataclass(frozen=True)
class RobotContext:
    """Read-only per-robot data built once (model compile takes ~0.3–0.7 s) and shared by clips."""

    spec: RobotSpec
    model: mujoco.MjModel
    skeleton: RobotSkeleton
    nominal: np.ndarray
    """(nq,) nominal standing qpos, soles on z = 0, root at the origin facing +x."""


def robot_context(spec: RobotSpec, menagerie_root: str | None = None) -> RobotContext:
    """Compile the robot model and measure its geometry (see :func:`load_robot_model`)."""
    model = load_robot_model(spec, menagerie_root=menagerie_root)
    return RobotContext(
        spec=spec,
        model=model,
        skeleton=robot_skeleton(model, spec),
        nominal=nominal_qpos(model, spec),
    )


@dataclass(frozen=True)
class Targets:
    """World-frame IK targets of every body-map entry, at the input frame rate."""

    pos: np.ndarray
    """(T, B, 3) positions (m), B = len(spec.body_map)."""
    quat: np.ndarray
    """(T, B, 4) orientations (w, x, y, z), sign-continuous in time."""
    stance: np.ndarray
    """(T, 2) human stance (heel or toe down) of the left and right foot."""
    info: dict = field(default_factory=dict)
    """Scales and offsets used (JSON-serialisable)."""


def _apply_offsets(
    pos: np.ndarray, rot: np.ndarray, spec: RobotSpec
) -> tuple[np.ndarray, np.ndarray]:
    """Per-body position/orientation offsets of the spec; returns positions and quaternions."""
    quat = matrix_to_quat(rot)  # (T, B, 4)
    for b, target in enumerate(spec.body_map):
        if any(target.position_offset):
            pos[:, b] += rot[:, b] @ np.asarray(target.position_offset)
        if target.orientation_offset != (1.0, 0.0, 0.0, 0.0):
            quat[:, b] = quat_mul(quat[:, b], np.asarray(target.orientation_offset))
    return pos, quat_fix(quat)


def build_targets(
    joints: np.ndarray, fps: float, ctx: RobotContext, cfg: RetargetConfig
) -> Targets:
    """Target poses of all body-map entries from a human clip.

    Args:
        joints: ``(T, 22, 3)`` SMPL-22 positions, metres, Z-up world.
        fps: Frame rate (Hz).
        ctx: Robot context.
        cfg: Stage config (stance settings).
    """
    spec, skel = ctx.spec, ctx.skeleton
    j = joints.astype(np.float64)
    scaled = scale_human(j, skel, spec)
    contacts, clearance = ground.detect_contacts(j, fps, cfg.stance)
    feet = ground.foot_targets(j, fps, scaled, skel, contacts, clearance, cfg.stance)
    scaled = scaled.shifted(ground.ground_offset(scaled, feet, fps))
    thigh = np.array([skel.lengths[f"{s}_thigh"] for s in _SIDES])
    shin = np.array([skel.lengths[f"{s}_shin"] for s in _SIDES])
    scaled = scaled.shifted(ground.reach_offset(scaled.hips, feet.pos, thigh, shin, fps))
    heading = np.stack([np.cos(feet.yaw), np.sin(feet.yaw), np.zeros_like(feet.yaw)], axis=-1)
    knees = ground.two_bone_knees(scaled.hips, feet.pos, scaled.hips + heading, thigh, shin)
    n, eye = len(j), np.broadcast_to(np.eye(3), (len(j), 3, 3))
    rest = skel.rest_rot
    by_joint = {
        "pelvis": (scaled.pelvis_pos, scaled.pelvis_rot @ rest[spec.pelvis_body]),
        "spine3": (scaled.torso_pos, scaled.torso_rot @ rest[spec.torso_body]),
    }
    for k, s in enumerate(_SIDES):
        by_joint[f"{s}_hip"] = (scaled.hips[:, k], scaled.pelvis_rot)
        by_joint[f"{s}_knee"] = (knees[:, k], eye)
        by_joint[f"{s}_ankle"] = (feet.pos[:, k], feet.rot[:, k] @ rest[spec.foot_bodies[k]])
        by_joint[f"{s}_shoulder"] = (scaled.shoulders[:, k], scaled.torso_rot)
        by_joint[f"{s}_elbow"] = (scaled.elbows[:, k], eye)
        by_joint[f"{s}_wrist"] = (scaled.wrists[:, k], eye)
    pos = np.zeros((n, len(spec.body_map), 3))
    rot = np.zeros((n, len(spec.body_map), 3, 3))
    for b, target in enumerate(spec.body_map):
        if target.human_joint not in by_joint:
            raise BadClipError(
                "<joints>",
                "unsupported_body_map",
                f"no target rule for human joint {target.human_joint!r}",
            )
        pos[:, b], rot[:, b] = by_joint[target.human_joint]
    pos, quat = _apply_offsets(pos, rot, spec)
    info = {
        "root_scale": scaled.root_scale,
        "segment_scales": {k: round(v, 6) for k, v in scaled.scales.items()},
    }
    return Targets(pos=pos, quat=quat, stance=contacts.stance, info=info)


def _initial_qpos(ctx: RobotContext, targets: Targets) -> np.ndarray:
    """Nominal pose with the root turned to the first pelvis target's heading and moved under it."""
    spec, model = ctx.spec, ctx.model
    data = mujoco.MjData(model)
    data.qpos[:] = ctx.nominal
    mujoco.mj_kinematics(model, data)
    pel = spec.body_map.index(spec.target("pelvis"))
    p_target, q_target = targets.pos[0, pel], targets.quat[0, pel]
    yaw = quat_yaw(q_target)
    root_id, pel_id = model.body(spec.root_body).id, model.body(spec.pelvis_body).id
    offset = data.xpos[root_id] - data.xpos[pel_id]  # root − pelvis at nominal (world)
    c, s = np.cos(yaw), np.sin(yaw)
    rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    q = ctx.nominal.copy()
    q[:3] = p_target + rz @ offset
    q[3:7] = quat_mul(quat_from_axis_angle(np.array([0.0, 0.0, 1.0]), yaw), ctx.nominal[3:7])
    return q


@dataclass(frozen=True)
class RetargetResult:
    """The retargeted clip."""

    qpos_50hz: np.ndarray
    """(T50, nq) float64 qpos at ``output_fps`` (root xyz m, root quat wxyz, joints rad)."""
    features_20fps: np.ndarray
    """(T20, D) float32 canonical robot features at ``feature_fps``."""
    quality: dict
    """:func:`~lla_tasks.retarget.quality.clip_quality` at ``output_fps``."""
    qpos_ik: np.ndarray
    """(T, nq) float64 IK solution at the input rate (before resampling and lifting)."""
    targets: Targets
    """Targets at the input rate."""
    info: dict
    """Scales, IK iterations, timings (JSON-serialisable)."""


def retarget_motion(
    joints: np.ndarray, fps: float, robot: RobotSpec | RobotContext, cfg: RetargetConfig
) -> RetargetResult:
    """Retarget a human clip (see the module docstring).

    Args:
        joints: ``(T, 22, 3)`` SMPL-22 positions, metres, Z-up world, at ``fps``.
        fps: Input frame rate (Hz); IK runs on every input frame.
        robot: A spec (the model is compiled here) or a prebuilt :class:`RobotContext`.
        cfg: Stage config.

    Raises:
        BadClipError: unusable joints (shape, NaN, degenerate bones, fewer than 2 frames).
        IKFailedError: a frame's QP had no solution.
    """
    problem = validate_joints(np.asarray(joints))
    if problem is not None or len(joints) < 2:
        raise BadClipError("<joints>", "bad_joints", problem or "fewer than 2 frames")
    ctx = robot if isinstance(robot, RobotContext) else robot_context(robot, cfg.menagerie_root)
    spec, model = ctx.spec, ctx.model
    t0 = time.perf_counter()
    targets = build_targets(joints, fps, ctx, cfg)
    t1 = time.perf_counter()
    solver = ClipIK(model, spec.body_map, ctx.nominal, cfg.ik, fps)
    qpos_ik, iters = solver.solve(targets.pos, targets.quat, _initial_qpos(ctx, targets))
    t2 = time.perf_counter()
    qpos = _resample_lifted(ctx, qpos_ik, fps, cfg.output_fps)
    rows = spec.key_body_rows()
    key_t = resample_joints(targets.pos[:, rows], fps, cfg.output_fps).astype(np.float64)
    stance = _resample_mask(targets.stance, fps, cfg.output_fps)
    quality = clip_quality(model, spec, qpos, cfg.output_fps, key_t, stance, ctx.skeleton.foot)
    feats = robot_features(
        model,
        spec,
        _resample_lifted(ctx, qpos_ik, fps, cfg.feature_fps),
        cfg.feature_fps,
        ctx.skeleton.foot,
    )
    t3 = time.perf_counter()
    info = {
        **targets.info,
        "ik_iterations_mean": float(iters.mean()),
        "ik_iterations_max": int(iters.max()),
        "input_frames": int(len(joints)),
        "input_fps": float(fps),
        "seconds_targets": t1 - t0,
        "seconds_ik": t2 - t1,
        "seconds_post": t3 - t2,
    }
    return RetargetResult(
        qpos_50hz=qpos,
        features_20fps=feats,
        quality=quality,
        qpos_ik=qpos_ik,
        targets=targets,
        info=info,
    )


def _resample_lifted(
    ctx: RobotContext, qpos: np.ndarray, src_fps: float, dst_fps: float
) -> np.ndarray:
    """Resample ``(T, nq)`` to ``dst_fps`` and raise frames whose soles are below z = 0."""
    out = resample_qpos(qpos, src_fps, dst_fps)
    feet = foot_track(ctx.model, ctx.spec, out, ctx.skeleton.foot)
    out[:, 2] = ground.lift_out_of_floor(out[:, 2], feet.lowest)
    return out


def _resample_mask(mask: np.ndarray, src_fps: float, dst_fps: float) -> np.ndarray:
    """Nearest-frame resampling of a ``(T, ...)`` bool mask on the resample_joints time grid."""
    n = len(mask)
    n_dst = int(np.floor((n - 1) / src_fps * dst_fps + 1e-9)) + 1
    idx = np.clip(np.round(np.arange(n_dst) / dst_fps * src_fps).astype(int), 0, n - 1)
    return mask[idx]
