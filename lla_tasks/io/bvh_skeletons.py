"""Maps from known BVH skeletons to the SMPL-22 joints.

Each SMPL joint is either one source joint, or a point ``(1 - t) * a + t * b`` on the bone from
source joint ``a`` to its child ``b``. Such a point is fixed in ``a``'s frame, so it moves rigidly
with ``a``. Every interpolation below is chosen so that each SMPL bone joins two points of one rigid
source body, or a body's pivot and a point on it, which keeps every SMPL bone length constant
over the clip (checked in the tests to 1 mm).

Known skeletons (names matched case-insensitively):

``cmu_motionbuilder`` — CMU mocap in Bruce Hahne's (cgspeed) "MotionBuilder-friendly" BVH
(31 joints, ``Zrotation Yrotation Xrotation``; frame 0 is an added T-pose)::

    pelvis        Hips             the CMU root, at the pelvis centre above the hip joints
    left_hip      LeftUpLeg        femur head (LHipJoint sits at the root, offset 0, so unused)
    left_knee     LeftLeg
    left_ankle    LeftFoot
    left_foot     LeftToeBase      ball of the foot, like SMPL's foot/toe joint
    spine1        Spine            end of CMU "lowerback", ~10 cm above the root (SMPL: ~11 cm)
    spine2        Spine→Spine1 0.7 on the CMU "upperback" bone; 0.7 mirrors SMPL's spine2/spine3
                                   split (spine1→spine2 ≈ 13 cm, spine2→spine3 ≈ 5 cm)
    spine3        Spine1           top of "upperback": the pivot of Neck and both collars, which
                                   must coincide with SMPL's spine3 for rigid collar/neck bones
    neck          Neck1            top of CMU "lowerneck" = base of the cervical spine
    head          Head             top of "upperneck" (skull base, SMPL head is ~10 cm above neck)
    left_collar   LeftShoulder→LeftArm 0.4
                                   LeftShoulder (clavicle) has offset 0 at Spine1; 0.4 of the way
                                   to the shoulder puts the collar ~8 cm lateral, as in SMPL
    left_shoulder LeftArm          humerus head
    left_elbow    LeftForeArm
    left_wrist    LeftHand
    (right side the same with Right*)

Note: the cgspeed conversion gives the CMU "thorax" bone no length (``Neck`` and both clavicles
have offset 0 from ``Spine1``), so CMU subjects come out ~10 cm shorter in the trunk than their
leg length suggests (head top ≈ 1.43–1.50 m for hips at ≈ 0.92–1.0 m). The data is kept as is.

``cmu_3dsmax`` — the same CMU tree in the cgspeed "3ds Max-friendly" flavour (e.g. 131_xx),
arm joints in ``Zrotation Xrotation Yrotation``. Same choices, other names::

    pelvis Hips; left_hip LeftHip; left_knee LeftKnee; left_ankle LeftAnkle; left_foot LeftToe;
    spine1 Chest; spine2 Chest→Chest2 0.7; spine3 Chest2; neck Neck; head Head;
    left_collar LeftCollar→LeftShoulder 0.4; left_shoulder LeftShoulder; left_elbow LeftElbow;
    left_wrist LeftWrist  (``lowerback``/``lowerneck`` have offset 0 like LowerBack/Neck above)

``lafan1`` — Ubisoft LAFAN1 (22 joints, centimetres), one source joint per SMPL joint::

    pelvis Hips; left_hip LeftUpLeg; left_knee LeftLeg; left_ankle LeftFoot; left_foot LeftToe;
    spine1 Spine; spine2 Spine1; spine3 Spine2; neck Neck; head Head; left_collar LeftShoulder;
    left_shoulder LeftArm; left_elbow LeftForeArm; left_wrist LeftHand
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lla_tasks.errors import BadClipError
from lla_tasks.motion.skeleton import JOINT_NAMES

__all__ = [
    "JointSpec",
    "BvhSkeletonMap",
    "CMU_MOTIONBUILDER",
    "CMU_3DSMAX",
    "LAFAN1",
    "KNOWN_SKELETONS",
    "detect_skeleton",
    "smpl_from_source",
]

#: A source joint name, or ``(a, b, t)``: the point ``(1 - t) * p_a + t * p_b``.
JointSpec = str | tuple[str, str, float]


@dataclass(frozen=True)
class BvhSkeletonMap:
    """How one BVH skeleton becomes SMPL-22.

    Attributes:
        name: Registry name, e.g. ``"cmu_motionbuilder"``.
        joints: SMPL joint name → :data:`JointSpec`, one entry for each of the 22 joints.
        tpose_frame0: Whether files of this flavour start with an added T-pose frame.
    """

    name: str
    joints: Mapping[str, JointSpec]
    tpose_frame0: bool = False

    def __post_init__(self) -> None:
        if set(self.joints) != set(JOINT_NAMES):
            raise ValueError(f"{self.name}: joints must map exactly the 22 SMPL joints")

    def source_joints(self) -> tuple[str, ...]:
        """Every source joint name the map reads, in first-use order."""
        out: list[str] = []
        for spec in self.joints.values():
            for n in (spec,) if isinstance(spec, str) else spec[:2]:
                if n not in out:
                    out.append(n)  # type: ignore[arg-type]
        return tuple(out)


def _sided(common: dict[str, JointSpec], left: dict[str, JointSpec]) -> dict[str, JointSpec]:
    """Complete a map from its left side: ``Left``→``Right`` and ``L``→``R`` prefixes."""

    def mirror(name: str) -> str:
        if name.startswith("Left"):
            return "Right" + name[4:]
        return name

    out = dict(common)
    for smpl, spec in left.items():
        out[smpl] = spec
        right = "right_" + smpl[len("left_") :]
        out[right] = (
            mirror(spec) if isinstance(spec, str) else (mirror(spec[0]), mirror(spec[1]), spec[2])
        )
    return out


CMU_MOTIONBUILDER = BvhSkeletonMap(
    name="cmu_motionbuilder",
    tpose_frame0=True,
    joints=_sided(
        {
            "pelvis": "Hips",
            "spine1": "Spine",
            "spine2": ("Spine", "Spine1", 0.7),
            "spine3": "Spine1",
            "neck": "Neck1",
            "head": "Head",
        },
        {
            "left_hip": "LeftUpLeg",
            "left_knee": "LeftLeg",
            "left_ankle": "LeftFoot",
            "left_foot": "LeftToeBase",
            "left_collar": ("LeftShoulder", "LeftArm", 0.4),
            "left_shoulder": "LeftArm",
            "left_elbow": "LeftForeArm",
            "left_wrist": "LeftHand",
        },
    ),
)

CMU_3DSMAX = BvhSkeletonMap(
    name="cmu_3dsmax",
    joints=_sided(
        {
            "pelvis": "Hips",
            "spine1": "Chest",
            "spine2": ("Chest", "Chest2", 0.7),
            "spine3": "Chest2",
            "neck": "Neck",
            "head": "Head",
        },
        {
            "left_hip": "LeftHip",
            "left_knee": "LeftKnee",
            "left_ankle": "LeftAnkle",
            "left_foot": "LeftToe",
            "left_collar": ("LeftCollar", "LeftShoulder", 0.4),
            "left_shoulder": "LeftShoulder",
            "left_elbow": "LeftElbow",
            "left_wrist": "LeftWrist",
        },
    ),
)

LAFAN1 = BvhSkeletonMap(
    name="lafan1",
    joints=_sided(
        {
            "pelvis": "Hips",
            "spine1": "Spine",
            "spine2": "Spine1",
            "spine3": "Spine2",
            "neck": "Neck",
            "head": "Head",
        },
        {
            "left_hip": "LeftUpLeg",
            "left_knee": "LeftLeg",
            "left_ankle": "LeftFoot",
            "left_foot": "LeftToe",
            "left_collar": "LeftShoulder",
            "left_shoulder": "LeftArm",
            "left_elbow": "LeftForeArm",
            "left_wrist": "LeftHand",
        },
    ),
)

#: Tried in this order; the first map whose joints are all present wins.
KNOWN_SKELETONS: tuple[BvhSkeletonMap, ...] = (CMU_MOTIONBUILDER, CMU_3DSMAX, LAFAN1)


def detect_skeleton(names: Sequence[str], path: str | Path = "<bvh>") -> BvhSkeletonMap:
    """Pick the known skeleton whose joint names a file uses.

    Args:
        names: The file's joint names.
        path: The file, for the error message.

    Raises:
        BadClipError: ``"unknown_skeleton"``, naming the closest map and the joints it misses.
    """
    have = {n.lower() for n in names}
    best: tuple[int, BvhSkeletonMap, list[str]] | None = None
    for skel in KNOWN_SKELETONS:
        missing = [n for n in skel.source_joints() if n.lower() not in have]
        if not missing:
            return skel
        if best is None or len(missing) < best[0]:
            best = (len(missing), skel, missing)
    assert best is not None
    _, skel, missing = best
    raise BadClipError(
        path,
        "unknown_skeleton",
        f"joint names match no known skeleton; closest is {skel.name}, missing {missing}",
    )


def smpl_from_source(
    positions: np.ndarray, names: Sequence[str], skel: BvhSkeletonMap
) -> np.ndarray:
    """Gather SMPL-22 joints from source joint positions.

    Args:
        positions: ``(F, J, 3)`` source joint positions (any unit, any frame).
        names: The ``J`` source joint names, in the order of ``positions``.
        skel: The map to apply.

    Returns:
        ``(F, 22, 3)`` float64 in the same unit and frame, in SMPL-22 (HumanML3D) order.
    """
    index = {n.lower(): i for i, n in enumerate(names)}
    ia, ib, t = [], [], []
    for smpl in JOINT_NAMES:
        spec = skel.joints[smpl]
        a, b, w = (spec, spec, 0.0) if isinstance(spec, str) else spec
        ia.append(index[a.lower()])
        ib.append(index[b.lower()])
        t.append(w)
    w_b = np.asarray(t)[None, :, None]  # (1, 22, 1)
    return (1.0 - w_b) * positions[:, ia] + w_b * positions[:, ib]
