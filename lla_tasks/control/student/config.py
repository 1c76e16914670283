"""``StudentConfig``: the ``student`` params block (CVAE, masking, DAgger, evaluation).

Every field is checked when the config is built, before any simulator or model exists.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from lla_tasks.sim.config import ROBOTS

__all__ = ["MaskConfig", "CvaeConfig", "DaggerConfig", "StudentConfig"]


def _check_prob(**values: float) -> None:
    for name, v in values.items():
        if not 0.0 <= v <= 1.0:
            raise ValueError(f"`{name}` must be in the range [0, 1], got {v}")


@dataclass(frozen=True)
class MaskConfig:
    """The random masking function M(g_track) of the student's vocab observation.

    Applied per sample, in this order: the whole goal; each of its four terms (q̂, q̂̇,
    root position, root rotation); each remaining dimension. A masked value is replaced by 0
    (the normalised mean) and a keep flag per dimension is appended, so that the network can
    tell "masked" from "zero".
    """

    tokens_only_prob: float = 0.5
    """Probability that the whole of g_track is masked (the run-time condition: tokens only).
    Half of the samples, so that the prior is trained as much for execution as for tracking."""
    term_prob: float = 0.25
    """Probability that each goal term is masked as a whole (MaskedMimic-style partial goals)."""
    dim_prob: float = 0.1
    """Probability that each remaining single dimension is masked."""

    def __post_init__(self) -> None:
        _check_prob(tokens_only_prob=self.tokens_only_prob, term_prob=self.term_prob,
                    dim_prob=self.dim_prob)


@dataclass(frozen=True)
class CvaeConfig:
    """The CVAE policy: prior ρ(z | s, g_vocab), residual encoder E(z | s, g_track),
    decoder D(a | s, z)."""

    latent_dim: int = 32
    """Width of z (MaskedMimic: 64; a small run needs less)."""
    prior_hidden: tuple[int, ...] = (512, 256)
    """Prior MLP hidden widths."""
    encoder_hidden: tuple[int, ...] = (512, 256)
    """Encoder MLP hidden widths."""
    decoder_hidden: tuple[int, ...] = (512, 256, 128)
    """Decoder MLP hidden widths (the teacher's actor widths)."""
    activation: Literal["elu", "relu", "tanh"] = "elu"
    """Hidden activation (the teacher's)."""
    kl_weight: float = 0.01
    """λ_KL of ‖a_T − a_S‖² + λ_KL·KL(E ‖ ρ) (sums over action and latent dimensions)."""
    prior_imitation_weight: float = 0.0
    """λ_P of an extra imitation term on the run-time action, ``λ_P·‖a_T − D(s, μ_ρ)‖²``: the
    decoder fed the prior's mean (what tokens-only execution uses) instead of the encoder's
    sample. The paper's a^vocab is "sampled from D(a | s, g_vocab)"; with only the encoder
    path trained, the posterior carries the motion and the prior's mean, pulled by λ_KL
    alone, decodes to standing still. 0 = the encoder path only (MaskedMimic's training).
    (Our reading / addition.)"""
    token_embedding: Literal["codebook", "learned"] = "codebook"
    """``codebook``: the tokenizer's frozen code vectors of the N codes, concatenated (N·d):
    tokens that mean similar motion are close, and a token the executable clips rarely show
    (the language model emits human-side tokens) still lands in a meaningful place.
    ``learned``: a trainable embedding per (sub-codebook, id), the ablation."""
    learned_embedding_dim: int = 32
    """Width per sub-codebook of the ``learned`` embedding."""
    phase: bool = True
    """Append the phase within the current token's 0.2 s (0 … 1) to g_vocab. Known at run
    time from the step counter; without it the ten control steps of a token see the same
    command. (Our addition to the paper's g_vocab.)"""
    lookahead_tokens: int = 0
    """How many token positions after the current one also enter g_vocab (their code
    vectors, concatenated after the current token's; past the end the last token is held).
    0 is the paper's g_vocab (the current token only). With 1 the student sees the next
    0.2 s coming and can start a movement before its token begins instead of a token late.
    The whole sequence is known before execution (the language model emits it first), so
    this reads nothing the run-time path lacks. (Our addition.)"""
    min_log_std: float = -5.0
    """Lower clamp of the predicted log σ (prior and encoder)."""
    max_log_std: float = 2.0
    """Upper clamp of the predicted log σ."""

    def __post_init__(self) -> None:
        if self.latent_dim < 1 or self.learned_embedding_dim < 1:
            raise ValueError("`latent_dim` and `learned_embedding_dim` must be >= 1")
        if self.kl_weight < 0 or self.prior_imitation_weight < 0:
            raise ValueError("`kl_weight` and `prior_imitation_weight` must be >= 0")
        if self.lookahead_tokens < 0:
            raise ValueError(f"`lookahead_tokens` must be >= 0, got {self.lookahead_tokens}")
        for name in ("prior_hidden", "encoder_hidden", "decoder_hidden"):
            if not getattr(self, name) or min(getattr(self, name)) < 1:
                raise ValueError(f"`{name}` must be a non-empty list of widths >= 1")
        if self.min_log_std >= self.max_log_std:
            raise ValueError("`min_log_std` must be < `max_log_std`")


@dataclass(frozen=True)
class DaggerConfig:
    """DAgger (Ross et al. 2011): roll out, relabel with the teacher, aggregate, retrain."""

    iterations: int = 12
    """DAgger iterations (the total, counting resumed ones)."""
    num_envs: int = 32
    """Environments stepped side by side per rollout."""
    steps_per_iteration: int = 100
    """Control steps per environment and iteration (2 s at 50 Hz)."""
    beta_start: float = 1.0
    """Teacher-mixing probability β at iteration 0 (1: the first data is the teacher's own
    state distribution, i.e. behaviour cloning)."""
    beta_decay: float = 0.5
    """β_i = max(beta_min, beta_start · beta_decay^i) (Ross et al.: β_i = p^i)."""
    beta_min: float = 0.0
    """Floor of β."""
    epochs: int = 4
    """Passes over the aggregated dataset after each rollout."""
    batch_size: int = 512
    """Samples per optimiser step."""
    lr: float = 1.0e-3
    """Adam learning rate."""
    max_grad_norm: float = 1.0
    """Gradient-norm clip."""
    max_samples: int = 400000
    """Cap on the aggregated dataset (oldest samples dropped first; 0: no cap)."""
    human_token_prob: float = 0.5
    """Probability that a training sample is conditioned on the clip's human-side tokens
    instead of its robot-side tokens (same motion, same vocabulary; the language model emits
    human-side tokens)."""
    eval_clips: int = 8
    """Training clips rolled out tokens-only after each iteration for the curves (0: none)."""
    loss_units: Literal["action", "radians", "torque"] = "action"
    """Units of the per-joint imitation error ‖a_T − a_S‖² (both imitation terms):
    ``action``: the normalised actions (one unit = a quarter of each motor's torque limit);
    ``radians``: the joint-target error (``scale ⊙ Δa``); ``torque``: the PD torque error
    (``0.25·effort ⊙ Δa``, N·m). The per-joint weights are normalised to mean 1, so the
    loss keeps its scale against λ_KL. In action units the five-N·m wrist servos, whose action
    scale is 0.0047 rad, take two thirds of the tokens-only error while the knees' error is
    0.08 rad, 126 N·m RMS (measured on the default data). Randomised success on the 7 held-out
    clips (140 episodes; teacher 0.49), tokens-only / unmasked: action 0.29 / 0.31, radians
    0.29 / 0.41, torque 0.19 / 0.36: the unit changes how well the dense goal is imitated,
    not what the tokens carry, so the default stays."""

    def __post_init__(self) -> None:
        for name in ("iterations", "num_envs", "steps_per_iteration", "epochs", "batch_size"):
            if getattr(self, name) < 1:
                raise ValueError(f"`{name}` must be >= 1")
        _check_prob(beta_start=self.beta_start, beta_decay=self.beta_decay,
                    beta_min=self.beta_min, human_token_prob=self.human_token_prob)
        if self.beta_min > self.beta_start:
            raise ValueError("`beta_min` must be <= `beta_start`")
        if self.lr <= 0 or self.max_grad_norm <= 0:
            raise ValueError("`lr` and `max_grad_norm` must be > 0")
        if self.max_samples < 0 or self.eval_clips < 0:
            raise ValueError("`max_samples` and `eval_clips` must be >= 0")


@dataclass(frozen=True)
class StudentConfig:
    """The ``student`` block: distil the teacher into a token-driven CVAE controller."""

    robot: str = "unitree_g1"
    """Robot name."""
    retarget_dir: str = "data/retarget"
    """Retarget output root (``<robot>/qpos/<clip>.npy`` at 50 Hz)."""
    filter_dir: str = "data/filter"
    """Filter output root: trains on ``<robot>/executable.parquet``'s executable clips; every
    retargeted clip when the filter kept none or has not run (as the tokenizer stage)."""
    train_clips: Literal["executable", "retargeted"] = "executable"
    """Training clips: ``executable`` = the filter's executable clips (the paper's G1-executable
    subset); ``retargeted`` = every retargeted clip of the train split with robot tokens (DAgger
    labels every state the rollouts visit, so clips the teacher cannot finish still teach what
    the tokens mean). Evaluation stays on the held-out executable clips either way. On the
    default data the filter keeps 4 of 96 clips: 3 training clips are too few for the student to
    execute an unseen clip even with g_track unmasked (survival 0.22 on ``syn_0008``), while the
    72 retargeted ones give 1.0 (with ``prior_imitation_weight`` 1, ``lookahead_tokens`` 1 and
    20 DAgger iterations, tokens-only 1.0 at 31.8 mm against the teacher's 30.1 mm)."""
    tokens_dir: str = "data/tokens"
    """Tokenizer export (``robot/<clip>.npy`` and ``human/<clip>.npy``, ``tokens.parquet``)."""
    tokenizer_model_dir: str = "models/tokenizer"
    """Tokenizer model (frozen codebooks, token timing)."""
    teacher_dir: str = "models/teacher"
    """Teacher root (``<robot>/policy.pt``); the student runs in the teacher's sim config."""
    out_dir: str = "models/student"
    """Output root: ``<robot>/{policy.pt, checkpoints/, curves.csv, config.yaml, rollouts/}``."""
    reports_dir: str = "reports"
    """``student.json``, ``student.md``, ``student_curves.csv``, ``student_curves.png``."""
    cvae: CvaeConfig = field(default_factory=CvaeConfig)
    """The policy."""
    mask: MaskConfig = field(default_factory=MaskConfig)
    """M(g_track)."""
    dagger: DaggerConfig = field(default_factory=DaggerConfig)
    """Distillation."""
    heldout_splits: tuple[str, ...] = ("val", "test")
    """Ingest splits held out of training and evaluated (the training clips when none)."""
    eval_max_clips: int = 0
    """Cap on the evaluated held-out clips (0: all)."""
    randomized_episodes: int = 20
    """Episodes per evaluated clip of a second, randomised comparison of the teacher and the
    student (domain randomisation and reset noise of the teacher's sim config, the same seeds
    for every controller): the frame-0 table is one deterministic episode per clip, which
    on a small held-out set says little. 0 turns it off."""
    mpjpe_threshold_mm: float = 100.0
    """Success needs root-relative MPJPE below this (the filter's threshold)."""
    end_effector_height_m: float = 0.25
    """Rows scored after the fact against the clip (the run-time path, decode-then-track)
    also need every end effector's (ankles, wrists) world height within this of the clip's at
    every step: TrackingEnv's end-effector termination. MPJPE alone is an average over
    14 bodies: a robot standing through a one-armed wave scores 46 mm and would pass."""
    start_pose: Literal["rest", "nominal"] = "rest"
    """Where the run-time path starts (no reference there, so no clip frame to start from):
    ``rest``: :func:`~.runtime.rest_pose` of the training clips' first frames, stored in
    ``policy.pt``; ``nominal``: the robot's nominal (menagerie home) pose. On the default data
    the nominal pose bends the hips and knees 0.25 rad more than any clip's first frame, the
    40 Hz servos snap to the clip within 0.1 s and the robot falls about a second later: the
    student's run-time path completed 0 of 7 held-out clips from it and 4 of 7 from the rest
    pose (the same trained student), the teacher on the dense reference 2 and 4 of 7."""
    log_rollouts: int = 2
    """MCAP logs of this many reference-free token executions (evaluated clips, by id)."""
    fall_height_fraction: float = 0.6
    """Run time, no reference: fallen when the anchor (torso) is below this fraction of its
    standing height …"""
    fall_tilt_deg: float = 60.0
    """… or tilted more than this from upright (the teacher's orientation termination, 0.8 on
    the gravity projection, is ~37° relative to the reference; upright is the reference here)."""
    resume: bool = True
    """Continue from the newest checkpoint when there is one."""
    device: Literal["cpu", "cuda", "auto"] = "cpu"
    """Torch device of the student (and the teacher labels)."""
    torch_threads: int = 1
    """Torch CPU threads (the simulator takes the other core)."""
    seed: int = 0
    """Seed of the model, the rollouts, the masks, the evaluation."""

    def __post_init__(self) -> None:
        if self.robot not in ROBOTS:
            raise ValueError(f"`robot` must be one of {list(ROBOTS)}, got {self.robot!r}")
        if self.mpjpe_threshold_mm <= 0 or self.end_effector_height_m <= 0:
            raise ValueError("`mpjpe_threshold_mm` and `end_effector_height_m` must be > 0")
        if (self.eval_max_clips < 0 or self.log_rollouts < 0 or self.randomized_episodes < 0
                or self.torch_threads < 1):
            raise ValueError("`eval_max_clips`, `log_rollouts`, `randomized_episodes` must be "
                             ">= 0, `torch_threads` >= 1")
        if not 0 < self.fall_height_fraction < 1:
            raise ValueError("`fall_height_fraction` must be in the range (0, 1)")
        if not 0 < self.fall_tilt_deg < 180:
            raise ValueError("`fall_tilt_deg` must be in the range (0, 180)")
