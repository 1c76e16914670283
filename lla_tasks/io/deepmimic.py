"""DeepMimic ``humanoid3d`` motion files → canonical SMPL-22 ``HumanMotion``.

Format (xbpeng/DeepMimic ``data/motions/humanoid3d_*.txt``): JSON
``{"Loop": ..., "Frames": [...]}``, each frame ``[dt, root_pos(3), root_rot(4: w x y z), dofs]``
where the joint dofs follow the character file's ``Skeleton.Joints`` in ID order: ``spherical`` →
quaternion (w x y z, local to the parent), ``revolute`` → one angle (radians) about the joint's
local z axis, ``fixed`` → none. The root position and rotation are in the world frame. Every joint
sits at ``Attach{X,Y,Z}`` in its parent's frame.

Frame and units (checked on ``humanoid3d_character.txt``): metres, Y up, the character faces +x
with its right side at +z (right hip ``AttachZ = +0.085``); x × y = z, so the frame is
right-handed. The standing root is at ≈ 0.85–0.88 m, the sole 0.88 m below the root (thigh
0.4215 + shin 0.4099 + 0.05 from ankle to the sole of the foot box) and the head sphere's top
0.7375 m above it: the character is ≈ 1.62 m tall. The proper rotation :data:`DEEPMIMIC_TO_ZUP`
maps (x forward, y up, z right) to our (x forward, y left, z up).

SMPL-22 from the 15 DeepMimic joints (fixed points on rigid bodies, so every SMPL bone length is
constant)::

    pelvis        root
    left_hip      left_hip        (right_* likewise for all sided joints)
    left_knee     left_knee
    left_ankle    left_ankle
    left_foot     ankle frame (0.11, -0.03, 0): ball of the foot, 2 cm above the sole of the foot
                  box (box reaches 0.1335 m forward, sole 0.05 m below the ankle)
    spine1        root→chest 0.5     (0.118 m above the root; SMPL ≈ 0.11 m)
    spine2        chest              (0.236 m; SMPL ≈ 0.24 m)
    spine3        chest→neck 0.25    (0.292 m; SMPL ≈ 0.30 m)
    neck          neck
    head          neck frame (0, 0.10, 0): 0.57 of the way to the head sphere's centre, ~0.18 m
                  below the head top as in SMPL
    left_collar   neck→left_shoulder 0.45 (≈ 8 cm lateral of the midline, as in SMPL)
    left_shoulder left_shoulder
    left_elbow    left_elbow
    left_wrist    left_wrist

The character has no pelvis drop: its hips sit level with the root (SMPL's hips are ≈ 7 cm below
its pelvis joint).
"""

from __future__ import annotations

import json
import logging
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lla_tasks.errors import BadClipError
from lla_tasks.io.bvh import read_text
from lla_tasks.motion.clip import HumanMotion, validate_joints
from lla_tasks.motion.skeleton import JOINT_NAMES, standing_height

__all__ = [
    "DEEPMIMIC_TO_ZUP",
    "DeepMimicCharacter",
    "read_deepmimic_character",
    "deepmimic_forward_kinematics",
    "deepmimic_text",
    "load_deepmimic_motion",
]

log = logging.getLogger(__name__)

#: ``p_zup = DEEPMIMIC_TO_ZUP @ p_deepmimic``: (x fwd, y up, z right) → (x fwd, y left, z up).
DEEPMIMIC_TO_ZUP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])

_DOFS = {"none": 0, "spherical": 4, "revolute": 1, "fixed": 0}

# Fixed points in a joint's own frame (metres, DeepMimic axes), see the module docstring.
_FOOT_IN_ANKLE = np.array([0.11, -0.03, 0.0])
_HEAD_IN_NECK = np.array([0.0, 0.10, 0.0])

# SMPL joint -> DeepMimic joint, ("lerp", a, b, t), or ("point", joint, local offset).
_SMPL_FROM_DM: dict[str, tuple] = {
    "pelvis": ("joint", "root"),
    "spine1": ("lerp", "root", "chest", 0.5),
    "spine2": ("joint", "chest"),
    "spine3": ("lerp", "chest", "neck", 0.25),
    "neck": ("joint", "neck"),
    "head": ("point", "neck", _HEAD_IN_NECK),
}
for _side in ("left", "right"):
    _SMPL_FROM_DM.update(
        {
            f"{_side}_hip": ("joint", f"{_side}_hip"),
            f"{_side}_knee": ("joint", f"{_side}_knee"),
            f"{_side}_ankle": ("joint", f"{_side}_ankle"),
            f"{_side}_foot": ("point", f"{_side}_ankle", _FOOT_IN_ANKLE),
            f"{_side}_collar": ("lerp", "neck", f"{_side}_shoulder", 0.45),
            f"{_side}_shoulder": ("joint", f"{_side}_shoulder"),
            f"{_side}_elbow": ("joint", f"{_side}_elbow"),
            f"{_side}_wrist": ("joint", f"{_side}_wrist"),
        }
    )

# Skill names as words: whole-name overrides first, then word by word.
_SKILL_NAMES = {"dance_a": "dance", "dance_b": "dance"}
_SKILL_WORDS = {
    "spinkick": "spin kick",
    "sideflip": "side flip",
    "backflip": "back flip",
    "frontflip": "front flip",
    "getup": "get up",
    "facedown": "face down",
    "faceup": "face up",
    "walkrun": "walk run",
}


@dataclass(frozen=True)
class DeepMimicCharacter:
    """The kinematic tree of a DeepMimic character file.

    Attributes:
        names: ``J`` joint names in ID order (parents precede children).
        parents: ``(J,)`` int64 parent index, ``-1`` for the root.
        types: Joint type per joint (``none``, ``spherical``, ``revolute``, ``fixed``).
        attach: ``(J, 3)`` float64 joint position in the parent's frame, metres.
        dof_start: ``(J,)`` int64 first column of each joint's dofs in a frame (after ``dt``,
            root position and root rotation, which take columns 0..7).
    """

    names: tuple[str, ...]
    parents: np.ndarray
    types: tuple[str, ...]
    attach: np.ndarray
    dof_start: np.ndarray

    @property
    def frame_size(self) -> int:
        """Values per motion frame: ``dt`` + root (7) + joint dofs."""
        return 8 + sum(_DOFS[t] for t in self.types[1:])


def read_deepmimic_character(path: str | Path) -> DeepMimicCharacter:
    """Read ``Skeleton.Joints`` of a DeepMimic character JSON file.

    Raises:
        BadClipError: ``"unreadable"`` (missing, not UTF-8, not JSON) or ``"bad_header"``
            (missing keys, unsupported joint type, non-zero ``AttachTheta``, bad tree order).
    """
    doc = _load_json(path)
    try:
        joints = sorted(doc["Skeleton"]["Joints"], key=lambda j: int(j["ID"]))
        names = tuple(str(j["Name"]) for j in joints)
        parents = np.asarray([int(j["Parent"]) for j in joints], dtype=np.int64)
        types = tuple(str(j["Type"]).lower() for j in joints)
        attach = np.asarray([[float(j[f"Attach{a}"]) for a in "XYZ"] for j in joints])
        theta = np.asarray([[float(j.get(f"AttachTheta{a}", 0.0)) for a in "XYZ"] for j in joints])
    except (KeyError, TypeError, ValueError) as exc:
        raise BadClipError(
            path, "bad_header", f"character Skeleton.Joints malformed: {exc!r}"
        ) from None
    if [int(j["ID"]) for j in joints] != list(range(len(joints))) or not len(joints):
        raise BadClipError(path, "bad_header", "joint IDs must be 0..J-1")
    if parents[0] != -1 or any(not 0 <= p < i for i, p in enumerate(parents[1:], start=1)):
        raise BadClipError(
            path, "bad_header", "joint 0 must be the root and parents precede children"
        )
    unknown = sorted({t for t in types[1:] if t not in _DOFS})
    if unknown:
        raise BadClipError(path, "bad_header", f"unsupported joint type(s) {unknown}")
    if np.abs(theta).max() > 1e-9:
        raise BadClipError(path, "bad_header", "non-zero AttachTheta is not supported")
    sizes = [0] + [_DOFS[t] for t in types[1:]]
    # Column 0 is dt, 1..3 the root position, 4..7 the root rotation; joint dofs start at 8.
    starts = 8 + np.cumsum([0] + sizes[:-1])
    return DeepMimicCharacter(names, parents, types, attach, starts.astype(np.int64))


def _load_json(path: str | Path) -> dict:
    text = read_text(path)
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        reason = "truncated" if exc.pos >= len(text.rstrip()) else "unreadable"
        raise BadClipError(
            path, reason, f"not valid JSON: {exc.msg} at line {exc.lineno}"
        ) from None
    if not isinstance(doc, dict):
        raise BadClipError(
            path, "bad_header", f"top level is a JSON {type(doc).__name__}, not an object"
        )
    return doc


def _quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """``(..., 4)`` quaternions w x y z (normalised here) → ``(..., 3, 3)`` rotation matrices."""
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def _rot_z(theta: np.ndarray) -> np.ndarray:
    """``(F,)`` angles (rad) → ``(F, 3, 3)`` rotations about z."""
    c, s = np.cos(theta), np.sin(theta)
    out = np.zeros(theta.shape + (3, 3))
    out[..., 0, 0], out[..., 0, 1], out[..., 1, 0], out[..., 1, 1] = c, -s, s, c
    out[..., 2, 2] = 1.0
    return out


def deepmimic_forward_kinematics(
    char: DeepMimicCharacter, frames: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Global joint positions and orientations.

    Args:
        char: The character.
        frames: ``(F, char.frame_size)`` motion frames (``dt`` in column 0).

    Returns:
        ``(positions (F, J, 3), rotations (F, J, 3, 3))`` in metres, DeepMimic world axes (Y up).
    """
    n_f, n_j = frames.shape[0], len(char.names)
    pos = np.empty((n_f, n_j, 3))
    rot = np.empty((n_f, n_j, 3, 3))
    pos[:, 0] = frames[:, 1:4]
    rot[:, 0] = _quat_to_matrix(frames[:, 4:8])
    eye = np.broadcast_to(np.eye(3), (n_f, 3, 3))
    for j in range(1, n_j):
        p, c = int(char.parents[j]), int(char.dof_start[j])
        kind = char.types[j]
        local = (
            _quat_to_matrix(frames[:, c : c + 4])
            if kind == "spherical"
            else _rot_z(frames[:, c])
            if kind == "revolute"
            else eye
        )
        rot[:, j] = rot[:, p] @ local
        pos[:, j] = pos[:, p] + rot[:, p] @ char.attach[j]
    return pos, rot


def _smpl_joints(
    char: DeepMimicCharacter, pos: np.ndarray, rot: np.ndarray, path: str | Path
) -> np.ndarray:
    """SMPL-22 ``(F, 22, 3)`` (DeepMimic axes) from DeepMimic FK output."""
    index = {n: i for i, n in enumerate(char.names)}
    needed = {spec[1] for spec in _SMPL_FROM_DM.values()}
    needed |= {spec[2] for spec in _SMPL_FROM_DM.values() if spec[0] == "lerp"}
    missing = sorted(needed - set(index))
    if missing:
        raise BadClipError(path, "unknown_skeleton", f"character lacks joint(s) {missing}")
    out = np.empty((pos.shape[0], len(JOINT_NAMES), 3))
    for k, smpl in enumerate(JOINT_NAMES):
        spec = _SMPL_FROM_DM[smpl]
        if spec[0] == "joint":
            out[:, k] = pos[:, index[spec[1]]]
        elif spec[0] == "lerp":
            a, b, t = index[spec[1]], index[spec[2]], spec[3]
            out[:, k] = (1.0 - t) * pos[:, a] + t * pos[:, b]
        else:
            j = index[spec[1]]
            out[:, k] = pos[:, j] + rot[:, j] @ spec[2]
    return out


def deepmimic_text(path: str | Path) -> str:
    """Caption from a motion file name: ``humanoid3d_spinkick.txt`` → ``"spin kick"``."""
    stem = re.sub(r"^humanoid3d_", "", Path(path).stem.lower())
    if stem in _SKILL_NAMES:
        return _SKILL_NAMES[stem]
    return " ".join(_SKILL_WORDS.get(w, w) for w in stem.split("_") if w)


def _frames_array(path: str | Path, doc: dict, frame_size: int) -> np.ndarray:
    """Validate ``doc["Frames"]`` and return it as ``(F, frame_size)`` float64."""
    frames = doc.get("Frames")
    if not isinstance(frames, list):
        raise BadClipError(path, "bad_header", "no 'Frames' list in the motion file")
    if not frames:
        raise BadClipError(path, "zero_frames", "'Frames' is empty")
    for k, row in enumerate(frames):
        if not isinstance(row, list) or len(row) != frame_size:
            n = len(row) if isinstance(row, list) else type(row).__name__
            raise BadClipError(
                path, "channel_count", f"frame {k} has {n} values, the character needs {frame_size}"
            )
    try:
        arr = np.asarray(frames, dtype=np.float64)
    except (TypeError, ValueError):
        raise BadClipError(path, "bad_header", "'Frames' holds non-numeric values") from None
    bad = ~np.isfinite(arr)
    if bad.any():
        f, c = np.argwhere(bad)[0]
        raise BadClipError(
            path, "nan_values", f"{int(bad.sum())} NaN/inf value(s), first at frame {f} value {c}"
        )
    return arr


def _fps_from_dt(path: str | Path, dt: np.ndarray) -> float:
    """Frame rate from the per-frame ``dt`` column (the last frame's dt is often 0)."""
    steps = dt[:-1] if len(dt) > 1 else dt
    steps = steps[steps > 0]
    if steps.size == 0:
        raise BadClipError(path, "bad_header", "no positive frame duration dt")
    step = float(np.median(steps))
    if np.abs(steps - step).max() > 0.01 * step:
        log.warning(
            "%s: frame durations vary (%.5f..%.5f s), using the median",
            path,
            steps.min(),
            steps.max(),
        )
    fps = 1.0 / step
    nearest = round(fps)
    return float(nearest) if nearest > 0 and abs(fps - nearest) <= 5e-4 * fps else fps


def load_deepmimic_motion(
    path: str | Path, character_path: str | Path, texts: tuple[str, ...] | None = None
) -> HumanMotion:
    """Load a DeepMimic ``humanoid3d`` clip as SMPL-22 joint positions.

    Args:
        path: The motion file (``humanoid3d_<skill>.txt``).
        character_path: The character file (``humanoid3d_character.txt``).
        texts: Captions; default one caption from the file name (:func:`deepmimic_text`).

    Returns:
        ``HumanMotion`` with ``joints (T, 22, 3)`` float32 metres, Z-up (x forward, y left, z up),
        ``fps = 1 / dt``; ``meta`` holds ``source``, ``path``, ``loop``, ``unit``, ``height_m``.

    Raises:
        BadClipError: ``"unreadable"``, ``"truncated"`` (JSON cut short), ``"bad_header"``,
            ``"zero_frames"``, ``"channel_count"``, ``"nan_values"``, ``"unknown_skeleton"``.
    """
    doc = _load_json(path)
    char = read_deepmimic_character(character_path)
    frames = _frames_array(path, doc, char.frame_size)  # (F, 44) for humanoid3d
    fps = _fps_from_dt(path, frames[:, 0])
    pos, rot = deepmimic_forward_kinematics(char, frames)
    joints = _smpl_joints(char, pos, rot, path) @ DEEPMIMIC_TO_ZUP.T  # (F, 22, 3) metres, Z-up
    joints = joints.astype(np.float32)
    problem = validate_joints(joints)
    if problem is not None:
        raise BadClipError(path, "nan_values", f"forward kinematics gave {problem}")
    meta = {
        "source": "deepmimic",
        "path": str(path),
        "character": str(character_path),
        "loop": str(doc.get("Loop", "")),
        "unit": "metres",
        "height_m": round(standing_height(joints), 4),
    }
    return HumanMotion(
        joints=joints,
        fps=fps,
        texts=tuple(texts) if texts is not None else (deepmimic_text(path),),
        meta=meta,
    )
