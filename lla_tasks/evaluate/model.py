"""The trained evaluator: φm and φt together, with the feature normaliser and the backbone.

:class:`Evaluator` is what later stages use: ``Evaluator.load("models/evaluator")``, then
``encode_motions([features (T, D), …]) -> (N, E)`` and ``encode_texts([str, …]) -> (N, E)``
(unit vectors; Euclidean distances between them are the protocol's distances). GRPO's
``r_dist`` is ``exp(−λm‖φm(m_gen) − φm(m_ref)‖) + exp(−λt‖φm(m_gen) − φt(w_ref)‖)`` on these.

Checkpoint ``evaluator.pt`` (``torch.save`` of plain tensors and dicts; load with
``weights_only=True``): ``config`` (the resolved ``evaluator`` block), ``feature_dim``,
``mean`` / ``std`` ``(D,)``, ``backbone`` (name), ``backbone_dim``, ``motion`` / ``text``
state dicts, ``meta`` (training-set source and label, clip counts).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from lla_tasks.config import from_mapping, to_mapping
from lla_tasks.errors import ConfigError
from lla_tasks.evaluate.config import EvaluatorConfig
from lla_tasks.evaluate.motion_encoder import DOWNSAMPLE, MotionEncoder
from lla_tasks.evaluate.text_encoder import SentenceBackbone, TextProjection, load_backbone

__all__ = ["CHECKPOINT", "Evaluator", "pad_batch", "usable_length"]

CHECKPOINT = "evaluator.pt"


def usable_length(n: int, max_frames: int) -> int:
    """Frames the encoder uses of an ``n``-frame motion: ≤ ``max_frames``, a multiple of 4."""
    return max(DOWNSAMPLE, min(n, max_frames) // DOWNSAMPLE * DOWNSAMPLE)


def pad_batch(motions: Sequence[np.ndarray], device: str = "cpu"
              ) -> tuple[torch.Tensor, torch.Tensor]:
    """Zero-pad motions ``[(T_i, D)]`` into ``(B, T_max, D)`` float32 and lengths ``(B,)``."""
    lengths = torch.tensor([len(m) for m in motions], dtype=torch.int64)
    out = torch.zeros(len(motions), int(lengths.max()), motions[0].shape[1])
    for i, m in enumerate(motions):
        out[i, : len(m)] = torch.as_tensor(np.asarray(m, dtype=np.float32))
    return out.to(device), lengths


class Evaluator:
    """φm, φt, the feature normaliser and the frozen text backbone."""

    def __init__(self, cfg: EvaluatorConfig, feature_dim: int, mean: np.ndarray,
                 std: np.ndarray, backbone: SentenceBackbone, device: str = "cpu") -> None:
        self.cfg = cfg
        self.feature_dim = feature_dim
        self.mean = np.asarray(mean, np.float32)  # (D,)
        self.std = np.asarray(std, np.float32)  # (D,), floored > 0
        self.backbone = backbone
        self.device = device
        self.motion = MotionEncoder(feature_dim, cfg.embed_dim, cfg.motion).to(device)
        self.text = TextProjection(backbone.dim, cfg.text.hidden, cfg.embed_dim,
                                   cfg.text.dropout).to(device)
        self.meta: dict = {}
        self._text_cache: dict[str, np.ndarray] = {}

    def normalize(self, features: np.ndarray) -> np.ndarray:
        """``(T, D)`` raw features → zero-mean unit-variance features (training statistics)."""
        f = np.asarray(features, dtype=np.float32)
        if f.ndim != 2 or f.shape[1] != self.feature_dim:
            raise ValueError(f"features must be (T, {self.feature_dim}), got {f.shape}")
        return (f - self.mean) / self.std

    def backbone_vectors(self, texts: Sequence[str]) -> np.ndarray:
        """Frozen backbone embeddings ``(N, backbone_dim)``, cached per distinct text."""
        missing = sorted({t for t in texts if t not in self._text_cache})
        if missing:
            for t, v in zip(missing, self.backbone.embed(missing), strict=True):
                self._text_cache[t] = v
        return np.stack([self._text_cache[t] for t in texts]) if texts else np.zeros(
            (0, self.backbone.dim), np.float32)

    @torch.no_grad()
    def encode_motions(self, motions: Sequence[np.ndarray], normalized: bool = False,
                       batch: int = 128) -> np.ndarray:
        """φm of raw feature arrays ``[(T_i, D)]`` (T_i ≥ 4) → ``(N, E)`` float64 unit rows.

        Each motion is cut to its first :func:`usable_length` frames (≤ ``data.max_frames``,
        a multiple of 4); crop beforehand for other windows.
        """
        self.motion.eval()
        out = []
        for s in range(0, len(motions), batch):
            chunk = [m if normalized else self.normalize(m) for m in motions[s:s + batch]]
            chunk = [m[: usable_length(len(m), self.cfg.data.max_frames)] for m in chunk]
            x, lengths = pad_batch(chunk, self.device)
            out.append(self.motion(x, lengths).cpu().numpy())
        return np.concatenate(out).astype(np.float64) if out else np.zeros((0, self.cfg.embed_dim))

    @torch.no_grad()
    def encode_texts(self, texts: Sequence[str]) -> np.ndarray:
        """φt of captions → ``(N, E)`` float64 unit rows."""
        self.text.eval()
        vecs = torch.as_tensor(self.backbone_vectors(list(texts)), device=self.device)
        return self.text(vecs).cpu().numpy().astype(np.float64)

    def state(self) -> dict:
        """The checkpoint dictionary (see the module docstring)."""
        return {
            "config": to_mapping(self.cfg), "feature_dim": self.feature_dim,
            "mean": torch.as_tensor(self.mean), "std": torch.as_tensor(self.std),
            "backbone": self.backbone.name, "backbone_dim": self.backbone.dim,
            "motion": self.motion.state_dict(), "text": self.text.state_dict(),
            "meta": dict(self.meta),
        }

    def save(self, folder: str | Path) -> Path:
        """Write ``<folder>/evaluator.pt`` atomically; returns its path."""
        from lla_tasks.io.atomic import atomic_path

        path = Path(folder) / CHECKPOINT
        with atomic_path(path) as tmp:
            torch.save(self.state(), tmp)
        return path

    @classmethod
    def load(cls, folder: str | Path, device: str = "cpu") -> Evaluator:
        """Load ``<folder>/evaluator.pt``; the same text backbone must load as in training.

        Raises:
            ConfigError: no checkpoint, or the backbone differs from the training one.
        """
        path = Path(folder) / CHECKPOINT
        if not path.is_file():
            raise ConfigError(f"no evaluator at {path} (run `lla evaluator` first)")
        state = torch.load(path, map_location="cpu", weights_only=True)
        cfg = from_mapping(EvaluatorConfig, state["config"], "evaluator (checkpoint)")
        backbone = load_backbone(cfg.text, device, expect=state["backbone"])
        ev = cls(cfg, int(state["feature_dim"]), state["mean"].numpy(), state["std"].numpy(),
                 backbone, device)
        ev.motion.load_state_dict(state["motion"])
        ev.text.load_state_dict(state["text"])
        ev.meta = dict(state["meta"])
        return ev
