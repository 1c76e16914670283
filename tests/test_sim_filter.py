"""The executability filter stage: falling clips rejected, standing clips kept, report counts."""

from __future__ import annotations

import json

import numpy as np
import pyarrow.parquet as pq
import pytest

from lla_tasks.config import from_mapping
from lla_tasks.errors import ConfigError
from lla_tasks.sim.config import FilterConfig, SimConfig
from lla_tasks.sim.model import build_sim_model
from lla_tasks.sim.reference import arm_wave_qpos, falling_qpos, standing_qpos
from lla_tasks.stages import filter as filter_stage

# PD replay at a 30 Hz natural frequency stands on its own: a controller that keeps a
# standing clip without training, so the test is about the filter, not about learning.
STIFF = {"pd": {"natural_frequency_hz": 30.0, "damping_ratio": 1.0}}


@pytest.fixture(scope="module")
def retarget_dir(tmp_path_factory, menagerie_root):
    root = tmp_path_factory.mktemp("retarget")
    sim = build_sim_model(SimConfig())
    qdir = root / "unitree_g1" / "qpos"
    qdir.mkdir(parents=True)
    np.save(qdir / "fall.npy", falling_qpos(sim, 2.5))
    np.save(qdir / "stand.npy", standing_qpos(sim, 2.5))
    np.save(qdir / "wave.npy", arm_wave_qpos(sim, 2.5))
    np.save(qdir / "broken.npy", np.zeros((4, 5)))
    return root


def _cfg(retarget_dir, out, **over) -> FilterConfig:
    return from_mapping(FilterConfig, {"retarget_dir": str(retarget_dir), "out_dir": str(out),
                                       "controller": "pd_replay", "sim": STIFF, **over})


def test_filter_rejects_falling_clip_and_keeps_standing_clip(retarget_dir, tmp_path) -> None:
    """The clip that tips the robot over fails a termination; standing and waving are kept."""
    filter_stage.run(_cfg(retarget_dir, tmp_path, log_rollouts=0))
    rows = {r["clip_id"]: r for r in
            pq.read_table(tmp_path / "unitree_g1" / "executable.parquet").to_pylist()}
    assert not rows["fall"]["executable"] and rows["fall"]["reason"] not in ("ok", "mpjpe")
    assert rows["stand"]["executable"] and rows["stand"]["reason"] == "ok"
    assert rows["wave"]["executable"] and rows["wave"]["mpjpe_mm"] < 100.0


def test_report_has_retention_rate_and_reason_counts(retarget_dir, tmp_path) -> None:
    """report.json: 2 of 4 clips executable (retention 0.5), unreadable clip counted by reason."""
    filter_stage.run(_cfg(retarget_dir, tmp_path, log_rollouts=0))
    report = json.loads((tmp_path / "unitree_g1" / "report.json").read_text())
    assert report["clips"] == 4 and report["executable"] == 2
    assert report["retention_rate"] == pytest.approx(0.5)
    assert report["reasons"]["ok"] == 2 and report["reasons"]["qpos_shape"] == 1
    assert sum(report["reasons"].values()) == 4


def test_rollout_logs_written_for_first_clips(retarget_dir, tmp_path) -> None:
    """log_rollouts = 2 writes an MCAP for the first two clips (by id) that load."""
    report = filter_stage.run(_cfg(retarget_dir, tmp_path, log_rollouts=2))
    assert report["rollout_logs"] == ["fall.mcap"]  # "broken" (first) cannot be rolled out


def test_teacher_controller_needs_a_policy(retarget_dir, tmp_path) -> None:
    """Asking for teacher rollouts without a trained policy fails before any rollout."""
    cfg = _cfg(retarget_dir, tmp_path, controller="teacher", teacher_dir=str(tmp_path / "none"))
    with pytest.raises(ConfigError, match="no teacher policy"):
        filter_stage.run(cfg)


def test_simulated_qpos_stored_for_every_rollout(retarget_dir, tmp_path) -> None:
    """qpos/<clip>.npy (S, nq) for every clip rolled out: the whole clip when executable,
    survived steps + 1 when it fell, starting at the reference's frame 0; none when quarantined;
    a stale file of an earlier run is removed."""
    stale = tmp_path / "unitree_g1" / "qpos" / "gone.npy"
    stale.parent.mkdir(parents=True)
    np.save(stale, np.zeros((3, 3)))
    report = filter_stage.run(_cfg(retarget_dir, tmp_path, log_rollouts=0))
    base = tmp_path / "unitree_g1"
    rows = {r["clip_id"]: r for r in pq.read_table(base / "executable.parquet").to_pylist()}
    assert not stale.exists() and rows["broken"]["qpos_file"] == ""
    assert report["qpos_fps"] == pytest.approx(50.0) and report["qpos_stored"] == 3
    assert report["qpos_stored_executable"] == 2
    for cid in ("fall", "stand", "wave"):
        assert rows[cid]["qpos_file"] == f"qpos/{cid}.npy"
        sim = np.load(base / rows[cid]["qpos_file"])
        ref = np.load(retarget_dir / "unitree_g1" / "qpos" / f"{cid}.npy")
        assert sim.dtype == np.float32 and sim.shape == (rows[cid]["steps"] + 1, ref.shape[1])
        assert np.allclose(sim[0, 7:], ref[0, 7:], atol=1e-5)  # frame-0 start, no noise
        if rows[cid]["executable"]:
            assert len(sim) == len(ref)
    fall = np.load(base / "qpos" / "fall.npy")
    assert len(fall) < rows["fall"]["frames"] and fall[-1, 2] < fall[0, 2]  # it went down


def test_evaluator_reads_the_filter_rollouts_as_its_physical_set(retarget_dir, tmp_path) -> None:
    """The evaluator's data loader takes the filter's own outputs: the executable rollouts
    (stand, wave) become 20 fps features whose root height is the simulated one — the robot
    stands, so within 3 cm of the reference's 0.79 m; with a higher minimum it falls back."""
    from dataclasses import replace

    from lla_tasks.evaluate.config import MotionDataConfig
    from lla_tasks.evaluate.data import choose_source, load_motion_set
    from lla_tasks.io import clip_store

    clip_store.write_clip_table(tmp_path / "ingest", [
        clip_store.ClipRecord(c, "synthetic", c, 20.0, 50, 50.0, 125, (f"the robot does {c}",),
                              "train", 1.7, "") for c in ("broken", "fall", "stand", "wave")])
    filter_stage.run(_cfg(retarget_dir, tmp_path / "filter", log_rollouts=0))
    data = MotionDataConfig(ingest_dir=str(tmp_path / "ingest"), retarget_dir=str(retarget_dir),
                            filter_dir=str(tmp_path / "filter"), min_physical_clips=2)
    choice = choose_source(data)
    assert choice.source == "teacher_rollouts" and choice.kind == "physical"
    motions = load_motion_set(data)
    assert [c.clip_id for c in motions.clips] == ["stand", "wave"]
    sim = np.load(tmp_path / "filter" / "unitree_g1" / "qpos" / "stand.npy")
    stand = motions.clips[0].features  # (T20, 110)
    assert stand.shape == (int((len(sim) - 1) * 20 / 50) + 1, 110)
    z20 = np.interp(np.arange(len(stand)) / 20.0, np.arange(len(sim)) / 50.0, sim[:, 2])
    assert np.allclose(stand[:, 0], z20, atol=1e-5)  # root height = simulated z at 20 fps
    ref_z = np.load(retarget_dir / "unitree_g1" / "qpos" / "stand.npy")[0, 2]
    assert np.abs(stand[:, 0] - ref_z).max() < 0.03
    kin = tmp_path / "kinematic"
    (kin / "unitree_g1" / "features").mkdir(parents=True)
    np.save(kin / "unitree_g1" / "features" / "stand.npy", stand)
    fallback = choose_source(replace(data, retarget_dir=str(kin), min_physical_clips=3))
    assert fallback.source == "retarget" and fallback.kind == "kinematic fallback"
    assert "kept 2 executable teacher rollouts, fewer than min_physical_clips 3" in fallback.reason
