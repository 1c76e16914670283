"""The shared response parser/validator and the motion vocabulary extension."""

from __future__ import annotations

import os

import numpy as np
import pytest
import torch

os.environ.setdefault("HF_HUB_OFFLINE", "1")
torch.set_num_threads(1)

from lla_tasks.lla.response import REASONS, format_reward, parse_response  # noqa: E402

N, K = 3, 8


def _motion(ids: list[tuple[int, int]]) -> str:
    return "".join(f"<cb{i}_{j}>" for i, j in ids)


GOOD = "<think>1. step back\n2. wave</think><motion>" + _motion(
    [(0, 1), (1, 2), (2, 3), (0, 7), (1, 0), (2, 5)]) + "</motion>"


def test_good_response_parses_to_ids_and_steps() -> None:
    """A well-formed response gives (S, N) ids, the CoT and its steps."""
    r = parse_response(GOOD, N, K)
    assert r.ok and r.reason == "ok"
    np.testing.assert_array_equal(r.token_ids, [[1, 2, 3], [7, 0, 5]])
    assert r.cot == "1. step back\n2. wave" and r.steps == ("step back", "wave")
    assert format_reward(GOOD, N, K) == 1.0


def test_empty_think_and_whitespace_are_accepted() -> None:
    """An atomic response (empty think) with whitespace between tokens is well-formed."""
    text = "  <think></think>\n<motion> <cb0_0> <cb1_1>\n<cb2_2> </motion>\n"
    r = parse_response(text, N, K)
    assert r.ok and r.cot == "" and r.num_steps == 1


@pytest.mark.parametrize(("text", "reason"), [
    ("", "empty"),
    ("   ", "empty"),
    ("<motion><cb0_0><cb1_0><cb2_0></motion>", "missing_think"),
    ("hello <think></think><motion><cb0_0><cb1_0><cb2_0></motion>", "missing_think"),
    ("<think>wave<motion><cb0_0><cb1_0><cb2_0></motion>", "unclosed_think"),
    ("<think></think><cb0_0><cb1_0><cb2_0></motion>", "missing_motion"),
    ("<think></think><motion><cb0_0><cb1_0><cb2_0>", "unclosed_motion"),
    ("<think><think></think><motion><cb0_0><cb1_0><cb2_0></motion>", "duplicate_tag"),
    ("<think></think><motion><cb0_0><think><cb1_0><cb2_0></motion>", "duplicate_tag"),
    ("<think></think><motion><cb0_0>wave<cb1_0><cb2_0></motion>", "text_in_motion"),
    ("<think></think><motion><cb0_0><cb1_0><cb2_0></motion> and more", "trailing_text"),
    ("<think></think><motion><cb0_0><cb1_0><cb2_0></motion><motion></motion>", "trailing_text"),
    ("<think></think><motion></motion>", "empty_motion"),
    ("<think></think><motion><cb0_0><cb2_0><cb1_0></motion>", "wrong_order"),
    ("<think></think><motion><cb1_0><cb2_0><cb0_0></motion>", "wrong_order"),
    ("<think></think><motion><cb0_0><cb1_8><cb2_0></motion>", "invalid_id"),
    ("<think></think><motion><cb0_0><cb1_0><cb2_0><cb0_1></motion>", "incomplete_cycle"),
])
def test_bad_responses_are_rejected_with_their_reason(text: str, reason: str) -> None:
    """Each malformed response is rejected, naming the first problem."""
    r = parse_response(text, N, K)
    assert not r.ok and r.reason == reason and r.token_ids is None
    assert r.reason in REASONS and r.detail
    assert format_reward(text, N, K) == 0.0


def test_min_steps() -> None:
    """Fewer cycles than ``min_steps`` is ``too_short``."""
    assert parse_response(GOOD, N, K, min_steps=3).reason == "too_short"
    assert parse_response(GOOD, N, K, min_steps=2).ok


def test_roundtrip_with_tokenizer_ids_to_text() -> None:
    """The tokenizer stage's text form parses back to the same ids."""
    from lla_tasks.lla.data import response_text

    ids = np.random.default_rng(0).integers(0, K, (5, N))
    r = parse_response(response_text("turn left", ids), N, K)
    assert r.ok and r.cot == "turn left"
    np.testing.assert_array_equal(r.token_ids, ids)


def test_extend_tokenizer_adds_tokens_once_and_keeps_them_whole() -> None:
    """Motion/structure tokens are added once, never split, and decode to their text."""
    from lla_tasks.lla.base_model import train_bpe_tokenizer
    from lla_tasks.lla.vocab import extend_tokenizer, motion_vocab

    tok = train_bpe_tokenizer(["a person waves the right hand", "someone walks"], 300)
    before = len(tok)
    assert extend_tokenizer(tok, N, K) == 4 + N * K
    assert extend_tokenizer(tok, N, K) == 0 and len(tok) == before + 4 + N * K
    ids = tok(GOOD, add_special_tokens=False)["input_ids"]
    v = motion_vocab(tok, N, K)
    assert ids[0] == v.think_open and ids[-1] == v.motion_close
    assert [i for i in ids if i in v.code_of()] == [v.code_ids[k % N][j] for k, j in
                                                     enumerate([1, 2, 3, 7, 0, 5])]
    assert tok.decode(ids, skip_special_tokens=True) == GOOD


def test_resize_embeddings_grows_rows_at_the_mean() -> None:
    """New embedding rows start at the mean of the old rows; old rows are unchanged."""
    from lla_tasks.lla.base_model import build_default_model
    from lla_tasks.lla.config import ModelConfig
    from lla_tasks.lla.vocab import resize_embeddings

    cfg = ModelConfig(hidden_size=16, num_layers=1, num_heads=2, num_kv_heads=1,
                      intermediate_size=32, max_positions=32)
    model = build_default_model(cfg, 300, 1, 0, seed=0)
    old = model.get_input_embeddings().weight.detach().clone()
    assert resize_embeddings(model, 340) == 340
    new = model.get_input_embeddings().weight.detach()
    torch.testing.assert_close(new[:300], old)
    torch.testing.assert_close(new[300:], old.mean(0, keepdim=True).expand(40, -1))
    assert model.get_output_embeddings().weight.shape[0] == 340
    assert model(torch.tensor([[339, 5]])).logits.shape == (1, 2, 340)
