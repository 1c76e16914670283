"""``TokenizerConfig``: the ``tokenizer`` block of params.yaml, validated before any model is built.

Defaults are the small embedded run (synthetic data, 2 CPU cores, about three minutes); every
default says where it comes from. T2M-GPT / MoMask values are in REFERENCE_RECIPES.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

__all__ = ["TokenizerConfig", "MAX_SINGLE_CODEBOOK"]

#: Largest single codebook the "one codebook of equal bits" ablation may build (its EMA update
#: holds a (positions, codes) one-hot matrix per step); above it, set ``single_codebook_size``.
MAX_SINGLE_CODEBOOK = 16384


@dataclass(frozen=True)
class TokenizerConfig:
    """The ``tokenizer`` block of params.yaml (paper section 3.1)."""

    ingest_dir: str = "data/ingest"
    """Ingest output (clip table + human HumanML3D-263 features at 20 fps)."""
    retarget_dir: str = "data/retarget"
    """Retarget output; robot features are read from ``<retarget_dir>/<robot>/features/``."""
    filter_dir: str = "data/filter"
    """Filter output; ``<filter_dir>/<robot>/executable.parquet`` (when present) limits the
    paired clips to the executable ones. Absent: every retargeted clip counts as paired."""
    robot: str = "unitree_g1"
    """Registered robot name (``lla_tasks.robots``)."""
    model_dir: str = "models/tokenizer"
    """Where the model, its resolved config, normalisation stats and loss curve go."""
    tokens_dir: str = "data/tokens"
    """Where the exported token sequences (ids + ``<cb{i}_{j}>`` text) go."""
    reports_dir: str = "reports"
    """Where ``tokenizer.json`` / ``tokenizer.md`` and their plots go."""

    num_codebooks: int = 2
    """N: sub-blocks of every latent step, one codebook each (implicit partitioning). 2 × 128
    codes = 14 bits per step, so the "one codebook of equal bits" ablation (128² = 16384 codes)
    stays buildable; 4 × 64 (24 bits) measured only slightly better at equal steps."""
    codebook_size: int = 128
    """K: codes per sub-codebook (T2M-GPT: 512 in one codebook)."""
    code_dim: int = 32
    """d: width of one sub-block; the latent step is N·d wide."""
    width: int = 64
    """Channels of the convolutional encoders/decoders (T2M-GPT: 512; CPU-sized: ~0.15 s per
    step on 2 cores)."""
    depth: int = 2
    """Residual blocks per resolution level (T2M-GPT: 3)."""
    dilation_growth: int = 3
    """Dilation growth of the residual blocks (T2M-GPT: 3)."""
    downsample: int = 4
    """Temporal downsampling factor, a power of two (T2M-GPT / MoMask: 4): one token step = 4
    frames = 0.2 s at 20 fps."""

    window: int = 64
    """Training window in frames (T2M-GPT: 64); shorter clips are padded and masked."""
    batch_size: int = 32
    """Windows per step (each human window; the paired ones also give a robot window)."""
    steps: int = 800
    """Optimiser steps (the default run fits ~3 minutes on 2 cores)."""
    lr: float = 1e-3
    """Adam learning rate (T2M-GPT: 2e-4 for 300k steps; a short run needs a larger one)."""
    warmup_steps: int = 50
    """Linear learning-rate warm-up steps."""
    lr_decay_start: float = 0.6
    """Share of ``steps`` after which the rate decays linearly to 10% (T2M-GPT: step decay)."""
    alpha: float = 0.02
    """Commitment weight α (T2M-GPT: 0.02)."""
    beta: float = 1.0
    """Cross-reconstruction weight β (human tokens → robot motion and back)."""
    align_weight: float = 0.0
    """γ: weight of an optional latent alignment ``||E_h(m_h) - E_r(m_r)||²`` on paired windows
    (not in the paper's loss). Measured at 1.0: token agreement on training clips 38% → 67%,
    reconstruction ~15% worse; 0 (the paper's loss) by default."""
    position_weight: float = 0.5
    """Extra weight on the position blocks (human ``ric``, robot key bodies); T2M-GPT's 0.5."""
    root_weight: float = 0.5
    """Extra weight on the root channels that decoding integrates into the trajectory (human
    root yaw/linear velocity and height; robot root height, velocity, yaw rate). Measured at
    1.0: global (drifting) MPJPE about halved, pelvis-aligned MPJPE ~10% worse."""
    ema_decay: float = 0.99
    """EMA decay of the codebooks (T2M-GPT: 0.99)."""
    dead_code_ratio: float = 0.1
    """A code whose EMA cluster size is below this share of the mean is replaced by a batch
    vector (vector-quantize-pytorch's ``dead_code_threshold_ratio``; 0 disables expiry)."""
    kmeans_init: bool = True
    """Initialise every codebook by k-means on the first batch."""
    kmeans_iters: int = 10
    """k-means iterations of that initialisation."""
    rotation_trick: bool = False
    """Gradient through the quantiser by the rotation trick instead of the plain straight-through
    estimator (T2M-GPT uses straight-through)."""
    source_balance: float = 0.5
    """Sampling of training windows: a clip is drawn with probability ∝ its frames × its
    source's weight, the sources' total masses ∝ frames^(1 - source_balance): 0 = every frame
    alike, 1 = every source (synthetic, bvh, deepmimic, amass) alike. 0.5 keeps the small real
    sets from drowning in synthetic clips."""
    paired_share: float = 0.0
    """Share of the training windows drawn from paired clips (those with a robot motion), the
    rest from human-only clips: the paired clips' sampling probabilities (after
    ``source_balance``) are scaled to sum to this. Only paired windows train the robot branch
    and the cross terms; 0 leaves them at their natural share (0.24 on the default data,
    26 of 96 clips paired)."""
    mirror_prob: float = 0.5
    """Probability of mirroring a training window left/right (both embodiments together)."""
    std_floor: float = 1e-3
    """Lower bound on the per-feature normalisation std (constant features stay finite)."""

    partitioned: bool = True
    """Ablation switch: False = one codebook over the whole latent step with equal bits."""
    single_codebook_size: int = 0
    """Codes of that single codebook; 0 = K^N (equal bits), which must be at most
    :data:`MAX_SINGLE_CODEBOOK`."""
    cross_loss: bool = True
    """Ablation switch: False drops the β·cross term."""

    seed: int = 0
    """Seed of weights, window sampling, augmentation and k-means."""
    device: Literal["cpu", "cuda", "auto"] = "auto"
    """Training device; ``auto`` = CUDA when available."""
    threads: int = 0
    """torch CPU threads (0 = torch's default)."""
    log_every: int = 50
    """Steps between rows of the loss curve (``loss.csv``)."""
    ckpt_every: int = 400
    """Steps between resumable checkpoints."""
    resume: bool = True
    """Continue from ``<model_dir>/checkpoint.pt`` when it was written by the same config."""
    heldout_splits: tuple[str, ...] = ("val", "test")
    """Ingest splits whose clips are held out (never trained on) and measured."""
    eval_sources: tuple[str, ...] = ("bvh", "deepmimic", "amass")
    """Sources counted as real clips in the acceptance figures (synthetic is reported apart)."""

    def __post_init__(self) -> None:
        positive = ("num_codebooks", "codebook_size", "code_dim", "width", "depth", "window",
                    "batch_size", "steps", "log_every", "ckpt_every", "dilation_growth",
                    "kmeans_iters")
        for name in positive:
            if getattr(self, name) < 1:
                raise ValueError(f"`{name}` must be >= 1")
        if self.downsample < 1 or self.downsample & (self.downsample - 1):
            raise ValueError("`downsample` must be a power of two >= 1")
        if self.window % self.downsample:
            raise ValueError("`window` must be a multiple of `downsample`")
        for name in ("lr", "alpha", "ema_decay"):
            if getattr(self, name) <= 0:
                raise ValueError(f"`{name}` must be > 0")
        for name in ("beta", "align_weight", "position_weight", "root_weight", "std_floor",
                     "warmup_steps", "threads"):
            if getattr(self, name) < 0:
                raise ValueError(f"`{name}` must be >= 0")
        for name in ("mirror_prob", "lr_decay_start", "source_balance", "paired_share"):
            if not 0 <= getattr(self, name) <= 1:
                raise ValueError(f"`{name}` must be in the range [0, 1]")
        if not 0 <= self.dead_code_ratio < 1:
            raise ValueError("`dead_code_ratio` must be in the range [0, 1)")
        if self.ema_decay >= 1:
            raise ValueError("`ema_decay` must be in the range (0, 1)")
        if self.codebook_size < 2:
            raise ValueError("`codebook_size` must be >= 2")
        if self.single_codebook_size < 0:
            raise ValueError("`single_codebook_size` must be >= 0 (0 = K^N)")
        if not self.partitioned and self.single_size() > MAX_SINGLE_CODEBOOK:
            raise ValueError(
                f"one codebook of equal bits needs K^N = {self.codebook_size}^"
                f"{self.num_codebooks} codes (> {MAX_SINGLE_CODEBOOK}); set "
                "`single_codebook_size` explicitly")
        unknown = set(self.heldout_splits) - {"train", "val", "test"}
        if unknown or "train" in self.heldout_splits:
            raise ValueError("`heldout_splits` must be a subset of ['val', 'test']")

    def single_size(self) -> int:
        """Codes of the single-codebook ablation (K^N unless ``single_codebook_size`` is set)."""
        return self.single_codebook_size or self.codebook_size**self.num_codebooks

    @property
    def latent_dim(self) -> int:
        """Width of one latent step, N·d."""
        return self.num_codebooks * self.code_dim

    @property
    def bits_per_step(self) -> float:
        """Information per latent step in bits: N·log2(K), or log2 of the single codebook."""
        if self.partitioned:
            return self.num_codebooks * math.log2(self.codebook_size)
        return math.log2(self.single_size())

    def quantizer_layout(self) -> tuple[int, int, int]:
        """(codebooks, codes per codebook, dim per codebook) actually built."""
        if self.partitioned:
            return self.num_codebooks, self.codebook_size, self.code_dim
        return 1, self.single_size(), self.latent_dim
