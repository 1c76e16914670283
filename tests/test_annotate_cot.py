"""CoT parsing and validation: what models write becomes ordered steps, or a named problem."""

from __future__ import annotations

import pytest

from lla_tasks.annotate.cot import CotLimits, format_steps, parse_cot


@pytest.mark.parametrize("raw", [
    "1. Walks forward.\n2. Turns left.",
    "<think>1) walks forward\n2) turns left</think>",
    "Step 1: walks forward\nStep 2: turns left",
    "1. walks forward 2. turns left",
    "- walks forward\n- turns left",
    "```\n1. walks forward\n2. turns left\n```",
])
def test_formats_models_write_parse_to_two_steps(raw: str) -> None:
    """Numbered lines, inline numbers, bullets, think tags and code fences all parse."""
    res = parse_cot(raw)
    assert res.valid and len(res.steps) == 2
    assert res.text.startswith("1. ") and "\n2. " in res.text


def test_continuation_lines_join_their_step() -> None:
    """Unnumbered lines after a step continue it."""
    res = parse_cot("1. walks forward and\n   keeps going\n2. stops")
    assert res.steps[0] == "walks forward and keeps going"


@pytest.mark.parametrize(("raw", "problem"), [
    ("", "empty"),
    ("The person walks forward.", "no_steps"),
    ("2. walks forward\n1. stops here", "out_of_order"),
    ("1. x7 @@ 9\n2. ## 12 %%", "not_text"),
])
def test_unreadable_output_is_reported_not_raised(raw: str, problem: str) -> None:
    """Garbage comes back invalid with the reason, never as an exception."""
    res = parse_cot(raw)
    assert not res.valid and res.problem == problem and res.text == "" and res.raw == raw


def test_limits_bound_steps_and_length() -> None:
    """Too many or too long steps are rejected by the configured limits."""
    many = format_steps([f"step number {i} moves" for i in range(10)])
    assert parse_cot(many, CotLimits(max_steps=8)).problem == "too_many_steps"
    long = "1. " + "walks forward " * 40
    assert parse_cot(long, CotLimits(max_step_chars=100)).problem == "step_too_long"
