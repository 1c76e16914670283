"""BVH mocap → canonical SMPL-22 :class:`~lla_tasks.motion.clip.HumanMotion`.

Steps of :func:`load_bvh_motion`:

1. Parse (:func:`lla_tasks.io.bvh.read_bvh`) and recognise the skeleton by its joint names
   (:func:`lla_tasks.io.bvh_skeletons.detect_skeleton`).
2. Drop the T-pose reference frame 0 that cgspeed's MotionBuilder-friendly CMU files carry
   (auto-detected, see :func:`has_tpose_frame0`).
3. Forward kinematics, then gather the 22 SMPL joints.
4. Units: BVH files carry no unit. The candidate scales of :data:`UNIT_SCALES` are tried and the
   one whose standing height (:func:`lla_tasks.motion.skeleton.standing_height`, from bone
   lengths, so pose-independent) is closest to :data:`REFERENCE_HEIGHT_M` (in log ratio) wins.
   Neighbouring candidates differ by ≥ 2.2×, so every adult (and most children) is resolved.
5. Axes: BVH is Y-up with, for CMU, x to the subject's left and z forward; the fixed proper
   rotation :func:`lla_tasks.motion.skeleton.yup_to_zup` (det +1: nothing is mirrored) takes
   (x left, y up, z forward) to our Z-up frame (x forward, y left, z up).
6. The floor is left where the recording put it (no vertical shift); ``meta["floor_z_m"]``
   reports an estimate (5th percentile of the per-frame lowest foot joint, metres).
"""

from __future__ import annotations

import csv
import dataclasses
import io
import logging
from pathlib import Path

import numpy as np

from lla_tasks.errors import BadClipError
from lla_tasks.io.bvh import BvhData, forward_kinematics, read_bvh, read_text
from lla_tasks.io.bvh_skeletons import BvhSkeletonMap, detect_skeleton, smpl_from_source
from lla_tasks.motion.clip import HumanMotion, validate_joints
from lla_tasks.motion.skeleton import FOOT_JOINTS, standing_height, yup_to_zup

__all__ = [
    "UNIT_SCALES",
    "REFERENCE_HEIGHT_M",
    "load_bvh_motion",
    "detect_unit",
    "has_tpose_frame0",
    "read_cmu_manifest",
]

log = logging.getLogger(__name__)

#: Metres per file unit for each length unit a BVH file may use. ``cmu_asf`` is the CMU ASF unit
#: kept by the cgspeed conversion: 1 unit = 1/0.45 inch ≈ 0.05644 m.
UNIT_SCALES: dict[str, float] = {
    "metres": 1.0,
    "centimetres": 0.01,
    "millimetres": 0.001,
    "inches": 0.0254,
    "cmu_asf": 0.0254 / 0.45,
}

#: Typical adult standing height (m) the unit detection aims at.
REFERENCE_HEIGHT_M = 1.7

# standing_height() is proportional to the leg chain (no additive allowance), so a height
# measured in file units scales linearly with the unit.
_HEIGHT_ALLOWANCE_M = 0.0
# Frame 0 is a T-pose when at least this fraction of its rotation channels is exactly zero.
_TPOSE_ZERO_FRACTION = 0.8


def detect_unit(joints_src: np.ndarray) -> tuple[str, float, float]:
    """Choose the length unit of SMPL-22 joints given in file units.

    Args:
        joints_src: ``(F, 22, 3)`` joint positions in the file's unknown unit.

    Returns:
        ``(unit name, metres per unit, standing height in metres)``.
    """
    chain = standing_height(joints_src[: min(len(joints_src), 8)]) - _HEIGHT_ALLOWANCE_M
    best = min(
        UNIT_SCALES.items(),
        key=lambda kv: abs(
            np.log(max(chain * kv[1] + _HEIGHT_ALLOWANCE_M, 1e-9) / REFERENCE_HEIGHT_M)
        ),
    )
    return best[0], best[1], float(chain * best[1] + _HEIGHT_ALLOWANCE_M)


def has_tpose_frame0(bvh: BvhData, skel: BvhSkeletonMap) -> bool:
    """Whether frame 0 is cgspeed's added T-pose reference frame.

    True when the skeleton flavour is known to carry one (MotionBuilder-friendly CMU naming), at
    least 80 % of frame 0's rotation channels are exactly 0, and frame 1 (if any) has fewer zeros.
    """
    if not skel.tpose_frame0 or bvh.num_frames == 0:
        return False
    rot = bvh.motion[: min(2, bvh.num_frames), bvh.rotation_columns()]  # (≤2, R)
    zeros = (np.abs(rot) < 1e-9).mean(axis=1)
    return bool(zeros[0] >= _TPOSE_ZERO_FRACTION and (len(zeros) == 1 or zeros[1] < zeros[0]))


def _snap_fps(frame_time: float) -> float:
    """``1 / frame_time``, snapped to the nearest integer within 0.05 % (``.0083333`` → 120)."""
    fps = 1.0 / frame_time
    nearest = round(fps)
    return float(nearest) if nearest > 0 and abs(fps - nearest) <= 5e-4 * fps else fps


def load_bvh_motion(
    path: str | Path, texts: tuple[str, ...] = (), skip_tpose: bool | None = None
) -> HumanMotion:
    """Load a BVH clip as SMPL-22 joint positions.

    Args:
        path: The ``.bvh`` file (CMU MotionBuilder / 3ds Max naming, or LAFAN1).
        texts: Captions to attach (e.g. the CMU manifest description).
        skip_tpose: Drop frame 0: ``None`` detects cgspeed's T-pose frame
            (:func:`has_tpose_frame0`), ``True`` always drops it, ``False`` never.

    Returns:
        ``HumanMotion`` with ``joints (T, 22, 3)`` float32 metres, Z-up (x forward, y left, z up),
        ``fps`` = the file's rate; ``meta`` holds ``source``, ``skeleton``, ``unit``,
        ``unit_scale_m``, ``height_m``, ``skipped_tpose``, ``source_frames``, ``frame_time_s``,
        ``floor_z_m``.

    Raises:
        BadClipError: any reason of :func:`~lla_tasks.io.bvh.read_bvh`, ``"unknown_skeleton"``, or
            ``"zero_frames"`` when nothing is left after the T-pose frame.
    """
    bvh = read_bvh(path)
    skel = detect_skeleton(bvh.names, path)
    skip = has_tpose_frame0(bvh, skel) if skip_tpose is None else bool(skip_tpose)
    if skip:
        if bvh.num_frames <= 1:
            raise BadClipError(path, "zero_frames", "only the T-pose frame 0, no performance")
        bvh = dataclasses.replace(bvh, motion=bvh.motion[1:])
    positions, _ = forward_kinematics(bvh)  # (F, J, 3) file units, Y-up
    joints_src = smpl_from_source(positions, bvh.names, skel)  # (F, 22, 3)
    unit, scale, height = detect_unit(joints_src)
    joints = yup_to_zup(joints_src * scale).astype(np.float32)  # (F, 22, 3) metres, Z-up
    problem = validate_joints(joints)
    if problem is not None:
        raise BadClipError(path, "nan_values", f"forward kinematics gave {problem}")
    feet = [j for pair in FOOT_JOINTS for j in pair]
    meta = {
        "source": "bvh",
        "path": str(path),
        "skeleton": skel.name,
        "unit": unit,
        "unit_scale_m": scale,
        "height_m": round(height, 4),
        "skipped_tpose": skip,
        "source_frames": bvh.num_frames + int(skip),
        "frame_time_s": bvh.frame_time,
        "floor_z_m": float(np.percentile(joints[:, feet, 2].min(axis=1), 5)),
    }
    log.debug("%s: %s skeleton, unit %s, height %.2f m", path, skel.name, unit, height)
    return HumanMotion(joints=joints, fps=_snap_fps(bvh.frame_time), texts=tuple(texts), meta=meta)


def read_cmu_manifest(directory: str | Path) -> dict[str, str]:
    """Read ``manifest.csv`` (columns ``file``, ``description``) of a CMU BVH folder.

    Args:
        directory: Folder that may hold ``manifest.csv``.

    Returns:
        File name (e.g. ``"12_01.bvh"``) → official CMU description; empty when there is no
        manifest.

    Raises:
        BadClipError: ``"unreadable"`` (not UTF-8) or ``"bad_header"`` (columns missing).
    """
    path = Path(directory) / "manifest.csv"
    if not path.is_file():
        return {}
    reader = csv.DictReader(io.StringIO(read_text(path)))
    fields = reader.fieldnames or []
    if "file" not in fields or "description" not in fields:
        raise BadClipError(
            path, "bad_header", f"manifest needs columns file, description; has {fields}"
        )
    return {row["file"]: (row["description"] or "").strip() for row in reader if row.get("file")}
