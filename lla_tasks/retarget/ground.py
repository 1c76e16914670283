"""Ground handling: stance from the human feet, locked robot feet, soles on the floor.

Steps (all vectorised over the clip, before any IK):

1. :func:`detect_contacts`: a human foot point (ankle = heel proxy, SMPL ``*_foot`` = toe) is in
   contact while it is within ``height_threshold_m`` of its resting height (5th percentile of
   its height over the clip) and moves horizontally slower than ``speed_threshold_m_s``; runs
   shorter than ``min_duration_s`` are dropped and gaps shorter than ``max_gap_s`` filled.
   A foot is in *stance* while its heel or toe is in contact, *flat* while its heel is.
2. :func:`foot_targets`: the robot foot's yaw is the human foot's (read from the normal of the
   shin–foot plane, so it stays defined with the toes pointing down) and its pitch is the
   human's relative to the flat-foot pitch, forced flat while the heel is down. The robot toe
   point (front of the sole) is locked in x, y at its median over each stance run and eased
   (smoothstep over ``blend_s``) to the free target before and after the run, so stance feet do
   not slide and a foot rolling onto its toes pivots about them. Near a stance the lock also
   holds while the sole target is below ``lock_height_m`` and releases by ``release_height_m``:
   feet lift before they move and land before they stop. The height is analytic: the lowest
   point of the sole under the target orientation is put at the human foot's clearance above
   its resting height (times ``clearance_scale``), at least ``swing_clearance_m`` in mid-swing
   (:func:`swing_bump`), and eased to exactly z = 0 inside each stance. Airborne feet stay up.
3. :func:`ground_offset`: one vertical offset per frame for the whole upper body so that the
   scaled leg chain of the stance foot (both feet, weighted, when airborne) ends at its target,
   then :func:`reach_offset` lowers the pelvis where a leg could not reach its foot target.
4. :func:`two_bone_knees`: knees placed exactly at the robot's thigh and shin lengths from hip
   and ankle target, in the plane of the foot's heading (a robot knee bends over its toes; the
   ankle has no yaw joint, so a human knee splayed off the foot direction is unreachable).

No IK result is needed; the soles of the IK solution may still be a few millimetres off, which
the retargeter removes by lifting penetrating frames (:func:`lift_out_of_floor`).

World frame: Z-up, metres, radians; ``(T, 2, ...)`` arrays are (left, right).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lla_tasks.motion.skeleton import FOOT_JOINTS, JOINT_INDEX
from lla_tasks.retarget.config import StanceConfig
from lla_tasks.retarget.scaling import RobotSkeleton, ScaledHuman

__all__ = [
    "Contacts",
    "FootTargets",
    "gaussian_smooth",
    "runs",
    "clean_mask",
    "smoothstep",
    "nearest_run",
    "edge_weight",
    "inner_weight",
    "swing_bump",
    "detect_contacts",
    "foot_targets",
    "ground_offset",
    "reach_offset",
    "two_bone_knees",
    "lift_out_of_floor",
    "rot_z_y",
]

REST_PERCENTILE = 5.0
"""Percentile of a foot point's height taken as its resting height (robust to a few bad frames)."""


def gaussian_smooth(x: np.ndarray, sigma_frames: float) -> np.ndarray:
    """Gaussian filter along axis 0 with edge replication; identity for sigma below 0.1 frame."""
    if sigma_frames < 0.1 or len(x) < 2:
        return np.array(x, dtype=np.float64, copy=True)
    r = int(np.ceil(3 * sigma_frames))
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma_frames) ** 2)
    k /= k.sum()
    pad = np.concatenate([np.repeat(x[:1], r, axis=0), x, np.repeat(x[-1:], r, axis=0)])
    flat = pad.reshape(len(pad), -1)
    out = np.stack([np.convolve(flat[:, i], k, mode="valid") for i in range(flat.shape[1])], axis=1)
    return out.reshape(x.shape)


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Half-open ``[start, end)`` index ranges where a ``(T,)`` bool mask is True."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    d = np.diff(m.astype(np.int8))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(), strict=True))


def clean_mask(mask: np.ndarray, fps: float, min_duration_s: float, max_gap_s: float) -> np.ndarray:
    """Fill gaps shorter than ``max_gap_s`` then drop runs shorter than ``min_duration_s``."""
    out = np.asarray(mask, bool).copy()
    max_gap = int(round(max_gap_s * fps))
    spans = runs(out)
    for (_, e0), (s1, _) in zip(spans[:-1], spans[1:], strict=True):
        if s1 - e0 <= max_gap:
            out[e0:s1] = True
    min_len = int(round(min_duration_s * fps))
    for s, e in runs(out):
        if e - s < min_len:
            out[s:e] = False
    return out


def smoothstep(x: np.ndarray) -> np.ndarray:
    """``3x² − 2x³`` on [0, 1] (zero slope at both ends), clipped outside."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def nearest_run(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For every frame, the run of ``mask`` it belongs to (runs own the gaps up to the midpoint).

    Returns:
        ``owner (T,)`` index in :func:`runs` (−1 when the mask has no run), ``dist (T,)``
        frames outside the owner run (0 inside) and ``half (T,)`` frames from the owner run's
        edge to the end of its region on that side (the gap midpoint or the clip end).
    """
    n = len(mask)
    owner, dist, half = np.full(n, -1), np.zeros(n), np.ones(n)
    spans = runs(mask)
    for i, (s, e) in enumerate(spans):
        lo = 0 if i == 0 else (spans[i - 1][1] + s) // 2
        hi = n if i == len(spans) - 1 else (e + spans[i + 1][0]) // 2
        t = np.arange(lo, hi)
        owner[lo:hi] = i
        dist[lo:hi] = np.where(t < s, s - t, np.where(t >= e, t - e + 1, 0))
        half[lo:hi] = np.where(t < s, s - lo, np.where(t >= e, hi - e, 1))
    return owner, dist, np.maximum(half, 1)


def edge_weight(mask: np.ndarray, fps: float, blend_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Weight of the owner run: 1 inside runs, easing to 0 over ``blend_s`` outside them.

    Returns:
        ``weight (T,)`` in [0, 1] (smoothstep ramps, never reaching past the gap midpoint) and
        ``owner (T,)`` from :func:`nearest_run`.
    """
    owner, dist, half = nearest_run(mask)
    r = max(blend_s * fps, 1e-9)
    w = smoothstep(1.0 - dist / np.minimum(r + 1.0, half))
    return np.where(owner >= 0, w, 0.0), owner


def inner_weight(mask: np.ndarray, fps: float, blend_s: float) -> np.ndarray:
    """``(T,)`` weight 0 outside runs, easing up to 1 over ``blend_s`` inside each run's ends."""
    n = len(mask)
    weight = np.zeros(n)
    r = max(blend_s * fps, 0.0)
    for s, e in runs(mask):
        t = np.arange(s, e)
        weight[s:e] = smoothstep(np.minimum(t - s + 1, e - t) / (r + 1.0))
    return weight


@dataclass(frozen=True)
class Contacts:
    """Human foot contacts per frame, ``(T, 2)`` bool (left, right)."""

    heel: np.ndarray
    """Ankle joint in contact (foot flat or heel strike)."""
    toe: np.ndarray
    """Toe joint (SMPL ``*_foot``) in contact."""

    @property
    def stance(self) -> np.ndarray:
        """``(T, 2)`` heel or toe in contact."""
        return self.heel | self.toe


def _point_contact(p: np.ndarray, fps: float, cfg: StanceConfig) -> tuple[np.ndarray, np.ndarray]:
    """Contact mask ``(T,)`` and clearance ``(T,)`` (m above rest) of one point track ``(T, 3)``."""
    ps = gaussian_smooth(p, 0.01 * fps)
    speed = (
        np.linalg.norm(np.gradient(ps[:, :2], axis=0), axis=-1) * fps
        if len(p) > 1
        else np.zeros(len(p))
    )
    clearance = ps[:, 2] - np.percentile(ps[:, 2], REST_PERCENTILE)
    raw = (clearance < cfg.height_threshold_m) & (speed < cfg.speed_threshold_m_s)
    return clean_mask(raw, fps, cfg.min_duration_s, cfg.max_gap_s), np.maximum(clearance, 0.0)


def detect_contacts(
    joints: np.ndarray, fps: float, cfg: StanceConfig
) -> tuple[Contacts, np.ndarray]:
    """Heel and toe contacts of both human feet, and each foot's clearance.

    Args:
        joints: ``(T, 22, 3)`` SMPL-22 positions, metres, Z-up.
        fps: Frame rate (Hz).
        cfg: Thresholds.

    Returns:
        :class:`Contacts` and ``clearance (T, 2)``: the lower of the heel's and the toe's height
        above their resting heights (m, >= 0), the human foot's distance from the floor.
    """
    heel, toe, clear = [], [], []
    for ankle, toe_j in FOOT_JOINTS:
        h, ch = _point_contact(joints[:, ankle].astype(np.float64), fps, cfg)
        t, ct = _point_contact(joints[:, toe_j].astype(np.float64), fps, cfg)
        heel.append(h)
        toe.append(t)
        clear.append(np.minimum(ch, ct))
    return Contacts(np.stack(heel, 1), np.stack(toe, 1)), np.stack(clear, 1)


def rot_z_y(yaw: np.ndarray, pitch: np.ndarray) -> np.ndarray:
    """Rotations ``Rz(yaw) @ Ry(pitch)`` as ``(..., 3, 3)``; positive pitch tips +x downwards."""
    cy, sy, cp, sp = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch)
    z = np.zeros_like(yaw)
    return np.stack(
        [
            np.stack([cy * cp, -sy, cy * sp], -1),
            np.stack([sy * cp, cy, sy * sp], -1),
            np.stack([-sp, z, cp], -1),
        ],
        -2,
    )


def _blend_locked(
    free: np.ndarray, weight: np.ndarray, owner: np.ndarray, locks: np.ndarray
) -> np.ndarray:
    """``(1 − w) free + w lock[owner]`` per frame; ``free`` ``(T, ...)``, ``locks`` ``(R, ...)``."""
    if len(locks) == 0:
        return free.copy()
    lk = locks[np.maximum(owner, 0)]
    w = weight.reshape(-1, *([1] * (free.ndim - 1)))
    return (1.0 - w) * free + w * lk


@dataclass(frozen=True)
class FootTargets:
    """Robot foot body targets, world frame."""

    pos: np.ndarray
    """(T, 2, 3) foot body origin (m)."""
    rot: np.ndarray
    """(T, 2, 3, 3) foot body orientation (before the body's rest rotation)."""
    yaw: np.ndarray
    """(T, 2) foot heading (rad, unwrapped)."""
    stance_weight: np.ndarray
    """(T, 2) 1 during stance, ramping to 0 over the blend window."""


def _foot_angles(
    joints: np.ndarray, ankle: int, toe: int, knee: int, heel: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Unwrapped yaw ``(T,)`` and pitch relative to the flat-foot pitch ``(T,)`` of a human foot.

    The foot frame has x along ankle → toe and y normal to the shin–foot plane
    (``(knee − ankle) × (toe − ankle)``); yaw is read from y, so it stays defined when the toes
    point straight down, and pitch is the x axis' angle below the horizontal in that heading.
    """
    j = joints.astype(np.float64)
    f = j[:, toe] - j[:, ankle]
    y = np.cross(j[:, knee] - j[:, ankle], f)
    yaw = np.unwrap(np.arctan2(-y[:, 0], y[:, 1]))
    fwd = np.stack([np.cos(yaw), np.sin(yaw)], axis=-1)
    pitch = np.arctan2(-f[:, 2], np.sum(f[:, :2] * fwd, axis=-1))
    rest = np.median(pitch[heel]) if heel.any() else np.median(pitch)
    return yaw, pitch - rest


def swing_bump(mask: np.ndarray, fps: float, rise_s: float) -> np.ndarray:
    """``(T,)`` in [0, 1]: 0 in stance, easing up to 1 over ``rise_s`` after a stance and back
    down before the next one (a short swing peaks lower). Before the first and after the last
    stance the foot is taken to be mid-swing at the clip boundary. No stance at all: zeros."""
    n = len(mask)
    out = np.zeros(n)
    spans = runs(mask)
    if not spans:
        return out
    r = max(rise_s * fps, 0.0) + 1.0
    t = np.arange(n)
    bounds = [(None, spans[0][0])] + [
        (e, s) for (_, e), (s, _) in zip(spans[:-1], spans[1:], strict=True)
    ]
    bounds.append((spans[-1][1], None))
    for e, s_next in bounds:
        lo, hi = (0 if e is None else e), (n if s_next is None else s_next)
        tt = t[lo:hi]
        after = np.full(len(tt), np.inf) if e is None else tt - e + 1
        before = np.full(len(tt), np.inf) if s_next is None else s_next - tt
        out[lo:hi] = smoothstep(np.minimum(after, before) / r)
    return out


def _xy_lock_weight(
    owner: np.ndarray,
    dist: np.ndarray,
    half: np.ndarray,
    w_time: np.ndarray,
    sole: np.ndarray,
    cfg: StanceConfig,
) -> np.ndarray:
    """Weight of the locked x, y: the time ramp, or full while the sole is below
    ``lock_height_m`` (easing off up to ``release_height_m``) within the owner's region."""
    span = max(cfg.release_height_m - cfg.lock_height_m, 1e-6)
    w_height = smoothstep((cfg.release_height_m - sole) / span)
    window = smoothstep(1.0 - dist / half)  # 0 where the owner changes
    return np.where(owner >= 0, np.maximum(w_time, w_height * window), 0.0)


def foot_targets(
    joints: np.ndarray,
    fps: float,
    scaled: ScaledHuman,
    skel: RobotSkeleton,
    contacts: Contacts,
    clearance: np.ndarray,
    cfg: StanceConfig,
) -> FootTargets:
    """Robot foot targets with stance locking and soles on the floor (see the module docstring).

    Args:
        joints: ``(T, 22, 3)`` human positions (m, Z-up).
        fps: Frame rate (Hz).
        scaled: The human rebuilt with robot proportions (its chain ankles give the free x, y).
        skel: Robot geometry (sole points, toe points).
        contacts: Human contacts.
        clearance: ``(T, 2)`` human foot clearance (m).
        cfg: Stance settings.
    """
    n = len(joints)
    pos, rot = np.zeros((n, 2, 3)), np.zeros((n, 2, 3, 3))
    wst, yaws = np.zeros((n, 2)), np.zeros((n, 2))
    for k, (ankle, toe) in enumerate(FOOT_JOINTS):
        knee = JOINT_INDEX[("left_knee", "right_knee")[k]]
        stance = contacts.stance[:, k]
        yaw, pitch = _foot_angles(joints, ankle, toe, knee, contacts.heel[:, k])
        w_flat, _ = edge_weight(contacts.heel[:, k], fps, cfg.blend_s)
        w, owner = edge_weight(stance, fps, cfg.blend_s)
        _, dist, half = nearest_run(stance)
        spans = runs(stance)
        yaw = _blend_locked(yaw, w, owner, np.array([np.median(yaw[s:e]) for s, e in spans]))
        r = rot_z_y(yaw, (1.0 - w_flat) * pitch)  # (T, 3, 3)
        sole = (
            (1.0 - inner_weight(stance, fps, cfg.blend_s)) * clearance[:, k] * cfg.clearance_scale
        )  # (T,) target height of the lowest sole point
        sole = np.maximum(sole, cfg.swing_clearance_m * swing_bump(stance, fps, cfg.swing_rise_s))
        toe_free = scaled.ankles[:, k] + r @ skel.toe_point[k]  # (T, 3)
        toe_lock = np.array([np.median(toe_free[s:e, :2], axis=0) for s, e in spans]).reshape(-1, 2)
        w_xy = _xy_lock_weight(owner, dist, half, w, sole, cfg)
        toe_xy = _blend_locked(toe_free[:, :2], w_xy, owner, toe_lock)
        pos[:, k, :2] = toe_xy - (r @ skel.toe_point[k])[:, :2]
        lowest = skel.foot.lowest_offsets(np.repeat(r[:, None], 2, axis=1))[:, k]
        pos[:, k, 2] = sole - lowest
        rot[:, k], wst[:, k], yaws[:, k] = r, w, yaw
    return FootTargets(pos=pos, rot=rot, yaw=yaws, stance_weight=wst)


def ground_offset(scaled: ScaledHuman, feet: FootTargets, fps: float) -> np.ndarray:
    """Vertical offset ``(T,)`` (m) that puts the scaled leg chain on the foot targets.

    Per frame, the chain-to-target height error of each foot is averaged with weight
    ``stance_weight + 0.05`` (so the stance foot decides, and both feet do while airborne),
    then smoothed over 0.04 s.
    """
    err = feet.pos[:, :, 2] - scaled.ankles[:, :, 2]  # (T, 2)
    w = feet.stance_weight + 0.05
    return gaussian_smooth((err * w).sum(1) / w.sum(1), 0.04 * fps)


def reach_offset(
    hips: np.ndarray,
    ankles: np.ndarray,
    thigh: np.ndarray,
    shin: np.ndarray,
    fps: float,
    reach: float = 0.98,
) -> np.ndarray:
    """Vertical offset ``(T,)`` <= 0 (m) lowering the hips until both legs reach their ankles.

    Args:
        hips: ``(T, 2, 3)`` hip positions; ankles: ``(T, 2, 3)`` ankle targets.
        thigh, shin: ``(2,)`` robot segment lengths (m).
        fps: Frame rate (for the 0.04 s smoothing, applied after a moving minimum).
        reach: Fraction of the full leg length allowed (keeps the knee off its singularity).
    """
    r = ankles - hips  # (T, 2, 3)
    lmax = reach * (thigh + shin)  # (2,)
    horiz2 = np.sum(r[..., :2] ** 2, axis=-1)
    need = r[..., 2] + np.sqrt(np.maximum(lmax**2 - horiz2, 0.0))  # (T, 2)
    too_far = np.linalg.norm(r, axis=-1) > lmax
    dz = np.where(too_far, np.minimum(need, 0.0), 0.0).min(axis=1)  # (T,)
    half = max(int(round(0.04 * fps)), 1)
    pad = np.concatenate([np.zeros(half), dz, np.zeros(half)])
    eroded = np.min(np.lib.stride_tricks.sliding_window_view(pad, 2 * half + 1), axis=1)
    return np.minimum(gaussian_smooth(eroded, 0.5 * half), 0.0)


def two_bone_knees(
    hips: np.ndarray, ankles: np.ndarray, knee_hint: np.ndarray, thigh: np.ndarray, shin: np.ndarray
) -> np.ndarray:
    """Knee positions ``(T, 2, 3)`` at exact thigh/shin lengths, bending towards ``knee_hint``.

    An out-of-reach ankle gets a straight leg pointing at it.
    """
    d_vec = ankles - hips
    d = np.linalg.norm(d_vec, axis=-1, keepdims=True)  # (T, 2, 1)
    u = d_vec / np.maximum(d, 1e-9)
    lo, hi = np.abs(thigh - shin)[:, None] + 1e-6, (thigh + shin)[:, None] - 1e-6
    dc = np.clip(d, lo, hi)
    along = (thigh[:, None] ** 2 - shin[:, None] ** 2 + dc**2) / (2 * dc)
    h = np.sqrt(np.maximum(thigh[:, None] ** 2 - along**2, 0.0))
    pole = knee_hint - hips
    pole = pole - np.sum(pole * u, axis=-1, keepdims=True) * u
    norm = np.linalg.norm(pole, axis=-1, keepdims=True)
    fallback = np.broadcast_to([1.0, 0.0, 0.0], pole.shape)  # forward, if the hint is on the line
    pole = np.where(norm > 1e-6, pole / np.maximum(norm, 1e-12), fallback)
    return hips + along * u + h * pole


def lift_out_of_floor(root_z: np.ndarray, lowest: np.ndarray) -> np.ndarray:
    """Root heights ``(T,)`` raised by the penetration of the lowest sole point, if any.

    Args:
        root_z: ``(T,)`` root heights (m).
        lowest: ``(T, F)`` lowest sole point of each foot (m).
    """
    return root_z + np.maximum(-lowest.min(axis=1), 0.0)
