"""Constrained decoding: a ``LogitsProcessor`` that only allows well-formed continuations.

Our addition to the paper (which relies on SFT + the format reward alone). The processor
follows the response grammar of :mod:`lla_tasks.lla.response` token by token:

1. first token: ``<think>``;
2. inside the think block: any token except eos, special tokens, motion tokens, and tokens
   whose text contains ``<`` or ``>`` (so that no structure tag can be spelled out of
   pieces); ``</think>`` is forced after ``max_cot_tokens`` or when the budget left would not
   fit the shortest motion;
3. then ``<motion>``; inside the motion block only the next sub-codebook's K tokens, in cyclic
   order; ``</motion>`` only at a cycle boundary with at least ``min_steps`` cycles, and forced
   at ``max_steps`` cycles or when another whole cycle would not fit the budget;
4. after ``</motion>``: eos.

Every sequence it lets through that reaches eos within ``max_new_tokens`` parses as ok with
:func:`~lla_tasks.lla.response.parse_response`, whatever the model's logits.
"""

from __future__ import annotations

from typing import Any

import torch

from lla_tasks.lla.vocab import MotionVocab

__all__ = ["MotionGrammarProcessor", "min_response_tokens"]


def min_response_tokens(num_codebooks: int, min_steps: int) -> int:
    """Shortest well-formed response in tokens: 4 tags + min_steps·N + eos."""
    return 5 + num_codebooks * min_steps


class MotionGrammarProcessor:
    """Masks every logit that would break the response template (a transformers
    ``LogitsProcessor``: ``__call__(input_ids (B, L), scores (B, V)) -> scores``).

    Args:
        vocab: Motion/structure token ids of the tokenizer.
        tokenizer: The tokenizer (to find special tokens and ``<``/``>`` pieces).
        prompt_length: Columns of ``input_ids`` that are prompt (left-padded batch width).
        max_new_tokens: The generation budget (must fit the shortest response).
        min_steps, max_steps: Allowed motion length in N-token cycles.
        max_cot_tokens: Longest think block.
    """

    def __init__(self, vocab: MotionVocab, tokenizer: Any, prompt_length: int,
                 max_new_tokens: int, min_steps: int = 1, max_steps: int = 10**6,
                 max_cot_tokens: int = 10**6) -> None:
        need = min_response_tokens(vocab.num_codebooks, min_steps)
        if max_new_tokens < need:
            raise ValueError(f"`max_new_tokens` {max_new_tokens} < {need}, the shortest "
                             f"response with {min_steps} steps")
        if not 1 <= min_steps <= max_steps:
            raise ValueError("need 1 <= min_steps <= max_steps")
        self.vocab, self.prompt_length, self.max_new = vocab, prompt_length, max_new_tokens
        self.min_steps, self.max_steps, self.max_cot = min_steps, max_steps, max_cot_tokens
        self._free = self._free_text_ids(tokenizer)
        self._masks: dict[int, dict[str, torch.Tensor]] = {}

    def _free_text_ids(self, tokenizer: Any) -> torch.Tensor:
        """Ids allowed inside the think block (besides ``</think>``)."""
        v = self.vocab
        banned = set(tokenizer.all_special_ids) | {v.eos, v.think_open, v.think_close,
                                                   v.motion_open, v.motion_close}
        banned |= {t for row in v.code_ids for t in row}
        if tokenizer.pad_token_id is not None:
            banned.add(tokenizer.pad_token_id)
        pieces = tokenizer.convert_ids_to_tokens(list(range(len(tokenizer))))
        ok = []
        for i, p in enumerate(pieces):
            text = tokenizer.convert_tokens_to_string([p]) if p is not None else "<"
            if i not in banned and "<" not in text and ">" not in text:
                ok.append(i)
        return torch.tensor(ok, dtype=torch.long)

    def mask_set(self, width: int, device: torch.device) -> dict[str, torch.Tensor]:
        """Boolean allow-masks ``(width,)`` per grammar state (cached per vocab width)."""
        if width in self._masks:
            return self._masks[width]
        v = self.vocab

        def only(ids: list[int] | torch.Tensor) -> torch.Tensor:
            m = torch.zeros(width, dtype=torch.bool, device=device)
            m[torch.as_tensor(ids, dtype=torch.long, device=device)] = True
            return m

        masks = {"think_open": only([v.think_open]), "think_close": only([v.think_close]),
                 "motion_open": only([v.motion_open]), "motion_close": only([v.motion_close]),
                 "eos": only([v.eos]),
                 "free": only(torch.cat([self._free, torch.tensor([v.think_close])]))}
        for i, row in enumerate(v.code_ids):
            masks[f"cb{i}"] = only(list(row))
            if i == 0:
                masks["cb0_or_close"] = only([*row, v.motion_close])
        self._masks[width] = masks
        return masks

    def state(self, generated: list[int]) -> str:
        """Grammar state (a key of the mask set) after the ``generated`` response ids."""
        v, n = self.vocab, self.vocab.num_codebooks
        left = self.max_new - len(generated)  # tokens still to generate, this one included
        if not generated:
            return "think_open"
        if v.think_close not in generated:
            need = min_response_tokens(n, self.min_steps) - 1  # from </think> to eos
            long_cot = len(generated) - 1 >= self.max_cot
            return "think_close" if long_cot or left - 1 < need else "free"
        start = generated.index(v.think_close)
        if v.motion_open not in generated[start:]:
            return "motion_open"
        k = len(generated) - generated.index(v.motion_open) - 1  # motion tokens so far
        if v.motion_close in generated[start:]:
            return "eos"
        if k % n:
            return f"cb{k % n}"
        steps = k // n
        if steps < self.min_steps:
            return "cb0"
        if steps >= self.max_steps or left < n + 2:
            return "motion_close"
        return "cb0_or_close"

    def __call__(self, input_ids: torch.LongTensor, scores: torch.FloatTensor
                 ) -> torch.FloatTensor:
        masks = self.mask_set(scores.shape[-1], scores.device)
        allow = torch.stack([masks[self.state(row[self.prompt_length:].tolist())]
                             for row in input_ids])
        return scores.masked_fill(~allow, float("-inf"))
