"""Decode API: motion tokens → human joint positions, or → robot features → robot qpos.

Used by later stages (student, evaluation) and by ``lla command``. Token ids are ``(S, N)``
(see :mod:`lla_tasks.tokenizer.tokens`); either embodiment's tokens decode through either
decoder (the vocabulary is shared), so ``tokens_to_robot(tok, human_ids)`` is the
cross-embodiment path human motion → robot motion.

Robot qpos comes from the retarget stage's ``features_to_qpos`` (root path integrated from the
decoded root velocities and yaw rate, at 20 fps); hinge angles outside the model's joint
ranges are clamped, and counted.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from lla_tasks.motion.humanml3d import FPS, features_to_joints
from lla_tasks.tokenizer.tokens import Tokenizer

if TYPE_CHECKING:
    import mujoco

__all__ = [
    "JointLimitReport",
    "RobotMotion",
    "tokens_to_human_features",
    "tokens_to_human_joints",
    "tokens_to_robot_features",
    "tokens_to_robot",
    "robot_qpos",
    "clamp_joint_limits",
]


def tokens_to_human_features(tok: Tokenizer, ids: np.ndarray, frames: int | None = None
                             ) -> np.ndarray:
    """Token ids ``(S, N)`` → HumanML3D-263 features ``(4·S or frames, 263)`` (un-normalised)."""
    return tok.decode(ids, "human", frames)


def tokens_to_human_joints(tok: Tokenizer, ids: np.ndarray, frames: int | None = None
                           ) -> np.ndarray:
    """Token ids ``(S, N)`` → joint positions ``(4·S or frames, 22, 3)``.

    Metres, Z-up, 20 fps, in the canonical frame of HumanML3D features (floor z = 0, frame 0's
    root above the origin facing +x), root path integrated from the decoded velocities.
    """
    return features_to_joints(tokens_to_human_features(tok, ids, frames))


def tokens_to_robot_features(tok: Tokenizer, ids: np.ndarray, frames: int | None = None
                             ) -> np.ndarray:
    """Token ids ``(S, N)`` → robot canonical features ``(4·S or frames, D_r)`` at 20 fps."""
    return tok.decode(ids, "robot", frames)


@dataclass(frozen=True)
class JointLimitReport:
    """Joint-limit violations of a decoded trajectory (before clamping)."""

    violations: int
    """(frame, joint) entries outside the joint's range."""
    frames_with_violation: int
    """Frames with at least one violation."""
    max_excess_rad: float
    """Largest distance outside a range (rad, or m for slide joints)."""
    per_joint: dict[str, int]
    """Violations per joint name (joints without any are omitted)."""


@dataclass(frozen=True)
class RobotMotion:
    """A decoded robot motion."""

    features: np.ndarray  # (T, D_r) float32 canonical features, 20 fps
    qpos: np.ndarray  # (T, nq) float64, clamped to the joint ranges, 20 fps
    limits: JointLimitReport


def clamp_joint_limits(qpos: np.ndarray, model: mujoco.MjModel, tolerance: float = 1e-6
                       ) -> tuple[np.ndarray, JointLimitReport]:
    """Clamp the limited hinge/slide joints of ``qpos`` ``(T, nq)`` into their ranges.

    Args:
        qpos: Trajectory ``(T, nq)`` (free-joint coordinates are left alone).
        model: The robot model (``jnt_range``, ``jnt_limited``).
        tolerance: Excess below this is not counted as a violation.

    Returns:
        The clamped copy and the violation report.
    """
    import mujoco

    out = np.array(qpos, dtype=np.float64, copy=True)
    over = np.zeros(out.shape[0], bool)
    count, worst, per_joint = 0, 0.0, {}
    kinds = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
    for j in range(model.njnt):
        if not model.jnt_limited[j] or int(model.jnt_type[j]) not in kinds:
            continue
        adr = model.jnt_qposadr[j]
        lo, hi = model.jnt_range[j]
        excess = np.maximum(lo - out[:, adr], out[:, adr] - hi)  # (T,)
        bad = excess > tolerance
        if bad.any():
            per_joint[model.joint(j).name] = int(bad.sum())
            count += int(bad.sum())
            worst = max(worst, float(excess.max()))
            over |= bad
        out[:, adr] = np.clip(out[:, adr], lo, hi)
    return out, JointLimitReport(count, int(over.sum()), worst, per_joint)


def robot_qpos(features: np.ndarray, robot: str, model: mujoco.MjModel | None = None
               ) -> tuple[np.ndarray, JointLimitReport]:
    """Robot features ``(T, D_r)`` → clamped qpos ``(T, nq)`` (20 fps) and its violation report.

    The root path and heading are integrated from the velocities and the yaw rate by
    :func:`lla_tasks.retarget.features.features_to_qpos` (start at the origin, heading 0).
    """
    from lla_tasks.retarget.features import features_to_qpos
    from lla_tasks.robots import get_robot, load_robot_model

    spec = get_robot(robot)
    if model is None:
        model = load_robot_model(spec)
    return clamp_joint_limits(features_to_qpos(features, spec, FPS), model)


def tokens_to_robot(tok: Tokenizer, ids: np.ndarray, frames: int | None = None,
                    model: mujoco.MjModel | None = None) -> RobotMotion:
    """Token ids ``(S, N)`` → robot features → qpos trajectory, clamped to the joint limits.

    Args:
        tok: The tokenizer (its ``cfg.robot`` names the robot).
        ids: Token ids ``(S, N)`` of either embodiment.
        frames: Crop to this many 20 fps frames (default ``4·S``).
        model: The robot's MuJoCo model (loaded from the registry when None).
    """
    features = tokens_to_robot_features(tok, ids, frames)
    qpos, limits = robot_qpos(features, tok.cfg.robot, model)
    return RobotMotion(features, qpos, limits)
