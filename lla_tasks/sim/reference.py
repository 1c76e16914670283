"""Reference motions: retargeted qpos at the control rate → cached kinematic targets.

A clip arrives as ``(T, nq)`` float64 qpos in MuJoCo layout (free joint: position xyz in
metres, quaternion wxyz; then the hinge angles in radians, model order) at 50 Hz, the control
rate. ``ReferenceMotion.from_qpos`` runs ``mj_kinematics`` once per frame and caches, for
the tracked bodies, world positions, orientations and finite-difference linear and angular
velocities, plus joint angles and velocities. World frame, Z-up.

Synthetic references for tests and smoke runs: ``standing_qpos`` (the nominal pose),
``arm_wave_qpos`` (standing with a sinusoidal arm gesture) and ``falling_qpos`` (the rigid
nominal pose tipping forward about the toes by 90°).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from lla_tasks.errors import BadClipError
from lla_tasks.sim.model import SimModel
from lla_tasks.sim.quat import angular_velocity_fd, quat_from_axis_angle, quat_mul, quat_rotate

__all__ = [
    "ReferenceMotion",
    "forward_kinematics",
    "resample_qpos",
    "standing_qpos",
    "arm_wave_qpos",
    "falling_qpos",
    "list_clip_ids",
    "load_reference",
]


@dataclass(frozen=True, eq=False)
class ReferenceMotion:
    """Kinematic targets of one clip at the control rate (arrays indexed by frame first).

    Body arrays cover ``SimModel.tracked_bodies`` (K bodies, same order).
    """

    clip_id: str
    """Clip identifier."""
    fps: float
    """Frame rate (Hz), equal to the control rate."""
    qpos: np.ndarray
    """``(T, nq)`` qpos (unit root quaternions)."""
    joint_pos: np.ndarray
    """``(T, nj)`` hinge angles (rad)."""
    joint_vel: np.ndarray
    """``(T, nj)`` hinge velocities (rad/s), central differences."""
    body_pos: np.ndarray
    """``(T, K, 3)`` world positions of the tracked bodies (m)."""
    body_quat: np.ndarray
    """``(T, K, 4)`` world orientations (wxyz)."""
    body_lin_vel: np.ndarray
    """``(T, K, 3)`` world linear velocities of the body origins (m/s)."""
    body_ang_vel: np.ndarray
    """``(T, K, 3)`` world angular velocities (rad/s)."""
    root_index: int
    """Index of the root body among the K tracked bodies."""

    @property
    def num_frames(self) -> int:
        return int(self.qpos.shape[0])

    @property
    def duration(self) -> float:
        """Seconds from the first to the last frame."""
        return (self.num_frames - 1) / self.fps

    def qvel(self, frame: int) -> np.ndarray:
        """``(nv,)`` MuJoCo velocity at ``frame``: root linear (world), root angular (root
        frame, MuJoCo's free-joint convention), hinge velocities."""
        r = self.root_index
        quat = self.qpos[frame, 3:7]
        ang_local = quat_rotate(quat * np.array([1, -1, -1, -1]), self.body_ang_vel[frame, r])
        return np.concatenate([self.body_lin_vel[frame, r], ang_local, self.joint_vel[frame]])

    @classmethod
    def from_qpos(cls, sim: SimModel, qpos: np.ndarray, fps: float, clip_id: str = "clip"
                  ) -> ReferenceMotion:
        """Build the cached targets of a clip.

        Args:
            sim: The simulation model (its control rate must equal ``fps`` after resampling).
            qpos: ``(T, nq)`` qpos trajectory at ``fps``.
            fps: Its frame rate (Hz); resampled to the control rate when different.
            clip_id: Identifier carried into logs and tables.

        Raises:
            BadClipError: wrong width, fewer than 2 frames, non-finite values or zero quaternions.
        """
        qpos = validate_qpos(sim, np.asarray(qpos, dtype=np.float64), clip_id)
        rate = 1.0 / sim.control_dt
        if abs(fps - rate) > 1e-6:
            qpos = resample_qpos(qpos, fps, rate)
        dt = 1.0 / rate
        pos, quat = forward_kinematics(sim, qpos, sim.tracked_bodies)
        joint_pos = qpos[:, sim.qpos_adr]
        return cls(
            clip_id=clip_id, fps=rate, qpos=qpos, joint_pos=joint_pos,
            joint_vel=np.gradient(joint_pos, dt, axis=0),
            body_pos=pos, body_quat=quat, body_lin_vel=np.gradient(pos, dt, axis=0),
            body_ang_vel=angular_velocity_fd(quat, dt), root_index=sim.root_index,
        )


def validate_qpos(sim: SimModel, qpos: np.ndarray, clip_id: str) -> np.ndarray:
    """Check shape and values; return a copy with unit root quaternions."""
    nq = sim.model.nq
    if qpos.ndim != 2 or qpos.shape[1] != nq:
        raise BadClipError(clip_id, "qpos_shape", f"expected (T, {nq}), got {qpos.shape}")
    if qpos.shape[0] < 2:
        raise BadClipError(clip_id, "too_short", f"{qpos.shape[0]} frames (need >= 2)")
    if not np.all(np.isfinite(qpos)):
        raise BadClipError(clip_id, "nan_values", "qpos has NaN or inf")
    norm = np.linalg.norm(qpos[:, 3:7], axis=1)
    if np.any(norm < 1e-6):
        raise BadClipError(clip_id, "zero_quaternion", "a root quaternion has zero norm")
    out = qpos.copy()
    out[:, 3:7] /= norm[:, None]
    return out


def forward_kinematics(sim: SimModel, qpos: np.ndarray, bodies: np.ndarray | None = None
                       ) -> tuple[np.ndarray, np.ndarray]:
    """World poses of ``bodies`` (default: all bodies 1…nbody−1) for every frame of ``qpos``.

    Returns:
        ``(T, B, 3)`` positions (m) and ``(T, B, 4)`` orientations (wxyz).
    """
    model = sim.model
    ids = np.arange(1, model.nbody) if bodies is None else np.asarray(bodies)
    data = mujoco.MjData(model)
    pos = np.empty((len(qpos), len(ids), 3))
    quat = np.empty((len(qpos), len(ids), 4))
    for t, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        pos[t] = data.xpos[ids]
        quat[t] = data.xquat[ids]
    return pos, quat


def resample_qpos(qpos: np.ndarray, fps_in: float, fps_out: float) -> np.ndarray:
    """Resample a qpos track: linear for positions and angles, normalised lerp for the root
    quaternion (hemisphere-aligned first). ``(T, nq)`` → ``(T', nq)`` over the same span."""
    duration = (len(qpos) - 1) / fps_in
    n_out = int(np.floor(duration * fps_out + 1e-9)) + 1
    t_out = np.arange(n_out) / fps_out * fps_in
    i0 = np.clip(np.floor(t_out).astype(int), 0, len(qpos) - 1)
    i1 = np.clip(i0 + 1, 0, len(qpos) - 1)
    w = (t_out - i0)[:, None]
    quat = qpos[:, 3:7].copy()
    for t in range(1, len(quat)):  # consistent hemisphere so that lerp takes the short way
        if np.dot(quat[t], quat[t - 1]) < 0:
            quat[t] = -quat[t]
    out = (1 - w) * qpos[i0] + w * qpos[i1]
    q = (1 - w) * quat[i0] + w * quat[i1]
    out[:, 3:7] = q / np.linalg.norm(q, axis=1, keepdims=True)
    return out


def standing_qpos(sim: SimModel, seconds: float = 4.0, fps: float = 50.0) -> np.ndarray:
    """The nominal standing pose held still: ``(T, nq)``."""
    n = int(round(seconds * fps)) + 1
    return np.tile(sim.nominal_qpos, (n, 1))


def arm_wave_qpos(sim: SimModel, seconds: float = 4.0, fps: float = 50.0,
                  amplitude: float = 0.6, frequency_hz: float = 0.5) -> np.ndarray:
    """Standing with both arms swinging: shoulder pitch and elbow angles follow
    ``amplitude · sin(2π f t)`` (ramped in over the first half second) around the nominal pose."""
    qpos = standing_qpos(sim, seconds, fps)
    t = np.arange(len(qpos)) / fps
    wave = amplitude * np.sin(2 * np.pi * frequency_hz * t) * np.clip(t / 0.5, 0, 1)
    for name, sign in (("shoulder_pitch", -1.0), ("elbow", -0.5)):
        for side, mirror in (("left", 1.0), ("right", -1.0)):
            idx = [i for i, j in enumerate(sim.joint_names)
                   if side in j.lower() and name in j.lower()]
            for i in idx:
                lo, hi = sim.joint_range[i]
                qpos[:, sim.qpos_adr[i]] = np.clip(qpos[:, sim.qpos_adr[i]]
                                                   + sign * mirror * wave, lo, hi)
    return qpos


def falling_qpos(sim: SimModel, seconds: float = 3.0, fps: float = 50.0,
                 hold_s: float = 0.5, fall_s: float = 1.0) -> np.ndarray:
    """The rigid nominal pose tipping forward by 90° about a pivot line at the toes (y axis
    through x = 0.15 m, z = 0) after ``hold_s`` seconds, over ``fall_s`` seconds, then lying."""
    qpos = standing_qpos(sim, seconds, fps)
    t = np.arange(len(qpos)) / fps
    angle = 0.5 * np.pi * np.clip((t - hold_s) / fall_s, 0.0, 1.0) ** 2
    rot = quat_from_axis_angle(np.array([0.0, 1.0, 0.0]), angle)  # (T, 4), pitch forward
    pivot = np.array([0.15, 0.0, 0.0])
    qpos[:, 0:3] = pivot + quat_rotate(rot, qpos[:, 0:3] - pivot)
    qpos[:, 3:7] = quat_mul(rot, qpos[:, 3:7])
    return qpos


def list_clip_ids(qpos_dir: str | Path) -> list[str]:
    """Clip ids (file stems) of ``<qpos_dir>/*.npy``, sorted."""
    return sorted(p.stem for p in Path(qpos_dir).glob("*.npy") if not p.name.startswith("."))


def load_reference(sim: SimModel, path: str | Path, clip_id: str | None = None,
                   fps: float = 50.0) -> ReferenceMotion:
    """Load one retargeted ``<clip_id>.npy`` (``(T, nq)`` at ``fps``) as a reference.

    Raises:
        BadClipError: unreadable file or invalid qpos.
    """
    path = Path(path)
    clip_id = clip_id or path.stem
    try:
        qpos = np.load(path, allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise BadClipError(path, "unreadable", str(exc)) from exc
    return ReferenceMotion.from_qpos(sim, qpos, fps, clip_id)
