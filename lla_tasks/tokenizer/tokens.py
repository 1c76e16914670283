"""Motion tokens: the trained tokenizer as a runtime object, token ids ↔ ``<cb{i}_{j}>`` text.

Token ids of a clip are ``(S, N)`` integers: row s is latent step s (4 frames = 0.2 s at
20 fps), column i the code of sub-codebook i. The text form writes them row by row in cyclic
sub-codebook order ``<cb0_j><cb1_j>…<cb(N-1)_j><cb0_j>…`` with no separators; this is the
vocabulary the language model learns (paper section 3.3).

On disk (``data/tokens/``): ``<embodiment>/<clip_id>.npy`` ``(S, N)`` int16 and ``tokens.parquet``
(one row per clip and embodiment, with the text form); see :func:`export_tokens`.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from lla_tasks.config import from_mapping
from lla_tasks.errors import LlaError
from lla_tasks.tokenizer.config import TokenizerConfig
from lla_tasks.tokenizer.data import Normalizer
from lla_tasks.tokenizer.model import EMBODIMENTS, DualVQVAE

__all__ = [
    "MODEL_FILE",
    "Tokenizer",
    "load_tokenizer",
    "ids_to_text",
    "text_to_ids",
    "is_cyclic",
    "token_vocabulary",
    "tokens_path",
    "export_tokens",
]

MODEL_FILE = "model.pt"
_TOKEN_RE = re.compile(r"<cb(\d+)_(\d+)>")


def token_vocabulary(num_codebooks: int, codebook_size: int) -> list[str]:
    """Every motion token string, codebook-major: ``<cb0_0> … <cb0_{K-1}> <cb1_0> …``."""
    return [f"<cb{i}_{j}>" for i in range(num_codebooks) for j in range(codebook_size)]


def ids_to_text(ids: np.ndarray) -> str:
    """Token ids ``(S, N)`` → ``"<cb0_j><cb1_j>…"`` in cyclic order (S·N tokens)."""
    ids = np.asarray(ids)
    if ids.ndim != 2:
        raise ValueError(f"ids must have shape (S, N), got {ids.shape}")
    n = ids.shape[1]
    return "".join(f"<cb{i % n}_{int(j)}>" for i, j in enumerate(ids.reshape(-1)))


def _parse(text: str) -> list[tuple[int, int]]:
    pairs, pos = [], 0
    for m in _TOKEN_RE.finditer(text):
        if text[pos:m.start()].strip():
            raise ValueError(f"unexpected text {text[pos:m.start()]!r} between motion tokens")
        pairs.append((int(m.group(1)), int(m.group(2))))
        pos = m.end()
    if text[pos:].strip():
        raise ValueError(f"unexpected text {text[pos:]!r} after the motion tokens")
    return pairs


def is_cyclic(text: str, num_codebooks: int) -> bool:
    """Whether ``text`` is only motion tokens in cyclic order cb0, cb1, …, cb(N-1), cb0, …

    A trailing partial cycle counts as cyclic; :func:`text_to_ids` needs whole cycles.
    """
    try:
        pairs = _parse(text)
    except ValueError:
        return False
    return bool(pairs) and all(cb == k % num_codebooks for k, (cb, _) in enumerate(pairs))


def text_to_ids(text: str, num_codebooks: int, codebook_size: int | None = None) -> np.ndarray:
    """``<cb…>`` text → ids ``(S, N)`` int64 (whitespace between tokens is allowed).

    Raises:
        ValueError: other text, a token out of cyclic order, an incomplete last cycle, or an
            id outside ``[0, codebook_size)``.
    """
    pairs = _parse(text)
    for k, (cb, j) in enumerate(pairs):
        if cb != k % num_codebooks:
            raise ValueError(f"token {k} is <cb{cb}_{j}>, expected sub-codebook "
                             f"{k % num_codebooks} (cyclic order)")
        if codebook_size is not None and not 0 <= j < codebook_size:
            raise ValueError(f"token {k} <cb{cb}_{j}>: id outside [0, {codebook_size})")
    if len(pairs) % num_codebooks:
        raise ValueError(f"{len(pairs)} tokens is not a whole number of {num_codebooks}-cycles")
    return np.array([j for _, j in pairs], np.int64).reshape(-1, num_codebooks)


@dataclass
class Tokenizer:
    """A trained tokenizer ready to encode and decode (no EMA updates, no gradients)."""

    cfg: TokenizerConfig
    model: DualVQVAE
    norms: dict[str, Normalizer]
    device: torch.device
    meta: dict

    @property
    def num_codebooks(self) -> int:
        return self.model.quantizer.num_codebooks

    @property
    def codebook_size(self) -> int:
        return self.model.quantizer.codebook_size

    def encode(self, features: np.ndarray, embodiment: str) -> np.ndarray:
        """Raw features ``(T, D)`` (20 fps) → token ids ``(ceil(T/4), N)`` int64."""
        _check_embodiment(embodiment)
        x = self.norms[embodiment].normalize(np.asarray(features, np.float32))
        x_t = torch.from_numpy(x)[None].to(self.device)
        return self.model.tokenize(x_t, embodiment)[0].cpu().numpy()

    def decode(self, ids: np.ndarray, embodiment: str, frames: int | None = None
               ) -> np.ndarray:
        """Token ids ``(S, N)`` → raw features ``(4·S, D)`` of ``embodiment`` (or ``frames``)."""
        _check_embodiment(embodiment)
        ids_t = torch.as_tensor(np.asarray(ids, np.int64))[None].to(self.device)
        out = self.model.detokenize(ids_t, embodiment)[0].cpu().numpy()
        out = self.norms[embodiment].denormalize(out)
        return out[:frames] if frames is not None else out

    def text(self, ids: np.ndarray) -> str:
        return ids_to_text(ids)


def _check_embodiment(embodiment: str) -> None:
    if embodiment not in EMBODIMENTS:
        raise ValueError(f"embodiment must be one of {list(EMBODIMENTS)}, got {embodiment!r}")


def load_tokenizer(model_dir: str | Path, device: str = "cpu") -> Tokenizer:
    """Load ``<model_dir>/model.pt`` written by the tokenizer stage.

    Raises:
        LlaError: the file is missing (run ``lla tokenizer``).
    """
    path = Path(model_dir) / MODEL_FILE
    if not path.exists():
        raise LlaError(f"{path}: tokenizer model not found; run `lla tokenizer` first")
    payload = torch.load(path, map_location="cpu", weights_only=False)
    cfg = from_mapping(TokenizerConfig, payload["config"])
    model = DualVQVAE(cfg, payload["human_dim"], payload["robot_dim"])
    model.load_state_dict(payload["model"])
    dev = torch.device(device)
    model.to(dev).eval()
    norm = payload["norm"]
    norms = {e: Normalizer(np.asarray(norm[f"{e}_mean"]), np.asarray(norm[f"{e}_std"]))
             for e in EMBODIMENTS}
    meta = {k: v for k, v in payload.items() if k not in ("model", "norm", "config")}
    return Tokenizer(cfg, model, norms, dev, meta)


def tokens_path(tokens_dir: str | Path, embodiment: str, clip_id: str) -> Path:
    """``<tokens_dir>/<embodiment>/<clip_id>.npy``: ids ``(S, N)`` int16."""
    return Path(tokens_dir) / embodiment / f"{clip_id}.npy"


def export_tokens(tokens_dir: str | Path, rows: list[dict]) -> dict:
    """Write every clip's token ids and the table ``tokens.parquet`` atomically.

    Args:
        tokens_dir: Output folder (stale ``.npy`` files of clips not in ``rows`` are removed).
        rows: One per (clip, embodiment): ``clip_id``, ``source``, ``split``, ``embodiment``,
            ``paired`` (the clip has robot features), ``frames`` (20 fps), ``ids`` ``(S, N)``.

    Table columns: the row keys except ``ids``, plus ``steps`` (S), ``path`` (relative .npy)
    and ``text`` (the ``<cb{i}_{j}>`` form).
    """
    import pyarrow as pa

    from lla_tasks.io.atomic import atomic_save_npy, atomic_write_parquet

    root = Path(tokens_dir)
    keep: dict[str, set[str]] = {e: set() for e in EMBODIMENTS}
    table_rows = []
    for row in sorted(rows, key=lambda r: (r["clip_id"], r["embodiment"])):
        ids = np.asarray(row["ids"])
        path = tokens_path(root, row["embodiment"], row["clip_id"])
        atomic_save_npy(path, ids.astype(np.int16 if ids.max() < 2**15 else np.int32))
        keep[row["embodiment"]].add(path.name)
        table_rows.append({**{k: v for k, v in row.items() if k != "ids"},
                           "steps": int(len(ids)), "path": str(path.relative_to(root)),
                           "text": ids_to_text(ids)})
    for emb, names in keep.items():
        folder = root / emb
        for f in folder.glob("*.npy") if folder.is_dir() else ():
            if f.name not in names:
                f.unlink()
    atomic_write_parquet(root / "tokens.parquet", pa.Table.from_pylist(table_rows))
    return {"rows": len(table_rows),
            "by_embodiment": {e: len(n) for e, n in keep.items()}}
