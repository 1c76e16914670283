"""The SFT loop: a plain, readable PyTorch loop (AdamW, warm-up + cosine, response-only loss,
plus the grammar loss of :mod:`lla_tasks.lla.grammar_loss` when `grammar_loss_weight` > 0).

Why not TRL's ``SFTTrainer``: measured with the same model (0.42 M parameters), data (216
examples), batch (16) and thread (1, on the shared 2-core machine), 30 steps: TRL 1.16 took
1.23 s/step, this loop 0.64 s/step (TRL also logs entropy and token accuracy every step and pads
batches randomly; this loop buckets by length). The loop is also what we need and no more:
held-out loss on our schedule, the curve we plot, bit-exact resume.

Layout under ``out_dir``::

    checkpoint/   resumable: model + tokenizer (save_pretrained) + trainer_state.pt + state.json
    model/        final: model + tokenizer + sft_config.yaml + lla.json (N, K, prompt settings)

Both folders are written to a temporary sibling and renamed into place (never partial). A run
resumes from ``checkpoint/`` when its ``state.json`` carries the same config fingerprint.

Data-parallel (``torchrun``, :mod:`lla_tasks.distributed`): the model is wrapped in DDP; every
rank builds the same global batch of ``batch_size`` examples (same seeded order, same motion
noise) and runs its contiguous shard of about ``batch_size / W`` rows (the last, shorter batch
of an epoch splits near-evenly; the shards need not be equal); the loss is the sum of the
shard's response-token NLL over the *global* token count (``num_items_in_batch``), so DDP's
averaged gradient equals one process's gradient on the same batch (up to summation order), and
the gradient clipping, the optimiser step and the weights stay identical on every rank. The
logged train loss is the global batch's; held-out losses are summed over ranks' shares of the
evaluation sets. Rank 0 alone writes ``checkpoint/`` and ``model/``. Not identical: float
rounding (reduction order, kernels on smaller batches).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import math
import os
import shutil
import tempfile
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import yaml

from lla_tasks.config import to_mapping
from lla_tasks.distributed import DistContext, params_digest, wrap_ddp
from lla_tasks.io.atomic import TMP_PREFIX, atomic_write_json, atomic_write_text
from lla_tasks.lla.config import SftConfig
from lla_tasks.lla.data import MotionNoise, collate
from lla_tasks.lla.grammar_loss import GrammarTable, grammar_loss

__all__ = [
    "Encoded",
    "TrainResult",
    "resolve_device",
    "config_fingerprint",
    "atomic_dir",
    "save_model_dir",
    "read_checkpoint_state",
    "epoch_batches",
    "batch_indices",
    "lr_factor",
    "evaluate_loss",
    "shard_batch",
    "train_sft",
]

log = logging.getLogger(__name__)

Encoded = tuple[list[int], list[int]]
"""``(input_ids, labels)`` of one example (labels ``-100`` on the prompt)."""

CHECKPOINT, FINAL = "checkpoint", "model"
_NOT_TRAJECTORY = ("generation", "eval_every", "checkpoint_every", "eval_max_prompts",
                   "eval_samples", "constrained", "reports_dir", "out_dir", "threads", "device")


@dataclass
class TrainResult:
    """What the loop returns."""

    model: Any
    tokenizer: Any
    step: int
    """Optimiser steps done (``cfg.steps`` unless interrupted)."""
    resumed_from: int
    """Step the run resumed from (0 = fresh)."""
    seconds: float
    """Wall time of this run's steps (excluding evaluation)."""
    history: list[dict] = field(default_factory=list)
    """Loss-curve rows: step, lr, train_loss, train_eval_loss, heldout_loss, seconds."""


def resolve_device(name: str) -> torch.device:
    """``auto`` → CUDA when available, else CPU."""
    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    return torch.device(name)


def config_fingerprint(cfg: SftConfig) -> str:
    """Hash of the settings that change the training trajectory (not the reporting cadence,
    evaluation or generation settings: changing those reuses a finished checkpoint)."""
    keep = {k: v for k, v in to_mapping(cfg).items() if k not in _NOT_TRAJECTORY}
    text = json.dumps(keep, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@contextlib.contextmanager
def atomic_dir(path: str | Path) -> Iterator[Path]:
    """Yield an empty temporary folder next to ``path``; on success it replaces ``path``.

    The old folder is moved aside, the new one renamed in, then the old one removed, so
    ``path`` is never partially written (it is briefly absent between the two renames).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f"{TMP_PREFIX}{path.name}.", dir=path.parent))
    try:
        yield tmp
        old = None
        if path.exists():
            old = path.with_name(f"{TMP_PREFIX}{path.name}.old.{os.getpid()}")
            os.replace(path, old)
        os.replace(tmp, path)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)


def save_model_dir(folder: Path, model: Any, tokenizer: Any, cfg: SftConfig, meta: dict) -> None:
    """``save_pretrained`` model + tokenizer, the resolved config and ``lla.json``."""
    model.save_pretrained(folder)
    tokenizer.save_pretrained(folder)
    atomic_write_text(folder / "sft_config.yaml", yaml.safe_dump(to_mapping(cfg), sort_keys=False))
    atomic_write_json(folder / "lla.json", meta)


def read_checkpoint_state(out_dir: str | Path) -> dict | None:
    """``checkpoint/state.json`` of ``out_dir`` (None when there is no complete checkpoint)."""
    path = Path(out_dir) / CHECKPOINT / "state.json"
    return json.loads(path.read_text()) if path.exists() else None


BUCKET = 8
"""Batches per length bucket: examples of a bucket are sorted by length before batching."""


def epoch_batches(epoch: int, lengths: np.ndarray, batch_size: int, seed: int
                  ) -> list[np.ndarray]:
    """The batches (example indices) of one epoch, a fixed function of ``(seed, epoch)``.

    A seeded permutation is cut into buckets of ``BUCKET`` batches; each bucket is sorted by
    example length (a third fewer padded tokens on the default data: 1.08× the real tokens
    instead of 1.59× for random batches of 16), cut
    into batches, and its batches shuffled. A resumed run therefore sees exactly the batches
    of an uninterrupted one.
    """
    rng = np.random.default_rng([seed, epoch])
    perm = rng.permutation(len(lengths))
    batches: list[np.ndarray] = []
    for lo in range(0, len(perm), batch_size * BUCKET):
        part = perm[lo:lo + batch_size * BUCKET]
        part = part[np.argsort(lengths[part], kind="stable")]
        chunk = [part[i:i + batch_size] for i in range(0, len(part), batch_size)]
        batches += [chunk[j] for j in rng.permutation(len(chunk))]
    return batches


def batch_indices(step: int, lengths: np.ndarray, batch_size: int, seed: int) -> np.ndarray:
    """Example indices of optimiser step ``step`` (0-based); see :func:`epoch_batches`."""
    per_epoch = len(epoch_batches(0, lengths, batch_size, seed))
    epoch, k = divmod(step, per_epoch)
    return epoch_batches(epoch, lengths, batch_size, seed)[k]


def lr_factor(step: int, warmup: int, total: int) -> float:
    """Linear warm-up to 1, then cosine decay to 0.1 at ``total``."""
    if step < warmup:
        return (step + 1) / warmup
    t = min(1.0, (step - warmup) / max(1, total - warmup))
    return 0.1 + 0.9 * 0.5 * (1.0 + math.cos(math.pi * t))


@torch.no_grad()
def evaluate_loss(model: Any, data: Sequence[Encoded], pad_id: int, device: torch.device,
                  batch_size: int = 32, dist: DistContext | None = None) -> float:
    """Mean next-token NLL per response token over ``data`` (nan when empty).

    Data-parallel: each rank scores every W-th example and the sums are added over ranks
    (the same mean as one process, up to summation order).
    """
    if not data:
        return float("nan")
    if dist is not None and dist.distributed:
        total, count = _nll_sum(model, data[dist.rank::dist.world_size], pad_id, device,
                                batch_size)
        sums = dist.all_sum(torch.tensor([total, count], dtype=torch.float64,
                                         device=dist.device)).tolist()
        return sums[0] / max(sums[1], 1)
    total, count = _nll_sum(model, data, pad_id, device, batch_size)
    return total / max(count, 1)


def _nll_sum(model: Any, data: Sequence[Encoded], pad_id: int, device: torch.device,
             batch_size: int) -> tuple[float, int]:
    """Summed next-token NLL of the response tokens of ``data`` and their count."""
    model.eval()
    total, count = 0.0, 0
    for lo in range(0, len(data), batch_size):
        batch = {k: v.to(device) for k, v in collate(data[lo:lo + batch_size], pad_id).items()}
        logits = model(input_ids=batch["input_ids"],
                       attention_mask=batch["attention_mask"]).logits[:, :-1]
        labels = batch["labels"][:, 1:]
        nll = torch.nn.functional.cross_entropy(logits.reshape(-1, logits.shape[-1]).float(),
                                                labels.reshape(-1), ignore_index=-100,
                                                reduction="sum")
        total += float(nll)
        count += int((labels != -100).sum())
    model.train()
    return total, count


def shard_batch(batch: dict[str, torch.Tensor], dist: DistContext) -> dict[str, torch.Tensor]:
    """This rank's rows of a right-padded global batch, with the response-token count.

    Rows are a contiguous, near-equal shard (:meth:`~lla_tasks.distributed.DistContext.shard`
    with ``even=False``; exact either way, because the denominator is global); columns
    past the shard's longest example are dropped (right padding, causal attention: the kept
    logits do not change). Adds ``num_items_in_batch`` = (global next-token targets) / W, the
    loss denominator that makes the mean over ranks the global-batch mean.
    """
    global_items = int((batch["labels"][:, 1:] != -100).sum())
    rows = dist.shard(len(batch["input_ids"]), "examples in a batch", even=False)
    out = {k: v[rows] for k, v in batch.items()}
    width = max(int(out["attention_mask"].sum(1).max()), 1)
    out = {k: v[:, :width] for k, v in out.items()}
    out["num_items_in_batch"] = torch.tensor(global_items / dist.world_size,
                                             dtype=torch.float32)
    return out


def _save_checkpoint(out_dir: Path, model: Any, tokenizer: Any, opt: torch.optim.Optimizer,
                     cfg: SftConfig, step: int, history: list[dict], meta: dict) -> None:
    with atomic_dir(out_dir / CHECKPOINT) as tmp:
        save_model_dir(tmp, model, tokenizer, cfg, meta)
        torch.save({"optimizer": opt.state_dict(), "history": history}, tmp / "trainer_state.pt")
        atomic_write_json(tmp / "state.json", {"step": step, "fingerprint":
                                               config_fingerprint(cfg)})


def _load_trainer_state(out_dir: Path, opt: torch.optim.Optimizer) -> list[dict]:
    state = torch.load(out_dir / CHECKPOINT / "trainer_state.pt", map_location="cpu",
                       weights_only=False)
    opt.load_state_dict(state["optimizer"])
    return list(state["history"])


def _curve_row(step: int, lr: float, losses: list[float], model: Any, train_eval: Sequence[Encoded],
               heldout: Sequence[Encoded], pad_id: int, dist: DistContext, seconds: float
               ) -> dict:
    train_loss = dist.mean_floats({"x": float(np.mean(losses))})["x"] if losses else float("nan")
    device = dist.device
    row = {"step": step, "lr": lr, "train_loss": train_loss,
           "train_eval_loss": evaluate_loss(model, train_eval, pad_id, device, dist=dist),
           "heldout_loss": evaluate_loss(model, heldout, pad_id, device, dist=dist),
           "seconds": round(seconds, 2)}
    log.info("sft step %d: train %.3f (eval %.3f), held-out %.3f", step, row["train_loss"],
             row["train_eval_loss"], row["heldout_loss"])
    return row


def _global_batch(step: int, train: Sequence[Encoded], lengths: np.ndarray, cfg: SftConfig,
                  pad: int, noise: MotionNoise | None) -> dict[str, torch.Tensor]:
    """The whole batch of optimiser step ``step`` (CPU), motion noise applied."""
    idx = batch_indices(step, lengths, cfg.batch_size, cfg.seed)
    batch = collate([train[i] for i in idx], pad)
    if noise is not None:
        gen = torch.Generator().manual_seed(cfg.seed * 1_000_003 + step)
        batch["input_ids"] = noise(batch["input_ids"], gen)
    return batch


def backward_step(net: Any, batch: dict[str, torch.Tensor], dist: DistContext,
                  grammar: GrammarTable | None = None, grammar_weight: float = 0.0) -> float:
    """Forward + backward of this rank's shard of a global ``batch``; returns its NLL.

    ``net`` is the DDP-wrapped model under torchrun (gradients averaged in ``backward``), the
    model itself on one process. With ``grammar`` and ``grammar_weight`` > 0 the loss adds
    ``grammar_weight`` × :func:`~lla_tasks.lla.grammar_loss.grammar_loss` over the same
    denominator as the NLL (so DDP stays exact); the returned figure is the NLL alone.
    """
    shard = {k: v.to(dist.device) for k, v in shard_batch(batch, dist).items()}
    out = net(**shard)
    loss = out.loss
    if grammar is not None and grammar_weight > 0:
        loss = loss + grammar_weight * grammar_loss(out.logits, shard["labels"], grammar,
                                                    shard["num_items_in_batch"])
    loss.backward()
    return float(out.loss.detach())


def train_sft(cfg: SftConfig, model: Any, tokenizer: Any, train: Sequence[Encoded],
              heldout: Sequence[Encoded], meta: dict, resume_step: int = 0,
              progress: bool = True, noise: MotionNoise | None = None,
              dist: DistContext | None = None, grammar: GrammarTable | None = None
              ) -> TrainResult:
    """Run (or continue) SFT; checkpoints under ``cfg.out_dir``, final model in ``model/``.

    Every rank returns the same final weights; only rank 0 writes ``cfg.out_dir``.

    Args:
        cfg: The SFT settings.
        model, tokenizer: Base model (extended) or the checkpoint's, when resuming.
        train, heldout: Encoded examples.
        meta: Written to ``lla.json`` (N, K, …).
        resume_step: Step of the checkpoint ``model`` came from (its optimiser state is loaded).
        progress: Show a tqdm bar.
        noise: Motion-token input noise (None = plain SFT); seeded per step.
        dist: Data-parallel context (None = one process on ``cfg.device``).
        grammar: Response grammar for the grammar loss (weight ``cfg.grammar_loss_weight``;
            None = NLL only).
    """
    from tqdm import tqdm

    dist = dist or DistContext(device=resolve_device(cfg.device))
    # Fail fast: every batch (the epoch's last one is len(train) % batch_size) needs W rows.
    dist.shard(min(cfg.batch_size, len(train) % cfg.batch_size or cfg.batch_size),
               "smallest batch (train examples % batch_size)", even=False)
    out_dir, pad = Path(cfg.out_dir), tokenizer.pad_token_id
    model.to(dist.device).train()
    net = wrap_ddp(model, dist)  # DDP broadcasts rank 0's weights here
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, betas=(0.9, 0.95),
                            weight_decay=cfg.weight_decay)
    history = _load_trainer_state(out_dir, opt) if resume_step else []
    sub = np.random.default_rng(cfg.seed).permutation(len(train))[:64]
    train_eval = [train[i] for i in sorted(sub)]
    if not history:
        history.append(_curve_row(0, 0.0, [], model, train_eval, heldout, pad, dist, 0.0))
    seconds, losses = 0.0, []
    lengths = np.array([len(ids) for ids, _ in train])
    base_seconds = history[-1]["seconds"] if resume_step else 0.0
    for step in tqdm(range(resume_step, cfg.steps), desc="sft",
                     disable=not (progress and dist.is_main), initial=resume_step,
                     total=cfg.steps):
        t0 = time.perf_counter()
        lr = cfg.lr * lr_factor(step, cfg.warmup_steps, cfg.steps)
        for g in opt.param_groups:
            g["lr"] = lr
        opt.zero_grad(set_to_none=True)
        losses.append(backward_step(net, _global_batch(step, train, lengths, cfg, pad, noise),
                                    dist, grammar, cfg.grammar_loss_weight))
        torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
        opt.step()
        seconds += time.perf_counter() - t0
        done = step + 1
        if done % cfg.eval_every == 0 or done == cfg.steps:
            history.append(_curve_row(done, lr, losses, model, train_eval, heldout, pad, dist,
                                      base_seconds + seconds))
            losses = []
        if (done % cfg.checkpoint_every == 0 or done == cfg.steps) and dist.is_main:
            _save_checkpoint(out_dir, model, tokenizer, opt, cfg, done, history, meta)
    if dist.distributed:
        dist.check_same(params_digest(model), "SFT weights after training")
    if dist.is_main:
        with atomic_dir(out_dir / FINAL) as tmp:
            save_model_dir(tmp, model, tokenizer, cfg, {**meta, "step": cfg.steps})
    dist.barrier()
    return TrainResult(model, tokenizer, cfg.steps, resume_step, seconds, history)
