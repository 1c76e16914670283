"""Rendering: capsule skeleton and robot scenes, mp4 + frame grid, the render stage (CPU, EGL)."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # before anything imports mujoco (see conftest note)

from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from lla_tasks.errors import BadClipError, ConfigError  # noqa: E402
from lla_tasks.motion.synthetic import SkillSegment, SyntheticSpec, generate_clip  # noqa: E402
from lla_tasks.render.config import RenderConfig  # noqa: E402

W, H = 96, 72  # tiny frames keep software GL fast


def _gl_ok() -> bool:
    from lla_tasks.render.scene import gl_backend

    return gl_backend() in ("egl", "osmesa") or bool(os.environ.get("DISPLAY"))


pytestmark = pytest.mark.skipif(
    not _gl_ok(), reason="mujoco was imported before MUJOCO_GL=egl was set (set it in conftest)")


def _walk_clip(seconds: float = 2.0) -> tuple[np.ndarray, float]:
    spec = SyntheticSpec("syn_test", (SkillSegment("walk_forward", seconds, speed=1.0),), 1.7, 0)
    return generate_clip(spec).joints, spec.height_m


@pytest.fixture(scope="module")
def tiny_ingest(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two synthetic clips ingested into a temporary folder."""
    from lla_tasks.motion.synthetic import SyntheticConfig
    from lla_tasks.stages.ingest import IngestConfig, run

    out = tmp_path_factory.mktemp("ingest")
    run(IngestConfig(out_dir=str(out), synthetic=SyntheticConfig(num_clips=2, max_seconds=3.0)))
    return out


def test_human_frames_show_the_skeleton() -> None:
    """The capsule skeleton renders non-blank frames with blue (left) and red (right) limbs."""
    from lla_tasks.render.scene import render_human_frames

    joints, height = _walk_clip()
    frames = render_human_frames(joints, 20.0, height, W, H, stride=10)
    assert len(frames) == int(np.ceil(len(joints) / 10))
    img = frames[0].astype(int)
    assert img.shape == (H, W, 3) and frames[0].dtype == np.uint8
    blue = (img[..., 2] > img[..., 0] + 60).sum()
    red = (img[..., 0] > img[..., 2] + 60).sum()
    assert blue > 5 and red > 5, "left (blue) and right (red) limbs should both be visible"


def test_human_rendering_is_deterministic() -> None:
    """The same clip renders to the same pixels (the scene cache keeps no state)."""
    from lla_tasks.render.scene import render_human_frames

    joints, height = _walk_clip()
    a = render_human_frames(joints, 20.0, height, W, H, stride=15)
    render_human_frames(joints[::-1].copy(), 20.0, 1.5, W, H, stride=15)  # another clip between
    b = render_human_frames(joints, 20.0, height, W, H, stride=15)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))


def test_mp4_round_trip_and_grid(tmp_path: Path) -> None:
    """Frames written as mp4 read back with the same count and size; the grid tiles them."""
    from lla_tasks.render.video import frame_grid, read_video_frames, write_mp4

    frames = [np.full((H, W, 3), 20 * k, np.uint8) for k in range(6)]
    path = write_mp4(tmp_path / "v.mp4", frames, fps=10.0)
    assert path.exists() and not list(tmp_path.glob(".tmp-*"))
    back = read_video_frames(path, 6)
    assert len(back) == 6 and back[0].shape == (H, W, 3)
    assert abs(int(back[5].mean()) - 100) < 8  # lossy codec, same brightness
    grid = frame_grid(frames, 2, 3, [f"t={k}" for k in range(6)])
    assert grid.shape == (2 * H, 3 * W, 3)


def test_robot_scene_renders_nominal_pose(menagerie_root: Path) -> None:
    """The G1 on the stage, posed from its nominal qpos, renders the robot in view."""
    from lla_tasks.render.bench import demo_robot_qpos
    from lla_tasks.render.scene import render_robot_frames

    qpos = demo_robot_qpos("unitree_g1", 60, str(menagerie_root))
    for meshes in (False, True):
        frames = render_robot_frames("unitree_g1", qpos, 50.0, np.array([0.0, 1.0]), W, H,
                                     meshes=meshes, menagerie_root=str(menagerie_root))
        centre = frames[0][H // 4:3 * H // 4, W // 3:2 * W // 3].astype(int)
        assert centre.std() > 10, "the robot should stand in the middle of the frame"


def test_render_stage_writes_videos_grid_index(tiny_ingest: Path, tmp_path: Path,
                                               menagerie_root: Path) -> None:
    """The stage renders every clip, the robot where qpos exists, and writes the index."""
    from lla_tasks.io.clip_store import read_clip_table
    from lla_tasks.render.bench import demo_robot_qpos
    from lla_tasks.stages.render import read_index, robot_qpos_path, run

    clips = sorted(r.clip_id for r in read_clip_table(tiny_ingest))
    retarget = tmp_path / "retarget"
    qpath = robot_qpos_path(retarget, "unitree_g1", clips[0])
    qpath.parent.mkdir(parents=True)
    np.save(qpath, demo_robot_qpos("unitree_g1", 100, str(menagerie_root)))
    cfg = RenderConfig(ingest_dir=str(tiny_ingest), retarget_dir=str(retarget),
                       out_dir=str(tmp_path / "render"), width=W, height=H, frame_stride=5,
                       robot_meshes=False, menagerie_root=str(menagerie_root))
    report = run(cfg)
    assert report["clips"] == 2 and report["quarantined"] == 0 and report["robot_videos"] == 1
    rows = {r["clip_id"]: r for r in read_index(cfg.out_dir)}
    assert rows[clips[0]]["robot_mp4"] and not rows[clips[1]]["robot_mp4"]
    for r in rows.values():
        assert (Path(cfg.out_dir) / r["human_mp4"]).stat().st_size > 0
        assert (Path(cfg.out_dir) / r["grid_png"]).read_bytes()[:4] == b"\x89PNG"


def test_bad_qpos_is_quarantined(tiny_ingest: Path, tmp_path: Path,
                                 menagerie_root: Path) -> None:
    """A qpos file of the wrong width quarantines its clip as ``bad_qpos``."""
    from lla_tasks.io.clip_store import read_clip_table
    from lla_tasks.stages.render import render_clip, robot_qpos_path

    clip = sorted(r.clip_id for r in read_clip_table(tiny_ingest))[0]
    qpath = robot_qpos_path(tmp_path, "unitree_g1", clip)
    qpath.parent.mkdir(parents=True)
    np.save(qpath, np.zeros((10, 5)))
    cfg = RenderConfig(ingest_dir=str(tiny_ingest), retarget_dir=str(tmp_path),
                       out_dir=str(tmp_path / "r"), width=W, height=H, frame_stride=10,
                       menagerie_root=str(menagerie_root))
    with pytest.raises(BadClipError) as err:
        render_clip(cfg, clip)
    assert err.value.reason == "bad_qpos"


def test_config_rejects_bad_values() -> None:
    """Invalid render params fail when the config is built, naming the key."""
    from lla_tasks.config import from_mapping

    for bad in ({"subjects": ["dog"]}, {"frame_stride": 0}, {"width": 4}, {"workers": 0}):
        with pytest.raises(ConfigError):
            from_mapping(RenderConfig, bad, "render")
    assert from_mapping(RenderConfig, {"subjects": ["human"]}, "render").subjects == ("human",)
