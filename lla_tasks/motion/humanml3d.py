"""HumanML3D's 263-d motion features and their inverse, computed exactly as HumanML3D does.

The maths follows HumanML3D's ``motion_representation.ipynb`` (``process_file``) with its
``common/skeleton.py`` inverse kinematics, and T2M-GPT's ``recover_from_ric``. Our motions are
``(T, 22, 3)`` metres in the **Z-up** world (x forward, y left, z up); HumanML3D works in
**Y-up** (x left, y up, z forward). The public functions take and return Z-up arrays and
convert with :func:`~lla_tasks.motion.skeleton.zup_to_yup` internally, so all feature values
(velocities, ``ric`` offsets, 6D rotations) are in HumanML3D's own Y-up heading frame and are
directly comparable with HumanML3D data and its ``Mean.npy`` / ``Std.npy``.

Frame counts. ``T`` positions give ``T - 1`` feature rows: row ``t`` holds the pose of frame
``t`` plus the velocities from ``t`` to ``t + 1``. :func:`features_to_joints` returns one pose
per row, so ``features_to_joints(joints_to_features(j)) ≈ canonicalize_joints(j)[:-1]``; the
last input frame survives only in the last row's velocities (``local_vel`` holds all of it).
HumanML3D's released ``new_joints/<id>.npy`` are ``recover_from_ric(new_joint_vecs/<id>.npy)``
and so have as many frames as the feature files: sample 012314's 170 feature rows and 170
poses come from 171 source frames.

Differences from HumanML3D:

- ``uniform_skeleton`` (retargeting every subject onto one reference skeleton's bone lengths)
  is **not** applied: we keep the subject's proportions, so a positions round trip is exact.
  Joints that already have the reference proportions (all HumanML3D data) are unaffected.
- HumanML3D's ``qbetween`` returns NaN for exactly opposite directions (a bone pointing
  exactly against its rest direction, or a subject facing exactly -x); we return a half turn
  there and agree everywhere else.
- Arithmetic is float64 (HumanML3D's runs in float32 through torch); the output is float32.

HumanML3D quirks reproduced on purpose (its released data depend on them):

- The per-frame heading used by every rotation-invariant block comes from
  ``inverse_kinematics_np(..., smooth_forward=True)``, whose "across" vector is
  ``(l_hip - r_hip) + (r_shoulder - l_shoulder)`` (its hip term has the opposite sign of the
  one in ``process_file``), Gaussian-smoothed over time (sigma 20 frames, edge-padded), so it
  depends on up to 80 frames either side; the features of a clip's last rows change if frames
  are appended.
- Frame 0's heading is forced to the identity (``root_quat[0] = 1`` in HumanML3D's IK), i.e.
  to the unsmoothed hip/shoulder facing that ``process_file`` turned onto +z.
- Every kinematic chain's first local rotation is relative to the root heading, including the
  arm chains that start at spine3 (joint 9).
- Root linear velocity is rotated by the heading of frame ``t + 1``, joint velocities by the
  heading of frame ``t``.
"""

from __future__ import annotations

import itertools

import numpy as np
from scipy.ndimage import gaussian_filter1d

from lla_tasks.motion import rotations as rot
from lla_tasks.motion.skeleton import NUM_JOINTS, yup_to_zup, zup_to_yup

__all__ = [
    "FEATURE_DIM",
    "FPS",
    "joints_to_features",
    "features_to_joints",
    "canonicalize_joints",
    "feature_slices",
]

FEATURE_DIM = 263
#: HumanML3D features are defined on 20 fps motion; velocities are per frame at this rate.
FPS = 20.0

# HumanML3D paramUtil.t2m_raw_offsets: rest direction (Y-up) of the bone ending at each joint.
_RAW_OFFSETS = np.array(
    [
        [0, 0, 0],  # pelvis
        [1, 0, 0],  # left_hip
        [-1, 0, 0],  # right_hip
        [0, 1, 0],  # spine1
        [0, -1, 0],  # left_knee
        [0, -1, 0],  # right_knee
        [0, 1, 0],  # spine2
        [0, -1, 0],  # left_ankle
        [0, -1, 0],  # right_ankle
        [0, 1, 0],  # spine3
        [0, 0, 1],  # left_foot
        [0, 0, 1],  # right_foot
        [0, 1, 0],  # neck
        [1, 0, 0],  # left_collar
        [-1, 0, 0],  # right_collar
        [0, 0, 1],  # head
        [0, -1, 0],  # left_shoulder
        [0, -1, 0],  # right_shoulder
        [0, -1, 0],  # left_elbow
        [0, -1, 0],  # right_elbow
        [0, -1, 0],  # left_wrist
        [0, -1, 0],  # right_wrist
    ],
    dtype=np.float64,
)  # (22, 3)
# HumanML3D paramUtil.t2m_kinematic_chain, in its order (the IK walks chains in this order).
_KINEMATIC_CHAINS: tuple[tuple[int, ...], ...] = (
    (0, 2, 5, 8, 11),
    (0, 1, 4, 7, 10),
    (0, 3, 6, 9, 12, 15),
    (9, 14, 17, 19, 21),
    (9, 13, 16, 18, 20),
)
_R_HIP, _L_HIP, _R_SHOULDER, _L_SHOULDER = 2, 1, 17, 16
_FEET_L, _FEET_R = (7, 10), (8, 11)  # (ankle, toe) of each foot
_SMOOTH_SIGMA = 20.0  # frames (radius 80 at truncate=4); HumanML3D's smoothing of the IK facing
_UP = np.array([0.0, 1.0, 0.0])  # Y-up

_BLOCKS: tuple[tuple[str, int], ...] = (
    ("root_rot_vel", 1),
    ("root_lin_vel", 2),
    ("root_y", 1),
    ("ric", 3 * (NUM_JOINTS - 1)),
    ("rot6d", 6 * (NUM_JOINTS - 1)),
    ("local_vel", 3 * NUM_JOINTS),
    ("foot_contact", 4),
)


def feature_slices() -> dict[str, slice]:
    """Where each block lies in a 263-d HumanML3D feature vector.

    Returns:
        Ordered ``{name: slice}``:

        - ``root_rot_vel`` (1): yaw change from frame ``t`` to ``t + 1``, stored as HumanML3D
          does: ``arcsin`` of the y component of the heading delta quaternion, i.e. **half**
          the yaw angle in radians per frame. Its sign is that of the heading change, i.e.
          **negative when the body turns left** (counter-clockwise seen from above).
        - ``root_lin_vel`` (2): root displacement ``t → t + 1`` in metres per frame, in the
          heading frame of frame ``t + 1``, Y-up components ``(x = left, z = forward)``.
        - ``root_y`` (1): root (pelvis) height above the clip's floor, metres.
        - ``ric`` (63): joints 1..21 in the heading frame of frame ``t`` (Y-up), metres:
          horizontal offsets from the root, heights above the floor (not above the root).
        - ``rot6d`` (126): 6D (first two matrix columns) local rotations of joints 1..21 from
          HumanML3D's IK.
        - ``local_vel`` (66): displacement ``t → t + 1`` of all 22 joints, metres per frame, in
          the heading frame of frame ``t`` (Y-up).
        - ``foot_contact`` (4): 1.0 where the squared per-frame displacement of left ankle,
          left toe, right ankle, right toe (in that order) is below the threshold, else 0.0.
    """
    out: dict[str, slice] = {}
    start = 0
    for name, size in _BLOCKS:
        out[name] = slice(start, start + size)
        start += size
    assert start == FEATURE_DIM
    return out


def _check_joints(joints: np.ndarray, min_frames: int) -> np.ndarray:
    """``joints`` as float64 ``(T, 22, 3)``; ValueError unless finite with ``T >= min_frames``."""
    joints = np.asarray(joints)
    if joints.ndim != 3 or joints.shape[1:] != (NUM_JOINTS, 3):
        raise ValueError(f"joints must have shape (T, {NUM_JOINTS}, 3), got {joints.shape}")
    if joints.shape[0] < min_frames:
        raise ValueError(f"joints need at least {min_frames} frames, got {joints.shape[0]}")
    if not np.isfinite(joints).all():
        raise ValueError("joints contain NaN or inf")
    return joints.astype(np.float64)


def _forward_yup(joints: np.ndarray, hip_sign: float) -> np.ndarray:
    """Unnormalised horizontal facing ``(T, 3)`` from hips and shoulders, Y-up.

    ``across = hip_sign * (r_hip - l_hip) + (r_shoulder - l_shoulder)``, normalised, then
    ``forward = cross(up, across)``. ``hip_sign = +1`` is ``process_file``'s facing; ``-1`` is the
    one HumanML3D's IK uses (see module docstring).
    """
    across = hip_sign * (joints[:, _R_HIP] - joints[:, _L_HIP])
    across = across + joints[:, _R_SHOULDER] - joints[:, _L_SHOULDER]
    across = across / np.linalg.norm(across, axis=-1, keepdims=True)
    return np.cross(_UP, across)


def _heading_quat(forward: np.ndarray) -> np.ndarray:
    """Yaw quaternions ``(..., 4)`` turning horizontal ``forward`` (Y-up) onto +z.

    Equals HumanML3D's ``qbetween(forward, [0, 0, 1])`` (half angle in (-pi/2, pi/2], w >= 0)
    and stays defined when ``forward`` points along -z.
    """
    yaw = -np.arctan2(forward[..., 0], forward[..., 2])
    return rot.quat_from_axis_angle(_UP, yaw)


def _ik_heading(joints: np.ndarray) -> np.ndarray:
    """HumanML3D's IK root rotation ``(T, 4)`` of placed Y-up joints ``(T, 22, 3)``.

    The smoothed (quirky) facing of every frame turned onto +z, except frame 0, which HumanML3D
    sets to the identity (``process_file`` has already turned frame 0 to face +z).
    """
    forward = gaussian_filter1d(_forward_yup(joints, -1.0), _SMOOTH_SIGMA, axis=0, mode="nearest")
    heading = _heading_quat(forward)
    heading[0] = rot.quat_identity()
    return heading


def _local_rotations(joints: np.ndarray, root_quat: np.ndarray) -> np.ndarray:
    """HumanML3D's ``inverse_kinematics_np``: per-joint local quaternions ``(T, 22, 4)``.

    Joint ``j``'s rotation is the one that, composed down its chain from ``root_quat``, turns
    the raw rest offset of the bone ending at ``j`` onto that bone's direction.

    Args:
        joints: ``(T, 22, 3)`` Y-up positions.
        root_quat: ``(T, 4)`` root (heading) rotations, stored as joint 0.
    """
    quats = np.zeros((*joints.shape[:2], 4))
    quats[:, 0] = root_quat
    for chain in _KINEMATIC_CHAINS:
        world = root_quat  # (T, 4); every chain restarts from the root heading
        for parent, child in itertools.pairwise(chain):
            bone = joints[:, child] - joints[:, parent]  # (T, 3)
            bone_rot = rot.quat_between(_RAW_OFFSETS[child], bone)  # (T, 4)
            local = rot.quat_mul(rot.quat_conjugate(world), bone_rot)
            quats[:, child] = local
            world = rot.quat_mul(world, local)
    return quats


def _place_yup(joints: np.ndarray) -> np.ndarray:
    """``process_file``'s placement of Y-up joints ``(T, 22, 3)``: floor, origin, face +z."""
    placed = joints.copy()
    placed[..., 1] -= placed[..., 1].min()
    placed[..., [0, 2]] -= placed[0, 0, [0, 2]]
    face = _heading_quat(_forward_yup(placed[:1], hip_sign=1.0))  # (1, 4)
    return rot.quat_rotate(face[:, None], placed)


def joints_to_features(joints: np.ndarray, feet_threshold: float = 0.002) -> np.ndarray:
    """HumanML3D's 263-d features of a clip (``process_file`` without ``uniform_skeleton``).

    Args:
        joints: ``(T, 22, 3)`` joint positions, metres, Z-up world, 20 fps, ``T >= 2``.
        feet_threshold: Foot contact threshold (m²) on each foot joint's squared displacement
            from one frame to the next; HumanML3D uses 0.002 (about 4.5 cm per frame).

    Returns:
        ``(T - 1, 263)`` float32 features, blocks as in :func:`feature_slices`, values in
        HumanML3D's Y-up heading frames. Row ``t`` describes frame ``t`` and the step to
        ``t + 1``.
    """
    positions = _place_yup(zup_to_yup(_check_joints(joints, min_frames=2)))  # (T, 22, 3)
    heading = _ik_heading(positions)  # (T, 4)
    local_quats = _local_rotations(positions, heading)  # (T, 22, 4)
    step = positions[1:] - positions[:-1]  # (T-1, 22, 3)

    delta = rot.quat_mul(heading[1:], rot.quat_conjugate(heading[:-1]))  # (T-1, 4)
    root_rot_vel = np.arcsin(np.clip(delta[:, 2:3], -1.0, 1.0))  # (T-1, 1) half yaw
    root_lin_vel = rot.quat_rotate(heading[1:], step[:, 0])[:, [0, 2]]  # (T-1, 2)
    root_y = positions[:-1, 0, 1:2]  # (T-1, 1)

    centred = positions.copy()
    centred[..., [0, 2]] -= positions[:, :1, [0, 2]]
    ric = rot.quat_rotate(heading[:, None], centred)[:-1, 1:]  # (T-1, 21, 3)
    rot6d = rot.quat_to_rot6d(local_quats[:-1, 1:])  # (T-1, 21, 6)
    local_vel = rot.quat_rotate(heading[:-1, None], step)  # (T-1, 22, 3)

    speed_sq = np.sum(step**2, axis=-1)  # (T-1, 22)
    contact = (speed_sq[:, [*_FEET_L, *_FEET_R]] < feet_threshold).astype(np.float64)

    features = np.concatenate(
        (
            root_rot_vel,
            root_lin_vel,
            root_y,
            ric.reshape(len(ric), -1),
            rot6d.reshape(len(rot6d), -1),
            local_vel.reshape(len(local_vel), -1),
            contact,
        ),
        axis=-1,
    )
    return features.astype(np.float32)


def _recover_root(features: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """HumanML3D's ``recover_root_rot_pos``: heading ``(..., T, 4)`` and root ``(..., T, 3)``.

    The heading of row 0 is the identity; later ones integrate ``root_rot_vel``. Root ground
    positions integrate ``root_lin_vel`` rotated back to the world; the height is ``root_y``.
    """
    sl = feature_slices()
    half_yaw = np.zeros(features.shape[:-1])  # (..., T)
    half_yaw[..., 1:] = np.cumsum(features[..., :-1, sl["root_rot_vel"]][..., 0], axis=-1)
    heading = np.zeros((*features.shape[:-1], 4))
    heading[..., 0] = np.cos(half_yaw)
    heading[..., 2] = np.sin(half_yaw)

    step = np.zeros((*features.shape[:-1], 3))
    step[..., 1:, [0, 2]] = features[..., :-1, sl["root_lin_vel"]]
    root = np.cumsum(rot.quat_rotate(rot.quat_conjugate(heading), step), axis=-2)
    root[..., 1] = features[..., sl["root_y"]][..., 0]
    return heading, root


def features_to_joints(features: np.ndarray) -> np.ndarray:
    """Joint positions from HumanML3D features (HumanML3D's ``recover_from_ric``).

    Args:
        features: ``(..., T, 263)`` features (un-normalised), leading batch dims allowed.

    Returns:
        ``(..., T, 22, 3)`` float32 positions, metres, Z-up, in the canonical frame of the
        features: floor at z = 0, frame 0's root above the origin, frame 0 facing +x (see
        :func:`canonicalize_joints`). Only the ``root_*`` and ``ric`` blocks are used. Row
        ``t``'s pose is frame ``t`` of the clip the features came from.
    """
    features = np.asarray(features, dtype=np.float64)
    if features.ndim < 2 or features.shape[-1] != FEATURE_DIM:
        raise ValueError(f"features must have shape (..., T, {FEATURE_DIM}), got {features.shape}")
    heading, root = _recover_root(features)
    ric = features[..., feature_slices()["ric"]].reshape(*features.shape[:-1], NUM_JOINTS - 1, 3)
    joints = rot.quat_rotate(rot.quat_conjugate(heading)[..., None, :], ric)  # (..., T, 21, 3)
    joints[..., [0, 2]] += root[..., None, [0, 2]]
    joints = np.concatenate((root[..., None, :], joints), axis=-2)  # (..., T, 22, 3)
    return yup_to_zup(joints).astype(np.float32)


def canonicalize_joints(joints: np.ndarray) -> np.ndarray:
    """The rigid placement HumanML3D applies before computing features (``process_file``).

    Floor (lowest joint over the whole clip) to height 0, frame 0's root to the horizontal
    origin, then a yaw about the vertical so frame 0 faces +x. Facing is HumanML3D's unsmoothed
    hip/shoulder facing: ``forward = cross(up, (r_hip - l_hip) + (r_shoulder - l_shoulder))``.
    This is the frame :func:`features_to_joints` recovers:
    ``features_to_joints(joints_to_features(j)) ≈ canonicalize_joints(j)[:-1]``.

    Args:
        joints: ``(T, 22, 3)`` metres, Z-up world, ``T >= 1``.

    Returns:
        ``(T, 22, 3)`` float32, metres, Z-up canonical frame.
    """
    positions = _place_yup(zup_to_yup(_check_joints(joints, min_frames=1)))
    return yup_to_zup(positions).astype(np.float32)
