"""Prompt templates for the VLM backends (defaults; params.yaml ``annotate.prompts`` overrides).

The paper (sec. 3.3) gives a VLM rendered motion as context and asks for a motion
chain-of-thought for abstract or compositional captions; its prompt is not published, so the
default here states what the renders show (capsule skeleton, left limbs blue, right limbs red,
0.5 m floor squares, frames in time order with their times) and asks for ordered numbered
steps in the person's own frame — the format :func:`lla_tasks.annotate.cot.parse_cot` reads.

Placeholders (``str.format``): ``{caption}``, ``{seconds}`` (clip length, s), ``{frames}``
(images attached), ``{max_steps}``. Unknown placeholders are rejected when the config is built.
"""

from __future__ import annotations

import string
from dataclasses import dataclass

__all__ = ["PromptConfig", "PLACEHOLDERS", "DEFAULT_SYSTEM", "DEFAULT_USER", "render_prompt"]

PLACEHOLDERS: frozenset[str] = frozenset({"caption", "seconds", "frames", "max_steps"})

DEFAULT_SYSTEM = (
    "You are a motion analyst. You are shown frames rendered from a human motion capture clip: "
    "a capsule skeleton on a checkered floor whose squares are 0.5 m wide; the left arm and leg "
    "are blue, the right arm and leg red, the trunk and head grey. Frames are in time order and "
    "labelled with their number and time. You explain the motion as a chain of thought: the "
    "ordered body movements that make it up."
)

DEFAULT_USER = (
    'The clip lasts {seconds:.1f} s and its description is: "{caption}".\n'
    "Looking at the {frames} frame(s), break the motion into at most {max_steps} steps in the "
    "order they happen. Each step is one movement: say which body parts move, the direction "
    "(forward, backward, left, right from the person's own point of view), how far or how many "
    "times. Answer only with numbered lines: \"1. ...\", \"2. ...\"."
)


@dataclass(frozen=True)
class PromptConfig:
    """The ``annotate.prompts`` block: system and user templates."""

    system: str = DEFAULT_SYSTEM
    """System message (placeholders allowed)."""
    user: str = DEFAULT_USER
    """User message; must contain ``{caption}``."""

    def __post_init__(self) -> None:
        for name, template in (("system", self.system), ("user", self.user)):
            try:
                fields = {f for _, f, _, _ in string.Formatter().parse(template) if f}
            except ValueError as exc:
                raise ValueError(f"prompts.{name}: not a valid template ({exc})") from exc
            unknown = {f.split(".")[0].split("[")[0] for f in fields} - PLACEHOLDERS
            if unknown:
                raise ValueError(f"prompts.{name}: unknown placeholders {sorted(unknown)}; "
                                 f"allowed: {sorted(PLACEHOLDERS)}")
        if "{caption" not in self.user:
            raise ValueError("prompts.user must contain {caption}")


def render_prompt(cfg: PromptConfig, caption: str, seconds: float, frames: int,
                  max_steps: int) -> tuple[str, str]:
    """The (system, user) messages for one caption."""
    values = {"caption": caption, "seconds": seconds, "frames": frames, "max_steps": max_steps}
    return cfg.system.format(**values), cfg.user.format(**values)
