"""The evaluator and evaluate stages end to end on a small G1 fixture set written to disk.

Fixture: 6 "skills" of G1 joint motions (nominal pose + skill-specific joint sinusoids, some
walking forward) at 50 Hz, with captions, as the retarget stage would write them, plus a
filter output with "simulated" qpos (reference + noise) — so the evaluator must switch to the
teacher-rollout source — and one method's motion set.
"""

from __future__ import annotations

import json

import numpy as np
import pyarrow as pa
import pytest
import torch

from lla_tasks.config import from_mapping
from lla_tasks.evaluate.config import GROUND_TRUTH, EvaluateConfig, EvaluatorConfig
from lla_tasks.evaluate.data import load_motion_set, qpos_to_features, resolve_source
from lla_tasks.evaluate.motion_set import MotionSample, read_motion_set, write_motion_set
from lla_tasks.io import clip_store
from lla_tasks.io.atomic import atomic_save_npy, atomic_write_parquet

torch.set_num_threads(1)

ROBOT = "unitree_g1"
SKILLS = ((15, "raises the left arm"), (22, "raises the right arm"), (3, "bends the left knee"),
          (9, "bends the right knee"), (12, "twists the waist"), (0, "walks forward"))


def _qpos(nominal: np.ndarray, joint: int, rng: np.random.Generator) -> np.ndarray:
    n = int(rng.integers(100, 160))  # 2–3 s at 50 Hz
    t = np.arange(n) / 50.0
    q = np.repeat(nominal[None], n, axis=0)
    q[:, 7 + joint] += 0.6 * np.sin(2 * np.pi * rng.uniform(0.6, 1.0) * t)
    if joint == 0:
        q[:, 0] += 0.5 * t
        q[:, 7 + 6] -= 0.6 * np.sin(2 * np.pi * 0.8 * t)
    return q


@pytest.fixture(scope="module")
def workspace(tmp_path_factory, menagerie_root):
    from lla_tasks.evaluate.data import robot_model
    from lla_tasks.robots.registry import get_robot, nominal_qpos

    root = tmp_path_factory.mktemp("eval")
    nominal = nominal_qpos(robot_model(ROBOT), get_robot(ROBOT))
    rng = np.random.default_rng(0)
    records, refs = [], {}
    for k, (joint, phrase) in enumerate(SKILLS):
        for i in range(8):
            cid = f"s{k}_{i}"
            split = "train" if i < 5 else ("val" if i == 5 else "test")
            q = _qpos(nominal, joint, rng)
            refs[cid] = q
            texts = (f"a robot {phrase}", f"the humanoid {phrase}", f"someone {phrase}")
            records.append(clip_store.ClipRecord(cid, "synthetic", cid, 20.0, len(q) * 2 // 5,
                                                 50.0, len(q), texts, split, 1.7, ""))
            atomic_save_npy(root / "retarget" / ROBOT / "qpos" / f"{cid}.npy", q)
            atomic_save_npy(root / "retarget" / ROBOT / "features" / f"{cid}.npy",
                            qpos_to_features(q, ROBOT, 50.0))
            sim = q.copy()
            sim[:, 7:] += 0.01 * rng.standard_normal(sim[:, 7:].shape)
            atomic_save_npy(root / "filter" / ROBOT / "qpos" / f"{cid}.npy", sim)
    clip_store.write_clip_table(root / "ingest", records)
    ids = sorted(refs)
    exe = [cid != "s0_6" for cid in ids]  # one held-out clip is not executable
    atomic_write_parquet(root / "filter" / ROBOT / "executable.parquet", pa.table({
        "clip_id": ids, "executable": exe, "mpjpe_mm": [10.0] * len(ids)}))
    return root, refs


def _evaluator_cfg(root) -> EvaluatorConfig:
    return from_mapping(EvaluatorConfig, {
        "out_dir": str(root / "models" / "evaluator"),
        "data": {"ingest_dir": str(root / "ingest"), "retarget_dir": str(root / "retarget"),
                 "filter_dir": str(root / "filter")},
        "embed_dim": 32, "steps": 80, "log_every": 40, "lr": 3e-3,
        "motion": {"hidden": 32, "gru_hidden": 32},
        "text": {"model": "hashing-bow", "hidden": 64}})


def test_data_source_switches_to_teacher_rollouts(workspace) -> None:
    """With a filter table and simulated qpos present, the evaluator trains on rollouts."""
    root, _ = workspace
    cfg = _evaluator_cfg(root)
    assert resolve_source(cfg.data) == "teacher_rollouts"
    motions = load_motion_set(cfg.data)
    assert len(motions) == 47 and motions.feature_dim == 110  # the non-executable clip is out
    assert "physically simulated" in motions.label


def test_too_few_physical_clips_fall_back_to_the_kinematic_set(workspace, tmp_path) -> None:
    """Fewer executable rollouts than min_physical_clips, or no filter at all: every clip's
    kinematic retarget features, labelled "kinematic fallback" with the reason."""
    from dataclasses import replace

    from lla_tasks.evaluate.data import choose_source

    root, _ = workspace
    data = _evaluator_cfg(root).data
    choice = choose_source(replace(data, min_physical_clips=48))
    assert choice.source == "retarget" and choice.kind == "kinematic fallback"
    assert choice.physical_clips == 47 and "fewer than min_physical_clips 48" in choice.reason
    motions = load_motion_set(replace(data, min_physical_clips=48))
    assert len(motions) == 48 and motions.kind == "kinematic fallback"  # non-executable too
    assert "fewer than" in motions.reason
    none = choose_source(replace(data, filter_dir=str(tmp_path / "absent")))
    assert none.kind == "kinematic fallback" and "no filter output" in none.reason
    assert choose_source(data).kind == "physical"  # 47 >= 32


def test_stages_write_metrics_tables_plots(workspace) -> None:
    """lla evaluator then lla evaluate: metrics.json, results.md (Table 1/2), plots."""
    from lla_tasks.stages import evaluate, evaluator

    root, refs = workspace
    rep = evaluator.run(_evaluator_cfg(root))
    assert rep["training_set"] == "teacher_rollouts" and "fallback" in rep["text_backbone"]
    assert rep["training_set_kind"] == "physical" and "47 executable" in rep["training_set_reason"]
    assert (root / "models" / "evaluator" / "history.csv").read_text().startswith("step,")
    rng = np.random.default_rng(1)
    held = [c for c in refs if not c.endswith(("_0", "_1", "_2", "_3", "_4"))]
    samples = [MotionSample(f"{c}_0", c, 0, f"someone {SKILLS[int(c[1])][1]}", i % 2 == 0, 50.0,
                            "student", refs[c] + np.r_[np.zeros(7), 0.05 * rng.standard_normal(
                                29)][None], refs[c]) for i, c in enumerate(held)]
    write_motion_set(root / "gen" / "sft", ROBOT, samples)
    assert len(read_motion_set(root / "gen" / "sft", ROBOT)) == len(held)
    cfg = from_mapping(EvaluateConfig, {
        "evaluator_dir": str(root / "models" / "evaluator"), "reports_dir": str(root / "reports"),
        "repeats": 3, "mcap_prompts": 1,
        "rows": [{"key": GROUND_TRUTH, "name": "GT"},
                 {"key": "lla_sft", "name": "LLA-SFT", "motions_dir": str(root / "gen" / "sft")},
                 {"key": "lla_grpo", "name": "LLA-GRPO", "motions_dir": str(root / "nothing"),
                  "needs": "lla grpo"},
                 {"key": "tiny", "name": "One prompt", "motions_dir": str(root / "gen" / "one"),
                  "tables": ["2"]}]})
    write_motion_set(root / "gen" / "one", ROBOT, samples[:1])
    doc = evaluate.run(cfg)
    on_disk = json.loads((root / "reports" / "metrics.json").read_text())
    info = json.loads((root / "reports" / "evaluation.json").read_text())
    assert on_disk["rows"]["lla_sft"]["fid"]["mean"] == doc["rows"]["lla_sft"]["fid"]["mean"]
    assert "lla_grpo" not in on_disk["rows"] and info["rows"]["lla_grpo"]["status"] == "not_run"
    assert info["evaluator"]["training_set"] == "teacher_rollouts"
    assert info["evaluator"]["training_set_kind"] == "physical"
    gt, sft = doc["rows"][GROUND_TRUTH], doc["rows"]["lla_sft"]
    assert doc["protocol"]["eval_clips"] == 17 and doc["protocol"]["r_precision_pool_used"] == 17
    assert gt["success_rate"]["mean"] == pytest.approx(17 / 18)
    assert 0 < gt["mpjpe_mm"]["mean"] < sft["mpjpe_mm"]["mean"]
    assert sft["success_rate"]["mean"] == pytest.approx(0.5, abs=0.06)
    assert gt["r_top3"]["mean"] >= 0.0 and sft["e_acc_mm_per_frame2"]["mean"] > 0
    assert doc["rows"]["lla_grpo"]["status"] == "not_run"
    assert doc["rows"]["tiny"]["status"] == "failed"  # an honest failure, not numbers
    assert "1 samples for 1 prompts; need at least 2 prompts" in doc["rows"]["tiny"]["detail"]
    md = (root / "reports" / "results.md").read_text()
    assert "## Table 1" in md and "LLA-GRPO — not run (needs lla grpo)" in md and "**" in md
    assert "**physical** set" in md and "[physical: teacher rollouts" in md
    for name in ("generation.csv", "physics.csv", "r_precision.csv", "r_precision_fid.png",
                 "evaluator_training.png"):
        assert (root / "reports" / "plots" / name).is_file()
    assert set(doc["rollout_logs"]) == {GROUND_TRUTH, "lla_sft", "tiny"}  # built from the qpos
    for row, files in doc["rollout_logs"].items():
        assert len(files) == 1 and (root / "reports" / "rollouts" / row / files[0]).is_file()
