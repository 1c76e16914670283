"""The paper's reward r = r_format + r_dist + r_track, as short named terms.

- :func:`format_term`: r_format = 1 when :func:`~lla_tasks.lla.response.parse_response`
  accepts the response (``<think>…</think><motion>…</motion>`` and cyclic sub-codebook order),
  else 0. A malformed response cannot be executed: its other terms are 0 too.
- :func:`dist_terms`: r_dist = exp(−λm‖φm(m_gen) − φm(m_ref)‖) + exp(−λt‖φm(m_gen) − φt(w_ref)‖)
  with the evaluator's encoders (unit-norm embeddings), m_gen = the motion *rolled out in
  simulation*, m_ref = the prompt clip's robot motion, w_ref = the prompt caption.
- :func:`track_terms`: r_track = r_pos + r_acc of the rollout against the tokens' decoded
  reference (see :class:`~lla_tasks.lla.grpo.config.RewardConfig` for the formulas).

:func:`score` combines the terms of one response under the ablation switches.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from lla_tasks.lla.grpo.config import RewardConfig
from lla_tasks.lla.response import ParsedResponse

__all__ = ["RewardTerms", "format_term", "dist_terms", "track_terms", "score", "COMPONENTS"]

COMPONENTS = ("format", "dist_motion", "dist_text", "pos", "acc")
"""Logged reward components (r_dist = dist_motion + dist_text, r_track = pos + acc)."""


@dataclass(frozen=True)
class RewardTerms:
    """Every reward component of one response (switched-off terms are still measured and
    logged, but do not enter ``total``)."""

    format: float
    dist_motion: float
    """exp(−λm‖φm(m_gen) − φm(m_ref)‖)."""
    dist_text: float
    """exp(−λt‖φm(m_gen) − φt(w_ref)‖)."""
    pos: float
    """r_pos = coverage·exp(−MPJPE/σ_pos)."""
    acc: float
    """r_acc = coverage·exp(−E_acc/σ_acc)."""
    total: float
    """r_format + r_dist + r_track over the terms switched on."""

    @property
    def dist(self) -> float:
        return self.dist_motion + self.dist_text

    @property
    def track(self) -> float:
        return self.pos + self.acc

    def as_dict(self) -> dict[str, float]:
        return {**asdict(self), "dist": self.dist, "track": self.track}


def format_term(parsed: ParsedResponse) -> float:
    """r_format: 1.0 for a well-formed response, else 0.0."""
    return 1.0 if parsed.ok else 0.0


def dist_terms(gen: np.ndarray, ref: np.ndarray, text: np.ndarray, lambda_m: float,
               lambda_t: float) -> tuple[float, float]:
    """The two r_dist terms from embeddings ``(E,)`` of m_gen, m_ref and w_ref."""
    d_m = float(np.linalg.norm(np.asarray(gen) - np.asarray(ref)))
    d_t = float(np.linalg.norm(np.asarray(gen) - np.asarray(text)))
    return math.exp(-lambda_m * d_m), math.exp(-lambda_t * d_t)


def track_terms(mpjpe_mm: float, e_acc: float, coverage: float, sigma_pos_mm: float,
                sigma_acc: float) -> tuple[float, float]:
    """(r_pos, r_acc) of a rollout: MPJPE (mm) and E_acc (mm/frame²) against the reference,
    ``coverage`` ∈ [0, 1] = share of the reference executed before a fall. Non-finite errors
    (a rollout under 3 frames) score 0."""
    c = float(np.clip(coverage, 0.0, 1.0))
    if not (math.isfinite(mpjpe_mm) and math.isfinite(e_acc)):
        return 0.0, 0.0
    return c * math.exp(-mpjpe_mm / sigma_pos_mm), c * math.exp(-e_acc / sigma_acc)


def score(fmt: float, dist: tuple[float, float], track: tuple[float, float],
          cfg: RewardConfig) -> RewardTerms:
    """Combine measured terms into :class:`RewardTerms` under the switches of ``cfg``."""
    total = ((fmt if cfg.format else 0.0) + (sum(dist) if cfg.dist else 0.0)
             + (sum(track) if cfg.track else 0.0))
    return RewardTerms(fmt, dist[0], dist[1], track[0], track[1], total)
