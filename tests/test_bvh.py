"""BVH parsing, forward kinematics, skeleton maps and the SMPL-22 adapter (real CMU clips too).

Sanity checks on the real clips (all 9 CMU files of the shared mocap folder):

- bone lengths of the SMPL-22 output are constant to 1 mm over the clip;
- the standing height (:func:`standing_height`, from bone lengths) is 1.4–2.0 m;
- the skeleton is not mirrored: with ``fwd`` the toe-minus-ankle direction of both feet (which
  does not depend on left/right labels), ``left`` the left-minus-right hip vector and ``up`` the
  pelvis→neck vector, ``(fwd × left) · up > 0`` (x forward, y left, z up is right-handed);
- on the ground-locomotion clips the feet stay on one floor: in stance frames (the lowest foot
  joint moves < 0.3 m/s horizontally) the lowest foot joint's height, minus the clip's floor (the
  median of that height over stance frames), is within ±3 cm in ≥ 95 % of stance frames and
  within ±7 cm in all. The floor itself must lie 0–10 cm above z = 0 (joints are not soles: toe
  joints sit a few cm above the ground), which catches a wrong up axis, unit or vertical offset;
- on the forward walking/running clips the direction of travel agrees with the hips' left side.
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lla_tasks.errors import BadClipError
from lla_tasks.io.bvh import forward_kinematics, local_rotations, read_bvh
from lla_tasks.io.bvh_skeletons import CMU_3DSMAX, CMU_MOTIONBUILDER, LAFAN1, detect_skeleton
from lla_tasks.io.mocap_bvh import UNIT_SCALES, detect_unit, load_bvh_motion, read_cmu_manifest
from lla_tasks.motion.clip import HumanMotion
from lla_tasks.motion.skeleton import JOINT_INDEX, bone_lengths, standing_height

FIXTURES = Path(__file__).resolve().parent / "fixtures"
CMU_CLIPS = ["05_20", "09_01", "10_05", "12_01", "131_01", "131_02", "131_03", "16_27", "16_57"]
LOCOMOTION = ["12_01", "16_27", "131_01", "131_02", "09_01", "16_57"]
FORWARD_TRAVEL = ["12_01", "16_27", "09_01", "16_57"]
GOOD_MB = FIXTURES / "good" / "cmu_12_01_10frames.bvh"
GOOD_MAX = FIXTURES / "good" / "cmu_131_01_10frames.bvh"
BROKEN = {
    "truncated.bvh": "truncated",
    "nan_values.bvh": "nan_values",
    "zero_frames.bvh": "zero_frames",
    "channel_count.bvh": "channel_count",
    "unknown_skeleton.bvh": "unknown_skeleton",
    "bad_header.bvh": "bad_header",
    "binary_garbage.bvh": "unreadable",
    "non_numeric.bvh": "unreadable",
}


# ----------------------------------------------------------------------------- helpers


def max_bone_deviation_mm(joints: np.ndarray) -> float:
    """Largest (max − min) over time of any SMPL bone length, in mm."""
    bl = bone_lengths(joints.astype(np.float64))  # (T, 21)
    return float((bl.max(axis=0) - bl.min(axis=0)).max() * 1000.0)


def chirality(joints: np.ndarray) -> np.ndarray:
    """Per frame ``(fwd × left) · up`` (> 0 when not mirrored), see the module docstring."""
    j = joints.astype(np.float64)
    ji = JOINT_INDEX
    fwd = (j[:, ji["left_foot"]] - j[:, ji["left_ankle"]]) + (
        j[:, ji["right_foot"]] - j[:, ji["right_ankle"]]
    )
    left = j[:, ji["left_hip"]] - j[:, ji["right_hip"]]
    up = j[:, ji["neck"]] - j[:, ji["pelvis"]]
    return np.einsum("fi,fi->f", np.cross(fwd, left), up)


def stance_floor(joints: np.ndarray, fps: float) -> tuple[float, np.ndarray, float]:
    """``(floor z, lowest-foot-joint height − floor in stance frames, stance fraction)``."""
    feet = [JOINT_INDEX[n] for n in ("left_ankle", "left_foot", "right_ankle", "right_foot")]
    p = joints[:, feet].astype(np.float64)  # (T, 4, 3)
    low = p[..., 2].min(axis=1)
    lowest = p[..., 2].argmin(axis=1)
    speed = np.linalg.norm(np.gradient(p[..., :2], axis=0) * fps, axis=-1)  # (T, 4)
    stance = speed[np.arange(len(p)), lowest] < 0.3
    floor = float(np.median(low[stance]))
    return floor, low[stance] - floor, float(stance.mean())


@functools.cache
def _load_cmu(path: Path) -> HumanMotion:
    return load_bvh_motion(path)


def cmu(mocap: Path, name: str) -> HumanMotion:
    """A shared CMU clip, loaded once per session."""
    return _load_cmu(mocap / "cmu_bvh" / f"{name}.bvh")


def bvh_text(joints: list[tuple[str, int, tuple[float, float, float], str]], frames: list) -> str:
    """A BVH file from ``(name, parent index, offset, channels)`` rows and frame value rows."""
    children: dict[int, list[int]] = {}
    for k, (_, parent, _, _) in enumerate(joints):
        children.setdefault(parent, []).append(k)
    lines = ["HIERARCHY"]

    def emit(k: int, depth: int) -> None:
        name, parent, off, chans = joints[k]
        pad = "  " * depth
        lines.append(f"{pad}{'ROOT' if parent < 0 else 'JOINT'} {name}")
        lines.append(pad + "{")
        lines.append(f"{pad}  OFFSET {off[0]} {off[1]} {off[2]}")
        lines.append(f"{pad}  CHANNELS {len(chans.split())} {chans}")
        for c in children.get(k, []):
            emit(c, depth + 1)
        if k not in children:
            lines.append(f"{pad}  End Site\n{pad}  {{\n{pad}    OFFSET 0 1 0\n{pad}  }}")
        lines.append(pad + "}")

    emit(0, 0)
    lines += ["MOTION", f"Frames: {len(frames)}", "Frame Time: 0.033333"]
    lines += [" ".join(str(v) for v in row) for row in frames]
    return "\n".join(lines) + "\n"


ROT = "Zrotation Yrotation Xrotation"
POS_ROT = "Xposition Yposition Zposition " + ROT


def lafan1_like() -> list[tuple[str, int, tuple[float, float, float], str]]:
    """A LAFAN1-named T-pose skeleton in centimetres, Y up, facing +z, left side at +x."""
    rows: list[tuple[str, int, tuple[float, float, float], str]] = [
        ("Hips", -1, (0, 0, 0), POS_ROT)
    ]

    def add(name: str, parent: str, off: tuple[float, float, float]) -> None:
        rows.append((name, [r[0] for r in rows].index(parent), off, ROT))

    for side, s in (("Left", 1.0), ("Right", -1.0)):
        add(f"{side}UpLeg", "Hips", (9 * s, -6, 0))
        add(f"{side}Leg", f"{side}UpLeg", (0, -42, 0))
        add(f"{side}Foot", f"{side}Leg", (0, -41, 0))
        add(f"{side}Toe", f"{side}Foot", (0, -6, 14))
    for name, parent, off in (
        ("Spine", "Hips", (0, 10, 0)),
        ("Spine1", "Spine", (0, 13, 0)),
        ("Spine2", "Spine1", (0, 6, 0)),
        ("Neck", "Spine2", (0, 20, 0)),
        ("Head", "Neck", (0, 10, 0)),
    ):
        add(name, parent, off)
    for side, s in (("Left", 1.0), ("Right", -1.0)):
        add(f"{side}Shoulder", "Spine2", (7 * s, 15, 0))
        add(f"{side}Arm", f"{side}Shoulder", (12 * s, 0, 0))
        add(f"{side}ForeArm", f"{side}Arm", (26 * s, 0, 0))
        add(f"{side}Hand", f"{side}ForeArm", (25 * s, 0, 0))
    return rows


def lafan1_file(tmp_path: Path, n_frames: int = 3) -> Path:
    rows = lafan1_like()
    n_ch = sum(len(r[3].split()) for r in rows)
    frame = [0.0] * n_ch
    frame[1] = 96.0  # hips 96 cm above the floor
    path = tmp_path / "lafan1_like.bvh"
    path.write_text(bvh_text(rows, [frame] * n_frames))
    return path


# ----------------------------------------------------------------------------- parser and FK


def test_read_bvh_parses_hierarchy_and_motion() -> None:
    """The cropped CMU fixture yields 31 joints, 96 channels, 10 frames at 120 fps."""
    bvh = read_bvh(GOOD_MAX)
    assert bvh.num_joints == 31 and bvh.num_channels == 96 and bvh.num_frames == 10
    assert bvh.names[0] == "Hips" and bvh.parents[0] == -1
    assert all(0 <= p < j for j, p in enumerate(bvh.parents[1:], start=1))
    assert bvh.offsets.shape == (31, 3) and bvh.end_offsets.shape == (7, 3)
    assert bvh.channels[bvh.names.index("LeftShoulder")] == ("Zrotation", "Xrotation", "Yrotation")
    assert bvh.fps == pytest.approx(120.0, rel=1e-4)


@pytest.mark.parametrize("order", ["ZYX", "ZXY", "XYZ", "YXZ"])
def test_euler_channels_compose_in_file_order(tmp_path: Path, order: str) -> None:
    """Rotation channels compose as intrinsic rotations in the listed order (scipy uppercase)."""
    chans = " ".join(f"{a}rotation" for a in order)
    angles = np.random.default_rng(0).uniform(-170, 170, size=(4, 3))
    rows = [("Root", -1, (0, 0, 0), chans), ("Child", 0, (1, 2, 3), ROT)]
    path = tmp_path / "r.bvh"
    path.write_text(bvh_text(rows, [list(a) + [0, 0, 0] for a in angles]))
    got = local_rotations(read_bvh(path))[:, 0]  # (F, 3, 3)
    want = Rotation.from_euler(order, angles, degrees=True).as_matrix()
    np.testing.assert_allclose(got, want, atol=1e-12)


def test_forward_kinematics_rotates_child_offsets(tmp_path: Path) -> None:
    """A 90° root Y rotation turns a +x child offset to −z, and the child's own rotation
    does not move the child itself."""
    rows = [("Root", -1, (0, 0, 0), POS_ROT), ("Child", 0, (1, 0, 0), ROT)]
    path = tmp_path / "fk.bvh"
    path.write_text(bvh_text(rows, [[5, 6, 7, 0, 90, 0, 30, 40, 50]]))
    pos, rot = forward_kinematics(read_bvh(path))
    np.testing.assert_allclose(pos[0, 0], [5, 6, 7], atol=1e-12)
    np.testing.assert_allclose(pos[0, 1], [5, 6, 6], atol=1e-12)
    assert np.allclose(rot[0, 1] @ rot[0, 1].T, np.eye(3))


def test_position_channels_replace_the_offset(tmp_path: Path) -> None:
    """Where a joint has position channels, they are its local translation (not OFFSET + them)."""
    rows = [("Root", -1, (10, 20, 30), POS_ROT), ("Child", 0, (1, 0, 0), ROT)]
    path = tmp_path / "p.bvh"
    path.write_text(bvh_text(rows, [[1, 2, 3, 0, 0, 0, 0, 0, 0]]))
    pos, _ = forward_kinematics(read_bvh(path))
    np.testing.assert_allclose(pos[0, :, :], [[1, 2, 3], [2, 2, 3]])


def test_missing_file_is_unreadable(tmp_path: Path) -> None:
    """A file that does not exist raises ``unreadable`` naming the file."""
    with pytest.raises(BadClipError, match="nope.bvh") as err:
        read_bvh(tmp_path / "nope.bvh")
    assert err.value.reason == "unreadable"


def test_more_data_lines_than_frames_is_bad_header(tmp_path: Path) -> None:
    """Data lines beyond ``Frames:`` mean the header is wrong."""
    text = GOOD_MAX.read_text().replace("Frames: 10", "Frames: 8")
    path = tmp_path / "extra.bvh"
    path.write_text(text)
    with pytest.raises(BadClipError) as err:
        read_bvh(path)
    assert err.value.reason == "bad_header"


@pytest.mark.parametrize("name, reason", sorted(BROKEN.items()))
def test_broken_bvh_fixture_raises_its_reason(name: str, reason: str) -> None:
    """Each broken BVH fixture raises BadClipError with the reason its README lists."""
    path = FIXTURES / "broken" / name
    assert f"`{name}`" in (FIXTURES / "broken" / "README.md").read_text()
    with pytest.raises(BadClipError) as err:
        load_bvh_motion(path)
    assert err.value.reason == reason
    assert name in str(err.value) and err.value.detail


# ----------------------------------------------------------------------------- skeletons, units


def test_skeleton_flavours_are_detected_from_names() -> None:
    """MotionBuilder, 3ds Max and LAFAN1 namings each pick their own map."""
    assert detect_skeleton(read_bvh(GOOD_MB).names) is CMU_MOTIONBUILDER
    assert detect_skeleton(read_bvh(GOOD_MAX).names) is CMU_3DSMAX
    assert detect_skeleton([r[0] for r in lafan1_like()]) is LAFAN1


def test_unknown_skeleton_names_missing_joints() -> None:
    """An unknown naming raises ``unknown_skeleton`` listing the joints the closest map misses."""
    with pytest.raises(BadClipError, match="LeftToe") as err:
        detect_skeleton(["Hips", "Spine", "Chest", "thigh_l"], "x.bvh")
    assert err.value.reason == "unknown_skeleton"


@pytest.mark.parametrize("unit", sorted(UNIT_SCALES))
def test_unit_detection_recovers_each_unit(unit: str) -> None:
    """Joints of a 1.45–1.9 m body written in each unit are recognised as that unit."""
    joints_m = load_bvh_motion(GOOD_MAX).joints.astype(np.float64)
    for stretch in (1.0, 1.3):
        name, scale, height = detect_unit(joints_m * stretch / UNIT_SCALES[unit])
        assert name == unit and scale == UNIT_SCALES[unit]
        assert height == pytest.approx(standing_height(joints_m * stretch), rel=1e-6)


def test_lafan1_centimetres_become_metres_z_up(tmp_path: Path) -> None:
    """A LAFAN1-named T-pose in cm lands in metres, Z up, facing +x with its left side at +y."""
    m = load_bvh_motion(lafan1_file(tmp_path))
    j, ji = m.joints[0].astype(np.float64), JOINT_INDEX
    assert m.meta["unit"] == "centimetres" and m.meta["skeleton"] == "lafan1"
    np.testing.assert_allclose(j[ji["pelvis"]], [0, 0, 0.96], atol=1e-6)
    np.testing.assert_allclose(j[ji["left_hip"]] - j[ji["pelvis"]], [0, 0.09, -0.06], atol=1e-6)
    assert j[ji["left_foot"], 0] > j[ji["left_ankle"], 0] + 0.1  # toes point +x
    assert j[ji["head"], 2] > j[ji["neck"], 2] > j[ji["pelvis"], 2]
    assert m.fps == 30.0 and not m.meta["skipped_tpose"]


def test_tpose_frame0_is_skipped_for_motionbuilder_naming() -> None:
    """The 12_01 crop drops cgspeed's T-pose frame 0 by default, keeps it on request."""
    auto = load_bvh_motion(GOOD_MB)
    kept = load_bvh_motion(GOOD_MB, skip_tpose=False)
    assert auto.meta["skipped_tpose"] and auto.num_frames == 9
    assert kept.num_frames == 10
    np.testing.assert_array_equal(auto.joints, kept.joints[1:])


def test_3dsmax_naming_keeps_frame0() -> None:
    """131_xx files (3ds Max naming) have no T-pose frame and keep all frames."""
    m = load_bvh_motion(GOOD_MAX, texts=("Start Walk Stop",))
    assert not m.meta["skipped_tpose"] and m.num_frames == 10
    assert m.texts == ("Start Walk Stop",) and m.joints.dtype == np.float32


def test_file_with_only_the_tpose_frame_has_zero_frames(tmp_path: Path) -> None:
    """Nothing left after dropping the T-pose frame is ``zero_frames``."""
    head, _, rest = GOOD_MB.read_text().partition("MOTION")
    lines = rest.splitlines()
    path = tmp_path / "tpose_only.bvh"
    path.write_text(head + "MOTION\nFrames: 1\n" + lines[2] + "\n" + lines[3] + "\n")
    with pytest.raises(BadClipError) as err:
        load_bvh_motion(path)
    assert err.value.reason == "zero_frames"


def test_cmu_manifest_maps_files_to_descriptions(tmp_path: Path) -> None:
    """manifest.csv gives each file its CMU description; a folder without one gives {}."""
    assert read_cmu_manifest(tmp_path) == {}
    (tmp_path / "manifest.csv").write_text(
        'file,description\n16_27.bvh,"walk, 90-degree left turn"\n'
    )
    assert read_cmu_manifest(tmp_path) == {"16_27.bvh": "walk, 90-degree left turn"}


# ----------------------------------------------------------------------------- real CMU clips


def test_real_manifest_lists_every_clip(mocap: Path) -> None:
    """The shared manifest describes all 9 clips (12_01 is "walk")."""
    manifest = read_cmu_manifest(mocap / "cmu_bvh")
    assert sorted(manifest) == sorted(f"{c}.bvh" for c in CMU_CLIPS)
    assert manifest["12_01.bvh"] == "walk"


@pytest.mark.parametrize("clip", CMU_CLIPS)
def test_real_clip_frames_fps_and_unit(mocap: Path, clip: str) -> None:
    """Frames = header frames minus the T-pose frame (MotionBuilder files); 120 fps; ASF unit."""
    m = cmu(mocap, clip)
    header = read_bvh(mocap / "cmu_bvh" / f"{clip}.bvh").num_frames
    assert m.num_frames == header - (0 if clip.startswith("131") else 1)
    assert m.fps == 120.0 and m.meta["unit"] == "cmu_asf"
    assert m.joints.shape == (m.num_frames, 22, 3)


@pytest.mark.parametrize("clip", CMU_CLIPS)
def test_real_clip_bone_lengths_are_constant(mocap: Path, clip: str) -> None:
    """Every SMPL bone keeps its length to 1 mm over the clip."""
    assert max_bone_deviation_mm(cmu(mocap, clip).joints) < 1.0


@pytest.mark.parametrize("clip", CMU_CLIPS)
def test_real_clip_height_is_plausible(mocap: Path, clip: str) -> None:
    """The standing height from bone lengths is 1.4–2.0 m."""
    assert 1.4 <= standing_height(cmu(mocap, clip).joints) <= 2.0


@pytest.mark.parametrize("clip", CMU_CLIPS)
def test_real_clip_is_not_mirrored(mocap: Path, clip: str) -> None:
    """``(toe direction × left hip direction) · trunk up`` is positive in every frame."""
    assert (chirality(cmu(mocap, clip).joints) > 0).mean() == 1.0


@pytest.mark.parametrize("clip", LOCOMOTION)
def test_locomotion_feet_stay_on_one_floor(mocap: Path, clip: str) -> None:
    """In stance the lowest foot joint stays within ±3 cm (95 %) / ±7 cm (all) of one floor
    that lies 0–10 cm above z = 0."""
    m = cmu(mocap, clip)
    floor, offsets, stance = stance_floor(m.joints, m.fps)
    assert 0.0 <= floor <= 0.10
    assert stance >= 0.2
    assert (np.abs(offsets) <= 0.03).mean() >= 0.95
    assert np.abs(offsets).max() <= 0.07


@pytest.mark.parametrize("clip", FORWARD_TRAVEL)
def test_walking_direction_agrees_with_left_hip(mocap: Path, clip: str) -> None:
    """Moving forward (> 0.5 m/s), the left hip lies to the left of the travel direction."""
    m = cmu(mocap, clip)
    j = m.joints.astype(np.float64)
    vel = np.gradient(j[:, JOINT_INDEX["pelvis"], :2], axis=0) * m.fps
    left = (j[:, JOINT_INDEX["left_hip"]] - j[:, JOINT_INDEX["right_hip"]])[:, :2]
    moving = np.linalg.norm(vel, axis=1) > 0.5
    cross = vel[:, 0] * left[:, 1] - vel[:, 1] * left[:, 0]
    assert moving.sum() > 50 and (cross[moving] > 0).mean() >= 0.95
