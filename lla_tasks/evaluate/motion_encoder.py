"""Motion encoder φm over normalised robot canonical features (Guo et al. 2022 style).

Two parts, as Guo et al.'s evaluator: a *movement encoder* (two stride-2 1-D convolutions,
×4 temporal downsampling, like their unit length 4) turns ``(B, T, D)`` features into
``(B, T // 4, H)`` movement codes; a *motion encoder* (bidirectional GRU, final hidden states
of both directions) pools them into one vector, projected to a unit embedding ``(B, E)``.
``kind: conv`` replaces the GRU by a masked mean over time (a cheaper, order-blind baseline).

Inputs are padded batches with their true lengths; padding never reaches the pooled vector
(packed GRU sequences / masked mean).
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn.utils.rnn import pack_padded_sequence

from lla_tasks.evaluate.config import MotionEncoderConfig

__all__ = ["DOWNSAMPLE", "MovementEncoder", "MotionEncoder", "downsampled_lengths"]

DOWNSAMPLE = 4
"""Temporal downsampling of the movement encoder (two stride-2 convolutions)."""


def downsampled_lengths(lengths: torch.Tensor) -> torch.Tensor:
    """Valid movement-code steps of each motion: ``T // 4`` (at least 1), ``(B,)`` int64."""
    return torch.clamp(lengths // DOWNSAMPLE, min=1)


class MovementEncoder(nn.Module):
    """Features ``(B, T, D)`` → movement codes ``(B, T // 4, H)``.

    The first layer's outputs past each motion's end are zeroed, so the second convolution
    sees the same zero padding whether a motion is alone or padded beside a longer one.
    """

    def __init__(self, in_dim: int, hidden: int, dropout: float) -> None:
        super().__init__()
        self.conv1 = nn.Sequential(nn.Conv1d(in_dim, hidden, 4, 2, 1), nn.Dropout(dropout),
                                   nn.LeakyReLU(0.2))
        self.conv2 = nn.Sequential(nn.Conv1d(hidden, hidden, 4, 2, 1), nn.Dropout(dropout),
                                   nn.LeakyReLU(0.2))
        self.out = nn.Linear(hidden, hidden)

    def forward(self, x: torch.Tensor, lengths: torch.Tensor) -> torch.Tensor:
        h = self.conv1(x.transpose(1, 2))  # (B, H, T // 2)
        valid = torch.arange(h.shape[-1], device=h.device)[None, :] < (
            lengths.to(h.device)[:, None] // 2)
        h = self.conv2(h * valid[:, None, :].to(h.dtype))  # (B, H, T // 4)
        return self.out(h.transpose(1, 2))


class MotionEncoder(nn.Module):
    """φm: padded features ``(B, T, D)`` and lengths ``(B,)`` → unit embeddings ``(B, E)``."""

    def __init__(self, in_dim: int, embed_dim: int, cfg: MotionEncoderConfig) -> None:
        super().__init__()
        self.kind = cfg.kind
        self.movement = MovementEncoder(in_dim, cfg.hidden, cfg.dropout)
        if cfg.kind == "conv_gru":
            self.gru = nn.GRU(cfg.hidden, cfg.gru_hidden, batch_first=True, bidirectional=True)
            pooled = 2 * cfg.gru_hidden
        else:
            self.gru = None
            pooled = cfg.hidden
        self.head = nn.Sequential(
            nn.Linear(pooled, cfg.hidden), nn.LayerNorm(cfg.hidden), nn.LeakyReLU(0.2),
            nn.Linear(cfg.hidden, embed_dim),
        )

    def forward(self, x: torch.Tensor, lengths: torch.Tensor) -> torch.Tensor:
        """Args: ``x`` ``(B, T, D)`` normalised features (T ≥ 4), ``lengths`` ``(B,)`` frames."""
        codes = self.movement(x, lengths)  # (B, T // 4, H)
        steps = torch.clamp(downsampled_lengths(lengths.cpu()), max=codes.shape[1])
        if self.gru is not None:
            packed = pack_padded_sequence(codes, steps, batch_first=True, enforce_sorted=False)
            _, h = self.gru(packed)  # (2, B, G): last state of each direction
            pooled = torch.cat([h[0], h[1]], dim=-1)  # (B, 2G)
        else:
            mask = torch.arange(codes.shape[1])[None, :] < steps[:, None]  # (B, T // 4)
            mask = mask.to(codes.device, codes.dtype)[..., None]
            pooled = (codes * mask).sum(1) / mask.sum(1)
        return nn.functional.normalize(self.head(pooled), dim=-1)
