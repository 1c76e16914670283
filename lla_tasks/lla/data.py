"""SFT examples: prompt template + caption → ``<think>CoT</think><motion>tokens</motion>``.

Every caption of every clip that has human-branch tokens is one example (the paper trains on
the full human text–motion corpus; executability is not needed here). The CoT comes from the
annotate stage for abstract/compositional captions; atomic captions (and every caption when
``use_cot`` is off, or when no annotations exist yet) get an empty think block
``<think></think>``, since the format reward requires the response to begin with one.

The loss is on the response only: prompt positions carry label ``-100``. Prompt and response
are tokenised separately and concatenated, so the prompt's ids are exactly those
:func:`encode_prompt` gives at generation time.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from lla_tasks.errors import LlaError
from lla_tasks.io.clip_store import read_clip_table
from lla_tasks.lla.config import SftConfig
from lla_tasks.lla.vocab import MOTION_CLOSE, MOTION_OPEN, THINK_CLOSE, THINK_OPEN
from lla_tasks.tokenizer.tokens import ids_to_text, tokens_path

__all__ = [
    "IGNORE_INDEX",
    "SftExample",
    "Annotation",
    "read_vocab_size",
    "read_annotations",
    "format_cot",
    "response_text",
    "prompt_text",
    "encode_prompt",
    "encode_example",
    "build_examples",
    "corpus_text",
    "collate",
    "MotionNoise",
]

log = logging.getLogger(__name__)

IGNORE_INDEX = -100
"""Label of positions without loss (prompt, padding)."""


@dataclass(frozen=True)
class Annotation:
    """The annotate stage's row for one (clip, caption)."""

    kind: str
    """``atomic`` or ``compositional``."""
    cot: str
    """Motion chain-of-thought (empty for atomic captions)."""
    steps: tuple[str, ...]
    """The CoT's steps."""
    backend: str
    """Who wrote it (VLM name, rules, …)."""


@dataclass(frozen=True)
class SftExample:
    """One supervised example."""

    clip_id: str
    split: str
    """``train``, ``val`` or ``test`` (the clip's split)."""
    caption: str
    kind: str
    """``atomic`` or ``compositional`` (``atomic`` when unannotated)."""
    cot: str
    """The think-block text (empty for atomic captions or with ``use_cot`` off)."""
    token_ids: np.ndarray  # (S, N) int64 human-branch token ids
    response: str
    """``<think>…</think><motion>…</motion>`` (without the eos token)."""


def read_vocab_size(tokens_dir: str | Path, tokenizer_model_dir: str | Path) -> tuple[int, int]:
    """(N, K) from ``<tokens_dir>/vocab.json``, else the tokenizer's ``config.yaml``.

    Raises:
        LlaError: neither file exists (run ``lla tokenizer``).
    """
    vocab = Path(tokens_dir) / "vocab.json"
    if vocab.exists():
        d = json.loads(vocab.read_text())
        return int(d["num_codebooks"]), int(d["codebook_size"])
    cfg = Path(tokenizer_model_dir) / "config.yaml"
    if cfg.exists():
        d = yaml.safe_load(cfg.read_text())
        return int(d["num_codebooks"]), int(d["codebook_size"])
    raise LlaError(f"neither {vocab} nor {cfg} exists; run `lla tokenizer` first")


def read_annotations(annotate_dir: str | Path) -> dict[tuple[str, str], Annotation]:
    """``(clip_id, caption) → Annotation`` from ``annotations.parquet`` ({} when absent).

    Rows the annotate stage marked ``valid = false`` (a rejected CoT) keep their kind but get
    no CoT.
    """
    import pyarrow.parquet as pq

    path = Path(annotate_dir) / "annotations.parquet"
    if not path.exists():
        log.warning("%s not found: every caption is treated as atomic (no CoT)", path)
        return {}
    out = {}
    for r in pq.read_table(path).to_pylist():
        valid = r.get("valid", True) is not False  # a rejected CoT: empty think block
        out[(r["clip_id"], r["caption"])] = Annotation(
            kind=r.get("kind") or "atomic", cot=(r.get("cot") or "") if valid else "",
            steps=tuple(r.get("steps") or ()) if valid else (), backend=r.get("backend") or "")
    return out


def format_cot(ann: Annotation | None) -> str:
    """Think-block text: the CoT of a compositional caption ("" for atomic ones).

    The annotated ``cot`` text is used as is; without one, the steps are numbered lines.
    """
    if ann is None or ann.kind == "atomic":
        return ""
    if ann.cot.strip():
        return ann.cot.strip()
    return "\n".join(f"{k + 1}. {s.strip()}" for k, s in enumerate(ann.steps) if s.strip())


def response_text(cot: str, token_ids: np.ndarray) -> str:
    """``<think>{cot}</think><motion><cb0_j><cb1_j>…</motion>`` for ids ``(S, N)``."""
    return f"{THINK_OPEN}{cot}{THINK_CLOSE}{MOTION_OPEN}{ids_to_text(token_ids)}{MOTION_CLOSE}"


def prompt_text(tokenizer: Any, caption: str, template: str, chat: bool) -> str:
    """The model input before the response: the template, in a chat turn when asked."""
    user = template.format(caption=caption.strip())
    if chat and getattr(tokenizer, "chat_template", None):
        return tokenizer.apply_chat_template([{"role": "user", "content": user}],
                                             add_generation_prompt=True, tokenize=False)
    return user + "\n"


def encode_prompt(tokenizer: Any, caption: str, cfg: SftConfig) -> list[int]:
    """Prompt ids (no eos); at most ``cfg.max_prompt_tokens`` (kept from the right)."""
    text = prompt_text(tokenizer, caption, cfg.prompt_template, cfg.chat_template)
    chat = cfg.chat_template and getattr(tokenizer, "chat_template", None)
    ids = list(tokenizer(text, add_special_tokens=not chat)["input_ids"])
    if ids and ids[-1] == tokenizer.eos_token_id:
        ids = ids[:-1]
    if len(ids) > cfg.max_prompt_tokens:
        log.debug("prompt of %r cut to %d tokens", caption, cfg.max_prompt_tokens)
        ids = ids[-cfg.max_prompt_tokens:]
    return ids


def encode_example(tokenizer: Any, ex: SftExample, cfg: SftConfig
                   ) -> tuple[list[int], list[int]] | None:
    """``(input_ids, labels)`` with labels ``-100`` on the prompt; None when too long."""
    prompt = encode_prompt(tokenizer, ex.caption, cfg)
    resp = list(tokenizer(ex.response, add_special_tokens=False)["input_ids"])
    resp.append(tokenizer.eos_token_id)
    if len(resp) > cfg.max_response_tokens:
        return None
    return prompt + resp, [IGNORE_INDEX] * len(prompt) + resp


def build_examples(cfg: SftConfig) -> list[SftExample]:
    """Every (clip, caption) with human tokens, in clip-table order.

    Raises:
        LlaError: the clip table is missing, or no clip has tokens.
    """
    ann = read_annotations(cfg.annotate_dir)
    out, missing = [], 0
    for rec in read_clip_table(Path(cfg.ingest_dir)):
        path = tokens_path(cfg.tokens_dir, "human", rec.clip_id)
        if not path.exists():
            missing += 1
            continue
        ids = np.load(path, allow_pickle=False).astype(np.int64)  # (S, N)
        for caption in rec.texts:
            a = ann.get((rec.clip_id, caption))
            cot = format_cot(a) if cfg.use_cot else ""
            out.append(SftExample(rec.clip_id, rec.split, caption,
                                  a.kind if a else "atomic", cot, ids, response_text(cot, ids)))
    if missing:
        log.warning("%d clips have no human tokens under %s", missing, cfg.tokens_dir)
    if not out:
        raise LlaError(f"no clip of {cfg.ingest_dir} has tokens in {cfg.tokens_dir}/human/; "
                       "run `lla tokenizer` first")
    return out


def corpus_text(examples: Sequence[SftExample], template: str) -> list[str]:
    """Text the default BPE tokenizer is trained on: captions, CoTs, the prompt template and
    the chat roles (so that the fixed prompt text gets its own merges)."""
    fixed = [template.format(caption=""), "user", "assistant"]
    seen = dict.fromkeys(fixed + [e.caption for e in examples] + [e.cot for e in examples
                                                                  if e.cot])
    return list(seen)


def collate(batch: Sequence[tuple[list[int], list[int]]], pad_id: int) -> dict[str, Any]:
    """Right-pad to the longest: ``input_ids``, ``labels``, ``attention_mask`` ``(B, L)``."""
    import torch

    width = max(len(ids) for ids, _ in batch)
    ids = torch.full((len(batch), width), pad_id, dtype=torch.long)
    labels = torch.full((len(batch), width), IGNORE_INDEX, dtype=torch.long)
    mask = torch.zeros((len(batch), width), dtype=torch.long)
    for b, (x, y) in enumerate(batch):
        ids[b, :len(x)] = torch.tensor(x)
        labels[b, :len(y)] = torch.tensor(y)
        mask[b, :len(x)] = 1
    return {"input_ids": ids, "labels": labels, "attention_mask": mask}


class MotionNoise:
    """Replaces a share of the motion tokens of a batch's *inputs* by random codes of the same
    sub-codebook (labels untouched), so the cyclic order is learned as a rule that survives
    unfamiliar contexts (see ``SftConfig.motion_input_noise``).

    Args:
        code_ids: ``(N, K)`` token ids of ``<cb{i}_{j}>``.
        vocab_size: Width of the id lookup table (at least the largest id + 1).
        rate: Replacement probability per motion token.
    """

    def __init__(self, code_ids: Sequence[Sequence[int]], vocab_size: int, rate: float) -> None:
        import torch

        self.codes = torch.as_tensor(code_ids, dtype=torch.long)  # (N, K)
        self.codebook = torch.full((vocab_size,), -1, dtype=torch.long)  # id -> i, or -1
        for i, row in enumerate(self.codes):
            self.codebook[row] = i
        self.rate = rate

    def __call__(self, input_ids: Any, generator: Any) -> Any:
        """A noisy copy of ``input_ids`` ``(B, L)`` (CPU tensors)."""
        import torch

        cb = self.codebook[input_ids]  # (B, L) sub-codebook or -1
        hit = (cb >= 0) & (torch.rand(input_ids.shape, generator=generator) < self.rate)
        if not hit.any():
            return input_ids
        k = torch.randint(0, self.codes.shape[1], (int(hit.sum()),), generator=generator)
        out = input_ids.clone()
        out[hit] = self.codes[cb[hit], k]
        return out
