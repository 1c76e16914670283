"""Observation terms of the tracking teacher (paper §3.2), batched over N environments.

Proprioception, in the robot's local (root body) frame::

    s_t = [ṗ_root (3), ω_root (3), q_t (nj), q̇_t (nj), a_{t−1} (nj)]

Tracking goal, relative to the robot's current root (BeyondMimic-style relative targets)::

    g_t = [q̂_{t+1} (nj), q̂̇_{t+1} (nj), R_rootᵀ (p̂_root,t+1 − p_root,t) (3),
           rot6d(R_rootᵀ R̂_root,t+1) (6)]

where ``rot6d`` is the first two columns of the rotation matrix (the "⊖" of two rotations
expressed in the robot's root frame). The ``policy`` observation group is ``s_t ‖ g_t``;
the ``critic`` group adds privileged terms (root height, tracked-body positions of the robot
and of the next reference frame, both in the robot's root frame). Joint angles are raw
(radians), as in the paper; the policy's running normaliser centres them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lla_tasks.sim.quat import quat_mul, quat_rotate_inv, quat_to_rot6d

__all__ = [
    "KinematicState",
    "proprioception",
    "tracking_goal",
    "privileged",
    "proprioception_dim",
    "goal_dim",
    "privileged_dim",
]


@dataclass
class KinematicState:
    """Batched kinematic state of N robots (or N reference frames); world frame, Z-up.

    Body arrays cover the K tracked bodies.
    """

    body_pos: np.ndarray
    """``(N, K, 3)`` positions (m)."""
    body_quat: np.ndarray
    """``(N, K, 4)`` orientations (wxyz)."""
    body_lin_vel: np.ndarray
    """``(N, K, 3)`` linear velocities of the body origins (m/s)."""
    body_ang_vel: np.ndarray
    """``(N, K, 3)`` angular velocities (rad/s)."""
    joint_pos: np.ndarray
    """``(N, nj)`` hinge angles (rad)."""
    joint_vel: np.ndarray
    """``(N, nj)`` hinge velocities (rad/s)."""


def proprioception_dim(nj: int) -> int:
    """Width of ``s_t``."""
    return 6 + 3 * nj


def goal_dim(nj: int) -> int:
    """Width of ``g_t``."""
    return 2 * nj + 9


def privileged_dim(k: int) -> int:
    """Width of the critic's extra terms."""
    return 1 + 6 * k


def proprioception(robot: KinematicState, root: int, last_action: np.ndarray) -> np.ndarray:
    """``s_t`` of every environment: ``(N, 6 + 3 nj)``.

    Args:
        robot: Current robot state.
        root: Index of the root body among the tracked bodies.
        last_action: ``(N, nj)`` previous normalised action.
    """
    quat = robot.body_quat[:, root]
    lin = quat_rotate_inv(quat, robot.body_lin_vel[:, root])  # (N, 3) root frame
    ang = quat_rotate_inv(quat, robot.body_ang_vel[:, root])  # (N, 3) root frame
    return np.concatenate([lin, ang, robot.joint_pos, robot.joint_vel, last_action], axis=1)


def tracking_goal(robot: KinematicState, ref_next: KinematicState, root: int) -> np.ndarray:
    """``g_t`` of every environment: ``(N, 2 nj + 9)``.

    Args:
        robot: Current robot state (time t).
        ref_next: Reference at frame t+1.
        root: Index of the root body among the tracked bodies.
    """
    quat = robot.body_quat[:, root]
    dpos = quat_rotate_inv(quat, ref_next.body_pos[:, root] - robot.body_pos[:, root])
    quat_inv = quat * np.array([1.0, -1.0, -1.0, -1.0])
    drot = quat_to_rot6d(quat_mul(quat_inv, ref_next.body_quat[:, root]))  # (N, 6)
    return np.concatenate([ref_next.joint_pos, ref_next.joint_vel, dpos, drot], axis=1)


def privileged(robot: KinematicState, ref_next: KinematicState, root: int) -> np.ndarray:
    """Critic-only terms: ``(N, 1 + 6K)`` = root height, robot tracked-body positions and
    next-frame reference tracked-body positions, both relative to the robot's root, in its frame.
    """
    quat = robot.body_quat[:, root][:, None]  # (N, 1, 4)
    origin = robot.body_pos[:, root][:, None]  # (N, 1, 3)
    n = robot.body_pos.shape[0]
    own = quat_rotate_inv(quat, robot.body_pos - origin).reshape(n, -1)
    ref = quat_rotate_inv(quat, ref_next.body_pos - origin).reshape(n, -1)
    return np.concatenate([robot.body_pos[:, root, 2:3], own, ref], axis=1)
