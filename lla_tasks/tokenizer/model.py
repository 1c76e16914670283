"""The dual-branch VQ-VAE: T2M-GPT-style 1-D convolutional encoders/decoders per embodiment and
one shared, implicitly partitioned quantiser (paper section 3.1).

Shapes: motion ``(B, T, D)`` (frames at 20 fps, D = 263 for the human branch, the robot's
canonical feature width for the robot branch), latent ``(B, S, N·d)`` with ``S = T / 4``, token
ids ``(B, S, N)``. Every latent step is split into N sub-blocks of width d; sub-block i is
quantised by its own codebook of K codes (vector-quantize-pytorch ``VectorQuantize`` with EMA
updates, k-means initialisation and dead-code expiry). Both embodiments share the codebooks:
that is the unified vocabulary.

Architecture (T2M-GPT ``Encoder``/``Decoder``): encoder = conv3 + ReLU, then per ×2 level a
stride-2 conv4 and a dilated residual stack, then conv3 to N·d; decoder mirrors it with
nearest-neighbour upsampling.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor, nn
from vector_quantize_pytorch import VectorQuantize

from lla_tasks.tokenizer.config import TokenizerConfig

__all__ = [
    "ResBlock1D",
    "Encoder",
    "Decoder",
    "QuantizerOutput",
    "PartitionedQuantizer",
    "DualVQVAE",
    "EMBODIMENTS",
]

EMBODIMENTS = ("human", "robot")


class ResBlock1D(nn.Module):
    """Pre-activation residual block: ReLU → conv3 (dilated) → ReLU → conv1, plus the input."""

    def __init__(self, width: int, dilation: int) -> None:
        super().__init__()
        self.body = nn.Sequential(
            nn.ReLU(),
            nn.Conv1d(width, width, 3, padding=dilation, dilation=dilation),
            nn.ReLU(),
            nn.Conv1d(width, width, 1),
        )

    def forward(self, x: Tensor) -> Tensor:
        """``(B, C, T) -> (B, C, T)``."""
        return x + self.body(x)


def _res_stack(width: int, depth: int, growth: int, reverse: bool) -> nn.Sequential:
    dilations = [growth**i for i in range(depth)]
    if reverse:  # T2M-GPT's decoder runs the dilations from large to small
        dilations = dilations[::-1]
    return nn.Sequential(*(ResBlock1D(width, d) for d in dilations))


class Encoder(nn.Module):
    """Motion ``(B, T, D_in)`` → latent ``(B, T / 2^levels, D_out)``; T must divide by 2^levels."""

    def __init__(self, in_dim: int, out_dim: int, width: int, levels: int, depth: int,
                 growth: int) -> None:
        super().__init__()
        layers: list[nn.Module] = [nn.Conv1d(in_dim, width, 3, padding=1), nn.ReLU()]
        for _ in range(levels):
            layers += [nn.Conv1d(width, width, 4, stride=2, padding=1),
                       _res_stack(width, depth, growth, reverse=False)]
        layers.append(nn.Conv1d(width, out_dim, 3, padding=1))
        self.net = nn.Sequential(*layers)

    def forward(self, x: Tensor) -> Tensor:
        return self.net(x.transpose(1, 2)).transpose(1, 2)


class Decoder(nn.Module):
    """Latent ``(B, S, D_in)`` → motion ``(B, S · 2^levels, D_out)``."""

    def __init__(self, in_dim: int, out_dim: int, width: int, levels: int, depth: int,
                 growth: int) -> None:
        super().__init__()
        layers: list[nn.Module] = [nn.Conv1d(in_dim, width, 3, padding=1), nn.ReLU()]
        for _ in range(levels):
            layers += [_res_stack(width, depth, growth, reverse=True),
                       nn.Upsample(scale_factor=2, mode="nearest"),
                       nn.Conv1d(width, width, 3, padding=1)]
        layers += [nn.Conv1d(width, width, 3, padding=1), nn.ReLU(),
                   nn.Conv1d(width, out_dim, 3, padding=1)]
        self.net = nn.Sequential(*layers)

    def forward(self, z: Tensor) -> Tensor:
        return self.net(z.transpose(1, 2)).transpose(1, 2)


@dataclass
class QuantizerOutput:
    """What the quantiser returns for a latent batch ``(B, S, N·d)``."""

    quantized: Tensor
    """``(B, S, N·d)`` codes (straight-through / rotation-trick gradients to the input)."""
    indices: Tensor
    """``(B, S, N)`` int64 code ids, column i from sub-codebook i."""
    commitment: Tensor
    """Scalar mean commitment loss ``||z - sg(q)||²`` over the sub-codebooks."""


class PartitionedQuantizer(nn.Module):
    """N independent ``VectorQuantize`` codebooks, one per sub-block of a latent step.

    With ``num_codebooks = 1`` it is a plain VQ over the whole step (the ablation).
    ``sync_codebook`` (data-parallel training, :mod:`lla_tasks.distributed`): the EMA
    statistics (code counts and sums) are summed over ranks before each update, so every rank
    makes the update one process would make on the global batch; k-means initialisation and
    dead-code replacement sample from all ranks' vectors (same codebooks on every rank).
    """

    def __init__(self, num_codebooks: int, codebook_size: int, code_dim: int, *,
                 ema_decay: float, kmeans_init: bool, kmeans_iters: int,
                 dead_code_ratio: float, rotation_trick: bool,
                 sync_codebook: bool = False) -> None:
        super().__init__()
        self.num_codebooks = num_codebooks
        self.codebook_size = codebook_size
        self.code_dim = code_dim
        self.codebooks = nn.ModuleList(
            VectorQuantize(
                dim=code_dim,
                codebook_size=codebook_size,
                decay=ema_decay,
                kmeans_init=kmeans_init,
                kmeans_iters=kmeans_iters,
                dead_code_threshold_ratio=dead_code_ratio,
                commitment_weight=1.0,  # weighted by alpha in the training loss
                rotation_trick=rotation_trick,
                straight_through=False,
                sync_codebook=sync_codebook,
            )
            for _ in range(num_codebooks)
        )

    def forward(self, z: Tensor) -> QuantizerOutput:
        """Quantise ``z`` ``(B, S, N·d)``; in training mode this also updates the EMA codebooks."""
        parts = z.split(self.code_dim, dim=-1)  # N × (B, S, d)
        outs = [vq(p) for vq, p in zip(self.codebooks, parts, strict=True)]
        quantized = torch.cat([o[0] for o in outs], dim=-1)
        indices = torch.stack([o[1] for o in outs], dim=-1)
        commit = torch.stack([o[2].reshape(()) for o in outs]).mean()
        return QuantizerOutput(quantized, indices, commit)

    def lookup(self, indices: Tensor) -> Tensor:
        """Codes of ``indices`` ``(B, S, N)`` → ``(B, S, N·d)``."""
        if indices.shape[-1] != self.num_codebooks:
            raise ValueError(f"indices must end in {self.num_codebooks} codebooks, "
                             f"got shape {tuple(indices.shape)}")
        if int(indices.min()) < 0 or int(indices.max()) >= self.codebook_size:
            raise ValueError(f"token ids must be in [0, {self.codebook_size})")
        codes = [vq.codebook[indices[..., i]] for i, vq in enumerate(self.codebooks)]
        return torch.cat(codes, dim=-1)


class DualVQVAE(nn.Module):
    """E_human, E_robot → shared partitioned quantiser → D_human, D_robot.

    Inputs and outputs are *normalised* features (see :mod:`lla_tasks.tokenizer.data`).
    ``sync_codebook``: see :class:`PartitionedQuantizer` (True only inside a process group).
    """

    def __init__(self, cfg: TokenizerConfig, human_dim: int, robot_dim: int,
                 sync_codebook: bool = False) -> None:
        super().__init__()
        self.downsample = cfg.downsample
        self.human_dim, self.robot_dim = human_dim, robot_dim
        levels = int(math.log2(cfg.downsample))
        arch = dict(width=cfg.width, levels=levels, depth=cfg.depth, growth=cfg.dilation_growth)
        latent = cfg.latent_dim
        self.encoders = nn.ModuleDict({
            "human": Encoder(human_dim, latent, **arch),
            "robot": Encoder(robot_dim, latent, **arch),
        })
        self.decoders = nn.ModuleDict({
            "human": Decoder(latent, human_dim, **arch),
            "robot": Decoder(latent, robot_dim, **arch),
        })
        n, k, d = cfg.quantizer_layout()
        self.quantizer = PartitionedQuantizer(
            n, k, d, ema_decay=cfg.ema_decay, kmeans_init=cfg.kmeans_init,
            kmeans_iters=cfg.kmeans_iters, dead_code_ratio=cfg.dead_code_ratio,
            rotation_trick=cfg.rotation_trick, sync_codebook=sync_codebook)

    def pad(self, x: Tensor) -> Tensor:
        """Edge-pad ``(B, T, D)`` along time to a multiple of the downsampling factor."""
        extra = (-x.shape[1]) % self.downsample
        if extra == 0:
            return x
        return torch.cat([x, x[:, -1:].expand(-1, extra, -1)], dim=1)

    def encode(self, x: Tensor, embodiment: str) -> Tensor:
        """Normalised motion ``(B, T, D)`` → continuous latent ``(B, ceil(T/4), N·d)``."""
        return self.encoders[embodiment](self.pad(x))

    def decode(self, q: Tensor, embodiment: str) -> Tensor:
        """Quantised latent ``(B, S, N·d)`` → normalised motion ``(B, 4·S, D)``."""
        return self.decoders[embodiment](q)

    @torch.no_grad()
    def tokenize(self, x: Tensor, embodiment: str) -> Tensor:
        """Normalised motion ``(B, T, D)`` → token ids ``(B, ceil(T/4), N)`` (no EMA update)."""
        was_training = self.training
        self.eval()
        try:
            return self.quantizer(self.encode(x, embodiment)).indices
        finally:
            self.train(was_training)

    @torch.no_grad()
    def detokenize(self, indices: Tensor, embodiment: str) -> Tensor:
        """Token ids ``(B, S, N)`` → normalised motion ``(B, 4·S, D)`` of ``embodiment``."""
        return self.decode(self.quantizer.lookup(indices), embodiment)
