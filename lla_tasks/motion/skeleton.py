"""The SMPL 22-joint skeleton in HumanML3D joint order.

Canonical human motion in this project is an array of joint positions ``(T, 22, 3)`` in
metres, in a right-handed **Z-up** world frame, sampled at 20 fps. The first frame's facing
direction is whatever the source had; nothing is canonicalised in world coordinates.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "JOINT_NAMES",
    "PARENTS",
    "NUM_JOINTS",
    "JOINT_INDEX",
    "LEFT_RIGHT_PAIRS",
    "MIRROR_INDEX",
    "FOOT_JOINTS",
    "bone_lengths",
    "standing_height",
    "zup_to_yup",
    "yup_to_zup",
]

JOINT_NAMES: tuple[str, ...] = (
    "pelvis",
    "left_hip",
    "right_hip",
    "spine1",
    "left_knee",
    "right_knee",
    "spine2",
    "left_ankle",
    "right_ankle",
    "spine3",
    "left_foot",
    "right_foot",
    "neck",
    "left_collar",
    "right_collar",
    "head",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
)
NUM_JOINTS = len(JOINT_NAMES)
JOINT_INDEX: dict[str, int] = {n: i for i, n in enumerate(JOINT_NAMES)}

#: Parent of every joint (-1 for the root), the SMPL kinematic tree.
PARENTS: tuple[int, ...] = (
    -1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19,
)

LEFT_RIGHT_PAIRS: tuple[tuple[int, int], ...] = tuple(
    (JOINT_INDEX[n], JOINT_INDEX["right_" + n[len("left_"):]])
    for n in JOINT_NAMES
    if n.startswith("left_")
)


def _mirror_index() -> tuple[int, ...]:
    idx = list(range(NUM_JOINTS))
    for left, right in LEFT_RIGHT_PAIRS:
        idx[left], idx[right] = right, left
    return tuple(idx)


#: ``joints[:, MIRROR_INDEX]`` swaps left and right joints (positions still need y → −y).
MIRROR_INDEX: tuple[int, ...] = _mirror_index()

#: Ankle and toe joints of each foot: (left_ankle, left_foot), (right_ankle, right_foot).
FOOT_JOINTS: tuple[tuple[int, int], tuple[int, int]] = (
    (JOINT_INDEX["left_ankle"], JOINT_INDEX["left_foot"]),
    (JOINT_INDEX["right_ankle"], JOINT_INDEX["right_foot"]),
)


def bone_lengths(joints: np.ndarray) -> np.ndarray:
    """Length of every bone (child joint to its parent) per frame.

    Args:
        joints: ``(T, 22, 3)`` joint positions in metres.

    Returns:
        ``(T, 21)`` bone lengths in metres, bone ``k`` ends at joint ``k + 1``.
    """
    parents = np.asarray(PARENTS[1:])
    return np.linalg.norm(joints[:, 1:] - joints[:, parents], axis=-1)


def standing_height(joints: np.ndarray) -> float:
    """Subject height estimate in metres from the clip's mean leg length.

    Uses the Drillis–Contini segment proportions (hip joint at 0.530·H, ankle at 0.039·H, so
    hip→knee→ankle = 0.491·H). The leg is used because it is the one chain every source maps
    the same way; the trunk and head joints of BVH skeletons do not sit where SMPL's do (CMU's
    neck and collars coincide with its upper spine), which would bias a whole-body sum.

    Args:
        joints: ``(T, 22, 3)`` joint positions in metres.
    """
    bl = bone_lengths(joints).mean(axis=0)  # (21,)

    def length(child: str) -> float:
        return float(bl[JOINT_INDEX[child] - 1])

    leg = 0.5 * (
        length("left_knee") + length("left_ankle") + length("right_knee") + length("right_ankle")
    )
    return leg / LEG_TO_HEIGHT


#: Hip→knee→ankle length as a share of standing height (Drillis & Contini, 1966).
LEG_TO_HEIGHT = 0.530 - 0.039


# Z-up (x forward, y left, z up) <-> HumanML3D's Y-up (x left, y up, z forward).
_ZUP_TO_YUP = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])


def zup_to_yup(points: np.ndarray) -> np.ndarray:
    """Rotate ``(..., 3)`` points from Z-up to HumanML3D's Y-up frame (a proper rotation)."""
    return points @ _ZUP_TO_YUP.T


def yup_to_zup(points: np.ndarray) -> np.ndarray:
    """Inverse of :func:`zup_to_yup`."""
    return points @ _ZUP_TO_YUP
