#!/usr/bin/env python
"""Wall time of ``lla tokenizer`` and ``lla sft`` with 1 process and with ``--nproc 2`` (gloo,
CPU) on the same small data; prints one JSON line.

The data: ``--clips`` embedded synthetic clips ingested for real, robot features a fixed random
map of the human features in the G1's 110-d layout (as the tests do; the retargeter is not
needed to time training). SFT trains on the tokens of the one-process tokenizer run. Each
process uses one thread, so ``--nproc 2`` needs two free cores to show a speed-up.

    python scripts/ddp_cpu_timing.py --out /tmp/ddp_timing
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import yaml


def make_data(root: Path, clips: int) -> None:
    from lla_tasks.config import from_mapping
    from lla_tasks.io.clip_store import load_clip_features, read_clip_table
    from lla_tasks.stages.ingest import IngestConfig, run

    run(from_mapping(IngestConfig, {"out_dir": str(root / "ingest"),
                                    "synthetic": {"num_clips": clips}}))
    proj = np.random.default_rng(0).normal(size=(263, 110)).astype(np.float32) / np.sqrt(263)
    out = root / "retarget" / "unitree_g1" / "features"
    out.mkdir(parents=True, exist_ok=True)
    for rec in read_clip_table(root / "ingest"):
        f = load_clip_features(root / "ingest", rec.clip_id)
        np.save(out / f"{rec.clip_id}.npy", np.tanh(np.concatenate([f, f[-1:]]) @ proj))


def params(root: Path, name: str, tok_steps: int, sft_steps: int) -> Path:
    blocks = {
        "tokenizer": {"ingest_dir": str(root / "ingest"), "retarget_dir": str(root / "retarget"),
                      "filter_dir": str(root / "filter"), "model_dir": str(root / name / "tok"),
                      "tokens_dir": str(root / name / "tokens"),
                      "reports_dir": str(root / name / "reports"), "steps": tok_steps,
                      "batch_size": 32, "device": "cpu", "threads": 1, "resume": False,
                      "log_every": 25, "ckpt_every": 10 * tok_steps},
        "sft": {"ingest_dir": str(root / "ingest"), "tokens_dir": str(root / "w1" / "tokens"),
                "annotate_dir": str(root / "none"), "tokenizer_model_dir": str(root / "w1" / "tok"),
                "out_dir": str(root / name / "sft"), "reports_dir": str(root / name / "reports"),
                "steps": sft_steps, "batch_size": 16, "warmup_steps": 10, "eval_every": sft_steps,
                "checkpoint_every": sft_steps, "eval_max_prompts": 2, "eval_samples": 1,
                "device": "cpu", "threads": 1},
    }
    path = root / f"{name}.yaml"
    path.write_text(yaml.safe_dump(blocks))
    return path


def timed(cmd: list[str]) -> float:
    env = {**os.environ, "OMP_NUM_THREADS": "1", "HF_HUB_OFFLINE": "1"}
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return round(time.perf_counter() - t0, 1)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--out", default="/tmp/ddp_timing")
    p.add_argument("--clips", type=int, default=24)
    p.add_argument("--tokenizer-steps", type=int, default=150)
    p.add_argument("--sft-steps", type=int, default=60)
    args = p.parse_args()
    root = Path(args.out)
    make_data(root, args.clips)
    lla = [sys.executable, "-m", "lla_tasks.cli"]
    out: dict = {"cpu_count": os.cpu_count(), "note": "shared, noisy machine; 1 thread/process"}
    for stage in ("tokenizer", "sft"):
        for name, extra in (("w1", []), ("w2", ["--nproc", "2"])):
            cfg = params(root, name, args.tokenizer_steps, args.sft_steps)
            out[f"{stage}_{name}_s"] = timed([*lla, stage, "--params", str(cfg), *extra])
    for stage in ("tokenizer", "sft"):
        rep = json.loads((root / "w2" / "reports" / f"{stage}.json").read_text())
        out[f"{stage}_w2_train_seconds"] = rep["training"].get(
            "seconds", rep["training"].get("train_seconds"))
        rep1 = json.loads((root / "w1" / "reports" / f"{stage}.json").read_text())
        out[f"{stage}_w1_train_seconds"] = rep1["training"].get(
            "seconds", rep1["training"].get("train_seconds"))
    print(json.dumps(out, sort_keys=True))


if __name__ == "__main__":
    main()
