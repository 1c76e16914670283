"""One GRPO round's data: sample K responses per prompt, execute them, score them.

- :func:`sample_group`: K sampled completions per prompt with the policy (``model.generate``
  on the prompt ids SFT trained on), kept as token ids for the loss and parsed with
  :func:`~lla_tasks.lla.response.parse_response` for the rewards.
- :class:`RewardContext`: the evaluator (φm, φt), the prompt clips' reference motions and the
  physics pool; :meth:`RewardContext.score` turns parsed responses into
  :class:`~lla_tasks.lla.grpo.rewards.RewardTerms` plus the physics outcomes.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from lla_tasks.lla.grpo import rewards as rw
from lla_tasks.lla.grpo.config import GrpoConfig
from lla_tasks.lla.grpo.physics import PhysicsJob, PhysicsOutcome, PhysicsPool
from lla_tasks.lla.response import ParsedResponse, parse_response

__all__ = ["Prompt", "Group", "sample_group", "RewardContext", "Scored", "read_prompts"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Prompt:
    """A caption and the clip it describes (m_ref of r_dist)."""

    clip_id: str
    caption: str


def read_prompts(ingest_dir: str | Path, splits: Sequence[str]) -> list[Prompt]:
    """Every caption of every clip of ``splits``, in clip-table order."""
    from lla_tasks.io.clip_store import read_clip_table

    return [Prompt(r.clip_id, t) for r in read_clip_table(Path(ingest_dir)) if r.split in splits
            for t in r.texts]


@dataclass
class Group:
    """Sampled completions of a round, response ``b`` belongs to prompt ``b // K``."""

    input_ids: torch.Tensor  # (B, L) prompt + completion, right-padded with pad
    attention_mask: torch.Tensor  # (B, L)
    response_mask: torch.Tensor  # (B, L-1) 1 where position t predicts a completion token
    parsed: list[ParsedResponse]
    completion_tokens: list[int]
    """Completion length in tokens (eos included)."""


def _completion(row: list[int], eos: int, pad: int) -> list[int]:
    """Generated ids up to and including the first eos, pads dropped."""
    if eos in row:
        row = row[:row.index(eos) + 1]
    return [t for t in row if t != pad or t == eos]


@torch.no_grad()
def sample_group(lla: Any, prompts: Sequence[Prompt], k: int, seed: int, temperature: float,
                 max_new_tokens: int, constrained: bool = False) -> Group:
    """K completions per prompt (temperature sampling, no top-p/top-k truncation, so the
    sampled tokens follow exactly the distribution the loss's log-probabilities describe)."""
    from lla_tasks.lla.constrained import MotionGrammarProcessor
    from lla_tasks.lla.data import encode_prompt
    from lla_tasks.lla.generate import decode_response

    tok, v, dev = lla.tokenizer, lla.vocab, lla.device
    pad = tok.pad_token_id
    enc = [encode_prompt(tok, p.caption, lla.cfg) for p in prompts]
    width = max(map(len, enc))
    ids = torch.full((len(enc), width), pad, dtype=torch.long)
    mask = torch.zeros_like(ids)
    for b, p in enumerate(enc):
        ids[b, width - len(p):], mask[b, width - len(p):] = torch.tensor(p), 1
    g = lla.cfg.generation
    procs = [MotionGrammarProcessor(v, tok, width, max_new_tokens, g.min_motion_steps,
                                    g.max_motion_steps, g.max_cot_tokens)] if constrained else []
    lla.model.eval()
    torch.manual_seed(seed)
    out = lla.model.generate(input_ids=ids.to(dev), attention_mask=mask.to(dev), do_sample=True,
                             temperature=temperature, top_p=1.0, top_k=None,
                             num_return_sequences=k, max_new_tokens=max_new_tokens,
                             logits_processor=procs, pad_token_id=pad, eos_token_id=v.eos)
    comps = [_completion(row, v.eos, pad) for row in out[:, width:].tolist()]
    seqs = [enc[b // k] + c for b, c in enumerate(comps)]
    n = max(map(len, seqs))
    input_ids = torch.full((len(seqs), n), pad, dtype=torch.long)
    attn, resp = torch.zeros_like(input_ids), torch.zeros((len(seqs), n - 1), dtype=torch.long)
    for b, s in enumerate(seqs):
        p = len(enc[b // k])
        input_ids[b, :len(s)], attn[b, :len(s)] = torch.tensor(s), 1
        resp[b, p - 1:len(s) - 1] = 1  # position t predicts token t + 1
    parsed = [parse_response(decode_response(lla, c), v.num_codebooks, v.codebook_size,
                             g.min_motion_steps) for c in comps]
    return Group(input_ids.to(dev), attn.to(dev), resp.to(dev), parsed, [len(c) for c in comps])


@dataclass
class Scored:
    """Rewards and physics of a list of responses."""

    terms: list[rw.RewardTerms]
    outcomes: list[PhysicsOutcome | None]
    """Physics of each response (None: malformed, or physics not needed)."""
    physics_seconds: float = 0.0
    reward_seconds: float = 0.0
    timings: dict = field(default_factory=dict)


class RewardContext:
    """Everything the reward needs: switches, evaluator, reference motions, physics pool.

    Args:
        cfg: The GRPO settings.
        pool: Physics processes (None: no physics, only r_format — both terms that need a
            rollout must then be off).
        evaluator: φm/φt (None: r_dist is not measured; it must then be off).
    """

    def __init__(self, cfg: GrpoConfig, pool: PhysicsPool | None, evaluator: Any = None) -> None:
        if cfg.rewards.dist and evaluator is None:
            raise ValueError("rewards.dist is on but no evaluator was given")
        if (cfg.rewards.dist or cfg.rewards.track) and pool is None:
            raise ValueError("r_dist / r_track need physics rollouts: give a PhysicsPool")
        self.cfg, self.pool, self.ev = cfg, pool, evaluator
        self._ref: dict[str, np.ndarray] = {}

    def ref_embedding(self, clip_id: str) -> np.ndarray:
        """φm of the prompt clip's robot motion ``(E,)`` (cached)."""
        if clip_id not in self._ref:
            path = Path(self.cfg.retarget_dir) / self.cfg.robot / "features" / f"{clip_id}.npy"
            feats = np.load(path, allow_pickle=False).astype(np.float32)  # (T20, D)
            self._ref[clip_id] = self.ev.encode_motions([feats])[0]
        return self._ref[clip_id]

    def score(self, parsed: Sequence[ParsedResponse], prompts: Sequence[Prompt],
              seeds: Sequence[int]) -> Scored:
        """Rewards of ``parsed[b]`` answering ``prompts[b]``, executed with ``seeds[b]``."""
        t0 = time.perf_counter()
        jobs = [PhysicsJob(b, r.token_ids, int(seeds[b])) for b, r in enumerate(parsed) if r.ok]
        outs: list[PhysicsOutcome | None] = [None] * len(parsed)
        if self.pool is not None:
            for o in self.pool.run(jobs):
                outs[o.index] = o
        t1 = time.perf_counter()
        emb = self._embeddings(outs)
        terms = []
        for b, (r, o) in enumerate(zip(parsed, outs, strict=True)):
            dist = track = (0.0, 0.0)
            if o is not None and o.ok:
                track = rw.track_terms(o.mpjpe_mm, o.e_acc, o.coverage,
                                      self.cfg.rewards.sigma_pos_mm, self.cfg.rewards.sigma_acc)
                if b in emb:
                    t = self.ev.encode_texts([prompts[b].caption])[0]
                    dist = rw.dist_terms(emb[b], self.ref_embedding(prompts[b].clip_id), t,
                                        self.cfg.rewards.lambda_m, self.cfg.rewards.lambda_t)
            terms.append(rw.score(rw.format_term(r), dist, track, self.cfg.rewards))
        return Scored(terms, outs, t1 - t0, time.perf_counter() - t1)

    def _embeddings(self, outs: Sequence[PhysicsOutcome | None]) -> dict[int, np.ndarray]:
        """φm of every executed motion, batched: response index → ``(E,)``."""
        if self.ev is None:
            return {}
        idx = [b for b, o in enumerate(outs) if o is not None and o.ok]
        if not idx:
            return {}
        emb = self.ev.encode_motions([outs[b].features for b in idx])  # (n, E)
        return dict(zip(idx, emb, strict=True))
