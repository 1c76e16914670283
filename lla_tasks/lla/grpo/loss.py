"""The GRPO objective (paper eq. GRPO; DeepSeekMath's GRPO, TRL's token-level aggregation).

For a prompt x and its K sampled responses y^(k) with rewards R_k:

- group-normalised advantage  Ã_k = (R_k − mean(R)) / (std(R) + δ)   (std with ddof = 1, as
  TRL; a group whose rewards are all equal gets Ã = 0 and contributes no policy gradient);
- per response token t the likelihood ratio r = π_φ(y_t | ·) / π_old(y_t | ·) and the clipped
  surrogate  −min(r·Ã, clip(r, 1 − ε, 1 + ε)·Ã);
- the KL term towards the frozen reference π_ref, k3 estimator per token:
  exp(log π_ref − log π_φ) − (log π_ref − log π_φ) − 1  (≥ 0, zero when π_φ = π_ref);
- loss = Σ_tokens [surrogate + β·KL] / Σ_tokens (TRL's ``dapo`` aggregation: every response
  token weighs the same, long responses are not down-weighted).

All tensors are ``(B, L)`` over response positions with a 0/1 ``mask`` (padding = 0).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

__all__ = ["group_advantages", "zero_std_share", "clipped_surrogate", "kl_k3", "GrpoLoss",
           "grpo_loss", "token_logprobs"]

ADV_EPS = 1e-4
"""δ in the advantage denominator (TRL's 1e-4)."""


def group_advantages(rewards: torch.Tensor, group_size: int, eps: float = ADV_EPS
                     ) -> torch.Tensor:
    """Group-normalised advantages of rewards ``(G·K,)`` laid out group by group.

    Args:
        rewards: ``(G·K,)`` total reward per response; responses ``[gK, (g+1)K)`` share a prompt.
        group_size: K.
        eps: δ added to the group standard deviation.

    Returns:
        ``(G·K,)`` advantages ``(R − mean_g) / (std_g + δ)`` (std with ddof = 1).
    """
    if rewards.ndim != 1 or rewards.numel() % group_size:
        raise ValueError(f"rewards must be (G*{group_size},), got {tuple(rewards.shape)}")
    r = rewards.view(-1, group_size)  # (G, K)
    adv = (r - r.mean(dim=1, keepdim=True)) / (r.std(dim=1, keepdim=True) + eps)
    return adv.reshape(-1)


def zero_std_share(rewards: torch.Tensor, group_size: int, tol: float = 1e-8) -> float:
    """Share of groups whose rewards are all equal (no learning signal, trl#3857)."""
    r = rewards.view(-1, group_size)
    return float(((r.max(dim=1).values - r.min(dim=1).values) <= tol).float().mean())


def clipped_surrogate(logp: torch.Tensor, old_logp: torch.Tensor, adv: torch.Tensor,
                      eps: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-token clipped surrogate loss ``(B, L)`` and whether the clip was active ``(B, L)``.

    Args:
        logp: ``(B, L)`` log π_φ of the sampled tokens (with gradient).
        old_logp: ``(B, L)`` log π_old of the same tokens (no gradient).
        adv: ``(B,)`` advantage of each response.
        eps: Clip range ε.
    """
    ratio = torch.exp(logp - old_logp)  # (B, L)
    a = adv.unsqueeze(1)  # (B, 1)
    unclipped, clipped = ratio * a, torch.clamp(ratio, 1 - eps, 1 + eps) * a
    return -torch.minimum(unclipped, clipped), (clipped < unclipped)


def kl_k3(logp: torch.Tensor, ref_logp: torch.Tensor) -> torch.Tensor:
    """Per-token k3 estimate of KL(π_φ ‖ π_ref) ``(B, L)``: ``e^d − d − 1``, d = ref − logp."""
    d = ref_logp - logp
    return torch.exp(d) - d - 1


@dataclass(frozen=True)
class GrpoLoss:
    """The loss and its parts (scalars; ``loss`` carries the gradient)."""

    loss: torch.Tensor
    surrogate: float
    """Mean clipped-surrogate term per token."""
    kl: float
    """Mean k3 KL per token."""
    clip_fraction: float
    """Share of tokens where the clipped branch was taken."""


def grpo_loss(logp: torch.Tensor, old_logp: torch.Tensor, ref_logp: torch.Tensor | None,
              adv: torch.Tensor, mask: torch.Tensor, eps: float, beta: float) -> GrpoLoss:
    """Token-level GRPO loss: Σ mask·(surrogate + β·KL) / Σ mask.

    Args:
        logp, old_logp, ref_logp: ``(B, L)`` log-probabilities (policy, behaviour, reference;
            ``ref_logp`` may be None when ``beta`` is 0).
        adv: ``(B,)`` advantages.
        mask: ``(B, L)`` 1 on response tokens.
        eps: Clip range.
        beta: KL coefficient.
    """
    m = mask.to(logp.dtype)
    n = m.sum().clamp(min=1.0)
    surr, clipped = clipped_surrogate(logp, old_logp, adv, eps)
    kl = kl_k3(logp, ref_logp) if ref_logp is not None else torch.zeros_like(logp)
    loss = ((surr + beta * kl) * m).sum() / n
    with torch.no_grad():
        return GrpoLoss(loss, float((surr * m).sum() / n), float((kl * m).sum() / n),
                        float((clipped.to(m.dtype) * m).sum() / n))


def token_logprobs(model: torch.nn.Module, input_ids: torch.Tensor, attention_mask: torch.Tensor,
                   temperature: float = 1.0) -> torch.Tensor:
    """log π(token_t | tokens_<t) of every position ``(B, L−1)`` (position t predicts t + 1).

    Logits are divided by ``temperature`` (the sampling temperature), so the ratio compares the
    distributions the tokens were drawn from.
    """
    logits = model(input_ids=input_ids, attention_mask=attention_mask).logits[:, :-1]
    logits = logits.float() / temperature  # (B, L−1, V)
    return torch.log_softmax(logits, dim=-1).gather(-1, input_ids[:, 1:, None]).squeeze(-1)
