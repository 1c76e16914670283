"""Data-parallel training (torchrun, gloo on CPU) of the tokenizer and SFT against one process.

One ``torchrun --nproc_per_node=2`` launch (``tests/dist_worker.py``) trains a tiny tokenizer and
a tiny SFT model through the CLI and computes each trainer's first-step gradient; the same
trainings and gradients are computed here in one process on the same data. Independent
expectations: the one-process gradient is the plain ``loss.backward()`` of the whole global
batch (no sharding, no rescaling, no collectives); writes are recorded at ``os.replace``.
"""

from __future__ import annotations

import csv
import dataclasses
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from tests.test_lla_sft import TINY_MODEL, write_fixture
from tests.test_tokenizer_training import TINY, dataset  # noqa: F401 - the tokenizer fixture

torch.set_num_threads(1)
os.environ.setdefault("HF_HUB_OFFLINE", "1")

REPO = Path(__file__).resolve().parents[1]
SFT_TINY = {"model": TINY_MODEL, "lr": 5e-3, "warmup_steps": 2, "steps": 20, "batch_size": 4,
            "eval_every": 10, "checkpoint_every": 10, "device": "cpu", "eval_max_prompts": 1,
            "eval_samples": 1, "threads": 1,
            "generation": {"max_new_tokens": 40, "max_cot_tokens": 16, "min_motion_steps": 1,
                           "max_motion_steps": 6}}


def _blocks(tok_root: Path, sft_root: Path, name: str) -> dict:
    """``tokenizer`` and ``sft`` params blocks writing under ``<root>/<name>/``."""
    tok = {**TINY, "steps": 20, "threads": 1, "ingest_dir": str(tok_root / "ingest"),
           "retarget_dir": str(tok_root / "retarget"), "filter_dir": str(tok_root / "filter"),
           "model_dir": str(tok_root / name / "model"),
           "tokens_dir": str(tok_root / name / "tokens"),
           "reports_dir": str(tok_root / name / "reports")}
    sft = {**SFT_TINY, "ingest_dir": str(sft_root / "ingest"),
           "tokens_dir": str(sft_root / "tokens"), "annotate_dir": str(sft_root / "annotate"),
           "tokenizer_model_dir": str(sft_root / "none"), "out_dir": str(sft_root / name / "sft"),
           "reports_dir": str(sft_root / name / "reports")}
    return {"tokenizer": tok, "sft": sft}


def _grad_blocks(tok_root: Path, sft_root: Path) -> dict:
    """First-step gradient configs: 48-frame windows (some clips are shorter, so shards differ
    in real frames and paired windows), no k-means initialisation (random per rank); SFT
    batches of 3 examples (unequal shards)."""
    blocks = _blocks(tok_root, sft_root, "grad")
    blocks["tokenizer"].update(window=48, kmeans_init=False)
    blocks["sft"].update(batch_size=3)  # shards of 1 and 2 examples: uneven, still exact
    return blocks


@pytest.fixture(scope="module")
def runs(dataset: Path, tmp_path_factory: pytest.TempPathFactory) -> dict:  # noqa: F811
    """Run the 2-process launch and the 1-process trainings; returns their paths and times."""
    from lla_tasks.config import from_mapping
    from lla_tasks.lla.config import SftConfig
    from lla_tasks.stages import sft, tokenizer
    from lla_tasks.tokenizer.config import TokenizerConfig

    root = tmp_path_factory.mktemp("dist")
    sft_root = write_fixture(root / "sft_data")
    params, grad_params = root / "params.yaml", root / "grad.yaml"
    params.write_text(yaml.safe_dump(_blocks(dataset, sft_root, "w2")))
    grad_params.write_text(yaml.safe_dump(_grad_blocks(dataset, sft_root)))
    out = root / "out"
    env = {**os.environ, "OMP_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1"}
    t0 = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=2",
         str(REPO / "tests" / "dist_worker.py"), "--params", str(params),
         "--grad-params", str(grad_params), "--out", str(out)],
        cwd=REPO, env=env, capture_output=True, text=True, timeout=300)
    seconds_w2 = time.perf_counter() - t0
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-5000:]
    one = _blocks(dataset, sft_root, "w1")
    t0 = time.perf_counter()
    tok_report = tokenizer.run(from_mapping(TokenizerConfig, one["tokenizer"]), progress=False)
    sft_report = sft.run(from_mapping(SftConfig, one["sft"]), progress=False)
    return {"out": out, "blocks": {"w1": one, "w2": _blocks(dataset, sft_root, "w2"),
                                   "grad": _grad_blocks(dataset, sft_root)},
            "reports_w1": {"tokenizer": tok_report, "sft": sft_report},
            "stdout": proc.stdout, "seconds": {"w2_launch": seconds_w2,
                                               "w1": time.perf_counter() - t0}}


def _tokenizer_losses(reports_dir: str) -> list[float]:
    with open(Path(reports_dir).parent / "model" / "loss.csv") as fh:
        return [float(r["loss"]) for r in csv.DictReader(fh)]


def test_both_world_sizes_finish_and_the_loss_falls(runs: dict) -> None:
    """W=2 and W=1 both write their reports, and their training losses fall."""
    import json

    for world in ("w1", "w2"):
        tok, sft = runs["blocks"][world]["tokenizer"], runs["blocks"][world]["sft"]
        losses = _tokenizer_losses(tok["reports_dir"])
        assert losses[-1] < losses[0], (world, losses)
        tok_report = json.loads((Path(tok["reports_dir"]) / "tokenizer.json").read_text())
        assert tok_report["training"]["world_size"] == int(world[1])
        sft_report = json.loads((Path(sft["reports_dir"]) / "sft.json").read_text())
        assert sft_report["training"]["world_size"] == int(world[1])
        assert sft_report["loss"]["train_end"] < sft_report["loss"]["train_start"] - 0.3, world
        assert (Path(sft["out_dir"]) / "model" / "model.safetensors").exists()


def test_only_rank_zero_writes_and_prints(runs: dict) -> None:
    """Rank 1 renames no file into place; rank 0 writes each final output exactly once."""
    out = runs["out"]
    assert (out / "writes_rank1.txt").read_text() == ""
    writes = (out / "writes_rank0.txt").read_text().split()
    tok, sft = runs["blocks"]["w2"]["tokenizer"], runs["blocks"]["w2"]["sft"]
    once = [Path(tok["model_dir"]) / "model.pt", Path(tok["model_dir"]) / "loss.csv",
            Path(tok["tokens_dir"]) / "vocab.json", Path(tok["reports_dir"]) / "tokenizer.json",
            Path(sft["out_dir"]) / "model", Path(sft["reports_dir"]) / "sft.json"]
    for path in once:
        assert writes.count(str(path)) == 1, (path, writes.count(str(path)))
    assert runs["stdout"].count('"stage": "tokenizer"') == 1  # one JSON summary, from rank 0
    assert runs["stdout"].count('"stage": "sft"') == 1


@pytest.mark.parametrize("stage", ["tokenizer", "sft"])
def test_weights_are_identical_across_ranks(runs: dict, stage: str) -> None:
    """After training, both ranks hold bit-identical weights (and buffers)."""
    a = torch.load(runs["out"] / f"{stage}_weights_rank0.pt")
    b = torch.load(runs["out"] / f"{stage}_weights_rank1.pt")
    assert a.keys() == b.keys()
    for name in a:
        assert torch.equal(a[name], b[name]), name


def _one_process_tokenizer_gradient(block: dict) -> dict:
    """``loss.backward()`` of the whole first global batch in one process."""
    from lla_tasks.config import from_mapping
    from lla_tasks.stages.tokenizer import prepare
    from lla_tasks.tokenizer.config import TokenizerConfig
    from lla_tasks.tokenizer.data import WindowSampler
    from lla_tasks.tokenizer.model import DualVQVAE
    from lla_tasks.tokenizer.train import _to_tensors, compute_losses

    cfg = from_mapping(TokenizerConfig, block)
    prep = prepare(cfg)
    sampler = WindowSampler(prep.train_clips, cfg.window, prep.norms["human"],
                            prep.norms["robot"], prep.human_mirror, prep.robot_mirror,
                            cfg.mirror_prob, cfg.source_balance)
    torch.manual_seed(cfg.seed)
    model = DualVQVAE(cfg, 263, prep.data.robot_dim).train()
    batch = _to_tensors(sampler.sample(cfg.batch_size, np.random.default_rng(cfg.seed)),
                        torch.device("cpu"))
    loss = compute_losses(model, batch, cfg, prep.slices)["loss"]
    loss.backward()
    return {"loss": float(loss.detach()), "paired": int(batch["paired"].sum()),
            "grads": {n: p.grad for n, p in model.named_parameters() if p.grad is not None}}


def _one_process_sft_gradient(block: dict) -> dict:
    """HF's mean-over-tokens NLL + the grammar loss (mean over the same targets), backward on
    the whole first global batch."""
    from lla_tasks.config import from_mapping
    from lla_tasks.lla.config import SftConfig
    from lla_tasks.lla.grammar_loss import grammar_loss
    from tests.sft_batch import first_sft_batch

    cfg = from_mapping(SftConfig, {**block, "out_dir": block["out_dir"] + "_w1"})
    model, grammar, batch = first_sft_batch(cfg)
    out = model(**batch)
    (out.loss + cfg.grammar_loss_weight * grammar_loss(out.logits, batch["labels"], grammar)
     ).backward()
    return {"loss": float(out.loss.detach()),
            "grads": {n: p.grad for n, p in model.named_parameters() if p.grad is not None}}


@pytest.mark.parametrize("stage", ["tokenizer", "sft"])
def test_averaged_gradient_equals_the_one_process_gradient(runs: dict, stage: str) -> None:
    """Two shards' all-reduced gradient = one process's gradient of the same global batch."""
    block = runs["blocks"]["grad"][stage]
    ref = (_one_process_tokenizer_gradient if stage == "tokenizer"
           else _one_process_sft_gradient)(block)
    got = torch.load(runs["out"] / f"{stage}_grad.pt")
    assert got["loss"] == pytest.approx(ref["loss"], rel=1e-5)
    assert got["grads"].keys() == ref["grads"].keys()
    for name, g in ref["grads"].items():
        torch.testing.assert_close(got["grads"][name], g, rtol=1e-4, atol=1e-7, msg=name)
    if stage == "tokenizer":  # the check covers the paired-window (robot branch) terms
        assert 0 < ref["paired"] < block["batch_size"]
        assert any(n.startswith("encoders.robot") for n in ref["grads"])


def test_nproc_reexecutes_under_torchrun(monkeypatch: pytest.MonkeyPatch) -> None:
    """``lla tokenizer --nproc 2 ...`` runs torch.distributed.run with the other arguments."""
    from lla_tasks import cli

    calls = []
    monkeypatch.delenv("WORLD_SIZE", raising=False)
    monkeypatch.setattr(cli.subprocess, "call", lambda cmd: calls.append(cmd) or 0)
    assert cli.main(["tokenizer", "--nproc", "2", "--set", "tokenizer.steps=3"]) == 0
    (cmd,) = calls
    assert cmd[1:5] == ["-m", "torch.distributed.run", "--standalone", "--nproc_per_node=2"]
    assert cmd[5:] == ["-m", "lla_tasks.cli", "tokenizer", "--set", "tokenizer.steps=3"]


def test_non_distributed_stage_refuses_torchrun(monkeypatch: pytest.MonkeyPatch) -> None:
    """A stage without data-parallel support exits with an error under WORLD_SIZE > 1."""
    from lla_tasks import cli

    monkeypatch.setenv("WORLD_SIZE", "2")
    assert cli.main(["ingest"]) == 2


def test_shard_requires_a_divisible_batch() -> None:
    """Shards are contiguous and cover the batch: equal ones refuse an uneven split, near-equal
    ones allow it, and no shard may be empty."""
    from lla_tasks.distributed import DistContext

    shards = [DistContext(rank=r, world_size=3).shard(12) for r in range(3)]
    assert [(s.start, s.stop) for s in shards] == [(0, 4), (4, 8), (8, 12)]
    with pytest.raises(ValueError, match="divisible by the world size 3"):
        DistContext(rank=0, world_size=3).shard(8)
    uneven = [DistContext(rank=r, world_size=2).shard(13, even=False) for r in range(2)]
    assert [(s.start, s.stop) for s in uneven] == [(0, 6), (6, 13)]
    with pytest.raises(ValueError, match="smaller than the world size"):
        DistContext(rank=0, world_size=2).shard(1, even=False)


def test_sharded_sampling_keeps_the_global_batch(dataset: Path) -> None:  # noqa: F811
    """The shards drawn by two ranks concatenate to the one-process batch, bit for bit."""
    from lla_tasks.config import from_mapping
    from lla_tasks.stages.tokenizer import prepare
    from lla_tasks.tokenizer.config import TokenizerConfig
    from lla_tasks.tokenizer.data import WindowSampler

    block = _blocks(dataset, dataset, "shard")["tokenizer"]
    cfg = from_mapping(TokenizerConfig, {**block, "window": 48})
    prep = prepare(cfg)
    sampler = WindowSampler(prep.train_clips, cfg.window, prep.norms["human"],
                            prep.norms["robot"], prep.human_mirror, prep.robot_mirror, 0.5)
    whole = sampler.sample(8, np.random.default_rng(7))
    parts = [sampler.sample(8, np.random.default_rng(7), keep=slice(lo, lo + 4))
             for lo in (0, 4)]
    for field in dataclasses.fields(whole):
        joined = np.concatenate([getattr(p, field.name) for p in parts])
        np.testing.assert_array_equal(joined, getattr(whole, field.name), err_msg=field.name)
