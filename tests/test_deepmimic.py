"""DeepMimic humanoid3d reader: kinematics, axes, SMPL-22 mapping, texts, errors, real clips.

The real-clip checks mirror ``tests/test_bvh.py``: constant bone lengths (1 mm), standing height
1.4–2.0 m, not mirrored (``(toe direction × left hip direction) · trunk up > 0`` in upright
frames, or in all frames of a clip that is never upright such as ``crawl``), and on walk, run
and jog one floor under the stance foot (±3 cm in 95 % of stance frames, ±7 cm in all, floor
0–10 cm above z = 0) with the travel direction agreeing with the left hip.
"""

from __future__ import annotations

import functools
import json
from pathlib import Path

import numpy as np
import pytest

from lla_tasks.errors import BadClipError
from lla_tasks.io.deepmimic import (
    DEEPMIMIC_TO_ZUP,
    deepmimic_text,
    load_deepmimic_motion,
    read_deepmimic_character,
)
from lla_tasks.motion.clip import HumanMotion
from lla_tasks.motion.skeleton import JOINT_INDEX, bone_lengths, standing_height

FIXTURES = Path(__file__).resolve().parent / "fixtures"
CHARACTER = FIXTURES / "good" / "humanoid3d_character.txt"
GOOD = FIXTURES / "good" / "humanoid3d_walk_6frames.txt"
SKILLS = [
    "backflip", "cartwheel", "crawl", "dance_a", "dance_b", "dance_spin", "getup_facedown",
    "getup_faceup", "jog", "jump", "kick", "punch", "roll", "run", "sideflip", "spin",
    "spinkick", "stealthy_walk", "walk", "zombie_walk",
]  # fmt: skip
LOCOMOTION = ["walk", "run", "jog"]
BROKEN = {
    "humanoid3d_malformed.txt": "unreadable",
    "humanoid3d_truncated.txt": "truncated",
    "humanoid3d_channel_count.txt": "channel_count",
    "humanoid3d_nan.txt": "nan_values",
}


@functools.cache
def _load_clip(folder: Path, skill: str) -> HumanMotion:
    path = folder / f"humanoid3d_{skill}.txt"
    return load_deepmimic_motion(path, folder / "humanoid3d_character.txt")


def clip(mocap: Path, skill: str) -> HumanMotion:
    """A shared DeepMimic clip, loaded once per session."""
    return _load_clip(mocap / "deepmimic", skill)


def chirality(joints: np.ndarray) -> np.ndarray:
    """Per frame ``(fwd × left) · up`` with fwd from the feet, left from the hips."""
    j, ji = joints.astype(np.float64), JOINT_INDEX
    fwd = j[:, ji["left_foot"]] - j[:, ji["left_ankle"]] + j[:, ji["right_foot"]]
    fwd -= j[:, ji["right_ankle"]]
    left = j[:, ji["left_hip"]] - j[:, ji["right_hip"]]
    up = j[:, ji["neck"]] - j[:, ji["pelvis"]]
    return np.einsum("fi,fi->f", np.cross(fwd, left), up)


def frame(values: dict[str, list[float]], root: list[float] | None = None) -> list[float]:
    """One humanoid3d frame: identity pose unless ``values`` sets a joint's dofs."""
    char = read_deepmimic_character(CHARACTER)
    row = [1 / 30] + (root or [0.0, 0.9, 0.0, 1.0, 0.0, 0.0, 0.0])
    for name, kind in zip(char.names[1:], char.types[1:], strict=True):
        default = {"spherical": [1.0, 0.0, 0.0, 0.0], "revolute": [0.0], "fixed": []}[kind]
        row += values.get(name, default)
    return row


def write_motion(tmp_path: Path, frames: list[list[float]], name: str = "humanoid3d_t.txt") -> Path:
    path = tmp_path / name
    path.write_text(json.dumps({"Loop": "none", "Frames": frames}))
    return path


# ----------------------------------------------------------------------------- kinematics


def test_character_tree_and_frame_layout() -> None:
    """The humanoid3d character has 15 joints and 44 values per frame, dofs after column 8."""
    char = read_deepmimic_character(CHARACTER)
    assert len(char.names) == 15 and char.frame_size == 44
    assert char.names[0] == "root" and char.types[char.names.index("left_knee")] == "revolute"
    assert char.dof_start[1] == 8 and char.dof_start[char.names.index("right_knee")] == 20


def test_rest_pose_geometry_in_z_up(tmp_path: Path) -> None:
    """The identity pose stands facing +x with its left hip at +y and the documented offsets."""
    m = load_deepmimic_motion(write_motion(tmp_path, [frame({})] * 2), CHARACTER)
    j, ji = m.joints[0].astype(np.float64), JOINT_INDEX
    np.testing.assert_allclose(j[ji["pelvis"]], [0, 0, 0.9], atol=1e-6)
    np.testing.assert_allclose(j[ji["left_hip"]], [0, 0.084887, 0.9], atol=1e-6)
    np.testing.assert_allclose(j[ji["left_ankle"]], [0, 0.084887, 0.9 - 0.831416], atol=1e-6)
    np.testing.assert_allclose(
        j[ji["left_foot"]] - j[ji["left_ankle"]], [0.11, 0, -0.03], atol=1e-6
    )
    np.testing.assert_allclose(j[ji["head"]], [0, 0, 0.9 + 0.460045 + 0.10], atol=1e-6)
    np.testing.assert_allclose(j[ji["spine2"]], [0, 0, 0.9 + 0.236151], atol=1e-6)
    assert j[ji["left_collar"], 1] > 0.05 and j[ji["left_shoulder"], 1] > j[ji["left_collar"], 1]


def test_zup_conversion_is_a_proper_rotation() -> None:
    """The DeepMimic → Z-up matrix is orthonormal with determinant +1 (nothing mirrored)."""
    np.testing.assert_allclose(DEEPMIMIC_TO_ZUP @ DEEPMIMIC_TO_ZUP.T, np.eye(3))
    assert np.linalg.det(DEEPMIMIC_TO_ZUP) == pytest.approx(1.0)


def test_root_quaternion_turns_the_body(tmp_path: Path) -> None:
    """A 90° root turn about DeepMimic's up axis (w x y z quaternion) turns the feet to +y."""
    s = np.sqrt(0.5)
    turned = frame({}, root=[0.0, 0.9, 0.0, s, 0.0, -s, 0.0])  # −90° about +y: +x → +z
    j = load_deepmimic_motion(write_motion(tmp_path, [turned]), CHARACTER).joints[0]
    toe = j[JOINT_INDEX["left_foot"]] - j[JOINT_INDEX["left_ankle"]]
    assert toe[1] < -0.1 and abs(toe[0]) < 1e-6  # DeepMimic +z (right) is our −y


def test_revolute_knee_bends_the_shin_backwards(tmp_path: Path) -> None:
    """A negative knee angle (the knee range is [−π, 0]) swings the ankle behind the knee."""
    bent = frame({"left_knee": [-np.pi / 2]})
    j = load_deepmimic_motion(write_motion(tmp_path, [bent]), CHARACTER).joints[0]
    shin = j[JOINT_INDEX["left_ankle"]] - j[JOINT_INDEX["left_knee"]]
    np.testing.assert_allclose(shin, [-0.40987, 0, 0], atol=1e-6)


def test_fps_comes_from_dt(tmp_path: Path) -> None:
    """fps = 1 / dt of the frames (the last frame's dt of 0 is ignored)."""
    rows = [frame({}) for _ in range(3)]
    for r in rows:
        r[0] = 0.016666
    rows[-1][0] = 0.0
    assert load_deepmimic_motion(write_motion(tmp_path, rows), CHARACTER).fps == 60.0


@pytest.mark.parametrize(
    "name, text",
    [
        ("humanoid3d_spinkick.txt", "spin kick"),
        ("humanoid3d_sideflip.txt", "side flip"),
        ("humanoid3d_backflip.txt", "back flip"),
        ("humanoid3d_cartwheel.txt", "cartwheel"),
        ("humanoid3d_getup_facedown.txt", "get up face down"),
        ("humanoid3d_getup_faceup.txt", "get up face up"),
        ("humanoid3d_dance_a.txt", "dance"),
        ("humanoid3d_zombie_walk.txt", "zombie walk"),
        ("humanoid3d_stealthy_walk.txt", "stealthy walk"),
        ("humanoid3d_walk.txt", "walk"),
    ],
)
def test_caption_from_file_name(name: str, text: str) -> None:
    """The skill in the file name becomes words."""
    assert deepmimic_text(name) == text


# ----------------------------------------------------------------------------- errors


@pytest.mark.parametrize("name, reason", sorted(BROKEN.items()))
def test_broken_deepmimic_fixture_raises_its_reason(name: str, reason: str) -> None:
    """Each broken DeepMimic fixture raises BadClipError with the reason its README lists."""
    assert f"`{name}`" in (FIXTURES / "broken" / "README.md").read_text()
    with pytest.raises(BadClipError) as err:
        load_deepmimic_motion(FIXTURES / "broken" / name, CHARACTER)
    assert err.value.reason == reason
    assert name in str(err.value) and err.value.detail


def test_empty_frames_is_zero_frames(tmp_path: Path) -> None:
    """``"Frames": []`` is ``zero_frames``."""
    with pytest.raises(BadClipError) as err:
        load_deepmimic_motion(write_motion(tmp_path, []), CHARACTER)
    assert err.value.reason == "zero_frames"


def test_missing_frames_key_is_bad_header(tmp_path: Path) -> None:
    """A JSON object without ``Frames`` is ``bad_header``."""
    path = tmp_path / "humanoid3d_x.txt"
    path.write_text('{"Loop": "wrap"}')
    with pytest.raises(BadClipError) as err:
        load_deepmimic_motion(path, CHARACTER)
    assert err.value.reason == "bad_header"


def test_character_without_a_mapped_joint_is_unknown_skeleton(tmp_path: Path) -> None:
    """A character whose joints lack one the SMPL map needs is ``unknown_skeleton``."""
    doc = json.loads(CHARACTER.read_text())
    doc["Skeleton"]["Joints"][1]["Name"] = "torso"
    char = tmp_path / "humanoid3d_character.txt"
    char.write_text(json.dumps(doc))
    with pytest.raises(BadClipError, match="chest") as err:
        load_deepmimic_motion(GOOD, char)
    assert err.value.reason == "unknown_skeleton"


def test_missing_character_is_unreadable(tmp_path: Path) -> None:
    """A character path that does not exist is ``unreadable`` and names that path."""
    with pytest.raises(BadClipError, match="nope.txt") as err:
        load_deepmimic_motion(GOOD, tmp_path / "nope.txt")
    assert err.value.reason == "unreadable"


def test_good_fixture_loads_as_walk() -> None:
    """The 6-frame walk fixture gives (6, 22, 3) float32 at 30 fps."""
    m = load_deepmimic_motion(GOOD, CHARACTER)
    assert m.joints.shape == (6, 22, 3) and m.joints.dtype == np.float32
    assert m.fps == 30.0 and m.meta["unit"] == "metres"


# ----------------------------------------------------------------------------- real clips


@pytest.mark.parametrize("skill", SKILLS)
def test_real_clip_bone_lengths_are_constant(mocap: Path, skill: str) -> None:
    """Every SMPL bone keeps its length to 1 mm over the clip."""
    bl = bone_lengths(clip(mocap, skill).joints.astype(np.float64))
    assert (bl.max(axis=0) - bl.min(axis=0)).max() < 1e-3


@pytest.mark.parametrize("skill", SKILLS)
def test_real_clip_height_is_plausible(mocap: Path, skill: str) -> None:
    """The humanoid3d character's standing height is 1.4–2.0 m (it is ≈ 1.6 m)."""
    assert 1.4 <= standing_height(clip(mocap, skill).joints) <= 2.0


@pytest.mark.parametrize("skill", SKILLS)
def test_real_clip_is_not_mirrored(mocap: Path, skill: str) -> None:
    """``(toe direction × left hip direction) · trunk up > 0`` in upright frames."""
    j = clip(mocap, skill).joints.astype(np.float64)
    trunk = j[:, JOINT_INDEX["neck"]] - j[:, JOINT_INDEX["pelvis"]]
    upright = trunk[:, 2] / np.linalg.norm(trunk, axis=1) > 0.8
    c = chirality(j)
    assert (c[upright] > 0).mean() == 1.0 if upright.any() else (c > 0).mean() >= 0.95


@pytest.mark.parametrize("skill", SKILLS)
def test_real_clip_fps(mocap: Path, skill: str) -> None:
    """fps from dt is one of the rates DeepMimic clips use."""
    assert clip(mocap, skill).fps in (16.0, 24.0, 30.0, 60.0, 120.0)


@pytest.mark.parametrize("skill", LOCOMOTION)
def test_locomotion_feet_stay_on_one_floor(mocap: Path, skill: str) -> None:
    """In stance the lowest foot joint stays within ±3 cm (95 %) / ±7 cm (all) of one floor
    0–10 cm above z = 0."""
    m = clip(mocap, skill)
    feet = [JOINT_INDEX[n] for n in ("left_ankle", "left_foot", "right_ankle", "right_foot")]
    p = m.joints[:, feet].astype(np.float64)
    low, lowest = p[..., 2].min(axis=1), p[..., 2].argmin(axis=1)
    speed = np.linalg.norm(np.gradient(p[..., :2], axis=0) * m.fps, axis=-1)
    stance = speed[np.arange(len(p)), lowest] < 0.3
    floor = np.median(low[stance])
    offsets = low[stance] - floor
    assert 0.0 <= floor <= 0.10 and stance.mean() >= 0.2
    assert (np.abs(offsets) <= 0.03).mean() >= 0.95 and np.abs(offsets).max() <= 0.07


@pytest.mark.parametrize("skill", LOCOMOTION)
def test_travel_direction_agrees_with_left_hip(mocap: Path, skill: str) -> None:
    """Moving forward (> 0.5 m/s), the left hip lies to the left of the travel direction."""
    m = clip(mocap, skill)
    j = m.joints.astype(np.float64)
    vel = np.gradient(j[:, JOINT_INDEX["pelvis"], :2], axis=0) * m.fps
    left = (j[:, JOINT_INDEX["left_hip"]] - j[:, JOINT_INDEX["right_hip"]])[:, :2]
    moving = np.linalg.norm(vel, axis=1) > 0.5
    cross = vel[:, 0] * left[:, 1] - vel[:, 1] * left[:, 0]
    assert moving.sum() >= 20 and (cross[moving] > 0).mean() >= 0.95
