"""Grammar loss for SFT: penalise the probability the model puts on ill-formed next tokens.

Our addition to the paper (whose SFT is next-token NLL only; it teaches the format through
the GRPO format reward). At every response position of a training example the response
grammar of :mod:`lla_tasks.lla.constrained` (the same allow-masks the constrained decoder
uses) says which next tokens keep the response well-formed, given the clean prefix. The
loss is the unlikelihood of the rest (Welleck et al. 2020):

    L_grammar = −Σ_t log(1 − p_illegal,t) = −Σ_t log Σ_{v allowed at t} p(v | y_<t)

summed over the response targets and divided by the same count as the NLL, so the two are
on one scale. The NLL already raises the target token, which is allowed; this term also
pushes down the *other* illegal tokens (a motion code inside the think block, a code of
the wrong sub-codebook), which is what unconstrained sampling at temperature > 0 trips over
on prompts it has not seen. Budget rules of the decoder (forced closes) are not applied:
the training responses are within budget by construction.

States, for the target at response position t (prefix y_<t):
``think_open`` (t = 0) · ``free`` (inside the think block) · ``motion_open`` (after
``</think>``) · ``cb{i}`` / ``cb0_or_close`` (inside the motion block, by the count of
codes so far) · ``eos`` (after ``</motion>``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch

from lla_tasks.lla.constrained import MotionGrammarProcessor
from lla_tasks.lla.vocab import MotionVocab

__all__ = ["IGNORE", "GrammarTable", "response_states", "grammar_loss"]

IGNORE = -1
"""State index of a position that is not a response target."""


def response_states(response: Sequence[int], vocab: MotionVocab, index: dict[str, int]
                    ) -> list[int]:
    """State index (into ``index``) of every target in ``response`` (one linear scan).

    Args:
        response: The response token ids, in order (``<think>`` … ``</motion>`` eos).
        vocab: Motion/structure ids.
        index: State name → row of the allow table.

    Returns:
        ``len(response)`` state indices; :data:`IGNORE` after eos.
    """
    n = vocab.num_codebooks
    out: list[int] = []
    phase, codes = "start", 0
    for tok in response:
        if phase == "start":
            out.append(index["think_open"])
            phase = "think" if tok == vocab.think_open else "done"
        elif phase == "think":
            out.append(index["free"])
            if tok == vocab.think_close:
                phase = "after_think"
        elif phase == "after_think":
            out.append(index["motion_open"])
            phase = "motion" if tok == vocab.motion_open else "done"
        elif phase == "motion":
            if codes % n:
                out.append(index[f"cb{codes % n}"])
            else:
                out.append(index["cb0" if codes == 0 else "cb0_or_close"])
            if tok == vocab.motion_close:
                phase = "after_motion"
            else:
                codes += 1
        elif phase == "after_motion":
            out.append(index["eos"])
            phase = "done"
        else:
            out.append(IGNORE)
    return out


class GrammarTable:
    """Allow-masks per grammar state and the per-example state sequences.

    Args:
        vocab: Motion/structure ids of the tokenizer.
        tokenizer: The tokenizer (free-text ids: no special tokens, no ``<``/``>`` pieces).
        width: Logit width (the model's vocabulary rows, at least ``len(tokenizer)``).
    """

    def __init__(self, vocab: MotionVocab, tokenizer: Any, width: int) -> None:
        proc = MotionGrammarProcessor(vocab, tokenizer, prompt_length=0, max_new_tokens=10**6)
        masks = proc.mask_set(width, torch.device("cpu"))
        self.names = sorted(masks)
        self.index = {name: i for i, name in enumerate(self.names)}
        self.allow = torch.stack([masks[name] for name in self.names])  # (S, V) bool
        self.vocab = vocab

    def states(self, labels: torch.Tensor) -> torch.Tensor:
        """``(B, L)`` state index of the target at every label position (:data:`IGNORE` on
        prompt, padding and after eos) from right-padded ``labels`` (``-100`` = ignored)."""
        out = torch.full(labels.shape, IGNORE, dtype=torch.long)
        for b, row in enumerate(labels.tolist()):
            cols = [t for t, y in enumerate(row) if y != -100]
            if not cols:
                continue
            states = response_states([row[t] for t in cols], self.vocab, self.index)
            out[b, cols] = torch.tensor(states, dtype=torch.long)
        return out


def grammar_loss(logits: torch.Tensor, labels: torch.Tensor, table: GrammarTable,
                 denominator: torch.Tensor | float | None = None) -> torch.Tensor:
    """Summed ``−log p(allowed next token)`` over the response targets, over ``denominator``.

    Args:
        logits: ``(B, L, V)`` model outputs; position t predicts ``labels[:, t + 1]``
            (Hugging Face's causal shift).
        labels: ``(B, L)`` targets, ``-100`` where not trained.
        table: The grammar.
        denominator: Divides the sum (the NLL's token count, so both share a scale);
            ``None`` = the number of counted targets.

    Targets whose own label the grammar would not allow are skipped (never the case for
    responses built by :mod:`lla_tasks.lla.data`; kept so odd data cannot give infinities).
    """
    states = table.states(labels[:, 1:].cpu()).to(logits.device)  # (B, L-1)
    target = labels[:, 1:]
    counted = states != IGNORE
    allow = table.allow.to(logits.device)[states.clamp(min=0)]  # (B, L-1, V)
    allow = allow[..., : logits.shape[-1]]
    label_ok = torch.gather(allow, -1, target.clamp(min=0).unsqueeze(-1)).squeeze(-1)
    counted = counted & label_ok
    logp = torch.log_softmax(logits[:, :-1].float(), dim=-1)
    legal = torch.logsumexp(logp.masked_fill(~allow, float("-inf")), dim=-1)  # (B, L-1)
    total = -torch.where(counted, legal, torch.zeros_like(legal)).sum()
    if denominator is None:
        denominator = counted.sum().clamp(min=1)
    return total / denominator
