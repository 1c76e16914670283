"""The in-memory human motion clip every source adapts to."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lla_tasks.motion.skeleton import NUM_JOINTS

__all__ = ["HumanMotion", "resample_joints", "validate_joints"]


@dataclass(frozen=True)
class HumanMotion:
    """A human motion on the SMPL-22 skeleton.

    Attributes:
        joints: ``(T, 22, 3)`` float32 joint positions, metres, Z-up world frame.
        fps: Sampling rate in frames per second.
        texts: Captions of the clip (may be empty; the stage supplies defaults).
        meta: Free-form provenance (source units, skipped frames, ...), JSON-serialisable.
    """

    joints: np.ndarray
    fps: float
    texts: tuple[str, ...] = ()
    meta: dict = field(default_factory=dict)

    @property
    def num_frames(self) -> int:
        return int(self.joints.shape[0])

    @property
    def duration_s(self) -> float:
        return self.num_frames / self.fps


def validate_joints(joints: np.ndarray) -> str | None:
    """Return a reason string when ``joints`` is not a usable ``(T, 22, 3)`` clip, else None."""
    if joints.ndim != 3 or joints.shape[1:] != (NUM_JOINTS, 3):
        return f"shape {joints.shape} is not (T, {NUM_JOINTS}, 3)"
    if joints.shape[0] == 0:
        return "zero frames"
    if not np.isfinite(joints).all():
        return "non-finite values (NaN or inf)"
    return None


def resample_joints(joints: np.ndarray, src_fps: float, dst_fps: float) -> np.ndarray:
    """Resample joint positions to a new rate by linear interpolation in time.

    Args:
        joints: ``(T, J, 3)`` positions sampled at ``src_fps``.
        src_fps: Source rate (Hz).
        dst_fps: Target rate (Hz).

    Returns:
        ``(T', J, 3)`` float32 with ``T' = floor((T - 1) * dst_fps / src_fps) + 1`` frames; the
        first frame is kept, the last sample never lies past the source's last frame.
    """
    t_src = joints.shape[0]
    if t_src == 0:
        return joints.astype(np.float32)
    if abs(src_fps - dst_fps) < 1e-9:
        return joints.astype(np.float32, copy=True)
    duration = (t_src - 1) / src_fps
    n_dst = int(np.floor(duration * dst_fps + 1e-9)) + 1
    t = np.arange(n_dst) / dst_fps * src_fps  # fractional source indices
    i0 = np.clip(np.floor(t).astype(int), 0, t_src - 1)
    i1 = np.clip(i0 + 1, 0, t_src - 1)
    w = (t - i0)[:, None, None]
    out = (1.0 - w) * joints[i0] + w * joints[i1]
    return out.astype(np.float32)
