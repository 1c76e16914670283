"""The procedural body of the synthetic motion source: rest skeleton, FK and two-bone IK.

Frames and units: the world is **Z-up** (x forward, y left, z up), metres, radians; the floor is
``z = 0``. Joints follow the SMPL-22 / HumanML3D order of :mod:`lla_tasks.motion.skeleton`.

A clip is described by a :class:`Track` (per-frame controls: pelvis path, ankle targets, hand
targets, spine and head angles) and turned into joint positions by :func:`pose_track`:

1. the pelvis height is lowered where needed so that every ankle target stays reachable;
2. torso joints get rotations from the spine/head angles;
3. legs (hip → knee → ankle) and arms (shoulder → elbow → wrist) are solved by analytic
   two-bone IK, and their bone rotations are the minimal rotations onto the solved directions;
4. one forward-kinematics pass over the per-joint **local rotations** gives the positions,
   so every bone keeps its rest length exactly in every frame.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np
from scipy.ndimage import gaussian_filter1d, maximum_filter1d

from lla_tasks.motion.skeleton import JOINT_INDEX, NUM_JOINTS, PARENTS

__all__ = [
    "REFERENCE_HEIGHT_M",
    "REST_OFFSETS",
    "LEG_EXTENSION",
    "TOE_OUT",
    "REST_ARM_ABD",
    "REST_ARM_ELBOW",
    "Body",
    "Track",
    "make_body",
    "rot_x",
    "rot_y",
    "rot_z",
    "align",
    "two_bone_ik",
    "forward_kinematics",
    "toe_pivot_ankle",
    "arm_pose",
    "neutral_hands",
    "standing_track",
    "pose_track",
]

#: Subject height (m) the rest offsets below are given for; they scale linearly with height.
REFERENCE_HEIGHT_M = 1.70

#: Rest offsets of every joint from its parent (m, Z-up, x forward, y left) for a 1.70 m subject
#: standing upright with straight legs and arms hanging. Bone lengths follow the SMPL/HumanML3D
#: proportions (thigh 0.385, shin 0.415, foot 0.145, upper arm 0.266, forearm 0.255). Heights
#: above the floor with straight legs: ankle 0.08, toe joint 0.03, hip 0.88, pelvis 0.945
#: (0.56·height; 0.94 with the knees unlocked), shoulder 1.40, head joint 1.56, head top ~1.70.
REST_OFFSETS: np.ndarray = np.array(
    [
        [0.000, 0.000, 0.000],  # pelvis (root; its position comes from the track)
        [-0.005, 0.080, -0.065],  # left_hip
        [-0.005, -0.080, -0.065],  # right_hip
        [-0.015, 0.000, 0.120],  # spine1
        [0.005, 0.005, -0.385],  # left_knee   (thigh)
        [0.005, -0.005, -0.385],  # right_knee
        [0.010, 0.000, 0.135],  # spine2
        [-0.020, 0.000, -0.415],  # left_ankle  (shin)
        [-0.020, 0.000, -0.415],  # right_ankle
        [0.005, 0.000, 0.055],  # spine3
        [0.135, 0.020, -0.050],  # left_foot   (ankle → toe joint)
        [0.135, -0.020, -0.050],  # right_foot
        [-0.015, 0.000, 0.215],  # neck
        [-0.010, 0.070, 0.120],  # left_collar
        [-0.010, -0.070, 0.120],  # right_collar
        [0.040, 0.000, 0.095],  # head
        [-0.010, 0.120, 0.030],  # left_shoulder
        [-0.010, -0.120, 0.030],  # right_shoulder
        [-0.010, 0.015, -0.265],  # left_elbow  (upper arm)
        [-0.010, -0.015, -0.265],  # right_elbow
        [0.010, 0.005, -0.255],  # left_wrist  (forearm)
        [0.010, -0.005, -0.255],  # right_wrist
    ]
)

#: Height (m) of the ankle joint above the floor when the foot is flat, at 1.70 m.
_ANKLE_REST_Z = 0.08
#: Largest hip–ankle distance as a fraction of thigh + shin: knees are never locked straight
#: (0.995 leaves ~11° of knee flexion), which also keeps the IK away from its singularity.
LEG_EXTENSION = 0.995
#: Lateral offset (m, at 1.70 m) of each ankle from the pelvis in the neutral stance.
_STANCE_HALF_WIDTH = 0.09
#: Toe-out of each foot in the neutral stance (rad).
TOE_OUT = 0.08

_J = JOINT_INDEX
_HIPS = (_J["left_hip"], _J["right_hip"])
_KNEES = (_J["left_knee"], _J["right_knee"])
_ANKLES = (_J["left_ankle"], _J["right_ankle"])
_TOES = (_J["left_foot"], _J["right_foot"])
_SHOULDERS = (_J["left_shoulder"], _J["right_shoulder"])
_ELBOWS = (_J["left_elbow"], _J["right_elbow"])
_WRISTS = (_J["left_wrist"], _J["right_wrist"])
_COLLARS = (_J["left_collar"], _J["right_collar"])
_SPINE = (_J["spine1"], _J["spine2"], _J["spine3"])


@dataclass(frozen=True, eq=False)
class Body:
    """A subject: rest offsets scaled to ``height_m`` and derived lengths (all metres)."""

    height_m: float
    offsets: np.ndarray  # (22, 3) rest offsets from the parent joint

    @property
    def scale(self) -> float:
        """Height relative to :data:`REFERENCE_HEIGHT_M`."""
        return self.height_m / REFERENCE_HEIGHT_M

    def bone(self, joint: int) -> float:
        """Length of the bone ending at ``joint``."""
        return float(np.linalg.norm(self.offsets[joint]))

    @property
    def thigh(self) -> float:
        """Hip → knee length."""
        return self.bone(_KNEES[0])

    @property
    def shin(self) -> float:
        """Knee → ankle length."""
        return self.bone(_ANKLES[0])

    @property
    def leg(self) -> float:
        """Thigh + shin."""
        return self.thigh + self.shin

    @property
    def upper_arm(self) -> float:
        """Shoulder → elbow length."""
        return self.bone(_ELBOWS[0])

    @property
    def forearm(self) -> float:
        """Elbow → wrist length."""
        return self.bone(_WRISTS[0])

    @property
    def ankle_z(self) -> float:
        """Ankle height above the floor with the foot flat."""
        return _ANKLE_REST_Z * self.scale

    @property
    def stance_half_width(self) -> float:
        """Lateral ankle offset from the pelvis in the neutral stance."""
        return _STANCE_HALF_WIDTH * self.scale

    def toe_offset(self, side: int) -> np.ndarray:
        """``(3,)`` ankle → toe joint in the foot frame (flat foot, yaw 0)."""
        return self.offsets[_TOES[side]]

    @property
    def stand_pelvis_z(self) -> float:
        """Pelvis height in the neutral stance (ankle under the hip, knees unlocked)."""
        hip = self.offsets[_HIPS[0]]
        return self.ankle_z + LEG_EXTENSION * self.leg - hip[2]

    def neutral_foot(self, side: int) -> np.ndarray:
        """``(2,)`` ankle position relative to the pelvis in the heading frame, neutral stance."""
        sign = 1.0 if side == 0 else -1.0
        return np.array([self.offsets[_HIPS[side], 0], sign * self.stance_half_width])


def make_body(height_m: float) -> Body:
    """The rest skeleton of a subject ``height_m`` metres tall (offsets scale linearly)."""
    if not 0.5 < height_m < 3.0:
        raise ValueError(f"`height_m` must be in (0.5, 3.0) m, got {height_m}")
    return Body(height_m=float(height_m), offsets=REST_OFFSETS * (height_m / REFERENCE_HEIGHT_M))


def _rot(axis: int, angle: np.ndarray) -> np.ndarray:
    a = np.asarray(angle, dtype=np.float64)
    c, s = np.cos(a), np.sin(a)
    out = np.zeros((*a.shape, 3, 3))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    out[..., axis, axis] = 1.0
    out[..., i, i] = c
    out[..., j, j] = c
    out[..., i, j] = -s
    out[..., j, i] = s
    return out


def rot_x(angle: np.ndarray) -> np.ndarray:
    """``(..., 3, 3)`` rotations about +x by ``angle`` (rad); +angle tilts +z towards −y."""
    return _rot(0, angle)


def rot_y(angle: np.ndarray) -> np.ndarray:
    """``(..., 3, 3)`` rotations about +y; +angle tilts +z forward (+x) and +x down."""
    return _rot(1, angle)


def rot_z(angle: np.ndarray) -> np.ndarray:
    """``(..., 3, 3)`` rotations about +z (yaw, counter-clockwise seen from above)."""
    return _rot(2, angle)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


def align(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Minimal rotations taking the unit vector ``a`` onto each unit vector ``b``.

    Built as the product of two half-turns, about ``h = (a + b)/|a + b|`` and about ``a``; for
    ``b = −a`` a half-turn about an axis perpendicular to ``a`` is used.

    Args:
        a: ``(3,)`` unit vector.
        b: ``(T, 3)`` unit vectors.

    Returns:
        ``(T, 3, 3)`` rotation matrices with ``R @ a = b``.
    """
    a = _unit(np.asarray(a, dtype=np.float64))
    h = a[None, :] + b  # (T, 3)
    norm = np.linalg.norm(h, axis=-1, keepdims=True)
    perp = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
    h = np.where(norm > 1e-9, h / np.maximum(norm, 1e-12), _unit(perp)[None, :])
    eye = np.eye(3)
    half_h = 2.0 * h[:, :, None] * h[:, None, :] - eye  # (T, 3, 3)
    half_a = 2.0 * np.outer(a, a) - eye
    return half_h @ half_a


def two_bone_ik(
    root: np.ndarray, target: np.ndarray, l1: float, l2: float, pole: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Analytic two-bone IK (law of cosines) in the plane containing ``pole``.

    Args:
        root: ``(T, 3)`` first joint (hip or shoulder), world metres.
        target: ``(T, 3)`` wanted end joint (ankle or wrist).
        l1: First bone length (m). l2: Second bone length (m).
        pole: ``(T, 3)`` direction the middle joint (knee, elbow) bends towards.

    Returns:
        ``(mid, end)``, each ``(T, 3)``: the middle joint and the reached end joint. ``end`` equals
        ``target`` when it is within reach, else the closest point on the root→target ray.
    """
    d = target - root
    dist = np.linalg.norm(d, axis=-1)
    u = d / np.maximum(dist, 1e-12)[:, None]
    reach = np.clip(dist, abs(l1 - l2) + 1e-6, (l1 + l2) * (1.0 - 1e-7))
    cos_a = np.clip((l1**2 + reach**2 - l2**2) / (2.0 * l1 * reach), -1.0, 1.0)
    sin_a = np.sqrt(1.0 - cos_a**2)
    p = pole - np.sum(pole * u, axis=-1, keepdims=True) * u
    p_norm = np.linalg.norm(p, axis=-1, keepdims=True)
    fallback = np.cross(u, np.array([0.0, 1.0, 0.0]))
    p = np.where(p_norm > 1e-9, p / np.maximum(p_norm, 1e-12), _unit(fallback))
    mid = root + l1 * (cos_a[:, None] * u + sin_a[:, None] * p)
    end = root + reach[:, None] * u
    return mid, end


def forward_kinematics(
    root_pos: np.ndarray, local_rot: np.ndarray, offsets: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Joint positions from per-joint local rotations.

    ``G[j] = G[parent] @ R[j]`` and ``p[j] = p[parent] + G[parent] @ offsets[j]``.

    Args:
        root_pos: ``(T, 3)`` pelvis positions (world, m).
        local_rot: ``(T, 22, 3, 3)`` rotation of each joint relative to its parent.
        offsets: ``(22, 3)`` rest offsets from the parent.

    Returns:
        ``(positions, global_rot)``: ``(T, 22, 3)`` metres and ``(T, 22, 3, 3)``.
    """
    T = root_pos.shape[0]
    pos = np.empty((T, NUM_JOINTS, 3))
    glob = np.empty((T, NUM_JOINTS, 3, 3))
    pos[:, 0] = root_pos
    glob[:, 0] = local_rot[:, 0]
    for j in range(1, NUM_JOINTS):
        p = PARENTS[j]
        glob[:, j] = glob[:, p] @ local_rot[:, j]
        pos[:, j] = pos[:, p] + glob[:, p] @ offsets[j]
    return pos, glob


def toe_pivot_ankle(
    body: Body, side: int, ankle_flat: np.ndarray, yaw: np.ndarray, pitch: np.ndarray
) -> np.ndarray:
    """Ankle position of a foot rolled by ``pitch`` about its (fixed) toe joint.

    Args:
        ankle_flat: ``(T, 3)`` ankle position of the flat foot.
        yaw: ``(T,)`` foot yaw (rad). pitch: ``(T,)`` foot pitch, + = heel up (rad).

    Returns:
        ``(T, 3)`` ankle positions; the toe joint stays where the flat foot had it.
    """
    toe = body.toe_offset(side)
    rz = rot_z(yaw)
    toe_world = ankle_flat + rz @ toe
    return toe_world - np.einsum("tij,tj->ti", rz, rot_y(pitch) @ toe)


@dataclass
class Track:
    """Per-frame controls of one clip (all arrays share the leading frame axis ``T``).

    Attributes:
        root: ``(T, 3)`` pelvis position, world m; ``z`` is an upper target that
            :func:`pose_track` lowers where an ankle target would be out of reach.
        yaw: ``(T,)`` pelvis heading about +z (rad); the heading frame is ``rot_z(yaw)``.
        pelvis_tilt: ``(T, 2)`` pelvis pitch (+ forward) and roll (+ towards the right), rad.
        spine: ``(T, 3)`` bend of the whole spine: pitch (+ forward), roll, twist (+ left), rad.
        head: ``(T, 2)`` neck pitch (+ down) and yaw (+ left), rad.
        ankles: ``(T, 2, 3)`` ankle targets [left, right], world m.
        foot_yaw: ``(T, 2)`` foot headings (rad). foot_pitch: ``(T, 2)`` + = toes down (rad).
        must_reach: ``(T, 2)`` bool, the pelvis is lowered to keep this ankle target reachable
            (False for a kicking leg, whose knee may straighten instead).
        hands: ``(T, 2, 3)`` wrist targets relative to the shoulder, in the torso (spine3) frame.
        elbow_pole: ``(T, 2, 3)`` direction each elbow bends towards, torso frame.
    """

    root: np.ndarray
    yaw: np.ndarray
    pelvis_tilt: np.ndarray
    spine: np.ndarray
    head: np.ndarray
    ankles: np.ndarray
    foot_yaw: np.ndarray
    foot_pitch: np.ndarray
    must_reach: np.ndarray
    hands: np.ndarray
    elbow_pole: np.ndarray

    @property
    def num_frames(self) -> int:
        """Number of frames ``T``."""
        return int(self.yaw.shape[0])

    def copy(self) -> Track:
        """A deep copy (every array copied)."""
        return replace(self, **{f.name: getattr(self, f.name).copy() for f in fields(self)})

    def slice(self, start: int, stop: int) -> Track:
        """Frames ``[start, stop)`` as a new track."""
        return replace(self, **{f.name: getattr(self, f.name)[start:stop] for f in fields(self)})

    def moved(self, xy: np.ndarray, yaw: float) -> Track:
        """The track rotated by ``yaw`` about +z and then shifted by ``xy`` (world frame)."""
        r2 = rot_z(np.array(yaw))[:2, :2]
        out = self.copy()
        out.root[:, :2] = self.root[:, :2] @ r2.T + xy
        out.ankles[..., :2] = self.ankles[..., :2] @ r2.T + xy
        out.yaw = self.yaw + yaw
        out.foot_yaw = self.foot_yaw + yaw
        return out


def arm_pose(
    body: Body, side: int, flex: np.ndarray, abd: np.ndarray, elbow: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Hand target and elbow pole of an arm given anatomical angles.

    Args:
        side: 0 left, 1 right.
        flex: ``(T,)`` shoulder flexion (rad): 0 hanging, π/2 straight forward, ~π overhead.
        abd: ``(T,)`` shoulder abduction (rad): 0 hanging, π/2 straight out to the side.
        elbow: ``(T,)`` elbow flexion (rad), the forearm folding forward.

    Returns:
        ``(hands, poles)``, each ``(T, 3)`` in the torso frame; hands relative to the shoulder.
    """
    sign = 1.0 if side == 0 else -1.0
    base = rot_y(-np.asarray(flex)) @ rot_x(sign * np.asarray(abd))  # (T, 3, 3)
    down = np.array([0.0, 0.0, -1.0])
    upper = base @ down
    fore = np.einsum("tij,tj->ti", base, rot_y(-np.asarray(elbow)) @ down)
    hands = body.upper_arm * upper + body.forearm * fore
    poles = base @ np.array([-1.0, 0.0, 0.0])  # the elbow points back, away from the forearm
    return hands, poles


#: Shoulder abduction (rad) and elbow flexion (rad) of the relaxed hanging arms.
REST_ARM_ABD = 0.06
REST_ARM_ELBOW = 0.2


def neutral_hands(body: Body, T: int) -> tuple[np.ndarray, np.ndarray]:
    """Relaxed hanging arms: ``(T, 2, 3)`` hand targets (torso frame) and elbow poles."""
    hands = np.empty((T, 2, 3))
    poles = np.empty((T, 2, 3))
    zero = np.zeros(T)
    for side in (0, 1):
        hands[:, side], poles[:, side] = arm_pose(
            body, side, zero, zero + REST_ARM_ABD, zero + REST_ARM_ELBOW
        )
    return hands, poles


def standing_track(body: Body, T: int) -> Track:
    """``T`` frames of the neutral stance at the origin, facing +x, arms hanging."""
    ankles = np.zeros((T, 2, 3))
    for side in (0, 1):
        ankles[:, side, :2] = body.neutral_foot(side)
        ankles[:, side, 2] = body.ankle_z
    hands, poles = neutral_hands(body, T)
    root = np.zeros((T, 3))
    root[:, 2] = body.stand_pelvis_z
    return Track(
        root=root,
        yaw=np.zeros(T),
        pelvis_tilt=np.zeros((T, 2)),
        spine=np.zeros((T, 3)),
        head=np.zeros((T, 2)),
        ankles=ankles,
        foot_yaw=np.tile([TOE_OUT, -TOE_OUT], (T, 1)),
        foot_pitch=np.zeros((T, 2)),
        must_reach=np.ones((T, 2), dtype=bool),
        hands=hands,
        elbow_pole=poles,
    )


def _reach_limited_height(
    body: Body, track: Track, pelvis_rot: np.ndarray, fps: float
) -> np.ndarray:
    """``(T,)`` pelvis height: the track's, lowered so every ``must_reach`` ankle is reachable."""
    hip_off = np.einsum("tij,kj->tki", pelvis_rot, body.offsets[list(_HIPS)])  # (T, 2, 3)
    hip_xy = track.root[:, None, :2] + hip_off[..., :2]
    reach = LEG_EXTENSION * body.leg
    horiz = np.minimum(np.linalg.norm(hip_xy - track.ankles[..., :2], axis=-1), 0.95 * reach)
    bound = track.ankles[..., 2] + np.sqrt(reach**2 - horiz**2) - hip_off[..., 2]  # (T, 2)
    bound = np.where(track.must_reach, bound, np.inf).min(axis=1)
    nominal = track.root[:, 2]
    # Smooth the lowering (not the target itself): widen it over ~0.25 s, blur it, and clip to
    # the bound again, so the kinks of the min disappear and free flights keep their apex.
    deficit = nominal - np.minimum(nominal, bound)
    size = max(1, round(0.125 * fps)) * 2 + 1
    deficit = gaussian_filter1d(maximum_filter1d(deficit, size, mode="nearest"), 0.075 * fps,
                                mode="nearest")
    return np.minimum(nominal - deficit, bound)


def _torso_rotations(track: Track) -> np.ndarray:
    """``(T, 22, 3, 3)`` local rotations with the pelvis, spine and neck set, others identity."""
    T = track.num_frames
    local = np.broadcast_to(np.eye(3), (T, NUM_JOINTS, 3, 3)).copy()
    local[:, 0] = rot_z(track.yaw) @ rot_y(track.pelvis_tilt[:, 0]) @ rot_x(track.pelvis_tilt[:, 1])
    per = track.spine / len(_SPINE)
    spine_local = rot_z(per[:, 2]) @ rot_y(per[:, 0]) @ rot_x(per[:, 1])
    for j in _SPINE:
        local[:, j] = spine_local
    local[:, _J["neck"]] = rot_z(track.head[:, 1]) @ rot_y(track.head[:, 0])
    return local


def _solve_legs(
    body: Body, track: Track, pos: np.ndarray, glob: np.ndarray, local: np.ndarray
) -> None:
    """Fill hip, knee and ankle local rotations in ``local`` (in place) by two-bone IK."""
    heading = np.stack([np.cos(track.yaw), np.sin(track.yaw), np.zeros_like(track.yaw)], -1)
    for side in (0, 1):
        hip, knee, ankle = _HIPS[side], _KNEES[side], _ANKLES[side]
        fy = track.foot_yaw[:, side]
        foot_fwd = np.stack([np.cos(fy), np.sin(fy), np.zeros_like(fy)], -1)
        pole = _unit(foot_fwd + heading)
        mid, end = two_bone_ik(pos[:, hip], track.ankles[:, side], body.thigh, body.shin, pole)
        g_hip = align(_unit(body.offsets[knee]), _unit(mid - pos[:, hip]))
        g_knee = align(_unit(body.offsets[ankle]), _unit(end - mid))
        g_ankle = rot_z(fy) @ rot_y(track.foot_pitch[:, side])
        local[:, hip] = np.swapaxes(glob[:, 0], -1, -2) @ g_hip
        local[:, knee] = np.swapaxes(g_hip, -1, -2) @ g_knee
        local[:, ankle] = np.swapaxes(g_knee, -1, -2) @ g_ankle


def _solve_arms(
    body: Body, track: Track, pos: np.ndarray, glob: np.ndarray, local: np.ndarray
) -> None:
    """Fill shoulder and elbow local rotations in ``local`` (in place) by two-bone IK."""
    for side in (0, 1):
        collar, shoulder, elbow, wrist = (
            _COLLARS[side], _SHOULDERS[side], _ELBOWS[side], _WRISTS[side]
        )
        g_c = glob[:, collar]  # equals the spine3 frame (collars carry no rotation)
        target = pos[:, shoulder] + np.einsum("tij,tj->ti", g_c, track.hands[:, side])
        pole = np.einsum("tij,tj->ti", g_c, track.elbow_pole[:, side])
        mid, end = two_bone_ik(pos[:, shoulder], target, body.upper_arm, body.forearm, pole)
        g_sh = align(_unit(body.offsets[elbow]), _unit(mid - pos[:, shoulder]))
        g_el = align(_unit(body.offsets[wrist]), _unit(end - mid))
        local[:, shoulder] = np.swapaxes(g_c, -1, -2) @ g_sh
        local[:, elbow] = np.swapaxes(g_sh, -1, -2) @ g_el


def pose_track(body: Body, track: Track, fps: float = 20.0) -> np.ndarray:
    """Joint positions of a track.

    Args:
        body: The subject.
        track: Per-frame controls (see :class:`Track`).
        fps: Frame rate of the track (sets the smoothing of the pelvis height).

    Returns:
        ``(T, 22, 3)`` float64 joint positions, world metres, Z-up; bone lengths equal the
        body's rest lengths in every frame.
    """
    local = _torso_rotations(track)
    root = track.root.copy()
    root[:, 2] = _reach_limited_height(body, track, local[:, 0], fps)
    pos, glob = forward_kinematics(root, local, body.offsets)
    _solve_legs(body, track, pos, glob, local)
    _solve_arms(body, track, pos, glob, local)
    joints, _ = forward_kinematics(root, local, body.offsets)
    return joints
