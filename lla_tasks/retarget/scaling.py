"""Human → robot scaling: per segment, by subject size, with the robot's own rigid geometry.

The human clip gives only joint positions, so the robot targets are rebuilt from them:

1. Human frames per frame: the hip midpoint, a pelvis frame (y from right to left hip, z along
   pelvis → spine1) and a torso frame (y from right to left shoulder, z along spine2 → neck),
   both x forward, right-handed.
2. The robot's rigid parts (pelvis → hips, pelvis → waist pivot → torso → shoulders) are placed
   with the robot's own offsets (:class:`RobotSkeleton`, measured on the model) in those frames.
3. Limbs are scaled per segment: each human bone vector (hip→knee, knee→ankle, shoulder→elbow,
   elbow→wrist) is multiplied by robot length / this subject's mean bone length (times the
   spec's per-segment multiplier), so the targets have exactly the robot's proportions.
4. The root path is scaled by subject size: the horizontal hip-midpoint displacement from the
   first frame is multiplied by robot leg length / subject leg length (stride scales with leg
   length); its height is set later by the ground handling (:mod:`lla_tasks.retarget.ground`).

Pre-rotation: the retargeter starts the robot in the human's first-frame heading
(:func:`heading_yaw`), so a clip facing away from the robot's default +x never asks IK for a
half turn on the first frame; :func:`rotate_about_z` rotates a clip (used by tests and tools).

World frame: Z-up (x forward, y left), metres, radians; arrays ``(T, ...)`` in time order.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from lla_tasks.errors import BadClipError
from lla_tasks.motion.skeleton import JOINT_INDEX
from lla_tasks.robots.geometry import FootGeometry
from lla_tasks.robots.registry import SEGMENTS, RobotSpec

__all__ = [
    "RobotSkeleton",
    "ScaledHuman",
    "robot_skeleton",
    "frame_from_axes",
    "human_frames",
    "heading_yaw",
    "rotate_about_z",
    "segment_scales",
    "scale_human",
]

_J = JOINT_INDEX
_SIDES = ("left", "right")


@dataclass(frozen=True)
class RobotSkeleton:
    """Rigid robot geometry measured once on the model at q = 0 (root at the identity pose).

    Offsets are expressed in the robot's canonical frame at q = 0 (x forward, y left, z up),
    which the human pelvis or torso frame rotates at run time; metres.
    """

    pelvis_from_hip_center: np.ndarray
    """(3,) pelvis origin − midpoint of the two hip bodies, pelvis frame."""
    hip_offsets: np.ndarray
    """(2, 3) left/right hip body − pelvis origin, pelvis frame."""
    pivot_in_pelvis: np.ndarray
    """(3,) waist pivot (joint anchor) − pelvis origin, pelvis frame."""
    torso_from_pivot: np.ndarray
    """(3,) torso origin − waist pivot, torso frame."""
    shoulder_offsets: np.ndarray
    """(2, 3) left/right shoulder body − torso origin, torso frame."""
    rest_rot: dict[str, np.ndarray]
    """(3, 3) orientation at q = 0 of the pelvis, torso and foot bodies, keyed by body name."""
    lengths: dict[str, float]
    """Robot length of every :data:`~lla_tasks.robots.registry.SEGMENTS` entry (m)."""
    foot: FootGeometry
    """Sole support points of the (left, right) foot bodies."""
    toe_point: np.ndarray
    """(2, 3) front-centre of each sole at its lowest height, foot body frame."""

    @property
    def leg_length(self) -> float:
        """Mean thigh + shin length (m)."""
        ls = self.lengths
        return 0.5 * (ls["left_thigh"] + ls["left_shin"] + ls["right_thigh"] + ls["right_shin"])


def robot_skeleton(model: mujoco.MjModel, spec: RobotSpec) -> RobotSkeleton:
    """Measure :class:`RobotSkeleton` on ``model`` (all hinges 0, root at the origin)."""
    data = mujoco.MjData(model)
    data.qpos[:] = model.qpos0
    mujoco.mj_kinematics(model, data)

    def pos(body: str) -> np.ndarray:
        return data.xpos[model.body(body).id].copy()

    def rot(body: str) -> np.ndarray:
        return data.xmat[model.body(body).id].reshape(3, 3).copy()

    tgt = {b.human_joint: b.body for b in spec.body_map}
    p_pel, p_tor = pos(spec.pelvis_body), pos(spec.torso_body)
    hips = np.stack([pos(tgt[f"{s}_hip"]) for s in _SIDES])
    shoulders = np.stack([pos(tgt[f"{s}_shoulder"]) for s in _SIDES])
    pivot = data.xanchor[model.joint(spec.waist_pivot_joint).id].copy()
    lengths = {
        seg: float(np.linalg.norm(pos(tgt[b]) - pos(tgt[a]))) for seg, (a, b) in SEGMENTS.items()
    }
    foot = FootGeometry(model, spec.foot_bodies)
    toes = []
    for pts, rad in zip(foot.points, foot.radii, strict=True):
        low = float((pts[:, 2] - rad).min())
        toes.append([float(pts[:, 0].max()), float(pts[:, 1].mean()), low])
    rest = {b: rot(b) for b in (spec.pelvis_body, spec.torso_body, *spec.foot_bodies)}
    return RobotSkeleton(
        pelvis_from_hip_center=p_pel - hips.mean(axis=0),
        hip_offsets=hips - p_pel,
        pivot_in_pelvis=pivot - p_pel,
        torso_from_pivot=p_tor - pivot,
        shoulder_offsets=shoulders - p_tor,
        rest_rot=rest,
        lengths=lengths,
        foot=foot,
        toe_point=np.array(toes),
    )


def frame_from_axes(left: np.ndarray, up: np.ndarray) -> np.ndarray:
    """Right-handed frames ``(..., 3, 3)`` (columns x forward, y left, z up) from two directions.

    ``y`` is exactly ``left`` normalised; ``z`` is ``up`` made orthogonal to it; ``x = y × z``.

    Args:
        left: ``(..., 3)`` vectors pointing to the subject's left.
        up: ``(..., 3)`` vectors pointing roughly up along the body.
    """
    y = left / np.linalg.norm(left, axis=-1, keepdims=True)
    z = up - np.sum(up * y, axis=-1, keepdims=True) * y
    z = z / np.linalg.norm(z, axis=-1, keepdims=True)
    x = np.cross(y, z)
    return np.stack([x, y, z], axis=-1)


def human_frames(joints: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hip midpoint and pelvis/torso frames of a clip.

    Args:
        joints: ``(T, 22, 3)`` SMPL-22 positions, metres, Z-up world.

    Returns:
        ``hip_center (T, 3)``, ``pelvis_rot (T, 3, 3)``, ``torso_rot (T, 3, 3)`` (world frame,
        columns x forward, y left, z up).
    """
    j = joints
    hip_center = 0.5 * (j[:, _J["left_hip"]] + j[:, _J["right_hip"]])
    pelvis_rot = frame_from_axes(
        j[:, _J["left_hip"]] - j[:, _J["right_hip"]], j[:, _J["spine1"]] - j[:, _J["pelvis"]]
    )
    torso_rot = frame_from_axes(
        j[:, _J["left_shoulder"]] - j[:, _J["right_shoulder"]],
        j[:, _J["neck"]] - j[:, _J["spine2"]],
    )
    return hip_center, pelvis_rot, torso_rot


def heading_yaw(joints: np.ndarray) -> np.ndarray:
    """Facing direction per frame: yaw (rad, about +z, 0 = +x) of the pelvis frame's x axis.

    Args:
        joints: ``(T, 22, 3)`` positions, Z-up.

    Returns:
        ``(T,)`` yaw in (−π, π].
    """
    left = joints[:, _J["left_hip"]] - joints[:, _J["right_hip"]]
    return np.arctan2(-left[:, 0], left[:, 1])  # forward = left × up = (l_y, −l_x, 0)


def rotate_about_z(joints: np.ndarray, yaw: float, origin: np.ndarray | None = None) -> np.ndarray:
    """Rotate a clip by ``yaw`` (rad) about the vertical axis through ``origin`` (default 0).

    Args:
        joints: ``(T, J, 3)`` positions, Z-up.

    Returns:
        ``(T, J, 3)`` rotated positions, same dtype.
    """
    c, s = np.cos(yaw), np.sin(yaw)
    rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    o = np.zeros(3) if origin is None else np.asarray(origin, dtype=np.float64)
    out = (joints.astype(np.float64) - o) @ rz.T + o
    return out.astype(joints.dtype)


def segment_scales(joints: np.ndarray, skel: RobotSkeleton, spec: RobotSpec) -> dict[str, float]:
    """Robot / subject length ratio of every limb segment, times the spec's multiplier.

    Args:
        joints: ``(T, 22, 3)`` positions (the subject's mean bone lengths are used).

    Raises:
        BadClipError: ``"degenerate_skeleton"`` when a bone is shorter than 2 cm.
    """
    mult = spec.segment_scale_dict()
    out = {}
    for seg, (a, b) in SEGMENTS.items():
        human = float(np.linalg.norm(joints[:, _J[b]] - joints[:, _J[a]], axis=-1).mean())
        if human < 0.02:
            raise BadClipError("<joints>", "degenerate_skeleton", f"{seg} is {human:.3f} m long")
        out[seg] = skel.lengths[seg] / human * mult[seg]
    return out


@dataclass(frozen=True)
class ScaledHuman:
    """The human rebuilt with the robot's proportions (world frame, metres), before ground handling.

    Heights are provisional: the ground handling adds one vertical offset per frame to every
    point (:meth:`shifted`).
    """

    root_scale: float
    """Robot leg length / subject leg length (applied to the horizontal root path)."""
    scales: dict[str, float]
    """Per-segment robot/subject length ratios."""
    pelvis_pos: np.ndarray
    """(T, 3) robot pelvis body origin."""
    pelvis_rot: np.ndarray
    """(T, 3, 3) pelvis orientation (human pelvis frame)."""
    torso_pos: np.ndarray
    """(T, 3) robot torso body origin."""
    torso_rot: np.ndarray
    """(T, 3, 3) torso orientation (human torso frame)."""
    hips: np.ndarray
    """(T, 2, 3) left/right hip body positions."""
    knees: np.ndarray
    """(T, 2, 3) chain knees (hip + scaled thigh vector)."""
    ankles: np.ndarray
    """(T, 2, 3) chain ankles (knee + scaled shin vector)."""
    shoulders: np.ndarray
    """(T, 2, 3) shoulder body positions."""
    elbows: np.ndarray
    """(T, 2, 3) elbows."""
    wrists: np.ndarray
    """(T, 2, 3) wrists."""

    def shifted(self, dz: np.ndarray) -> ScaledHuman:
        """A copy with every point raised by ``dz`` ``(T,)`` metres."""
        up = np.zeros((len(dz), 3))
        up[:, 2] = dz
        names = (
            "pelvis_pos",
            "torso_pos",
            "hips",
            "knees",
            "ankles",
            "shoulders",
            "elbows",
            "wrists",
        )
        moved = {
            n: getattr(self, n) + (up if getattr(self, n).ndim == 2 else up[:, None]) for n in names
        }
        return ScaledHuman(
            self.root_scale,
            self.scales,
            pelvis_rot=self.pelvis_rot,
            torso_rot=self.torso_rot,
            **moved,
        )


def _limbs(j: np.ndarray, start: np.ndarray, a: str, b: str, c: str, s1: list, s2: list):
    """Scaled two-segment chain ``start → b → c`` following human joints ``a → b → c``."""
    mid = start + np.stack(
        [s1[k] * (j[:, _J[f"{s}_{b}"]] - j[:, _J[f"{s}_{a}"]]) for k, s in enumerate(_SIDES)],
        axis=1,
    )
    end = mid + np.stack(
        [s2[k] * (j[:, _J[f"{s}_{c}"]] - j[:, _J[f"{s}_{b}"]]) for k, s in enumerate(_SIDES)],
        axis=1,
    )
    return mid, end


def scale_human(joints: np.ndarray, skel: RobotSkeleton, spec: RobotSpec) -> ScaledHuman:
    """Rebuild a clip with the robot's proportions (see the module docstring).

    Args:
        joints: ``(T, 22, 3)`` SMPL-22 positions, metres, Z-up world.
        skel: The robot's rigid geometry.
        spec: The robot spec (segment multipliers).

    Returns:
        :class:`ScaledHuman`; heights are the subject's hip height times the root scale, to be
        corrected by the ground handling.
    """
    j = joints.astype(np.float64)
    scales = segment_scales(j, skel, spec)
    human_leg = (
        np.mean(
            [
                skel.lengths[f"{s}_{seg}"] / scales[f"{s}_{seg}"]
                for s in _SIDES
                for seg in ("thigh", "shin")
            ]
        )
        * 2.0
    )
    root_scale = skel.leg_length / human_leg
    hip_c, r_pel, r_tor = human_frames(j)
    c = hip_c.copy()
    c[:, :2] = hip_c[0, :2] + root_scale * (hip_c[:, :2] - hip_c[0, :2])
    c[:, 2] = root_scale * hip_c[:, 2]
    pelvis = c + r_pel @ skel.pelvis_from_hip_center
    hips = pelvis[:, None] + np.einsum("tij,kj->tki", r_pel, skel.hip_offsets)
    pivot = pelvis + r_pel @ skel.pivot_in_pelvis
    torso = pivot + r_tor @ skel.torso_from_pivot
    shoulders = torso[:, None] + np.einsum("tij,kj->tki", r_tor, skel.shoulder_offsets)
    knees, ankles = _limbs(
        j,
        hips,
        "hip",
        "knee",
        "ankle",
        [scales["left_thigh"], scales["right_thigh"]],
        [scales["left_shin"], scales["right_shin"]],
    )
    elbows, wrists = _limbs(
        j,
        shoulders,
        "shoulder",
        "elbow",
        "wrist",
        [scales["left_upper_arm"], scales["right_upper_arm"]],
        [scales["left_forearm"], scales["right_forearm"]],
    )
    return ScaledHuman(
        root_scale=float(root_scale),
        scales=scales,
        pelvis_pos=pelvis,
        pelvis_rot=r_pel,
        torso_pos=torso,
        torso_rot=r_tor,
        hips=hips,
        knees=knees,
        ankles=ankles,
        shoulders=shoulders,
        elbows=elbows,
        wrists=wrists,
    )
