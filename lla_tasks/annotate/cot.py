"""Motion chain-of-thought text: parsing free model output into ordered steps, and validation.

A valid CoT is a non-empty list of ordered steps, written canonically as numbered lines::

    1. Walks forward at about 1.2 m/s for 3.0 s.
    2. Stops and waves the right hand.

:func:`parse_cot` accepts what models actually write: an optional ``<think>…</think>`` wrapper
or code fence, numbered lines (``1.``, ``1)``, ``Step 1:``), numbered steps run together on one
line, or bullet lists (renumbered in order); text after a step up to the next number continues
that step. It never raises: output it cannot read comes back with ``valid=False`` and a
``problem`` naming why (``empty``, ``no_steps``, ``out_of_order``, ``too_many_steps``,
``step_too_long``, ``too_long``, ``not_text``), with the raw text kept.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass

__all__ = ["CotResult", "CotLimits", "parse_cot", "format_steps", "validate_steps"]

_LINE_NUM = re.compile(r"^\s*(?:\*\*)?(?:step\s*)?(\d{1,3})\s*[.):]\s*(?:\*\*)?\s*(.*)$",
                       re.IGNORECASE)
_INLINE_NUM = re.compile(r"(?:(?<=\s)|^)(?:step\s*)?(\d{1,3})[.)]\s+", re.IGNORECASE)
_BULLET = re.compile(r"^\s*[-*•]\s+(.*)$")


@dataclass(frozen=True)
class CotLimits:
    """Bounds a CoT must respect (from the ``annotate`` params block)."""

    max_steps: int = 8
    max_step_chars: int = 300
    max_chars: int = 2000

    def __post_init__(self) -> None:
        if self.max_steps < 1 or self.max_step_chars < 1 or self.max_chars < 1:
            raise ValueError("CoT limits must be >= 1")


@dataclass(frozen=True)
class CotResult:
    """A parsed chain-of-thought.

    ``steps`` are the step texts without numbers; ``text`` their canonical numbered form (empty
    when invalid); ``raw`` what the backend returned.
    """

    steps: tuple[str, ...]
    text: str
    valid: bool
    problem: str
    raw: str


def format_steps(steps: Sequence[str]) -> str:
    """Canonical numbered form: ``"1. …\\n2. …"``."""
    return "\n".join(f"{i}. {s}" for i, s in enumerate(steps, 1))


def _strip_wrappers(raw: str) -> str:
    text = raw.strip()
    m = re.search(r"<think>(.*?)(?:</think>|$)", text, re.DOTALL | re.IGNORECASE)
    if m:
        text = m.group(1)
    text = re.sub(r"^```\w*\s*|\s*```$", "", text.strip())
    return text.strip()


def _numbered_lines(text: str) -> list[tuple[int, str]]:
    """``(number, text)`` per numbered line; following unnumbered lines continue a step."""
    out: list[tuple[int, str]] = []
    for line in text.splitlines():
        m = _LINE_NUM.match(line)
        if m:
            out.append((int(m.group(1)), m.group(2).strip()))
        elif out and line.strip():
            num, prev = out[-1]
            out[-1] = (num, f"{prev} {line.strip()}".strip())
    return out


def _inline_numbered(text: str) -> list[tuple[int, str]]:
    """``1. a 2. b`` on one line (numbers must start at 1 to count)."""
    marks = list(_INLINE_NUM.finditer(text))
    if not marks or marks[0].group(1) != "1":
        return []
    out = []
    for k, m in enumerate(marks):
        end = marks[k + 1].start() if k + 1 < len(marks) else len(text)
        out.append((int(m.group(1)), text[m.end():end].strip()))
    return out


def _split_steps(text: str) -> list[tuple[int, str]]:
    """``(number, text)`` steps of ``text``: numbered lines, else inline numbers, else bullets."""
    numbered = _numbered_lines(text)
    if len(numbered) >= 2 or (numbered and len(_inline_numbered(text)) < 2):
        return numbered
    inline = _inline_numbered(" ".join(text.split()))
    if inline:
        return inline
    bullets = [m.group(1).strip() for line in text.splitlines() if (m := _BULLET.match(line))]
    return list(enumerate(bullets, 1))


def _looks_like_text(step: str) -> bool:
    words = re.findall(r"[A-Za-z]{2,}", step)
    letters = sum(c.isalpha() for c in step)
    return len(words) >= 2 and letters >= 0.5 * max(len(step.replace(" ", "")), 1)


def validate_steps(steps: Sequence[str], limits: CotLimits) -> str:
    """The first problem of a step list ("" when valid)."""
    if not steps:
        return "no_steps"
    if len(steps) > limits.max_steps:
        return "too_many_steps"
    if any(not s for s in steps):
        return "empty_step"
    if any(len(s) > limits.max_step_chars for s in steps):
        return "step_too_long"
    if len(format_steps(steps)) > limits.max_chars:
        return "too_long"
    if not all(_looks_like_text(s) for s in steps):
        return "not_text"
    return ""


def parse_cot(raw: str, limits: CotLimits | None = None) -> CotResult:
    """Parse and validate backend output (never raises; see the module docstring)."""
    limits = limits or CotLimits()
    text = _strip_wrappers(raw or "")
    if not text:
        return CotResult((), "", False, "empty", raw or "")
    found = _split_steps(text)
    numbers = [n for n, _ in found]
    steps = tuple(" ".join(s.split()) for _, s in found)
    if found and numbers != list(range(1, len(numbers) + 1)):
        return CotResult(steps, "", False, "out_of_order", raw)
    problem = validate_steps(steps, limits)
    return CotResult(steps, "" if problem else format_steps(steps), not problem, problem, raw)
