"""``lla bench tokenizer``: training windows/s and encode clips/s of the tokenizer on CPU.

Throughput does not depend on the values of the features, so the benchmark feeds random
features of the real widths (263 human, the robot's canonical width) through the configured
architecture; it needs no stage output. Each figure is the median of ``repeats`` timings.
"""

from __future__ import annotations

import statistics
import time
from argparse import Namespace

import numpy as np
import torch

from lla_tasks.tokenizer.config import TokenizerConfig

__all__ = ["bench_tokenizer", "bench_tokenizer_cli"]


def _robot_dim(robot: str) -> int:
    try:
        from lla_tasks.retarget.features import feature_dim
        from lla_tasks.robots import get_robot

        return feature_dim(get_robot(robot))
    except Exception:  # noqa: BLE001 - the benchmark only needs a plausible width
        return 110


def _median_rate(fn: object, units: int, repeats: int) -> dict:
    rates = []
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        fn()  # type: ignore[operator]
        rates.append(units / max(time.perf_counter() - t0, 1e-9))
    return {"median": statistics.median(rates), "min": min(rates), "max": max(rates)}


def bench_tokenizer(cfg: TokenizerConfig, repeats: int = 3, train_steps: int = 10,
                    clips: int = 32, clip_frames: int = 100) -> dict:
    """Time training steps and whole-clip encoding on the CPU.

    Args:
        cfg: Architecture, batch size and window (device is forced to CPU).
        repeats: Timings per figure (median reported with the range).
        train_steps: Optimiser steps per timing (after two warm-up steps).
        clips: Clips encoded per timing.
        clip_frames: Frames per encoded clip (20 fps; 100 = 5 s).

    Returns:
        ``train.windows_per_s`` (paired windows: both branches, cross terms included),
        ``encode.clips_per_s`` / ``frames_per_s`` (human encoder, ids only), threads, config.
    """
    from lla_tasks.tokenizer.data import Normalizer
    from lla_tasks.tokenizer.model import DualVQVAE
    from lla_tasks.tokenizer.tokens import Tokenizer
    from lla_tasks.tokenizer.train import compute_losses

    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    robot_dim = _robot_dim(cfg.robot)
    model = DualVQVAE(cfg, 263, robot_dim)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr)
    b, w = cfg.batch_size, cfg.window
    batch = {"human": torch.randn(b, w, 263), "robot": torch.randn(b, w, robot_dim),
             "mask": torch.ones(b, w), "paired": torch.ones(b, dtype=torch.bool)}

    def steps(n: int = train_steps) -> None:
        for _ in range(n):
            loss = compute_losses(model, batch, cfg, None)["loss"]
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()

    steps(2)
    train = _median_rate(steps, train_steps * b, repeats)
    norms = {"human": Normalizer(np.zeros(263, np.float32), np.ones(263, np.float32)),
             "robot": Normalizer(np.zeros(robot_dim, np.float32), np.ones(robot_dim, np.float32))}
    tok = Tokenizer(cfg, model.eval(), norms, torch.device("cpu"), {})
    feats = [np.random.default_rng(i).normal(size=(clip_frames, 263)).astype(np.float32)
             for i in range(clips)]

    def encode() -> None:
        for f in feats:
            tok.encode(f, "human")

    encode()
    enc = _median_rate(encode, clips, repeats)
    return {
        "stage": "tokenizer", "device": "cpu", "threads": torch.get_num_threads(),
        "train": {"windows_per_s": train["median"],
                  "windows_per_s_range": [train["min"], train["max"]],
                  "steps_per_s": train["median"] / b, "batch_size": b, "window": w},
        "encode": {"clips_per_s": enc["median"], "clips_per_s_range": [enc["min"], enc["max"]],
                   "frames_per_s": enc["median"] * clip_frames, "clip_frames": clip_frames},
        "model": {"width": cfg.width, "depth": cfg.depth, "quantizer": cfg.quantizer_layout(),
                  "parameters": sum(p.numel() for p in model.parameters())},
        "repeats": repeats,
    }


def bench_tokenizer_cli(args: Namespace) -> dict:
    """The ``lla bench tokenizer`` entry: the ``tokenizer`` block of ``--params`` + ``--set``."""
    from lla_tasks.config import from_mapping, load_params

    params = load_params(args.params, getattr(args, "overrides", []))
    cfg = from_mapping(TokenizerConfig, params.get("tokenizer", {}), "tokenizer")
    return bench_tokenizer(cfg, repeats=args.repeats)
