"""The language model's motion vocabulary: ``<cb{i}_{j}>`` tokens plus the structure tokens.

A response is ``<think>CoT</think><motion><cb0_j><cb1_j>…</motion>`` (paper section 3.3).
:func:`extend_tokenizer` adds every missing token to any Hugging Face tokenizer as a single,
never-split added token (Qwen3 tokenizers already have ``<think>``/``</think>``; they are
reused), and :func:`resize_embeddings` grows the model's embedding (and an untied output
head) to the new vocabulary, initialising the new rows at the mean of the old ones (a common
choice that keeps the initial logits of new tokens at the average level).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from lla_tasks.tokenizer.tokens import token_vocabulary

if TYPE_CHECKING:
    import torch

__all__ = [
    "THINK_OPEN",
    "THINK_CLOSE",
    "MOTION_OPEN",
    "MOTION_CLOSE",
    "STRUCTURE_TOKENS",
    "MotionVocab",
    "motion_token",
    "extend_tokenizer",
    "motion_vocab",
    "resize_embeddings",
]

THINK_OPEN, THINK_CLOSE = "<think>", "</think>"
MOTION_OPEN, MOTION_CLOSE = "<motion>", "</motion>"
STRUCTURE_TOKENS = (THINK_OPEN, THINK_CLOSE, MOTION_OPEN, MOTION_CLOSE)


def motion_token(codebook: int, code: int) -> str:
    """``<cb{codebook}_{code}>``."""
    return f"<cb{codebook}_{code}>"


@dataclass(frozen=True)
class MotionVocab:
    """Token ids of the motion and structure tokens in one tokenizer."""

    num_codebooks: int
    """N sub-codebooks."""
    codebook_size: int
    """K codes per sub-codebook."""
    code_ids: tuple[tuple[int, ...], ...]
    """``code_ids[i][j]`` = id of ``<cb{i}_{j}>`` (N rows of K ids)."""
    think_open: int
    think_close: int
    motion_open: int
    motion_close: int
    eos: int
    """End-of-sequence id (ends a response)."""

    def code_of(self) -> dict[int, tuple[int, int]]:
        """Token id → (codebook i, code j)."""
        return {t: (i, j) for i, row in enumerate(self.code_ids) for j, t in enumerate(row)}


def _token_id(tokenizer: Any, token: str) -> int:
    ids = tokenizer.convert_tokens_to_ids([token])
    tid = ids[0] if ids else None
    if tid is None or tid == tokenizer.unk_token_id:
        raise KeyError(f"token {token!r} is not in the tokenizer; call extend_tokenizer first")
    return int(tid)


def extend_tokenizer(tokenizer: Any, num_codebooks: int, codebook_size: int) -> int:
    """Add the structure tokens and the N·K motion tokens (those missing) to ``tokenizer``.

    Added as non-special ``AddedToken``s (never split, kept by ``decode(skip_special_tokens=
    True)``, no whitespace stripping), so a response decodes back to its exact text.

    Args:
        tokenizer: Any ``PreTrainedTokenizer(Fast)``; modified in place.
        num_codebooks: N sub-codebooks.
        codebook_size: K codes per sub-codebook.

    Returns:
        How many tokens were added (0 when the tokenizer already had them all).
    """
    from tokenizers import AddedToken

    if num_codebooks < 1 or codebook_size < 1:
        raise ValueError("`num_codebooks` and `codebook_size` must be >= 1")
    vocab = tokenizer.get_vocab()
    wanted = [*STRUCTURE_TOKENS, *token_vocabulary(num_codebooks, codebook_size)]
    missing = [t for t in wanted if t not in vocab]
    if not missing:
        return 0
    return int(tokenizer.add_tokens([AddedToken(t, single_word=False, lstrip=False,
                                                rstrip=False, normalized=False, special=False)
                                     for t in missing]))


def motion_vocab(tokenizer: Any, num_codebooks: int, codebook_size: int) -> MotionVocab:
    """The ids of the motion/structure tokens in an extended tokenizer.

    Raises:
        KeyError: a token is missing (the tokenizer was not extended), or no eos token.
    """
    if tokenizer.eos_token_id is None:
        raise KeyError("the tokenizer has no eos token")
    codes = tuple(tuple(_token_id(tokenizer, motion_token(i, j)) for j in range(codebook_size))
                  for i in range(num_codebooks))
    return MotionVocab(num_codebooks, codebook_size, codes,
                       *(_token_id(tokenizer, t) for t in STRUCTURE_TOKENS),
                       eos=int(tokenizer.eos_token_id))


def resize_embeddings(model: torch.nn.Module, vocab_size: int) -> int:
    """Grow the input embedding (and an untied LM head) to ``vocab_size`` rows.

    New rows start at the mean of the existing rows. A model already that large is left alone.

    Returns:
        The model's vocabulary size afterwards.
    """
    import torch

    emb = model.get_input_embeddings()
    old = int(emb.weight.shape[0])
    if vocab_size <= old:
        return old
    model.resize_token_embeddings(vocab_size, mean_resizing=False)
    with torch.no_grad():
        new_emb = model.get_input_embeddings().weight
        new_emb[old:] = new_emb[:old].mean(dim=0, keepdim=True)
        head = model.get_output_embeddings()
        if head is not None and head.weight.data_ptr() != new_emb.data_ptr():
            head.weight[old:] = head.weight[:old].mean(dim=0, keepdim=True)
    return int(model.get_input_embeddings().weight.shape[0])
