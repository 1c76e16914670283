"""THE parser and validator of a model response, shared by generation, the GRPO format reward
and evaluation.

A well-formed response (paper section 3.3, format reward) is::

    <think>CoT text (may be empty)</think><motion><cb0_j><cb1_j>…<cb(N-1)_j><cb0_j>…</motion>

with only whitespace around the tags, motion tokens in cyclic sub-codebook order, every id in
``[0, K)``, a whole number of N-token cycles, and at least ``min_steps`` cycles. Anything else
is rejected with a ``reason`` code and a ``detail`` message naming what was wrong:

``empty`` · ``missing_think`` (no leading ``<think>``) · ``unclosed_think`` · ``missing_motion``
· ``unclosed_motion`` · ``duplicate_tag`` (a structure tag inside the CoT or the motion, or a
second block) · ``text_in_motion`` (non-token text between motion tokens) · ``trailing_text``
(after ``</motion>``) · ``empty_motion`` · ``wrong_order`` · ``invalid_id`` ·
``incomplete_cycle`` · ``too_short``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

from lla_tasks.lla.vocab import MOTION_CLOSE, MOTION_OPEN, STRUCTURE_TOKENS, THINK_CLOSE, THINK_OPEN

__all__ = ["ParsedResponse", "REASONS", "parse_response", "cot_steps", "format_reward"]

REASONS = ("ok", "empty", "missing_think", "unclosed_think", "missing_motion", "unclosed_motion",
           "duplicate_tag", "text_in_motion", "trailing_text", "empty_motion", "wrong_order",
           "invalid_id", "incomplete_cycle", "too_short")
"""Every ``ParsedResponse.reason``."""

_TOKEN = re.compile(r"<cb(\d+)_(\d+)>")
_STEP_PREFIX = re.compile(r"^\s*(?:\d+[.)]|[-*•])\s*")


@dataclass(frozen=True)
class ParsedResponse:
    """The outcome of :func:`parse_response`."""

    ok: bool
    """Well-formed (the format reward is 1)."""
    reason: str
    """``ok`` or the first problem found (one of :data:`REASONS`)."""
    detail: str
    """Human-readable explanation of ``reason``."""
    text: str
    """The response text as given."""
    cot: str = ""
    """Think-block text, stripped (also filled for some malformed responses)."""
    steps: tuple[str, ...] = ()
    """CoT split into steps (non-empty lines, list markers removed)."""
    motion_text: str = ""
    """The text between ``<motion>`` and ``</motion>``."""
    token_ids: np.ndarray | None = field(default=None, repr=False)
    """``(S, N)`` int64 ids when ok, else None."""

    @property
    def num_steps(self) -> int:
        """Latent steps S (0 when malformed)."""
        return 0 if self.token_ids is None else int(self.token_ids.shape[0])

    def as_dict(self) -> dict:
        """JSON-ready summary (ids as nested lists)."""
        return {"ok": self.ok, "reason": self.reason, "detail": self.detail, "cot": self.cot,
                "steps": list(self.steps), "num_steps": self.num_steps,
                "token_ids": None if self.token_ids is None else self.token_ids.tolist()}


def cot_steps(cot: str) -> tuple[str, ...]:
    """Non-empty lines of a CoT with leading ``1.``, ``2)``, ``-`` markers removed."""
    return tuple(s for s in (_STEP_PREFIX.sub("", line).strip() for line in cot.splitlines())
                 if s)


def _fail(text: str, reason: str, detail: str, cot: str = "", motion: str = "") -> ParsedResponse:
    return ParsedResponse(False, reason, detail, text, cot, cot_steps(cot), motion)


def _split_blocks(text: str) -> ParsedResponse | tuple[str, str]:
    """The (CoT, motion) texts of the template, or the failure."""
    body = text.strip()
    if not body:
        return _fail(text, "empty", "the response is empty")
    if not body.startswith(THINK_OPEN):
        return _fail(text, "missing_think", f"the response must begin with {THINK_OPEN}, "
                     f"got {body[:30]!r}")
    end = body.find(THINK_CLOSE)
    if end < 0:
        return _fail(text, "unclosed_think", f"no {THINK_CLOSE} after {THINK_OPEN}")
    cot, rest = body[len(THINK_OPEN):end], body[end + len(THINK_CLOSE):].strip()
    if any(tag in cot for tag in STRUCTURE_TOKENS):
        return _fail(text, "duplicate_tag", "a structure tag inside the think block", cot)
    if not rest.startswith(MOTION_OPEN):
        return _fail(text, "missing_motion", f"{MOTION_OPEN} must follow {THINK_CLOSE}, "
                     f"got {rest[:30]!r}", cot)
    close = rest.find(MOTION_CLOSE)
    if close < 0:
        return _fail(text, "unclosed_motion", f"no {MOTION_CLOSE} after {MOTION_OPEN}", cot,
                     rest[len(MOTION_OPEN):])
    motion, tail = rest[len(MOTION_OPEN):close], rest[close + len(MOTION_CLOSE):]
    if any(tag in motion for tag in STRUCTURE_TOKENS):
        return _fail(text, "duplicate_tag", "a structure tag inside the motion block", cot, motion)
    if tail.strip():
        return _fail(text, "trailing_text", f"text after {MOTION_CLOSE}: {tail.strip()[:30]!r}",
                     cot, motion)
    return cot, motion


def _motion_pairs(motion: str) -> list[tuple[int, int]] | str:
    """``(codebook, code)`` of every token, or the offending non-token text."""
    pairs, pos = [], 0
    for m in _TOKEN.finditer(motion):
        if motion[pos:m.start()].strip():
            return motion[pos:m.start()].strip()
        pairs.append((int(m.group(1)), int(m.group(2))))
        pos = m.end()
    return motion[pos:].strip() or pairs


def parse_response(text: str, num_codebooks: int, codebook_size: int, min_steps: int = 1
                   ) -> ParsedResponse:
    """Parse and validate one response (see the module docstring for the rules).

    Args:
        text: Decoded response (generated text after the prompt; eos/pad already removed).
        num_codebooks: N sub-codebooks.
        codebook_size: K codes per sub-codebook.
        min_steps: Fewest whole N-token cycles accepted.

    Returns:
        A :class:`ParsedResponse`; ``token_ids`` is ``(S, N)`` int64 when ``ok``.
    """
    blocks = _split_blocks(text)
    if isinstance(blocks, ParsedResponse):
        return blocks
    cot, motion = blocks
    cot = cot.strip()
    pairs = _motion_pairs(motion)
    if isinstance(pairs, str):
        return _fail(text, "text_in_motion", f"non-token text {pairs[:30]!r} in the motion",
                     cot, motion)
    if not pairs:
        return _fail(text, "empty_motion", "no motion tokens between the motion tags", cot, motion)
    for k, (cb, code) in enumerate(pairs):
        if cb != k % num_codebooks:
            return _fail(text, "wrong_order", f"token {k} is <cb{cb}_{code}>, expected "
                         f"sub-codebook {k % num_codebooks} (cyclic order)", cot, motion)
        if not 0 <= code < codebook_size:
            return _fail(text, "invalid_id", f"token {k} <cb{cb}_{code}>: id outside "
                         f"[0, {codebook_size})", cot, motion)
    if len(pairs) % num_codebooks:
        return _fail(text, "incomplete_cycle", f"{len(pairs)} tokens is not a whole number of "
                     f"{num_codebooks}-token cycles", cot, motion)
    ids = np.array([c for _, c in pairs], np.int64).reshape(-1, num_codebooks)
    if len(ids) < min_steps:
        return _fail(text, "too_short", f"{len(ids)} steps < {min_steps}", cot, motion)
    return ParsedResponse(True, "ok", f"{len(ids)} steps of {num_codebooks} tokens", text, cot,
                          cot_steps(cot), motion, ids)


def format_reward(text: str, num_codebooks: int, codebook_size: int, min_steps: int = 1
                  ) -> float:
    """The paper's binary format reward ``r_format`` = 1 if well-formed else 0."""
    return float(parse_response(text, num_codebooks, codebook_size, min_steps).ok)
