"""``GrpoConfig``: the ``grpo`` block of params.yaml (paper section 3.3, RL fine-tuning).

Validated before any model, simulator or process pool is built. Defaults are the small
embedded run (a ~0.4 M-parameter SFT model, the 216 training captions, 2 CPU cores). The
ablations of the paper's Table 2 are switches of this block:

============  =====================================================================
w/o CoT       ``sft_model_dir`` = an SFT model trained with ``sft.use_cot: false``
w/o RLFT      ``rl: false`` (the SFT model is evaluated as is, same prompts and seeds)
w/o r_dist    ``rewards.dist: false``
w/o r_track   ``rewards.track: false``
============  =====================================================================

GRPO settings start from TRL's ``GRPOConfig`` (see docs/REFERENCE_RECIPES.md): K = 8
generations per prompt, ε = 0.2, token-level ("dapo") loss aggregation; we set β > 0 since the
paper regularises towards the SFT reference with a KL term (TRL's default β is 0).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

__all__ = ["RewardConfig", "GrpoEvalConfig", "GrpoConfig", "VARIANTS"]

VARIANTS = ("full", "no_cot", "no_rl", "no_rdist", "no_rtrack")
"""Names of the Table 2 rows (``variant`` only names outputs; the switches do the work)."""


@dataclass(frozen=True)
class RewardConfig:
    """r = r_format + r_dist + r_track (each term can be switched off for the ablations).

    r_dist = exp(−λm‖φm(m_gen) − φm(m_ref)‖) + exp(−λt‖φm(m_gen) − φt(w_ref)‖) with the
    evaluator's unit-norm embeddings (distances in [0, 2]).
    r_track = r_pos + r_acc of the physics rollout against the tokens' decoded reference:
    r_pos = c·exp(−MPJPE/σ_pos), r_acc = c·exp(−E_acc/σ_acc), c = share of the reference
    executed before a fall (our choice: the paper gives no formula; without c a rollout that
    falls at once would score its few tracked frames as perfect).
    """

    format: bool = True
    """Use r_format (1 when the response parses: template + cyclic codebook order)."""
    dist: bool = True
    """Use r_dist (the "w/o r_dist" ablation switches it off)."""
    track: bool = True
    """Use r_track (the "w/o r_track" ablation switches it off)."""
    lambda_m: float = 2.0
    """λm (1/embedding distance): motion–motion term; 2 maps the typical 0.3–1.2 distances
    of the default evaluator to 0.55–0.09."""
    lambda_t: float = 2.0
    """λt: motion–text term (same scale as λm)."""
    sigma_pos_mm: float = 100.0
    """MPJPE scale (mm) of r_pos (the filter's 100 mm success threshold)."""
    sigma_acc: float = 2.0
    """E_acc scale (mm/frame²) of r_acc (the default teacher's E_acc is 0.4–1)."""

    def __post_init__(self) -> None:
        if min(self.lambda_m, self.lambda_t) <= 0 or min(self.sigma_pos_mm, self.sigma_acc) <= 0:
            raise ValueError("`lambda_m`, `lambda_t`, `sigma_pos_mm` and `sigma_acc` must be > 0")
        if not (self.format or self.dist or self.track):
            raise ValueError("at least one of `format`, `dist`, `track` must be on")


@dataclass(frozen=True)
class GrpoEvalConfig:
    """Held-out evaluation: every val/test caption, the same seeds for every variant."""

    splits: tuple[str, ...] = ("val", "test")
    """Clip splits whose captions are the held-out prompts (72 on the default data)."""
    samples: int = 1
    """Responses per prompt (72 rollouts on the default data)."""
    seed: int = 1000
    """Generation seed; sample k of prompt i executes with ``seed + k`` (same for every row)."""
    max_prompts: int = 0
    """At most this many prompts (0 = all)."""
    constrained: bool = False
    """Grammar-constrained decoding (False: r_format and the well-formed rate stay informative;
    ``lla command`` and ``lla evaluate-produce`` decode constrained)."""

    def __post_init__(self) -> None:
        if not self.splits or any(s not in ("train", "val", "test") for s in self.splits):
            raise ValueError(f"`splits` must be a non-empty subset of train/val/test, got "
                             f"{self.splits}")
        if self.samples < 1 or self.max_prompts < 0:
            raise ValueError("`samples` must be >= 1 and `max_prompts` >= 0")


@dataclass(frozen=True)
class GrpoConfig:
    """The ``grpo`` block: GRPO from the SFT checkpoint with humanoid physical feedback."""

    variant: Literal["full", "no_cot", "no_rl", "no_rdist", "no_rtrack"] = "full"
    """Name of this run in the reports (Table 2 row); the switches below make the variant."""
    sft_model_dir: str = "models/lla-sft/model"
    """Initial policy and KL reference (w/o CoT: an SFT model trained without CoT)."""
    rl: bool = True
    """False = "w/o RLFT": no training, the SFT model is evaluated and copied to ``out_dir``."""
    ingest_dir: str = "data/ingest"
    """Clip table (captions, splits)."""
    retarget_dir: str = "data/retarget"
    """``<robot>/features/<clip>.npy``: m_ref of r_dist (the prompt clip's robot motion)."""
    evaluator_dir: str = "models/evaluator"
    """φm, φt (``lla evaluator``); needed when ``rewards.dist`` is on."""
    tokenizer_model_dir: str = "models/tokenizer"
    """Motion tokenizer (the executor decodes tokens with it)."""
    student_dir: str = "models/student"
    """Token-driven controller (preferred executor when present, see ``make_executor``)."""
    teacher_dir: str = "models/teacher"
    """Teacher (decode-then-track executor when no student)."""
    out_dir: str = "models/lla-grpo"
    """``model/`` (final policy, loadable by ``load_lla``), ``grpo_config.yaml``."""
    motions_dir: str = "data/generated/lla_grpo"
    """Held-out motion set (``lla_tasks.evaluate.motion_set`` layout) for ``lla evaluate``."""
    reports_dir: str = "reports/grpo"
    """``<variant>.json`` (metrics), ``<variant>_steps.csv`` / ``.png`` (reward components)."""
    robot: str = "unitree_g1"
    """Robot the motions are executed on."""
    menagerie_root: str | None = None
    """Robot models (None = ``MENAGERIE_ROOT``)."""
    rewards: RewardConfig = field(default_factory=RewardConfig)
    """Reward terms and scales."""
    steps: int = 16
    """Generation rounds (each: ``prompts_per_step`` prompts × ``num_generations``); 16 rounds
    ≈ 3–8 min on 2 shared cores, depending on their load (physics is ~65–85% of a round)."""
    prompts_per_step: int = 2
    """Prompts per round (16 completions per round with K = 8)."""
    num_generations: int = 8
    """K samples per prompt (TRL's default)."""
    num_iterations: int = 2
    """Optimiser steps per generation round (μ; > 1 makes the clipped ratio bite)."""
    epsilon: float = 0.2
    """Clip range of the likelihood ratio (TRL/PPO's 0.2)."""
    beta: float = 0.04
    """KL coefficient towards the SFT reference (k3 estimator; DeepSeekMath's 0.04)."""
    lr: float = 1.0e-4
    """AdamW peak learning rate (SFT peaked at 2e-3; a pretrained Qwen wants ~1e-6). Measured:
    2e-4 without warm-up lowered the held-out reward (round 1: grad-norm 987, KL 105)."""
    warmup_steps: int = 4
    """Optimiser steps of linear warm-up, then constant: Adam's first steps move every
    parameter by about ``lr`` whatever its gradient, which knocked the 0.4 M SFT model off."""
    weight_decay: float = 0.0
    """AdamW weight decay (none: stay close to the reference)."""
    grad_clip: float = 1.0
    """Gradient-norm clip."""
    temperature: float = 1.0
    """Sampling temperature of the rollouts (log-probabilities use the same scaling)."""
    max_new_tokens: int = 448
    """Response budget in tokens (SFT's)."""
    constrained: bool = False
    """Grammar-constrained sampling (False: the format reward has something to teach)."""
    workers: int = 2
    """Physics processes (rollouts of one round run in parallel)."""
    seed: int = 0
    """Seeds prompt order and sampling."""
    threads: int = 1
    """torch CPU threads of the trainer process (workers use 1)."""
    device: Literal["cpu", "cuda", "auto"] = "cpu"
    """Where the language model trains."""
    eval: GrpoEvalConfig = field(default_factory=GrpoEvalConfig)
    """Held-out evaluation."""

    def __post_init__(self) -> None:
        if self.steps < 0 or self.prompts_per_step < 1 or self.num_iterations < 1:
            raise ValueError("`steps` must be >= 0, `prompts_per_step`/`num_iterations` >= 1")
        if self.num_generations < 2:
            raise ValueError("`num_generations` must be >= 2 (advantages are group-relative)")
        if not 0 < self.epsilon < 1 or self.beta < 0:
            raise ValueError("`epsilon` must be in (0, 1) and `beta` >= 0")
        if self.lr <= 0 or self.grad_clip <= 0 or self.temperature <= 0:
            raise ValueError("`lr`, `grad_clip` and `temperature` must be > 0")
        if self.workers < 0 or self.threads < 0 or self.max_new_tokens < 8:
            raise ValueError("`workers`/`threads` must be >= 0, `max_new_tokens` >= 8")
        if self.warmup_steps < 0:
            raise ValueError("`warmup_steps` must be >= 0")
