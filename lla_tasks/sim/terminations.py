"""Early-termination checks (BeyondMimic's), batched; each returns ``(N,)`` bool.

Reasons are bit flags so that one integer per environment records every check that fired;
``reason_names`` decodes them for tables and reports.
"""

from __future__ import annotations

import numpy as np

from lla_tasks.sim.config import TerminationConfig
from lla_tasks.sim.observations import KinematicState
from lla_tasks.sim.quat import quat_to_mat

__all__ = [
    "REASONS",
    "anchor_height_exceeded",
    "anchor_orientation_exceeded",
    "end_effector_height_exceeded",
    "unstable",
    "check_terminations",
    "reason_names",
    "primary_reason",
]

REASONS: dict[str, int] = {
    "anchor_height": 1,
    "anchor_orientation": 2,
    "end_effector_height": 4,
    "ground_contact": 8,
    "unstable": 16,
}
"""Bit flag of each failure reason."""


def anchor_height_exceeded(robot: KinematicState, ref: KinematicState, anchor: int,
                           threshold: float) -> np.ndarray:
    """``|z_anchor − ẑ_anchor| > threshold`` (m)."""
    return np.abs(robot.body_pos[:, anchor, 2] - ref.body_pos[:, anchor, 2]) > threshold


def projected_gravity_z(quat: np.ndarray) -> np.ndarray:
    """z component of the unit gravity direction (0, 0, −1) in the body frame: ``(...)``.

    −1 upright, 0 lying on a side, +1 upside down.
    """
    return -quat_to_mat(quat)[..., 2, 2]


def anchor_orientation_exceeded(robot: KinematicState, ref: KinematicState, anchor: int,
                                threshold: float) -> np.ndarray:
    """The anchor's projected-gravity z differs from the reference's by more than threshold."""
    err = projected_gravity_z(robot.body_quat[:, anchor]) - projected_gravity_z(
        ref.body_quat[:, anchor])
    return np.abs(err) > threshold


def end_effector_height_exceeded(robot: KinematicState, ref: KinematicState,
                                 bodies: np.ndarray, threshold: float) -> np.ndarray:
    """Any end-effector body's height error exceeds ``threshold`` (m)."""
    err = np.abs(robot.body_pos[:, bodies, 2] - ref.body_pos[:, bodies, 2])  # (N, E)
    return np.any(err > threshold, axis=-1)


def unstable(qpos: np.ndarray, qvel: np.ndarray, max_speed: float = 1.0e3) -> np.ndarray:
    """Non-finite state or any speed above ``max_speed`` (simulation blew up)."""
    finite = np.all(np.isfinite(qpos), axis=1) & np.all(np.isfinite(qvel), axis=1)
    return ~finite | np.any(np.abs(np.nan_to_num(qvel)) > max_speed, axis=1)


def check_terminations(cfg: TerminationConfig, robot: KinematicState, ref: KinematicState,
                       anchor: int, end_effectors: np.ndarray, ground_contact: np.ndarray,
                       qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
    """Bit flags ``(N,)`` int32 of every failure check that fired (0 = still alive).

    Args:
        cfg: Thresholds (0 disables a check).
        robot: Robot state; ref: reference at the same frame.
        anchor: Anchor index among the tracked bodies.
        end_effectors: ``(E,)`` indices among the tracked bodies.
        ground_contact: ``(N,)`` bool, a non-foot body touches the floor.
        qpos, qvel: ``(N, nq)``, ``(N, nv)`` raw state (for the stability check).
    """
    flags = np.zeros(qpos.shape[0], dtype=np.int32)
    if cfg.anchor_height > 0:
        flags |= REASONS["anchor_height"] * anchor_height_exceeded(
            robot, ref, anchor, cfg.anchor_height)
    if cfg.anchor_orientation > 0:
        flags |= REASONS["anchor_orientation"] * anchor_orientation_exceeded(
            robot, ref, anchor, cfg.anchor_orientation)
    if cfg.end_effector_height > 0:
        flags |= REASONS["end_effector_height"] * end_effector_height_exceeded(
            robot, ref, end_effectors, cfg.end_effector_height)
    if cfg.ground_contact:
        flags |= REASONS["ground_contact"] * ground_contact.astype(np.int32)
    flags |= REASONS["unstable"] * unstable(qpos, qvel)
    return flags


def reason_names(flags: int) -> list[str]:
    """Names of the reasons set in one flag word, in ``REASONS`` order."""
    return [name for name, bit in REASONS.items() if int(flags) & bit]


def primary_reason(flags: int) -> str:
    """The first reason set (``"ok"`` when none)."""
    names = reason_names(flags)
    return names[0] if names else "ok"
