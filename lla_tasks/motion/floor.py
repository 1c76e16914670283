"""Floor placement: put a clip's ground contact at z = 0.

Mocap files record heights relative to whatever the capture volume called zero (CMU clips
stand 3–7 cm high). We estimate the floor from the stance contacts of the feet and shift the
clip vertically so that a stance foot's lowest joint (the SMPL toe/ball joint, which sits
above the sole) is at ``toe_height`` — i.e. the soles rest at z = 0.
"""

from __future__ import annotations

import numpy as np

from lla_tasks.motion.skeleton import FOOT_JOINTS

__all__ = ["estimate_floor", "place_on_floor", "stance_mask"]

_FOOT = [i for pair in FOOT_JOINTS for i in pair]


def stance_mask(joints: np.ndarray, fps: float, speed_threshold: float = 0.3) -> np.ndarray:
    """Frames where the per-frame lowest foot joint moves slower than ``speed_threshold``.

    Args:
        joints: ``(T, 22, 3)`` metres, Z-up.
        fps: Frame rate (Hz).
        speed_threshold: Horizontal speed (m/s) under which the lowest foot joint is in stance.

    Returns:
        ``(T,)`` bool.
    """
    feet = joints[:, _FOOT]  # (T, 4, 3)
    lowest = np.argmin(feet[:, :, 2], axis=1)  # (T,)
    pos = feet[np.arange(len(feet)), lowest]  # (T, 3)
    vel = np.zeros(len(pos))
    if len(pos) > 1:
        # Speed of the same joint between consecutive frames (central where possible).
        idx = np.arange(len(pos))
        nxt = np.minimum(idx + 1, len(pos) - 1)
        prv = np.maximum(idx - 1, 0)
        a = feet[nxt, lowest, :2]
        b = feet[prv, lowest, :2]
        vel = np.linalg.norm(a - b, axis=-1) / np.maximum(nxt - prv, 1) * fps
    return vel < speed_threshold


def estimate_floor(joints: np.ndarray, fps: float, speed_threshold: float = 0.3) -> float:
    """Height (m) of the lowest foot joint in stance: the median over stance frames.

    Falls back to the 5th percentile of the lowest joint of the whole body when the feet are
    never in stance (e.g. a clip that is airborne or on hands and knees throughout).
    """
    lowest_foot = joints[:, _FOOT, 2].min(axis=1)  # (T,)
    stance = stance_mask(joints, fps, speed_threshold)
    if stance.sum() >= max(3, 0.1 * len(joints)):
        return float(np.median(lowest_foot[stance]))
    return float(np.percentile(joints[:, :, 2].min(axis=1), 5))


def place_on_floor(
    joints: np.ndarray, fps: float, toe_height: float = 0.02, speed_threshold: float = 0.3
) -> tuple[np.ndarray, float]:
    """Shift a clip vertically so its stance foot joints stand ``toe_height`` above z = 0.

    Returns:
        The shifted ``(T, 22, 3)`` float32 joints and the applied vertical shift (m).
    """
    shift = toe_height - estimate_floor(joints, fps, speed_threshold)
    out = joints.astype(np.float32, copy=True)
    out[..., 2] += np.float32(shift)
    return out, float(shift)
