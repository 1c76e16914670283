"""Contrastive training of φm and φt on the physical motion set (one loop, top to bottom).

Each step draws ``batch_size`` training clips, one random caption each and a random crop
(``crop_min_fraction``…1 of the motion, ≤ ``max_frames``, a multiple of 4), embeds both sides
and minimises either the symmetric InfoNCE loss on cosine logits / temperature (CLIP) or the
margin loss of Guo et al. 2022 (matched pairs pulled together, mismatched pairs pushed beyond
``margin``). Pairs whose captions are the same string are not used as negatives.
Every ``log_every`` steps a history row records the training loss and, on the validation
clips, the loss and R-Precision (pool = min(32, clips)).
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

import numpy as np
import torch
from torch import nn

from lla_tasks.evaluate.config import EvaluatorConfig
from lla_tasks.evaluate.data import MotionClip, MotionSet
from lla_tasks.evaluate.metrics import r_precision
from lla_tasks.evaluate.model import Evaluator, pad_batch, usable_length
from lla_tasks.evaluate.text_encoder import SentenceBackbone

__all__ = [
    "STD_FLOOR",
    "feature_normalizer",
    "random_crop",
    "info_nce",
    "margin_loss",
    "contrastive_loss",
    "validation_figures",
    "train_evaluator",
]

log = logging.getLogger(__name__)

STD_FLOOR = 0.01
"""Smallest per-dimension std of the normaliser: near-constant dims (gravity, contacts of a
never-lifting foot) must not be blown up into noise."""


def feature_normalizer(clips: Sequence[MotionClip]) -> tuple[np.ndarray, np.ndarray]:
    """Per-dimension mean and std ``(D,)`` over every frame of ``clips`` (std ≥ STD_FLOOR)."""
    frames = np.concatenate([c.features for c in clips]).astype(np.float64)  # (ΣT, D)
    return frames.mean(0).astype(np.float32), np.maximum(frames.std(0), STD_FLOOR).astype(
        np.float32)


def random_crop(x: np.ndarray, rng: np.random.Generator, min_fraction: float,
                max_frames: int) -> np.ndarray:
    """A random window of ``x (T, D)``: length in [min_fraction·T, T] (≤ max_frames, ×4)."""
    lo = max(4, int(np.ceil(min_fraction * len(x))))
    n = usable_length(int(rng.integers(lo, max(lo, len(x)) + 1)), max_frames)
    n = min(n, len(x) // 4 * 4)
    start = int(rng.integers(0, len(x) - n + 1))
    return x[start:start + n]


def _negatives_mask(texts: Sequence[str], device: torch.device) -> torch.Tensor:
    """``(B, B)`` bool: True where pair (i, j) may serve as a negative (different caption)."""
    ids = {t: k for k, t in enumerate(dict.fromkeys(texts))}
    code = torch.tensor([ids[t] for t in texts], device=device)
    return code[:, None] != code[None, :]


def info_nce(m: torch.Tensor, t: torch.Tensor, temperature: float,
             negatives: torch.Tensor) -> torch.Tensor:
    """Symmetric InfoNCE of unit embeddings ``(B, E)``; ``negatives`` ``(B, B)`` bool."""
    logits = m @ t.T / temperature  # (B, B)
    eye = torch.eye(len(m), dtype=torch.bool, device=m.device)
    logits = logits.masked_fill(~(negatives | eye), float("-inf"))
    target = torch.arange(len(m), device=m.device)
    return 0.5 * (nn.functional.cross_entropy(logits, target)
                  + nn.functional.cross_entropy(logits.T, target))


def margin_loss(m: torch.Tensor, t: torch.Tensor, margin: float,
                negatives: torch.Tensor) -> torch.Tensor:
    """Guo et al.'s contrastive loss: ``d²`` on matched pairs, ``max(0, margin − d)²`` on the
    negatives, each term averaged over its pairs."""
    d = torch.cdist(m, t)  # (B, B)
    pos = torch.diagonal(d).pow(2).mean()
    neg = torch.clamp(margin - d[negatives], min=0).pow(2)
    return pos + (neg.mean() if neg.numel() else d.new_zeros(()))


def contrastive_loss(m: torch.Tensor, t: torch.Tensor, texts: Sequence[str],
                     cfg: EvaluatorConfig) -> torch.Tensor:
    """The configured loss of a batch of matching embeddings and their caption strings."""
    neg = _negatives_mask(texts, m.device)
    if cfg.loss == "margin":
        return margin_loss(m, t, cfg.margin, neg)
    return info_nce(m, t, cfg.temperature, neg)


def _batch(ev: Evaluator, clips: Sequence[MotionClip], rng: np.random.Generator,
           crop: bool) -> tuple[torch.Tensor, torch.Tensor, list[str]]:
    """Embed one batch: random caption each, random crop when ``crop`` (else the start)."""
    cfg = ev.cfg
    motions, texts = [], []
    for c in clips:
        x = ev.normalize(c.features)
        x = (random_crop(x, rng, cfg.crop_min_fraction, cfg.data.max_frames) if crop
             else x[: usable_length(len(x), cfg.data.max_frames)])
        motions.append(x)
        texts.append(c.texts[int(rng.integers(len(c.texts)))])
    x, lengths = pad_batch(motions, ev.device)
    m = ev.motion(x, lengths)
    t = ev.text(torch.as_tensor(ev.backbone_vectors(texts), device=ev.device))
    return m, t, texts


@torch.no_grad()
def validation_figures(ev: Evaluator, clips: Sequence[MotionClip], seed: int = 0) -> dict:
    """Loss and R-Precision top-1/2/3 (pool min(32, N)) of ``clips`` (first caption each)."""
    if len(clips) < 2:
        return {}
    ev.motion.eval()
    ev.text.eval()
    rng = np.random.default_rng(seed)
    m, t, texts = _batch(ev, clips, rng, crop=False)
    loss = float(contrastive_loss(m, t, texts, ev.cfg))
    pool = min(32, len(clips))
    top = r_precision(m.cpu().numpy(), t.cpu().numpy(), pool, min(3, pool), rng)
    return {"val_loss": loss, "val_pool": pool,
            **{f"val_top{k + 1}": float(v) for k, v in enumerate(top)}}


def train_evaluator(cfg: EvaluatorConfig, train: MotionSet, val: MotionSet | None,
                    backbone: SentenceBackbone) -> tuple[Evaluator, list[dict]]:
    """Train φm and φt on ``train``; returns the evaluator (eval mode) and the history rows.

    Args:
        cfg: The evaluator config (sizes, loss, steps, seed, device).
        train: Training clips (at least 2).
        val: Validation clips for the history (optional).
        backbone: The frozen sentence-embedding backbone.
    """
    if len(train) < 2:
        raise ValueError(f"need at least 2 training clips, got {len(train)}")
    torch.manual_seed(cfg.seed)
    rng = np.random.default_rng(cfg.seed)
    mean, std = feature_normalizer(train.clips)
    ev = Evaluator(cfg, train.feature_dim, mean, std, backbone, cfg.device)
    ev.backbone_vectors([t for c in train.clips for t in c.texts])  # cache all captions once
    params = list(ev.motion.parameters()) + list(ev.text.parameters())
    opt = torch.optim.AdamW(params, lr=cfg.lr, weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=cfg.steps, eta_min=cfg.lr * 0.05)
    history: list[dict] = []
    running: list[float] = []
    bsz = min(cfg.batch_size, len(train))
    for step in range(1, cfg.steps + 1):
        ev.motion.train()
        ev.text.train()
        idx = rng.choice(len(train), bsz, replace=False)
        m, t, texts = _batch(ev, [train.clips[i] for i in idx], rng, crop=True)
        loss = contrastive_loss(m, t, texts, cfg)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        nn.utils.clip_grad_norm_(params, 1.0)
        opt.step()
        sched.step()
        running.append(loss.item())
        if step % cfg.log_every == 0 or step == cfg.steps:
            row = {"step": step, "train_loss": float(np.mean(running)),
                   **(validation_figures(ev, val.clips, cfg.seed) if val is not None else {})}
            history.append(row)
            log.info("evaluator step %d: %s", step, {k: round(v, 4) for k, v in row.items()})
            running = []
    ev.motion.eval()
    ev.text.eval()
    return ev, history
