"""Motion-set producers: generate → execute → motion set, with stand-in model and executor."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

from lla_tasks.config import from_mapping
from lla_tasks.errors import ConfigError
from lla_tasks.evaluate.config import EvaluateConfig
from lla_tasks.evaluate.motion_set import read_motion_set
from lla_tasks.evaluate.produce import evaluation_prompts, produce_motion_set
from lla_tasks.io import clip_store


def _fake_generate(prompts, samples, seed):
    """Well-formed responses, except the second sample of the first prompt."""
    out = []
    for i, _ in enumerate(prompts):
        row = []
        for k in range(samples):
            ok = not (i == 0 and k == 1)
            row.append(SimpleNamespace(ok=ok, reason="ok" if ok else "no_motion",
                                       token_ids=np.full((3, 2), i, np.int64) if ok else None))
        out.append(row)
    return out


class _FakeExecutor:
    """Executes tokens as a constant pose; falls when the token value is odd."""

    def execute_tokens(self, tokens, robot, seed):
        q = np.zeros((12, 36))
        q[:, 7] = tokens[0, 0]
        return SimpleNamespace(executor="fake", qpos=q, reference_qpos=q + 0.01,
                               fell=bool(tokens[0, 0] % 2), fps=50.0)


def test_produce_writes_the_motion_set_and_summary(tmp_path) -> None:
    """Executed samples land in the motion set; malformed ones are counted, not stored."""
    prompts = [("c0", "a person waves"), ("c1", "someone jumps"), ("c2", "a man kicks")]
    summary = produce_motion_set(_fake_generate, _FakeExecutor(), prompts, "toy", tmp_path,
                                 samples=2, seed=5)
    assert summary["executed"] == 5 and summary["well_formed_rate"] == pytest.approx(5 / 6)
    assert summary["malformed_reasons"] == {"no_motion": 1}
    samples = read_motion_set(tmp_path, "toy")
    assert [s.sample_id for s in samples] == ["c0_s0", "c1_s0", "c1_s1", "c2_s0", "c2_s1"]
    assert [s.success for s in samples] == [True, False, False, True, True]
    assert samples[1].text == "someone jumps" and samples[1].ref_qpos is not None
    assert json.loads((tmp_path / "toy" / "generation.json").read_text())["executors"] == ["fake"]


def test_evaluation_prompts_are_first_captions_of_the_splits(tmp_path) -> None:
    """One (clip id, first caption) per clip of the asked splits, sorted."""
    recs = [clip_store.ClipRecord(f"c{i}", "synthetic", "", 20.0, 40, 20.0, 40,
                                  (f"text {i}", "other"), split, 1.7, "")
            for i, split in enumerate(["train", "test", "val", "test"])]
    clip_store.write_clip_table(tmp_path, recs)
    assert evaluation_prompts(tmp_path, ["test"]) == [("c1", "text 1"), ("c3", "text 3")]


def test_produce_rejects_rows_without_a_producer() -> None:
    """The ground-truth row and ablation rows have no producer."""
    from lla_tasks.stages.evaluate import produce

    cfg = from_mapping(EvaluateConfig, {})
    with pytest.raises(ConfigError, match="no producer"):
        produce(cfg, "ground_truth")
