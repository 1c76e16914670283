"""Generation: caption → K sampled responses → :class:`~lla_tasks.lla.response.ParsedResponse`.

:func:`generate` (one prompt, K samples) and :func:`generate_batch` (many prompts, batched with
left padding) share one path: the prompt ids of :func:`~lla_tasks.lla.data.encode_prompt` (the
ids SFT trained on), ``model.generate`` with the configured temperature / top-p, optionally the
:class:`~lla_tasks.lla.constrained.MotionGrammarProcessor`, then the generated ids up to the
first eos are decoded and parsed by :func:`~lla_tasks.lla.response.parse_response`.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import torch
import yaml

from lla_tasks.config import from_mapping
from lla_tasks.errors import LlaError
from lla_tasks.lla.config import GenerationSettings, SftConfig
from lla_tasks.lla.constrained import MotionGrammarProcessor
from lla_tasks.lla.data import encode_prompt
from lla_tasks.lla.response import ParsedResponse, parse_response
from lla_tasks.lla.vocab import MotionVocab, motion_vocab

__all__ = ["LanguageActionModel", "load_lla", "generate", "generate_batch", "decode_response"]


@dataclass
class LanguageActionModel:
    """A trained LLA ready to generate: model, tokenizer, motion vocabulary and settings."""

    model: Any
    tokenizer: Any
    vocab: MotionVocab
    cfg: SftConfig
    """The settings it was trained with (prompt template, chat template, generation)."""

    @property
    def device(self) -> torch.device:
        return next(self.model.parameters()).device


def load_lla(model_dir: str | Path, device: str = "cpu",
             generation: GenerationSettings | None = None) -> LanguageActionModel:
    """Load a ``model/`` folder written by the SFT (or GRPO) stage.

    Args:
        model_dir: Folder with the checkpoint, ``sft_config.yaml`` and ``lla.json``.
        device: ``cpu``, ``cuda`` or ``auto``.
        generation: Override the stored generation settings.

    Raises:
        LlaError: the folder is missing or incomplete (run ``lla sft``).
    """
    from lla_tasks.lla.base_model import load_checkpoint
    from lla_tasks.lla.train import resolve_device

    model_dir = Path(model_dir)
    if not (model_dir / "lla.json").exists():
        raise LlaError(f"{model_dir}: no trained language-action model (lla.json); run `lla sft`")
    meta = json.loads((model_dir / "lla.json").read_text())
    cfg = from_mapping(SftConfig, yaml.safe_load((model_dir / "sft_config.yaml").read_text()))
    if generation is not None:
        cfg = replace(cfg, generation=generation)
    tok, model = load_checkpoint(model_dir)
    model.to(resolve_device(device)).eval()
    vocab = motion_vocab(tok, int(meta["num_codebooks"]), int(meta["codebook_size"]))
    return LanguageActionModel(model, tok, vocab, cfg)


def decode_response(lla: LanguageActionModel, ids: Sequence[int]) -> str:
    """Response text of generated ids: up to the first eos, pad removed, specials kept."""
    ids = list(ids)
    if lla.vocab.eos in ids:
        ids = ids[:ids.index(lla.vocab.eos)]
    pad = lla.tokenizer.pad_token_id
    ids = [i for i in ids if i != pad]
    return lla.tokenizer.decode(ids, skip_special_tokens=False,
                                clean_up_tokenization_spaces=False)


def _left_pad(prompts: list[list[int]], pad: int, device: torch.device
              ) -> tuple[torch.Tensor, torch.Tensor]:
    width = max(len(p) for p in prompts)
    ids = torch.full((len(prompts), width), pad, dtype=torch.long)
    mask = torch.zeros((len(prompts), width), dtype=torch.long)
    for b, p in enumerate(prompts):
        ids[b, width - len(p):] = torch.tensor(p)
        mask[b, width - len(p):] = 1
    return ids.to(device), mask.to(device)


@torch.no_grad()
def generate_batch(lla: LanguageActionModel, prompts: Sequence[str], samples: int = 1,
                   seed: int = 0, constrained: bool = True) -> list[list[ParsedResponse]]:
    """``samples`` parsed responses for each caption in ``prompts`` (one batched call).

    Args:
        lla: The model.
        prompts: Captions / commands (the prompt template is applied here).
        samples: Responses per prompt (sampled; temperature 0 = greedy, then ``samples`` = 1).
        seed: Seeds torch's sampler.
        constrained: Use the grammar processor (well-formed by construction).

    Returns:
        ``len(prompts)`` lists of ``samples`` responses.
    """
    g = lla.cfg.generation
    greedy = g.temperature == 0
    if greedy and samples > 1:
        raise ValueError("greedy decoding (temperature 0) gives one response; use samples=1")
    ids, mask = _left_pad([encode_prompt(lla.tokenizer, p, lla.cfg) for p in prompts],
                          lla.tokenizer.pad_token_id, lla.device)
    procs = []
    if constrained:
        procs.append(MotionGrammarProcessor(lla.vocab, lla.tokenizer, ids.shape[1],
                                            g.max_new_tokens, g.min_motion_steps,
                                            g.max_motion_steps, g.max_cot_tokens))
    torch.manual_seed(seed)
    sampling = {} if greedy else {"temperature": g.temperature, "top_p": g.top_p}
    out = lla.model.generate(
        input_ids=ids, attention_mask=mask, do_sample=not greedy, num_return_sequences=samples,
        max_new_tokens=g.max_new_tokens, logits_processor=procs, top_k=None,
        pad_token_id=lla.tokenizer.pad_token_id, eos_token_id=lla.vocab.eos, **sampling)
    gen = out[:, ids.shape[1]:].tolist()  # (len(prompts)·samples, ≤ max_new_tokens)
    n, k = lla.vocab.num_codebooks, lla.vocab.codebook_size
    parsed = [parse_response(decode_response(lla, row), n, k, g.min_motion_steps) for row in gen]
    return [parsed[i * samples:(i + 1) * samples] for i in range(len(prompts))]


def generate(lla: LanguageActionModel, prompt: str, samples: int = 1, seed: int = 0,
             constrained: bool = True) -> list[ParsedResponse]:
    """``samples`` parsed responses to one caption / command (see :func:`generate_batch`)."""
    if not prompt.strip():
        raise LlaError("the command is empty: say what the robot should do")
    return generate_batch(lla, [prompt], samples, seed, constrained)[0]
