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
