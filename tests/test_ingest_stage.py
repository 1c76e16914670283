"""The ingest stage end to end: synthetic default, real clips, broken inputs, reruns."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from lla_tasks.config import from_mapping
from lla_tasks.io import clip_store
from lla_tasks.motion.skeleton import FOOT_JOINTS, bone_lengths
from lla_tasks.stages import ingest

from .conftest import FIXTURES


def _cfg(tmp_path: Path, **blocks) -> ingest.IngestConfig:
    data = {"out_dir": str(tmp_path / "ingest"), "synthetic": {"num_clips": 6, "seed": 3}}
    data.update(blocks)
    return from_mapping(ingest.IngestConfig, data, "ingest")


def _folder_bytes(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


def test_synthetic_ingest_writes_table_arrays_and_report(tmp_path) -> None:
    """Six synthetic clips give six rows whose arrays have the documented shapes."""
    cfg = _cfg(tmp_path)
    report = ingest.run(cfg)
    out = Path(cfg.out_dir)
    rows = clip_store.read_clip_table(out)
    assert report["clips"] == len(rows) == 6 and report["quarantined"] == 0
    for r in rows:
        j = clip_store.load_clip_joints(out, r.clip_id)
        f = clip_store.load_clip_features(out, r.clip_id)
        assert j.shape == (r.frames, 22, 3) and j.dtype == np.float32
        assert f.shape == (r.frames - 1, 263)
        assert r.texts and r.split in ("train", "val", "test") and r.fps == 20.0
    assert json.loads((out / "report.json").read_text())["clips"] == 6


def test_same_params_give_identical_bytes(tmp_path) -> None:
    """Two runs with the same params produce byte-identical outputs."""
    a = _cfg(tmp_path / "a")
    b = _cfg(tmp_path / "b")
    ingest.run(a)
    ingest.run(b)
    assert _folder_bytes(Path(a.out_dir)) == _folder_bytes(Path(b.out_dir))


def test_killed_run_reruns_cleanly(tmp_path, monkeypatch) -> None:
    """A run killed after two clips leaves no table; the rerun equals a clean run."""
    cfg = _cfg(tmp_path)
    real_write = ingest.write_clip
    calls = {"n": 0}

    def dying_write(clip, out_dir):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt("killed")
        return real_write(clip, out_dir)

    monkeypatch.setattr(ingest, "write_clip", dying_write)
    with pytest.raises(KeyboardInterrupt):
        ingest.run(cfg)
    assert not (Path(cfg.out_dir) / clip_store.TABLE_NAME).exists()
    monkeypatch.setattr(ingest, "write_clip", real_write)
    ingest.run(cfg)
    clean = _cfg(tmp_path / "clean")
    ingest.run(clean)
    assert _folder_bytes(Path(cfg.out_dir)) == _folder_bytes(Path(clean.out_dir))


def test_broken_inputs_are_quarantined_with_reasons(tmp_path) -> None:
    """Every broken fixture is quarantined with a named reason; good files still ingest."""
    broken, good = FIXTURES / "broken", FIXTURES / "good"
    cfg = _cfg(tmp_path, synthetic={"enabled": False}, min_frames=2,
               bvh={"enabled": True, "paths": [str(broken), str(good)]},
               deepmimic={"enabled": True, "paths": [str(broken), str(good)],
                          "character": str(good / "humanoid3d_character.txt")})
    report = ingest.run(cfg)
    reasons = {q["reason"] for q in report["quarantine"]}
    assert len(reasons) >= 6, reasons
    assert report["clips"] == 3  # the two short CMU crops and the DeepMimic walk
    for q in report["quarantine"]:
        assert q["path"] and q["detail"], q
    good_ids = {r.clip_id for r in clip_store.read_clip_table(Path(cfg.out_dir))}
    assert all(q["clip_id"] not in good_ids for q in report["quarantine"])


@pytest.fixture(scope="module")
def real_ingest(tmp_path_factory, mocap) -> tuple[ingest.IngestConfig, dict]:
    out = tmp_path_factory.mktemp("real")
    cfg = from_mapping(ingest.IngestConfig, {
        "out_dir": str(out / "ingest"), "synthetic": {"enabled": False},
        "bvh": {"enabled": True, "paths": [str(mocap / "cmu_bvh")]},
        "deepmimic": {"enabled": True, "paths": [str(mocap / "deepmimic")]},
    }, "ingest")
    return cfg, ingest.run(cfg)


def test_every_real_clip_ingests_with_its_text(real_ingest, mocap) -> None:
    """All 9 CMU clips (with their official descriptions) and every DeepMimic clip ingest."""
    cfg, report = real_ingest
    n_dm = len([p for p in (mocap / "deepmimic").glob("humanoid3d_*.txt")
                if "character" not in p.name])
    assert report["by_source"] == {"bvh": 9, "deepmimic": n_dm}
    assert report["quarantined"] == 0
    rows = {r.clip_id: r for r in clip_store.read_clip_table(Path(cfg.out_dir))}
    assert rows["bvh_16_27"].texts == ("walk, 90-degree left turn",)
    assert "spin kick" in rows["dm_spinkick"].texts[0]


def test_real_clips_skeleton_sanity(real_ingest) -> None:
    """Bones are rigid within 1 mm and standing heights lie in 1.4–2.0 m."""
    cfg, _ = real_ingest
    for r in clip_store.read_clip_table(Path(cfg.out_dir)):
        j = clip_store.load_clip_joints(Path(cfg.out_dir), r.clip_id, native=True)
        bl = bone_lengths(j.astype(np.float64))
        assert (bl.max(0) - bl.min(0)).max() < 1e-3, r.clip_id
        assert 1.4 <= r.height_m <= 2.0, (r.clip_id, r.height_m)


def test_locomotion_feet_stay_near_floor(real_ingest) -> None:
    """On ground-locomotion clips the stance foot's lowest joint stays within ±3 cm of z = 0.

    The lowest foot joint is the SMPL toe joint, which ingest places ``floor.toe_height``
    above z = 0 (the sole's height), so the check is on ``lowest - toe_height``. Stance frames
    are those where that joint moves slower than 0.3 m/s; at least 95 % of them lie within
    ±3 cm and none beyond ±7 cm (CMU 131_02 has a recorded 6 cm toe dip for ~50 frames).
    """
    from lla_tasks.motion.floor import stance_mask

    cfg, _ = real_ingest
    ground = ["bvh_09_01", "bvh_12_01", "bvh_16_27", "bvh_16_57", "bvh_131_01", "bvh_131_02",
              "dm_walk", "dm_run", "dm_jog"]
    feet = [i for pair in FOOT_JOINTS for i in pair]
    for cid in ground:
        row = next(r for r in clip_store.read_clip_table(Path(cfg.out_dir)) if r.clip_id == cid)
        j = clip_store.load_clip_joints(Path(cfg.out_dir), cid, native=True)
        sole = j[:, feet, 2].min(axis=1) - cfg.floor.toe_height
        stance = stance_mask(j, row.native_fps)
        assert stance.mean() > 0.2, cid
        assert np.mean(np.abs(sole[stance]) <= 0.03) >= 0.95, cid
        assert np.abs(sole[stance]).max() <= 0.07, cid


def test_real_feature_round_trip_under_1mm(real_ingest) -> None:
    """Positions → HumanML3D-263 → positions has mean error ≤ 1 mm on every real clip."""
    from lla_tasks.motion.humanml3d import canonicalize_joints, features_to_joints

    cfg, _ = real_ingest
    for r in clip_store.read_clip_table(Path(cfg.out_dir)):
        j = clip_store.load_clip_joints(Path(cfg.out_dir), r.clip_id).astype(np.float64)
        f = clip_store.load_clip_features(Path(cfg.out_dir), r.clip_id)
        rec = features_to_joints(f)
        ref = canonicalize_joints(j)[: len(rec)]
        err = np.linalg.norm(rec - ref, axis=-1).mean()
        assert err <= 1e-3, (r.clip_id, err)


def test_config_rejects_bad_fraction() -> None:
    """Split fractions that leave no training data are refused with the rule stated."""
    from lla_tasks.errors import ConfigError

    with pytest.raises(ConfigError, match="val_fraction"):
        from_mapping(ingest.IngestConfig, {"val_fraction": 0.6, "test_fraction": 0.5})
    assert dataclasses.is_dataclass(ingest.IngestConfig)
