"""Reward terms of the tracking task: short named functions over batched arrays.

Tracking terms (BeyondMimic) are ``exp(-ē²/σ²)`` with ``ē²`` the mean squared error over the
tracked bodies (or joints): 1 at zero error, exp(−1) when every error equals σ. Relative body
targets re-anchor the reference on the robot: the reference bodies are moved rigidly so that
the reference anchor sits at the robot anchor's x, y (keeping the reference height) with the
robot anchor's heading. Regularisation: action rate, distance beyond soft joint limits;
penalties: undesired contacts, failure termination. The total reward is
``Σ weightᵢ · termᵢ · control_dt`` (Isaac Lab / mjlab convention).
"""

from __future__ import annotations

import numpy as np

from lla_tasks.sim.config import PDConfig, RewardConfig
from lla_tasks.sim.observations import KinematicState
from lla_tasks.sim.quat import quat_conj, quat_error_angle, quat_mul, quat_rotate, yaw_quat

__all__ = [
    "TERM_NAMES",
    "exp_kernel",
    "anchor_pos_error",
    "anchor_ori_error",
    "relative_targets",
    "body_pos_error",
    "body_ori_error",
    "velocity_error",
    "joint_pos_error",
    "action_rate",
    "action_rate_unit_scale",
    "joint_limit_violation",
    "soft_joint_limits",
    "compute_rewards",
]

TERM_NAMES: tuple[str, ...] = (
    "anchor_pos", "anchor_ori", "body_pos", "body_ori", "body_lin_vel", "body_ang_vel",
    "joint_pos", "action_rate", "joint_limit", "undesired_contact", "termination",
)
"""Reward terms in the order of ``compute_rewards``' term matrix columns."""


def exp_kernel(mean_sq_error: np.ndarray, sigma: float) -> np.ndarray:
    """``exp(-ē² / σ²)``: 1 at zero error, exp(−1) at RMS error σ."""
    return np.exp(-mean_sq_error / sigma**2)


def anchor_pos_error(robot: KinematicState, ref: KinematicState, anchor: int) -> np.ndarray:
    """Squared world distance of the anchor body to its reference (m²): ``(N,)``."""
    return np.sum((robot.body_pos[:, anchor] - ref.body_pos[:, anchor]) ** 2, axis=-1)


def anchor_ori_error(robot: KinematicState, ref: KinematicState, anchor: int) -> np.ndarray:
    """Squared rotation angle between the anchor and its reference (rad²): ``(N,)``."""
    return quat_error_angle(robot.body_quat[:, anchor], ref.body_quat[:, anchor]) ** 2


def relative_targets(robot: KinematicState, ref: KinematicState, anchor: int
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Reference body poses re-anchored on the robot's anchor (position x, y and heading).

    Returns:
        ``(N, K, 3)`` target positions and ``(N, K, 4)`` target orientations, world frame.
    """
    r_anchor_pos = robot.body_pos[:, anchor]  # (N, 3)
    g_anchor_pos = ref.body_pos[:, anchor]
    delta_yaw = quat_mul(yaw_quat(robot.body_quat[:, anchor]),
                         quat_conj(yaw_quat(ref.body_quat[:, anchor])))  # (N, 4)
    base = g_anchor_pos.copy()
    base[:, :2] = r_anchor_pos[:, :2]
    dq = delta_yaw[:, None]  # (N, 1, 4)
    pos = base[:, None] + quat_rotate(dq, ref.body_pos - g_anchor_pos[:, None])
    quat = quat_mul(np.broadcast_to(dq, ref.body_quat.shape), ref.body_quat)
    return pos, quat


def body_pos_error(robot: KinematicState, target_pos: np.ndarray) -> np.ndarray:
    """Mean over tracked bodies of the squared position error (m²): ``(N,)``."""
    return np.mean(np.sum((robot.body_pos - target_pos) ** 2, axis=-1), axis=-1)


def body_ori_error(robot: KinematicState, target_quat: np.ndarray) -> np.ndarray:
    """Mean over tracked bodies of the squared rotation-angle error (rad²): ``(N,)``."""
    return np.mean(quat_error_angle(robot.body_quat, target_quat) ** 2, axis=-1)


def velocity_error(value: np.ndarray, target: np.ndarray) -> np.ndarray:
    """Mean over bodies of the squared norm of ``value − target`` (both ``(N, K, 3)``)."""
    return np.mean(np.sum((value - target) ** 2, axis=-1), axis=-1)


def joint_pos_error(robot: KinematicState, ref: KinematicState) -> np.ndarray:
    """Mean over joints of the squared angle error (rad²): ``(N,)``."""
    return np.mean((robot.joint_pos - ref.joint_pos) ** 2, axis=-1)


REFERENCE_ACTION_SCALE_FACTOR = 0.25
"""BeyondMimic's action scale factor (action scale = factor · effort / Kp)."""


def action_rate_unit_scale(rewards: RewardConfig, pd: PDConfig) -> float:
    """Factor from the policy's normalised actions to those of the PD recipe at
    ``rewards.action_rate_reference_hz`` (see ``RewardConfig.action_rate_reference_hz``):
    ``(factor / 0.25) · (f_ref / f)²``; 1 when the reference is 0."""
    f_ref = rewards.action_rate_reference_hz
    if f_ref == 0:
        return 1.0
    return (pd.action_scale_factor / REFERENCE_ACTION_SCALE_FACTOR
            * (f_ref / pd.natural_frequency_hz) ** 2)


def action_rate(action: np.ndarray, last_action: np.ndarray) -> np.ndarray:
    """``‖a_t − a_{t−1}‖²`` of normalised actions ``(N, nj)`` → ``(N,)``."""
    return np.sum((action - last_action) ** 2, axis=-1)


def soft_joint_limits(joint_range: np.ndarray, factor: float) -> np.ndarray:
    """``(nj, 2)`` limits shrunk about each range's centre to ``factor`` of its width."""
    mid = joint_range.mean(axis=1, keepdims=True)
    half = 0.5 * (joint_range[:, 1:] - joint_range[:, :1]) * factor
    return np.concatenate([mid - half, mid + half], axis=1)


def joint_limit_violation(joint_pos: np.ndarray, soft: np.ndarray) -> np.ndarray:
    """Σ over joints of the distance (rad) outside the soft limits ``(nj, 2)``: ``(N,)``."""
    below = np.clip(soft[:, 0] - joint_pos, 0.0, None)
    above = np.clip(joint_pos - soft[:, 1], 0.0, None)
    return np.sum(below + above, axis=-1)


def compute_rewards(cfg: RewardConfig, robot: KinematicState, ref: KinematicState, anchor: int,
                    action: np.ndarray, last_action: np.ndarray, soft_limits: np.ndarray,
                    bad_contacts: np.ndarray, failed: np.ndarray, dt: float,
                    action_unit: float) -> tuple[np.ndarray, np.ndarray]:
    """The total reward and its weighted terms.

    Args:
        cfg: Weights and widths.
        robot: Robot state after the step (time t+1).
        ref: Reference at frame t+1.
        anchor: Anchor index among the tracked bodies.
        action, last_action: ``(N, nj)`` normalised actions a_t and a_{t−1}.
        soft_limits: ``(nj, 2)`` soft joint limits (rad).
        bad_contacts: ``(N,)`` number of contacts of non-allowed bodies.
        failed: ``(N,)`` bool, the step ended the episode by failure.
        dt: Control period (s).
        action_unit: Factor on both actions in the action-rate term
            (:func:`action_rate_unit_scale`; 1 = the policy's own units). Required: a caller
            that forgot it would price joint-target motion 256x too high at 40 Hz.

    Returns:
        ``(N,)`` total and ``(N, len(TERM_NAMES))`` weighted terms (each · dt), float64. With
        ``cfg.only_positive`` the total is ``max(0, Σ other terms) + termination term``.
    """
    target_pos, target_quat = relative_targets(robot, ref, anchor)
    raw = (
        (cfg.anchor_pos_weight, exp_kernel(anchor_pos_error(robot, ref, anchor),
                                           cfg.anchor_pos_sigma)),
        (cfg.anchor_ori_weight, exp_kernel(anchor_ori_error(robot, ref, anchor),
                                           cfg.anchor_ori_sigma)),
        (cfg.body_pos_weight, exp_kernel(body_pos_error(robot, target_pos), cfg.body_pos_sigma)),
        (cfg.body_ori_weight, exp_kernel(body_ori_error(robot, target_quat), cfg.body_ori_sigma)),
        (cfg.body_lin_vel_weight, exp_kernel(velocity_error(robot.body_lin_vel, ref.body_lin_vel),
                                             cfg.body_lin_vel_sigma)),
        (cfg.body_ang_vel_weight, exp_kernel(velocity_error(robot.body_ang_vel, ref.body_ang_vel),
                                             cfg.body_ang_vel_sigma)),
        (cfg.joint_pos_weight, exp_kernel(joint_pos_error(robot, ref), cfg.joint_pos_sigma)),
        (cfg.action_rate_weight, action_rate(action_unit * action, action_unit * last_action)),
        (cfg.joint_limit_weight, joint_limit_violation(robot.joint_pos, soft_limits)),
        (cfg.undesired_contact_weight, bad_contacts.astype(np.float64)),
        (cfg.termination_weight, failed.astype(np.float64)),
    )
    terms = np.stack([w * v * dt for w, v in raw], axis=1)
    total = terms[:, :-1].sum(axis=1)
    if cfg.only_positive:
        total = np.maximum(total, 0.0)
    return total + terms[:, -1], terms
