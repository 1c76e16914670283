#!/usr/bin/env python
"""One-GPU check of the three trainers' throughput; prints one JSON line.

Figures (each with the real model code, random inputs of the real widths, on CUDA when present):

- ``teacher.samples_per_s``: PPO rollout bookkeeping + update of the teacher's networks
  (``learner_rate`` of ``scripts/gpu_ppo_bench.py``: synthetic observations on the device, no
  physics), 4096 envs × 24 steps per iteration;
- ``tokenizer.windows_per_s``: optimiser steps of the dual VQ-VAE at the ``tokenizer`` block
  of ``params-paper.yaml`` (4 × 512 codes, width 512, batch 256 windows of 64 frames, paired:
  both branches and the cross terms);
- ``sft.tokens_per_s``: forward + backward + AdamW of a Qwen2.5-0.5B-shaped causal LM
  (random weights built from a config: nothing is downloaded), bfloat16 autocast, batch 16 ×
  512 tokens.

Without CUDA it says so (``"cuda": false``) and measures tiny sizes on the CPU, so the script
itself can be smoke-tested anywhere (``tests/test_gpu_check.py``). The whole run stays within
``--budget-s`` seconds of timed work plus start-up (default 360 s: under 8 minutes on one GPU).

Usage, from the repository root::

    python scripts/gpu_check.py                  # CUDA when available
    python scripts/gpu_check.py --budget-s 30    # a quick look
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections.abc import Callable
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from gpu_ppo_bench import learner_rate  # noqa: E402

REPO = Path(__file__).resolve().parents[1]

#: Per-device sizes: (teacher, tokenizer overrides, sft model + batch).
SIZES = {
    "cuda": {"teacher": {"num_envs": 4096, "num_steps_per_env": 24, "iterations": 3},
             "tokenizer": {},  # params-paper.yaml as it is
             "sft": {"hidden_size": 896, "num_layers": 24, "num_heads": 14, "num_kv_heads": 2,
                     "intermediate_size": 4864, "vocab_size": 151936, "batch": 16, "seq": 512}},
    "cpu": {"teacher": {"num_envs": 32, "num_steps_per_env": 4, "iterations": 1},
            "tokenizer": {"num_codebooks": 2, "codebook_size": 16, "code_dim": 8, "width": 16,
                          "depth": 1, "batch_size": 4, "window": 16},
            "sft": {"hidden_size": 32, "num_layers": 2, "num_heads": 2, "num_kv_heads": 1,
                    "intermediate_size": 64, "vocab_size": 512, "batch": 2, "seq": 32}},
}


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize()


def timed_rate(step: Callable[[], None], units: int, budget_s: float, device: torch.device,
               warmup: int = 2, max_steps: int = 200) -> dict:
    """Run ``step`` ``warmup`` times, then until ``budget_s`` is spent (at least 2 timed steps).

    Returns:
        ``per_s`` (``units`` per timed step / mean step time), ``steps``, ``seconds``.
    """
    for _ in range(warmup):
        step()
    _sync(device)
    t0, n = time.perf_counter(), 0
    while n < 2 or (time.perf_counter() - t0 < budget_s and n < max_steps):
        step()
        n += 1
        if n % 5 == 0:
            _sync(device)
    _sync(device)
    seconds = time.perf_counter() - t0
    return {"per_s": units * n / seconds, "steps": n, "seconds": round(seconds, 3)}


def teacher_rate(device: torch.device, sizes: dict) -> dict:
    """PPO samples/s of the teacher's learner (``gpu_ppo_bench.learner_rate``)."""
    from lla_tasks.config import from_mapping
    from lla_tasks.sim.config import TeacherConfig

    cfg = from_mapping(TeacherConfig, {"num_envs": sizes["num_envs"], "workers": 1,
                                       "num_steps_per_env": sizes["num_steps_per_env"],
                                       "device": device.type})
    out = learner_rate(cfg, str(device), sizes["iterations"])
    return {"samples_per_s": out["samples_per_s"], "num_envs": cfg.num_envs,
            "samples_per_iteration": out["samples_per_iteration"]}


def tokenizer_rate(device: torch.device, sizes: dict, budget_s: float) -> dict:
    """Training windows/s of the dual VQ-VAE (paired windows: every loss term)."""
    from lla_tasks.cli import stage_config
    from lla_tasks.tokenizer.model import DualVQVAE
    from lla_tasks.tokenizer.train import compute_losses

    over = [f"tokenizer.{k}={v}" for k, v in sizes.items()]
    cfg = stage_config("tokenizer", str(REPO / "params-paper.yaml"), over)
    torch.manual_seed(0)
    robot_dim = 110  # unitree_g1's canonical feature width
    model = DualVQVAE(cfg, 263, robot_dim).to(device).train()
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr)
    b, w = cfg.batch_size, cfg.window
    batch = {"human": torch.randn(b, w, 263, device=device),
             "robot": torch.randn(b, w, robot_dim, device=device),
             "mask": torch.ones(b, w, device=device),
             "paired": torch.ones(b, dtype=torch.bool, device=device)}

    def step() -> None:
        loss = compute_losses(model, batch, cfg, None)["loss"]
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    out = timed_rate(step, b, budget_s, device)
    return {"windows_per_s": out["per_s"], "steps": out["steps"], "batch_size": b, "window": w,
            "quantizer": list(cfg.quantizer_layout()), "width": cfg.width,
            "parameters": sum(p.numel() for p in model.parameters())}


def sft_rate(device: torch.device, sizes: dict, budget_s: float) -> dict:
    """Training tokens/s of a Qwen2-architecture causal LM (random weights)."""
    from transformers import Qwen2Config, Qwen2ForCausalLM

    cfg = Qwen2Config(vocab_size=sizes["vocab_size"], hidden_size=sizes["hidden_size"],
                      num_hidden_layers=sizes["num_layers"],
                      num_attention_heads=sizes["num_heads"],
                      num_key_value_heads=sizes["num_kv_heads"],
                      intermediate_size=sizes["intermediate_size"],
                      max_position_embeddings=max(1024, sizes["seq"]), tie_word_embeddings=True)
    torch.manual_seed(0)
    model = Qwen2ForCausalLM(cfg).to(device).train()
    opt = torch.optim.AdamW(model.parameters(), lr=2e-5)
    b, n = sizes["batch"], sizes["seq"]
    ids = torch.randint(0, cfg.vocab_size, (b, n), device=device)
    amp = torch.autocast("cuda", dtype=torch.bfloat16) if device.type == "cuda" else None

    def step() -> None:
        if amp is not None:
            with amp:
                loss = model(input_ids=ids, labels=ids).loss
        else:
            loss = model(input_ids=ids, labels=ids).loss
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    out = timed_rate(step, b * n, budget_s, device)
    return {"tokens_per_s": out["per_s"], "steps": out["steps"], "batch": b, "seq": n,
            "parameters": sum(p.numel() for p in model.parameters()),
            "dtype": "bfloat16-autocast" if amp is not None else "float32"}


def main(argv: list[str] | None = None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--budget-s", type=float, default=360.0,
                   help="timed seconds in all (split 1:1 between tokenizer and SFT after the "
                   "fixed teacher iterations); default %(default)s")
    p.add_argument("--cpu", action="store_true", help="tiny CPU sizes even when CUDA exists")
    args = p.parse_args(argv)
    cuda = torch.cuda.is_available() and not args.cpu
    device = torch.device("cuda" if cuda else "cpu")
    sizes = SIZES["cuda" if cuda else "cpu"]
    if not cuda:
        torch.set_num_threads(1)
    t0 = time.perf_counter()
    out: dict = {"cuda": cuda, "device": torch.cuda.get_device_name() if cuda else "cpu",
                 "torch": torch.__version__,
                 "note": "" if cuda else "no CUDA: tiny sizes on the CPU (a smoke test, not a "
                 "GPU figure)"}
    out["teacher"] = teacher_rate(device, sizes["teacher"])
    left = max(args.budget_s - (time.perf_counter() - t0), 2.0)
    out["tokenizer"] = tokenizer_rate(device, sizes["tokenizer"], left / 2)
    left = max(args.budget_s - (time.perf_counter() - t0), 1.0)
    out["sft"] = sft_rate(device, sizes["sft"], left)
    if cuda:
        out["max_memory_gib"] = round(torch.cuda.max_memory_allocated() / 2**30, 2)
    out["seconds"] = round(time.perf_counter() - t0, 1)
    print(json.dumps(out, sort_keys=True))
    return out


if __name__ == "__main__":
    main()
