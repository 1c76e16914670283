"""End-to-end smoke run: ``dvc repro`` of the whole pipeline in a scratch copy of the repo.

Small params (few clips, tiny budgets) so it fits in `make test`; it checks that every stage
runs from a clean checkout, that ``dvc metrics show`` lists the evaluation metrics, that a
second ``dvc repro`` is a no-op, and that changing one ingest param that does not change its
outputs reruns ingest only.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from .conftest import REPO_ROOT, shared_root

#: Parameter overrides that make every stage small enough for the test suite.
SMOKE = {
    ("ingest", "synthetic", "num_clips"): 6,
    ("retarget", "robots"): ["unitree_g1"],
    ("render", "max_clips"): 2,
    ("teacher", "num_envs"): 4,
    ("teacher", "num_steps_per_env"): 8,
    ("teacher", "iterations"): 2,
    ("teacher", "save_interval"): 1,
    ("teacher", "eval_episodes"): 2,
    ("teacher", "warm_start_steps"): 2,
    ("teacher", "warm_start_epochs"): 1,
    ("tokenizer", "steps"): 12,
    ("tokenizer", "batch_size"): 8,
    ("tokenizer", "kmeans_init"): False,
    ("student", "dagger", "iterations"): 2,
    ("student", "dagger", "num_envs"): 2,
    ("student", "dagger", "steps_per_iteration"): 10,
    ("student", "dagger", "epochs"): 1,
    ("student", "dagger", "batch_size"): 32,
    ("student", "dagger", "eval_clips"): 1,
    ("student", "cvae", "prior_hidden"): [32],
    ("student", "cvae", "encoder_hidden"): [32],
    ("student", "cvae", "decoder_hidden"): [32],
    ("student", "eval_max_clips"): 2,
    ("student", "log_rollouts"): 1,
    ("student", "randomized_episodes"): 2,
    ("sft", "steps"): 8,
    ("sft", "eval_every"): 4,
    ("sft", "checkpoint_every"): 4,
    ("sft", "eval_max_prompts"): 2,
    ("sft", "eval_samples"): 1,
    ("sft", "generation", "max_new_tokens"): 64,
    ("evaluator", "steps"): 4,
    ("evaluator", "batch_size"): 4,
    ("evaluator", "log_every"): 2,
    ("evaluator", "embed_dim"): 16,
    ("evaluator", "motion", "hidden"): 16,
    ("evaluator", "motion", "gru_hidden"): 16,
    ("evaluate", "splits"): ["train", "val", "test"],  # 6 clips: val/test alone may be empty
    ("grpo", "steps"): 1,
    ("grpo", "prompts_per_step"): 1,
    ("grpo", "num_generations"): 2,
    ("grpo", "num_iterations"): 1,
    ("grpo", "max_new_tokens"): 64,
    ("grpo", "workers"): 0,  # in-process physics: a spawned worker costs ~10 s of imports
    ("grpo", "eval", "splits"): ["train", "val", "test"],
    ("grpo", "eval", "max_prompts"): 1,
    ("grpo", "eval", "samples"): 1,
    ("evaluate", "repeats"): 2,
    ("evaluate", "mcap_prompts"): 1,
}


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    menagerie = shared_root() / "menagerie"
    if menagerie.is_dir():
        env.setdefault("MENAGERIE_ROOT", str(menagerie))
    env.setdefault("MUJOCO_GL", "egl")
    return env


def _copy_repo(dst: Path) -> None:
    files = subprocess.run(["git", "ls-files", "--cached", "--others", "--exclude-standard"],
                           cwd=REPO_ROOT, check=True, capture_output=True, text=True).stdout
    for rel in files.split():
        src = REPO_ROOT / rel
        if src.is_file() and not rel.startswith("tests/"):
            (dst / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dst / rel)


def _set(params: dict, key: tuple[str, ...], value) -> None:
    node = params
    for k in key[:-1]:
        node = node[k]
    node[key[-1]] = value


def _run(args: list[str], cwd: Path) -> str:
    res = subprocess.run(args, cwd=cwd, env=_env(), capture_output=True, text=True)
    assert res.returncode == 0, f"{args} failed:\n{res.stdout}\n{res.stderr}"
    return res.stdout + res.stderr


@pytest.mark.slow
def test_dvc_repro_end_to_end(tmp_path) -> None:
    """Every stage runs under dvc; rerun is a no-op; a no-effect ingest param reruns ingest only."""
    repo = tmp_path / "repo"
    repo.mkdir()
    _copy_repo(repo)
    params = yaml.safe_load((repo / "params.yaml").read_text())
    for key, value in SMOKE.items():
        _set(params, key, value)
    (repo / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    _run(["git", "init", "-q"], repo)
    _run(["git", "add", "-A"], repo)
    _run(["git", "-c", "user.email=t@t", "-c", "user.name=t", "commit", "-qm", "smoke"], repo)

    first = _run(["dvc", "repro"], repo)
    stages = yaml.safe_load((repo / "dvc.yaml").read_text())["stages"]
    for name in stages:
        assert f"Running stage '{name}'" in first, first
    assert (repo / "data" / "ingest" / "clips.parquet").exists()

    metrics = _run(["dvc", "metrics", "show"], repo)
    assert "reports/metrics.json" in metrics and "rows.ground_truth.fid.mean" in metrics, metrics
    results = (repo / "reports" / "results.md").read_text()
    assert "## Table 1" in results and "Physical reference (ground truth)" in results
    student = json.loads((repo / "reports" / "student.json").read_text())
    n_eval = len(student["clips"]["eval"])
    assert student["randomized"]["episodes_per_clip"] == 2 and n_eval >= 1
    assert all(r["episodes"] == 2 * n_eval for r in student["randomized"]["table"].values())
    assert "## Randomised: 2 episodes per clip" in (repo / "reports" / "student.md").read_text()

    second = _run(["dvc", "repro"], repo)
    assert "Running stage" not in second, second

    params["ingest"]["workers"] = 2  # same outputs, different params hash
    (repo / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    third = _run(["dvc", "repro"], repo)
    assert "Running stage 'ingest'" in third
    others = [s for s in stages if s != "ingest"]
    for name in others:
        assert f"Running stage '{name}'" not in third, third
