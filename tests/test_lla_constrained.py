"""The grammar-constrained logits processor never lets a malformed response through."""

from __future__ import annotations

import os

import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

os.environ.setdefault("HF_HUB_OFFLINE", "1")
torch.set_num_threads(1)

from lla_tasks.lla.base_model import train_bpe_tokenizer  # noqa: E402
from lla_tasks.lla.constrained import MotionGrammarProcessor, min_response_tokens  # noqa: E402
from lla_tasks.lla.response import parse_response  # noqa: E402
from lla_tasks.lla.vocab import extend_tokenizer, motion_vocab  # noqa: E402

N, K, EXTRA = 3, 5, 7  # EXTRA: padded embedding rows beyond the tokenizer (never allowed)
CORPUS = ["a person waves the right hand", "someone walks <forward> then turns",
          "the man jumps > twice", "1. step back\n2. kick"]


@pytest.fixture(scope="module")
def tok():
    t = train_bpe_tokenizer(CORPUS, 320)
    extend_tokenizer(t, N, K)
    return t


def _rollout(tok, seed: int, max_new: int, min_steps: int, max_steps: int, max_cot: int,
             bias: float) -> tuple[list[int], bool]:
    """Sample a response under the processor from random (adversarially biased) logits."""
    v = motion_vocab(tok, N, K)
    prompt = [5, 6]
    proc = MotionGrammarProcessor(v, tok, len(prompt), max_new, min_steps, max_steps, max_cot)
    g = torch.Generator().manual_seed(seed)
    attack = torch.tensor([v.eos, v.motion_close, v.think_close, v.think_open, v.motion_open,
                           tok.pad_token_id, *tok.all_special_ids])
    gen: list[int] = []
    while len(gen) < max_new:
        scores = torch.randn(1, len(tok) + EXTRA, generator=g)
        scores[0, attack] += bias
        masked = proc(torch.tensor([prompt + gen]), scores)
        allowed = torch.isfinite(masked[0])
        assert allowed.any(), f"no continuation allowed after {gen}"
        assert not allowed[len(tok):].any(), "an id beyond the tokenizer was allowed"
        choice = int(torch.argmax(masked[0] - torch.log(-torch.log(
            torch.rand(masked.shape[1], generator=g)))))
        assert allowed[choice]
        gen.append(choice)
        if choice == v.eos:
            return gen, True
    return gen, False


@settings(max_examples=60, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2**31 - 1), extra_budget=st.integers(0, 40),
       min_steps=st.integers(1, 3), span=st.integers(0, 4), max_cot=st.integers(0, 8),
       bias=st.sampled_from([0.0, 3.0, 8.0]))
def test_every_sampled_response_is_well_formed(tok, seed: int, extra_budget: int, min_steps: int,
                                               span: int, max_cot: int, bias: float) -> None:
    """Whatever the logits, the processor reaches eos within the budget and the text parses."""
    max_new = min_response_tokens(N, min_steps) + extra_budget
    gen, finished = _rollout(tok, seed, max_new, min_steps, min_steps + span, max_cot, bias)
    assert finished, "the response did not end within max_new_tokens"
    text = tok.decode(gen[:-1], skip_special_tokens=False)
    r = parse_response(text, N, K, min_steps=min_steps)
    assert r.ok, (r.reason, r.detail, text)
    assert min_steps <= r.num_steps <= min_steps + span


def test_budget_below_the_shortest_response_is_refused(tok) -> None:
    """A max_new_tokens that cannot fit the shortest response is an error at construction."""
    v = motion_vocab(tok, N, K)
    with pytest.raises(ValueError, match="shortest"):
        MotionGrammarProcessor(v, tok, 1, min_response_tokens(N, 2) - 1, min_steps=2)


def test_states_follow_the_template(tok) -> None:
    """The state machine forces the tags and the cyclic codebook order."""
    v = motion_vocab(tok, N, K)
    p = MotionGrammarProcessor(v, tok, 0, 100, min_steps=1, max_steps=2)
    c = v.code_ids
    assert p.state([]) == "think_open"
    assert p.state([v.think_open]) == "free"
    assert p.state([v.think_open, v.think_close]) == "motion_open"
    head = [v.think_open, v.think_close, v.motion_open]
    assert p.state(head) == "cb0"
    assert p.state(head + [c[0][1]]) == "cb1"
    assert p.state(head + [c[0][1], c[1][0], c[2][4]]) == "cb0_or_close"
    two = head + [c[0][1], c[1][0], c[2][4]] * 2
    assert p.state(two) == "motion_close"
    assert p.state(two + [v.motion_close]) == "eos"
