"""Training loop of the dual-branch VQ-VAE, readable top to bottom (nanoGPT style).

Per step: draw B human windows (clip ∝ length, mirrored with ``mirror_prob``); the paired ones
also carry the robot window of the same frames. Encode both, quantise them together (one EMA
update of the shared codebooks per step), decode, and minimise

    L = L_intra + α·L_commit + β·L_cross
    L_intra = rec(D_h(q_h), m_h) + rec(D_r(q_r), m_r)            (robot term on paired windows)
    L_cross = rec(D_r(q_h), m_r) + rec(D_h(q_r), m_h)            (paired windows only)
    L_align = ||E_h(m_h) - E_r(m_r)||²                          (paired; weight γ, optional)
    rec(x̂, x) = smoothL1(x̂, x) + w_pos · smoothL1(position block)    (T2M-GPT)
                + w_root · smoothL1(root channels integrated into the trajectory)

on normalised features, masked on padded frames. Human-only windows only train the human
branch. Checkpoints carry their config and every RNG state, so a resumed run continues exactly.

Data-parallel (``torchrun``, :mod:`lla_tasks.distributed`): every rank draws the same global
batch of ``batch_size`` windows and keeps its shard of ``batch_size / W``; each loss term is
normalised by its *global* count (frames, paired frames, paired latent steps, quantised rows),
the quantiser's EMA statistics and the gradients are summed/averaged over ranks, so a step's
gradient and EMA update equal one process's on the same batch (up to summation order), and the
logged metrics are the global batch's. Not identical: the first step's k-means initialisation
and dead-code replacement draw their samples per rank. Rank 0 alone writes checkpoints and
``loss.csv``.
"""

from __future__ import annotations

import csv
import io
import logging
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import Tensor
from torch.nn import functional
from tqdm.auto import tqdm

from lla_tasks.config import to_mapping
from lla_tasks.distributed import DistContext, average_gradients, broadcast_module, params_digest
from lla_tasks.io.atomic import atomic_path, atomic_write_text
from lla_tasks.motion.humanml3d import feature_slices
from lla_tasks.tokenizer.config import TokenizerConfig
from lla_tasks.tokenizer.data import Batch, Normalizer, WindowSampler
from lla_tasks.tokenizer.model import DualVQVAE

__all__ = [
    "TrainState",
    "resolve_device",
    "masked_recon",
    "loss_blocks",
    "compute_losses",
    "lr_at",
    "train",
    "backward_step",
    "save_checkpoint",
    "CHECKPOINT",
    "LOSS_CSV",
]

log = logging.getLogger(__name__)

CHECKPOINT = "checkpoint.pt"
LOSS_CSV = "loss.csv"
#: Keys that do not change the training trajectory (a checkpoint of another value resumes).
_RESUME_IGNORED = {"resume", "log_every", "ckpt_every", "model_dir", "tokens_dir", "reports_dir",
                   "device", "threads", "heldout_splits", "eval_sources"}
LOSS_FIELDS = ("step", "lr", "loss", "intra_human", "intra_robot", "cross_robot_from_human",
               "cross_human_from_robot", "commit", "align", "perplexity", "paired_share", "seconds")


def resolve_device(name: str) -> torch.device:
    """``cpu``, ``cuda`` or ``auto`` (CUDA when available)."""
    if name == "auto":
        name = "cuda" if torch.cuda.is_available() else "cpu"
    return torch.device(name)


@dataclass
class TrainState:
    """Everything a step changes: the model, the optimiser, the RNGs and the loss history."""

    model: DualVQVAE
    optimizer: torch.optim.Optimizer
    rng: np.random.Generator
    step: int = 0
    history: list[dict[str, float]] = field(default_factory=list)
    seconds: float = 0.0


def masked_recon(pred: Tensor, target: Tensor, mask: Tensor,
                 extra: list[tuple[slice, float]], frames: Tensor | None = None) -> Tensor:
    """Smooth-L1 reconstruction of ``(B, T, D)`` normalised features over the real frames.

    Args:
        pred: Decoded ``(B, T', D)`` with ``T' >= T`` (extra padded frames are cropped).
        target: ``(B, T, D)``.
        mask: ``(B, T)`` 1 on real frames.
        extra: ``(columns, weight)`` blocks whose mean error is added with that weight
            (T2M-GPT adds 0.5 × the position block).
        frames: Denominator (default: the real frames of ``mask``; data-parallel: the global
            count divided by W, so that the mean over ranks is the global-batch mean).
    """
    pred = pred[:, : target.shape[1]]
    frames = mask.sum().clamp(min=1.0) if frames is None else frames.clamp(min=1e-12)
    err = functional.smooth_l1_loss(pred, target, reduction="none")  # (B, T, D)
    loss = (err.mean(-1) * mask).sum() / frames
    for cols, weight in extra:
        if weight > 0:
            loss = loss + weight * (err[..., cols].mean(-1) * mask).sum() / frames
    return loss


def loss_blocks(cfg: TokenizerConfig, robot_slices: dict[str, slice] | None
                ) -> dict[str, list[tuple[slice, float]]]:
    """Extra-weighted blocks per embodiment: positions (``position_weight``) and the root
    channels that get integrated into the trajectory (``root_weight``)."""
    human = feature_slices()
    out = {"human": [(human["ric"], cfg.position_weight),
                     (slice(0, human["root_y"].stop), cfg.root_weight)], "robot": []}
    if robot_slices:
        out["robot"] = [(robot_slices["key_body_pos"], cfg.position_weight),
                        (slice(robot_slices["root_height"].start, robot_slices["yaw_rate"].stop),
                         cfg.root_weight)]
    return out


def _perplexity(indices: Tensor, codebook_size: int, dist: DistContext | None = None) -> float:
    """Mean over codebooks of exp(entropy) of the code histogram of ``indices`` ``(..., N)``
    (histograms summed over ranks: the global batch's perplexity)."""
    flat = indices.reshape(-1, indices.shape[-1])
    counts = torch.stack([torch.bincount(flat[:, i], minlength=codebook_size)
                          for i in range(flat.shape[1])]).float()  # (N, K)
    if dist is not None:
        counts = dist.all_sum(counts)
    out = []
    for i in range(flat.shape[1]):
        p = counts[i]
        p = p / p.sum()
        out.append(torch.exp(-(p[p > 0] * p[p > 0].log()).sum()).item())
    return float(np.mean(out))


def _denominators(mask: Tensor, mask_r: Tensor, downsample: int, rows: int,
                  dist: DistContext | None) -> Tensor:
    """``(4,)`` real frames, paired real frames, paired latent steps and quantised rows: of
    this batch, or (data-parallel) of the global batch divided by W."""
    counts = torch.stack([mask.sum(), mask_r.sum(), mask_r[:, ::downsample].sum(),
                          mask.new_tensor(float(rows))])
    if dist is None or not dist.distributed:
        return counts
    return dist.all_sum(counts) / dist.world_size


def compute_losses(model: DualVQVAE, batch: dict[str, Tensor], cfg: TokenizerConfig,
                   robot_slices: dict[str, slice] | None, dist: DistContext | None = None
                   ) -> dict[str, Tensor]:
    """All loss terms of one batch (see the module docstring); ``loss`` is the total.

    Args:
        model: The model, in training mode (the quantiser updates its EMA codebooks).
        batch: ``human`` (B, W, 263), ``robot`` (B, W, D_r), ``mask`` (B, W), ``paired`` (B,).
        cfg: Loss weights.
        robot_slices: The robot feature blocks (for the extra weights), or None.
        dist: Data-parallel context: ``batch`` is this rank's shard and every term is
            normalised by the global count / W, so the terms' mean over ranks (and the
            averaged gradient) is the global batch's. None = one process.
    """
    blocks = loss_blocks(cfg, robot_slices)
    wh, wr = blocks["human"], blocks["robot"]
    x_h, mask, paired = batch["human"], batch["mask"], batch["paired"]
    x_r, mask_r = batch["robot"][paired], mask[paired]
    n_pair = int(paired.sum())
    z_h = model.encode(x_h, "human")  # (B, S, N·d)
    z = torch.cat([z_h, model.encode(x_r, "robot")]) if n_pair else z_h
    den = _denominators(mask, mask_r, model.downsample, len(z), dist)
    qout = model.quantizer(z)
    q_h, q_r = qout.quantized[: len(x_h)], qout.quantized[len(x_h):]
    zero = x_h.new_zeros(())
    # The quantiser's commitment is a mean over this batch's rows: rescale to the global mean.
    commit = qout.commitment if dist is None or not dist.distributed else \
        qout.commitment * (len(z) / den[3])
    terms = {"intra_human": masked_recon(model.decode(q_h, "human"), x_h, mask, wh, den[0]),
             "intra_robot": zero, "cross_robot_from_human": zero,
             "cross_human_from_robot": zero, "commit": commit}
    if n_pair:
        terms["intra_robot"] = masked_recon(model.decode(q_r, "robot"), x_r, mask_r, wr, den[1])
        if cfg.cross_loss and cfg.beta > 0:
            terms["cross_robot_from_human"] = masked_recon(
                model.decode(q_h[paired], "robot"), x_r, mask_r, wr, den[1])
            terms["cross_human_from_robot"] = masked_recon(
                model.decode(q_r, "human"), x_h[paired], mask_r, wh, den[1])
        steps = mask_r[:, :: model.downsample]  # (P, S): latent steps starting on a real frame
        gap = (z_h[paired] - z[len(x_h):]).square().mean(-1)  # (P, S)
        terms["align"] = (gap * steps).sum() / den[2].clamp(min=1e-12)
    else:
        terms["align"] = zero
    terms["loss"] = (terms["intra_human"] + terms["intra_robot"] + cfg.alpha * terms["commit"]
                     + cfg.beta * (terms["cross_robot_from_human"]
                                   + terms["cross_human_from_robot"])
                     + cfg.align_weight * terms["align"])
    terms["indices"] = qout.indices.detach()
    return terms


def lr_at(step: int, cfg: TokenizerConfig) -> float:
    """Linear warm-up, constant, then linear decay to 10% from ``lr_decay_start · steps``."""
    if cfg.warmup_steps and step < cfg.warmup_steps:
        return cfg.lr * (step + 1) / cfg.warmup_steps
    start = cfg.lr_decay_start * cfg.steps
    if step < start or cfg.steps <= start:
        return cfg.lr
    return cfg.lr * (1.0 - 0.9 * (step - start) / (cfg.steps - start))


def _to_tensors(batch: Batch, device: torch.device) -> dict[str, Tensor]:
    return {"human": torch.from_numpy(batch.human).to(device),
            "robot": torch.from_numpy(batch.robot).to(device),
            "mask": torch.from_numpy(batch.mask).to(device),
            "paired": torch.from_numpy(batch.paired).to(device)}


def backward_step(state: TrainState, sampler: WindowSampler, cfg: TokenizerConfig,
                  robot_slices: dict[str, slice] | None, dist: DistContext
                  ) -> tuple[dict[str, Tensor], dict[str, Tensor]]:
    """Draw the step's batch (this rank's shard), compute the losses, backpropagate and
    average the gradients over ranks; the optimiser step is the caller's.

    Returns:
        ``(terms, batch)``: the loss terms of :func:`compute_losses` and this rank's shard.
    """
    batch = _to_tensors(sampler.sample(cfg.batch_size, state.rng,
                                       keep=dist.shard(cfg.batch_size)), dist.device)
    terms = compute_losses(state.model, batch, cfg, robot_slices, dist)
    state.optimizer.zero_grad(set_to_none=True)
    terms["loss"].backward()
    average_gradients(state.model.parameters(), dist)
    return terms, batch


def _train_step(state: TrainState, sampler: WindowSampler, cfg: TokenizerConfig,
                robot_slices: dict[str, slice] | None, dist: DistContext) -> dict[str, float]:
    lr = lr_at(state.step, cfg)
    for group in state.optimizer.param_groups:
        group["lr"] = lr
    terms, batch = backward_step(state, sampler, cfg, robot_slices, dist)
    state.optimizer.step()
    state.step += 1
    row = {k: float(v.detach()) for k, v in terms.items() if k != "indices"}
    row["paired_share"] = float(batch["paired"].float().mean())
    row = dist.mean_floats(row)  # shards are equal in size: the global batch's values
    row.update(step=state.step, lr=lr,
               perplexity=_perplexity(terms["indices"], state.model.quantizer.codebook_size,
                                      dist))
    return row


def _fingerprint(cfg: TokenizerConfig) -> dict[str, Any]:
    return {k: v for k, v in to_mapping(cfg).items() if k not in _RESUME_IGNORED}


def save_checkpoint(path: Path, state: TrainState, cfg: TokenizerConfig,
                    extra: dict[str, Any]) -> None:
    """Write a resumable checkpoint atomically (config, weights, optimiser, RNGs, history)."""
    payload = {"config": to_mapping(cfg), "step": state.step, "model": state.model.state_dict(),
               "optimizer": state.optimizer.state_dict(), "rng": state.rng.bit_generator.state,
               "torch_rng": torch.get_rng_state(), "history": state.history,
               "seconds": state.seconds, **extra}
    with atomic_path(path) as tmp:
        torch.save(payload, tmp)


def _try_resume(path: Path, state: TrainState, cfg: TokenizerConfig) -> bool:
    if not (cfg.resume and path.exists()):
        return False
    ckpt = torch.load(path, map_location="cpu", weights_only=False)
    if {k: v for k, v in ckpt["config"].items() if k not in _RESUME_IGNORED} != _fingerprint(cfg):
        log.info("checkpoint %s has another config; training from scratch", path)
        return False
    state.model.load_state_dict(ckpt["model"])
    state.optimizer.load_state_dict(ckpt["optimizer"])
    state.rng.bit_generator.state = ckpt["rng"]
    torch.set_rng_state(ckpt["torch_rng"])
    state.step, state.history = int(ckpt["step"]), list(ckpt["history"])
    state.seconds = float(ckpt.get("seconds", 0.0))
    log.info("resumed from %s at step %d", path, state.step)
    return True


def write_loss_csv(path: Path, history: list[dict[str, float]]) -> None:
    """The loss curve: one row per ``log_every`` steps (columns :data:`LOSS_FIELDS`)."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=LOSS_FIELDS, extrasaction="ignore")
    writer.writeheader()
    for row in history:
        writer.writerow({k: (f"{row[k]:.6g}" if isinstance(row[k], float) else row[k])
                         for k in LOSS_FIELDS})
    atomic_write_text(path, buf.getvalue())


def train(cfg: TokenizerConfig, sampler: WindowSampler, human_dim: int, robot_dim: int,
          out_dir: Path, robot_slices: dict[str, slice] | None, extra: dict[str, Any],
          progress: bool = True, dist: DistContext | None = None) -> TrainState:
    """Train (or resume and finish training) a tokenizer; returns the final state.

    Every rank returns the same final weights; only rank 0 writes ``out_dir``.

    Args:
        cfg: The config (seed, budget, loss weights, architecture).
        sampler: Training windows.
        human_dim, robot_dim: Feature widths.
        out_dir: Folder of ``checkpoint.pt`` and ``loss.csv``.
        robot_slices: The robot feature blocks (extra loss weights), or None.
        extra: Saved into every checkpoint (normalisation, feature layout).
        progress: Show a tqdm bar (rank 0).
        dist: Data-parallel context (None = one process on ``cfg.device``).
    """
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    dist = dist or DistContext(device=resolve_device(cfg.device))
    dist.shard(cfg.batch_size)  # fail fast: the global batch must split evenly
    torch.manual_seed(cfg.seed)
    model = DualVQVAE(cfg, human_dim, robot_dim, sync_codebook=dist.distributed).to(dist.device)
    optimizer = torch.optim.AdamW(model.parameters(), lr=cfg.lr, betas=(0.9, 0.99),
                                  weight_decay=0.0)
    state = TrainState(model, optimizer, np.random.default_rng(cfg.seed))
    ckpt_path = Path(out_dir) / CHECKPOINT
    _try_resume(ckpt_path, state, cfg)
    broadcast_module(model, dist)  # identical start on every rank (resumed or fresh)
    model.train()
    bar = tqdm(total=cfg.steps, initial=state.step, desc="tokenizer",
               disable=not (progress and dist.is_main))
    t0 = time.perf_counter() - state.seconds
    while state.step < cfg.steps:
        row = _train_step(state, sampler, cfg, robot_slices, dist)
        state.seconds = time.perf_counter() - t0
        if state.step % cfg.log_every == 0 or state.step == cfg.steps:
            state.history.append({**row, "seconds": state.seconds})
            bar.set_postfix(loss=f"{row['loss']:.3f}", ppl=f"{row['perplexity']:.1f}")
        if state.step % cfg.ckpt_every == 0 and state.step < cfg.steps and dist.is_main:
            save_checkpoint(ckpt_path, state, cfg, extra)
        bar.update(1)
    bar.close()
    if dist.distributed:
        dist.check_same(params_digest(model), "tokenizer weights after training")
    if dist.is_main:
        save_checkpoint(ckpt_path, state, cfg, extra)
        write_loss_csv(Path(out_dir) / LOSS_CSV, state.history)
    dist.barrier()
    return state


def normalizer_payload(human: Normalizer, robot: Normalizer) -> dict[str, np.ndarray]:
    """The normalisation statistics as saved with the model."""
    return {"human_mean": human.mean, "human_std": human.std,
            "robot_mean": robot.mean, "robot_std": robot.std}
