"""The SFT grammar loss: states follow the template, the loss has its analytic values."""

from __future__ import annotations

import math
import os

import pytest
import torch

os.environ.setdefault("HF_HUB_OFFLINE", "1")
torch.set_num_threads(1)

from lla_tasks.lla.base_model import train_bpe_tokenizer  # noqa: E402
from lla_tasks.lla.constrained import MotionGrammarProcessor  # noqa: E402
from lla_tasks.lla.grammar_loss import IGNORE, GrammarTable, grammar_loss  # noqa: E402
from lla_tasks.lla.vocab import extend_tokenizer, motion_vocab  # noqa: E402

N, K = 3, 4


@pytest.fixture(scope="module")
def setup():
    tok = train_bpe_tokenizer(["a person waves the right hand", "1. step back\n2. kick"], 300)
    extend_tokenizer(tok, N, K)
    v = motion_vocab(tok, N, K)
    return tok, v, GrammarTable(v, tok, len(tok))


def _response(tok, v) -> list[int]:
    text = tok.encode("wave", add_special_tokens=False)
    c = v.code_ids
    return ([v.think_open, *text, v.think_close, v.motion_open, c[0][1], c[1][2], c[2][3],
             c[0][0], c[1][0], c[2][0], v.motion_close, v.eos])


def test_states_name_the_template_positions(setup) -> None:
    """Hand-written states of <think>wave</think><motion> 2 cycles </motion> eos."""
    tok, v, table = setup
    resp = _response(tok, v)
    words = len(resp) - 11  # 4 tags, 6 codes, eos
    labels = torch.tensor([[-100, -100, *resp, -100]])  # prompt, response, padding
    got = [table.names[s] if s != IGNORE else None for s in table.states(labels)[0].tolist()]
    want = ([None, None, "think_open", *["free"] * (words + 1), "motion_open", "cb0", "cb1",
             "cb2", "cb0_or_close", "cb1", "cb2", "cb0_or_close", "eos", None])
    assert got == want


def test_states_match_the_constrained_decoder(setup) -> None:
    """At every prefix of a well-formed response, the table's state is the decoder's state
    (the decoder's own implementation, with budgets that never bind)."""
    tok, v, table = setup
    resp = _response(tok, v)
    proc = MotionGrammarProcessor(v, tok, 0, 10**6)
    states = table.states(torch.tensor([resp]))[0].tolist()
    for t in range(len(resp)):
        assert table.names[states[t]] == proc.state(resp[:t])


def test_loss_is_zero_when_all_mass_is_legal_and_analytic_when_uniform(setup) -> None:
    """All probability on allowed tokens -> ~0; uniform logits -> mean -log(|allowed|/V)."""
    tok, v, table = setup
    resp = _response(tok, v)
    labels = torch.tensor([[-100, *resp]])
    width = len(tok)
    states = table.states(labels[:, 1:])[0]
    allow = table.allow[states]  # (L-1, V): what may come at each target
    legal_logits = torch.where(allow, 0.0, -1e4)[None]
    logits = torch.cat([legal_logits, torch.zeros(1, 1, width)], dim=1)  # last column unused
    assert float(grammar_loss(logits, labels, table)) < 1e-6
    uniform = torch.zeros(1, labels.shape[1], width)
    want = sum(-math.log(int(a.sum()) / width) for a in allow) / len(allow)
    assert float(grammar_loss(uniform, labels, table)) == pytest.approx(want, rel=1e-5)


def test_loss_grows_with_mass_on_a_wrong_sub_codebook(setup) -> None:
    """Raising the logit of a cb0 code where cb1 must come raises the loss; gradients flow."""
    tok, v, table = setup
    resp = _response(tok, v)
    labels = torch.tensor([[-100, *resp]])
    t = resp.index(v.code_ids[0][1]) + 1  # logits column predicting the first cb1 token
    base = torch.zeros(1, labels.shape[1], len(tok), requires_grad=True)
    bad = base.detach().clone()
    bad[0, t, v.code_ids[0][2]] = 8.0
    plain = float(grammar_loss(base.detach(), labels, table))
    assert float(grammar_loss(bad, labels, table)) > plain
    grammar_loss(base, labels, table).backward()
    assert float(base.grad[0, t, v.code_ids[0][2]]) > 0  # descent lowers the illegal logit
    assert float(base.grad[0, t, v.code_ids[1][0]]) < 0  # and raises the legal ones
