"""``lla command`` end to end: a tiny trained LLA + a real tiny motion tokenizer + the decode
executor (kinematic replay: no student or teacher in the fixture) write MCAP, mp4 and verdict.

The fixture: six embedded synthetic clips ingested for real, robot features a fixed random map
of the human ones in the G1's 110-d layout (as in the tokenizer tests), a 5-step tokenizer
(N=2, K=8) and a 30-step SFT of a tiny Qwen3 on its tokens.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
import torch

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("MUJOCO_GL", "egl")
torch.set_num_threads(1)

from lla_tasks.config import from_mapping  # noqa: E402
from lla_tasks.errors import LlaError  # noqa: E402
from lla_tasks.lla.config import CommandConfig, SftConfig  # noqa: E402

ROBOT_DIM = 110
TOK = {"num_codebooks": 2, "codebook_size": 8, "code_dim": 4, "width": 16, "depth": 1,
       "window": 16, "batch_size": 8, "steps": 5, "lr": 3e-3, "warmup_steps": 0,
       "log_every": 5, "ckpt_every": 5, "device": "cpu", "kmeans_iters": 2}
PARAPHRASES = ("could you please give a friendly wave", "shuffle backwards and then hop")


@pytest.fixture(scope="module")
def trained(tmp_path_factory: pytest.TempPathFactory, menagerie_root: Path) -> Path:
    """Ingest → fake robot features → tokenizer → SFT, under one temporary root."""
    from lla_tasks.io.clip_store import load_clip_features, read_clip_table
    from lla_tasks.stages import sft
    from lla_tasks.stages.ingest import IngestConfig
    from lla_tasks.stages.ingest import run as ingest
    from lla_tasks.stages.tokenizer import run as tokenize
    from lla_tasks.tokenizer.config import TokenizerConfig

    root = tmp_path_factory.mktemp("cmd")
    ingest(from_mapping(IngestConfig, {
        "out_dir": str(root / "ingest"), "val_fraction": 0.2, "test_fraction": 0.2,
        "synthetic": {"num_clips": 6, "min_seconds": 2.0, "max_seconds": 3.0}}))
    proj = np.random.default_rng(0).normal(size=(263, ROBOT_DIM)).astype(np.float32) / 16.2
    out = root / "retarget" / "unitree_g1" / "features"
    out.mkdir(parents=True)
    for rec in read_clip_table(root / "ingest"):
        f = load_clip_features(root / "ingest", rec.clip_id)
        np.save(out / f"{rec.clip_id}.npy", np.tanh(np.concatenate([f, f[-1:]]) @ proj))
    tokenize(from_mapping(TokenizerConfig, {
        **TOK, "ingest_dir": str(root / "ingest"), "retarget_dir": str(root / "retarget"),
        "filter_dir": str(root / "filter"), "model_dir": str(root / "tokenizer"),
        "tokens_dir": str(root / "tokens"), "reports_dir": str(root / "reports")}),
        progress=False)
    sft.run(from_mapping(SftConfig, {
        "ingest_dir": str(root / "ingest"), "tokens_dir": str(root / "tokens"),
        "annotate_dir": str(root / "annotate"), "tokenizer_model_dir": str(root / "tokenizer"),
        "out_dir": str(root / "sft"), "reports_dir": str(root / "reports"), "steps": 30,
        "model": {"hidden_size": 32, "num_layers": 2, "num_heads": 2, "num_kv_heads": 1,
                  "intermediate_size": 64, "max_positions": 640, "bpe_vocab_size": 320},
        "lr": 5e-3, "batch_size": 4, "eval_every": 15, "checkpoint_every": 30,
        "device": "cpu", "eval_max_prompts": 2,
        "generation": {"max_new_tokens": 48, "max_motion_steps": 8}}), progress=False)
    return root


def command_cfg(root: Path, **over: object) -> CommandConfig:
    return from_mapping(CommandConfig, {
        "model_dir": str(root / "sft" / "model"), "tokenizer_model_dir": str(root / "tokenizer"),
        "student_dir": str(root / "student"), "teacher_dir": str(root / "teacher"),
        "out_root": str(root / "outputs"), "device": "cpu", "width": 64, "height": 48,
        "video_fps": 5.0, **over})


@pytest.fixture(scope="module")
def runtime(trained: Path):
    """The loaded model and executor, shared by the commands below."""
    from lla_tasks.lla.command import make_executor
    from lla_tasks.lla.generate import load_lla

    cfg = command_cfg(trained)
    return load_lla(cfg.model_dir), make_executor(cfg)


def _check_outputs(outcome, prompt: str) -> dict:
    from lla_tasks.lla.command import KINEMATIC
    from lla_tasks.sim.inspect import summarize_mcap

    assert outcome.exit_code == 0, outcome.message
    for f in ("rollout.mcap", "rollout.mp4", "verdict.json"):
        assert (outcome.out_dir / f).stat().st_size > 0, f
    verdict = json.loads((outcome.out_dir / "verdict.json").read_text())
    assert verdict["prompt"] == prompt and verdict["executor"] == KINEMATIC
    assert verdict["parse"]["ok"] and verdict["num_steps"] >= 2
    assert verdict["tokens_text"].startswith("<cb0_")
    assert isinstance(verdict["fell"], bool) and verdict["duration_s"] > 0
    assert verdict["tracking_error_mm"] == 0.0
    assert summarize_mcap(outcome.out_dir / "rollout.mcap")
    return verdict


@pytest.mark.slow
@pytest.mark.parametrize("prompt", ["a person waves the right hand", *PARAPHRASES])
def test_command_writes_mcap_mp4_and_verdict(trained: Path, runtime, prompt: str) -> None:
    """A training caption and two unseen paraphrases each give all three outputs."""
    from lla_tasks.lla.command import run_command

    lla, executor = runtime
    outcome = run_command(prompt, command_cfg(trained), samples=2, seed=1, lla=lla,
                          executor=executor)
    verdict = _check_outputs(outcome, prompt)
    assert len(verdict["responses"]) == 2 and verdict["chosen_sample"] in (0, 1)


def test_unparseable_generation_exits_3_and_still_writes_the_verdict(trained: Path,
                                                                     runtime) -> None:
    """Unconstrained sampling from random weights gives garbage: exit 3, reasons named."""
    from lla_tasks.lla.base_model import build_default_model
    from lla_tasks.lla.command import EXIT_UNPARSEABLE, run_command
    from lla_tasks.lla.config import ModelConfig
    from lla_tasks.lla.generate import LanguageActionModel

    lla, executor = runtime
    noise = build_default_model(ModelConfig(hidden_size=16, num_layers=1, num_heads=2,
                                            num_kv_heads=1, intermediate_size=16),
                                len(lla.tokenizer), lla.tokenizer.pad_token_id, lla.vocab.eos, 7)
    garbage = LanguageActionModel(noise.eval(), lla.tokenizer, lla.vocab, lla.cfg)
    outcome = run_command("wave", command_cfg(trained), samples=3, seed=0, constrained=False,
                          lla=garbage, executor=executor)
    assert outcome.exit_code == EXIT_UNPARSEABLE
    assert "well-formed" in outcome.message or "empty" in outcome.message
    verdict = json.loads((outcome.out_dir / "verdict.json").read_text())
    assert verdict["status"] == "unparseable" and verdict["executor"] is None
    assert [r["parse"]["ok"] for r in verdict["responses"]] == [False] * 3
    assert not (outcome.out_dir / "rollout.mcap").exists()


def test_unexecutable_motions_exit_4_with_the_reason(trained: Path, runtime) -> None:
    """When every well-formed motion fails to execute, the verdict names why (exit 4)."""
    from lla_tasks.errors import BadClipError
    from lla_tasks.lla.command import EXIT_NOT_EXECUTABLE, run_command

    class Broken:
        name = "broken"

        def execute_tokens(self, tokens: np.ndarray, robot: str, seed: int):
            raise BadClipError("command", "nan_values", "decoded qpos has NaN")

    lla, _ = runtime
    outcome = run_command("wave", command_cfg(trained), samples=2, lla=lla, executor=Broken())
    assert outcome.exit_code == EXIT_NOT_EXECUTABLE and "NaN" in outcome.message
    verdict = json.loads((outcome.out_dir / "verdict.json").read_text())
    assert verdict["status"] == "not_executable"
    assert all("execution_error" in r for r in verdict["responses"])


def test_empty_command_is_refused(trained: Path, runtime) -> None:
    """An empty command raises a clear error before generating."""
    from lla_tasks.lla.command import run_command

    lla, executor = runtime
    with pytest.raises(LlaError, match="empty"):
        run_command("   ", command_cfg(trained), lla=lla, executor=executor)


def test_constrained_generation_is_well_formed_on_paraphrases(runtime) -> None:
    """Constrained decoding gives well-formed responses even for unseen wordings."""
    from lla_tasks.lla.generate import generate_batch

    lla, _ = runtime
    out = generate_batch(lla, list(PARAPHRASES), samples=4, seed=3, constrained=True)
    assert all(r.ok for rs in out for r in rs)


@pytest.mark.slow
def test_teacher_tracks_the_decoded_reference_when_trained(trained: Path, runtime) -> None:
    """With a teacher policy present the executor is decode-then-track (physics) and the MCAP
    carries the simulated robot plus the reference."""
    from lla_tasks.lla.command import DecodeExecutor, run_command
    from lla_tasks.sim.config import TeacherConfig
    from lla_tasks.sim.model import build_sim_model
    from lla_tasks.sim.reference import standing_qpos
    from lla_tasks.sim.teacher import train_teacher

    teacher = TeacherConfig()
    tiny = {"num_envs": 4, "num_steps_per_env": 8, "iterations": 2, "save_interval": 2,
            "eval_episodes": 0, "ppo": {"actor_hidden": [32, 32], "critic_hidden": [32, 32],
                                        "num_mini_batches": 2, "num_learning_epochs": 2}}
    clips = [("stand", standing_qpos(build_sim_model(teacher.sim), 2.0))]
    train_teacher(from_mapping(TeacherConfig, tiny), clips,
                  trained / "teacher_t" / "unitree_g1", progress=False)
    lla, executor = runtime
    cfg = command_cfg(trained, teacher_dir=str(trained / "teacher_t"))
    outcome = run_command("a person waves the right hand", cfg, seed=0, lla=lla,
                          executor=DecodeExecutor(executor.tok, cfg))
    assert outcome.exit_code == 0, outcome.message
    verdict = json.loads((outcome.out_dir / "verdict.json").read_text())
    assert verdict["executor"].startswith("decode-then-track (teacher")
    assert verdict["tracking_error_mm"] > 0 and "termination" in verdict
    for f in ("rollout.mcap", "rollout.mp4"):
        assert (outcome.out_dir / f).stat().st_size > 0
