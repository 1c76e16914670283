"""The offline kinematic annotator: segments clips from their kinematics into ordered steps."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from lla_tasks.annotate.kinematic import KinematicConfig, kinematic_steps, motion_features
from lla_tasks.motion.synthetic import SkillSegment, SyntheticSpec, generate_clip


def _steps(*segments: SkillSegment, height: float = 1.7) -> str:
    spec = SyntheticSpec("syn_k", tuple(segments), height, 3)
    return " ".join(kinematic_steps(generate_clip(spec).joints, 20.0, height))


@pytest.mark.parametrize(("segment", "expected"), [
    (SkillSegment("walk_forward", 3.0, speed=1.1), "Walks forward"),
    (SkillSegment("walk_backward", 3.0, speed=0.6), "Walks backward"),
    (SkillSegment("walk_sideways", 3.0, speed=0.3, side="left"), "sideways to the left"),
    (SkillSegment("jump", 3.0, reps=2), "with both feet"),
    (SkillSegment("wave_right_hand", 3.0), "right hand above the shoulder and waves"),
    (SkillSegment("kick", 2.5, side="left"), "Kicks"),
    (SkillSegment("punch", 2.5, side="right"), "Punches forward with the right hand"),
    (SkillSegment("squat", 2.5), "Squats down"),
    (SkillSegment("bow", 2.5), "Bows forward"),
    (SkillSegment("clap", 3.0), "Claps"),
    (SkillSegment("turn", 3.0, side="left", angle_deg=90.0), "to the left"),
    (SkillSegment("march_in_place", 3.0), "Marches in place"),
])
def test_single_skills_are_named(segment: SkillSegment, expected: str) -> None:
    """Each synthetic skill's kinematics produce the step that names it."""
    assert expected in _steps(segment)


def test_jumps_are_not_hops() -> None:
    """Two-footed take-offs are jumps, never hops."""
    text = _steps(SkillSegment("jump", 3.0, reps=2))
    assert "Jumps" in text and "Hops" not in text


def test_composition_is_in_time_order() -> None:
    """Walk then kick: the walking step comes before the kick."""
    text = _steps(SkillSegment("walk_forward", 3.0, speed=1.2), SkillSegment("kick", 2.5,
                                                                              side="right"))
    assert 0 <= text.index("Walks forward") < text.index("Kicks")


def test_deterministic_and_bounded() -> None:
    """Same joints, same steps; never more than ``max_steps``."""
    spec = SyntheticSpec("syn_d", (SkillSegment("walk_forward", 2.0), SkillSegment("clap", 2.0),
                                   SkillSegment("squat", 2.0)), 1.7, 1)
    joints = generate_clip(spec).joints
    a = kinematic_steps(joints, 20.0, 1.7, max_steps=2)
    assert a == kinematic_steps(joints, 20.0, 1.7, max_steps=2) and 1 <= len(a) <= 2


def test_short_and_static_clips() -> None:
    """A two-frame static clip is a stand, not an error; bad shapes are rejected."""
    spec = SyntheticSpec("syn_s", (SkillSegment("idle", 1.0),), 1.7, 0)
    joints = generate_clip(spec).joints
    assert "Stands still" in kinematic_steps(joints[:2], 20.0)[0]
    with pytest.raises(ValueError):
        motion_features(np.zeros((5, 21, 3)))


def test_thresholds_validated() -> None:
    """Non-positive thresholds fail when the config is built."""
    with pytest.raises(ValueError):
        KinematicConfig(walk_speed=0.0)
    with pytest.raises(ValueError):
        KinematicConfig(walk_speed=1.0, run_speed=0.5)


@pytest.fixture(scope="module")
def real_ingest(mocap: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """CMU 131_03 (hop) and DeepMimic jump, ingested."""
    from lla_tasks.io.sources import BvhSourceConfig, DeepMimicSourceConfig
    from lla_tasks.motion.synthetic import SyntheticConfig
    from lla_tasks.stages.ingest import IngestConfig, run

    out = tmp_path_factory.mktemp("real")
    run(IngestConfig(
        out_dir=str(out), synthetic=SyntheticConfig(enabled=False),
        bvh=BvhSourceConfig(enabled=True, paths=(str(mocap / "cmu_bvh" / "131_03.bvh"),)),
        deepmimic=DeepMimicSourceConfig(enabled=True, paths=(
            str(mocap / "deepmimic" / "humanoid3d_jump.txt"),))))
    return out


def _real_steps(root: Path, clip_id: str) -> str:
    from lla_tasks.io.clip_store import load_clip_joints, read_clip_table

    rec = {r.clip_id: r for r in read_clip_table(root)}[clip_id]
    return " ".join(kinematic_steps(load_clip_joints(root, clip_id), rec.fps, rec.height_m))


def test_cmu_hop_is_a_hop(real_ingest: Path) -> None:
    """CMU 131_03 "Start Hop Stop": a one-footed take-off is reported as a hop."""
    text = _real_steps(real_ingest, "bvh_131_03")
    assert "Hops" in text and "takes off from the right foot alone" in text
    assert "Jumps" not in text


def test_deepmimic_jump_is_a_jump(real_ingest: Path) -> None:
    """DeepMimic's jump takes off from both feet: a jump."""
    text = _real_steps(real_ingest, "dm_jump")
    assert "Jumps with both feet" in text and "Hops" not in text
