"""The GRPO loop: a plain loop, readable top to bottom (why not TRL: see ``lla bench grpo``
and the stage docstring — measured, not assumed).

Per round: take ``prompts_per_step`` training captions → sample K completions each with the
current policy → execute the well-formed ones in the physics pool → rewards → group-normalised
advantages → reference log-probabilities (frozen SFT copy) → ``num_iterations`` AdamW steps on
the clipped surrogate + β·KL, the first step's log-probabilities serving as π_old. Every round
writes one row of reward components and timings.
"""

from __future__ import annotations

import copy
import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from lla_tasks.lla.grpo.config import GrpoConfig
from lla_tasks.lla.grpo.loss import group_advantages, grpo_loss, token_logprobs, zero_std_share
from lla_tasks.lla.grpo.rewards import RewardTerms
from lla_tasks.lla.grpo.rollout import Group, Prompt, RewardContext, Scored, sample_group

__all__ = ["GrpoResult", "round_prompts", "warmup_lr", "policy_update", "round_row",
           "train_grpo"]

log = logging.getLogger(__name__)


@dataclass
class GrpoResult:
    """What :func:`train_grpo` returns."""

    model: Any
    history: list[dict] = field(default_factory=list)
    """One row per round (see :func:`round_row`)."""
    executors: set[str] = field(default_factory=set)
    """Names of the executors that ran the rollouts."""


def round_prompts(prompts: Sequence[Prompt], step: int, per_step: int, seed: int
                  ) -> list[Prompt]:
    """Prompts of round ``step``: consecutive slices of seeded per-epoch permutations."""
    out, n = [], len(prompts)
    for j in range(step * per_step, (step + 1) * per_step):
        epoch, i = divmod(j, n)
        out.append(prompts[int(np.random.default_rng([seed, epoch]).permutation(n)[i])])
    return out


def warmup_lr(cfg: GrpoConfig, opt_step: int) -> float:
    """Learning rate of optimiser step ``opt_step`` (0-based): linear warm-up, then constant."""
    if cfg.warmup_steps and opt_step < cfg.warmup_steps:
        return cfg.lr * (opt_step + 1) / cfg.warmup_steps
    return cfg.lr


def policy_update(model: Any, ref: Any | None, opt: torch.optim.Optimizer, group: Group,
                  adv: torch.Tensor, cfg: GrpoConfig, first_step: int = 0) -> dict[str, float]:
    """``num_iterations`` optimiser steps on one round (the first is optimiser step
    ``first_step`` of the run, for the warm-up); returns the last step's loss parts."""
    ids, attn, mask = group.input_ids, group.attention_mask, group.response_mask
    ref_logp = None
    if ref is not None and cfg.beta > 0:
        with torch.no_grad():
            ref_logp = token_logprobs(ref, ids, attn, cfg.temperature)
    model.train()
    old_logp, stats = None, {}
    for it in range(cfg.num_iterations):
        for g in opt.param_groups:
            g["lr"] = warmup_lr(cfg, first_step + it)
        logp = token_logprobs(model, ids, attn, cfg.temperature)  # (B, L-1)
        if old_logp is None:
            old_logp = logp.detach()  # π_old = the policy that sampled the round
        out = grpo_loss(logp, old_logp, ref_logp, adv, mask, cfg.epsilon, cfg.beta)
        opt.zero_grad(set_to_none=True)
        out.loss.backward()
        gnorm = torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
        opt.step()
        stats = {"loss": float(out.loss.detach()), "surrogate": out.surrogate, "kl": out.kl,
                 "clip_fraction": out.clip_fraction, "grad_norm": float(gnorm),
                 "lr": opt.param_groups[0]["lr"]}
    return stats


def _mean(values: Sequence[float]) -> float:
    v = [x for x in values if np.isfinite(x)]
    return float(np.mean(v)) if v else float("nan")


def round_row(step: int, terms: Sequence[RewardTerms], scored: Scored, group: Group,
              rewards: torch.Tensor, k: int) -> dict[str, float]:
    """One log row: mean of every reward component, physics figures, lengths."""
    outs = [o for o in scored.outcomes if o is not None and o.ok]
    return {
        "step": step, "responses": len(terms),
        "well_formed": _mean([float(r.ok) for r in group.parsed]),
        "r_format": _mean([t.format for t in terms]),
        "r_dist_motion": _mean([t.dist_motion for t in terms]),
        "r_dist_text": _mean([t.dist_text for t in terms]),
        "r_dist": _mean([t.dist for t in terms]), "r_pos": _mean([t.pos for t in terms]),
        "r_acc": _mean([t.acc for t in terms]), "r_track": _mean([t.track for t in terms]),
        "reward": float(rewards.mean()), "reward_std": float(rewards.std()),
        "zero_std_groups": zero_std_share(rewards, k),
        "success": _mean([float(not o.fell) for o in outs]),
        "coverage": _mean([o.coverage for o in outs]),
        "mpjpe_mm": _mean([o.mpjpe_mm for o in outs]),
        "completion_tokens": _mean([float(n) for n in group.completion_tokens]),
        "motion_steps": _mean([float(r.num_steps) for r in group.parsed if r.ok]),
    }


def train_grpo(cfg: GrpoConfig, lla: Any, prompts: Sequence[Prompt], ctx: RewardContext,
               progress: bool = True) -> GrpoResult:
    """Run ``cfg.steps`` GRPO rounds on ``lla.model`` in place (reference = a frozen copy).

    Args:
        cfg: The GRPO settings.
        lla: The SFT :class:`~lla_tasks.lla.generate.LanguageActionModel` (trained in place).
        prompts: Training prompts.
        ctx: Rewards (evaluator, physics pool, switches).
        progress: Show a tqdm bar.
    """
    from tqdm import tqdm

    model, k = lla.model, cfg.num_generations
    ref = copy.deepcopy(model).eval().requires_grad_(False) if cfg.beta > 0 else None
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, betas=(0.9, 0.99),
                            weight_decay=cfg.weight_decay)
    result = GrpoResult(model)
    for step in tqdm(range(cfg.steps), desc="grpo", disable=not progress):
        t0 = time.perf_counter()
        batch = round_prompts(prompts, step, cfg.prompts_per_step, cfg.seed)
        group = sample_group(lla, batch, k, cfg.seed * 1_000_003 + step, cfg.temperature,
                             cfg.max_new_tokens, cfg.constrained)
        t1 = time.perf_counter()
        per_resp = [p for p in batch for _ in range(k)]
        seeds = [cfg.seed + step * len(per_resp) + b for b in range(len(per_resp))]
        scored = ctx.score(group.parsed, per_resp, seeds)
        result.executors |= {o.executor for o in scored.outcomes if o is not None}
        rewards = torch.tensor([t.total for t in scored.terms], dtype=torch.float32)
        adv = group_advantages(rewards, k).to(group.input_ids.device)
        t2 = time.perf_counter()
        stats = policy_update(model, ref, opt, group, adv, cfg, step * cfg.num_iterations)
        t3 = time.perf_counter()
        row = round_row(step + 1, scored.terms, scored, group, rewards, k)
        row.update(stats, generate_s=t1 - t0, physics_s=scored.physics_seconds,
                   reward_s=scored.reward_seconds, train_s=t3 - t2, step_s=t3 - t0)
        result.history.append(row)
        log.info("grpo round %d: reward %.3f (format %.2f, dist %.3f, track %.3f), kl %.4f, "
                 "%.1f s (physics %.1f s)", step + 1, row["reward"], row["r_format"],
                 row["r_dist"], row["r_track"], row["kl"], row["step_s"], row["physics_s"])
    model.eval()
    return result
