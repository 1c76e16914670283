"""``SftConfig`` (params block ``sft``) and ``CommandConfig`` (block ``command``).

Validated before any model is built. Defaults are the small embedded run: a 0.42 M-parameter
Qwen3-architecture model (3 blocks, width 96) with a byte-level BPE tokenizer trained on the
corpus text (~860 tokens with the motion vocabulary), SFT for 800 steps on the 216 training
captions of the synthetic clips: ~0.4 s/step on one contended CPU core, about 5 minutes.
Paper scale: ``base_model`` = a local Qwen checkpoint directory (the ``model`` sub-block is
then ignored) and a learning rate around 2e-5.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

__all__ = ["ModelConfig", "GenerationSettings", "SftConfig", "CommandConfig", "DEFAULT_TEMPLATE"]

DEFAULT_TEMPLATE = "Generate a humanoid motion for the instruction: {caption}"
"""The user turn: ``{caption}`` is replaced by the caption (paper: the textual description w)."""


@dataclass(frozen=True)
class ModelConfig:
    """The default base model, built from a config with random weights (``base_model: ""``)."""

    architecture: Literal["qwen3", "qwen2"] = "qwen3"
    """Qwen3 (per-head q/k RMSNorm; the paper's family) or Qwen2 decoder blocks."""
    hidden_size: int = 96
    """Model width (Qwen3-0.6B: 1024). 96 fits a few-minute CPU run (128 × 4 layers: 2× slower)."""
    num_layers: int = 3
    """Decoder blocks (Qwen3-0.6B: 28)."""
    num_heads: int = 4
    """Attention heads (head dim = hidden_size / num_heads = 24)."""
    num_kv_heads: int = 2
    """Key/value heads (grouped-query attention, as Qwen)."""
    intermediate_size: int = 288
    """SwiGLU hidden width (3× hidden, Qwen3-0.6B's ratio)."""
    max_positions: int = 640
    """Longest prompt + response in tokens (RoPE: no parameters; the longest default example
    is ~255 tokens; must cover ``max_prompt_tokens`` + ``max_response_tokens``)."""
    bpe_vocab_size: int = 600
    """Byte-level BPE vocabulary trained on the caption + CoT text (256 bytes + merges)."""
    rope_theta: float = 10000.0
    """RoPE base (short sequences: the classic value)."""

    def __post_init__(self) -> None:
        for name in ("hidden_size", "num_layers", "num_heads", "num_kv_heads",
                     "intermediate_size", "max_positions"):
            if getattr(self, name) < 1:
                raise ValueError(f"`{name}` must be >= 1")
        if self.hidden_size % self.num_heads:
            raise ValueError("`hidden_size` must be divisible by `num_heads`")
        if self.num_heads % self.num_kv_heads:
            raise ValueError("`num_heads` must be divisible by `num_kv_heads`")
        if self.bpe_vocab_size < 300:
            raise ValueError("`bpe_vocab_size` must be >= 300 (256 byte symbols + specials)")


@dataclass(frozen=True)
class GenerationSettings:
    """Sampling settings shared by evaluation, ``lla command`` and (later) GRPO."""

    temperature: float = 0.7
    """Softmax temperature (0 = greedy)."""
    top_p: float = 0.95
    """Nucleus sampling mass."""
    max_new_tokens: int = 448
    """Response budget in tokens (the longest default clip, 10 s, is 50 steps × 4 = 200 motion
    tokens; the rest leaves room for a CoT)."""
    min_motion_steps: int = 2
    """Shortest motion (latent steps of N tokens; 1 step = 0.2 s) the constraints allow."""
    max_motion_steps: int = 60
    """Longest motion the constraints allow (12 s at 0.2 s per step)."""
    max_cot_tokens: int = 200
    """Longest CoT the constraints allow before ``</think>`` is forced."""

    def __post_init__(self) -> None:
        if self.temperature < 0:
            raise ValueError("`temperature` must be >= 0")
        if not 0 < self.top_p <= 1:
            raise ValueError("`top_p` must be in (0, 1]")
        if self.min_motion_steps < 1 or self.max_motion_steps < self.min_motion_steps:
            raise ValueError("need 1 <= `min_motion_steps` <= `max_motion_steps`")
        if self.max_new_tokens < 8 or self.max_cot_tokens < 0:
            raise ValueError("`max_new_tokens` must be >= 8 and `max_cot_tokens` >= 0")


@dataclass(frozen=True)
class SftConfig:
    """The ``sft`` block of params.yaml (paper section 3.3, supervised fine-tuning)."""

    ingest_dir: str = "data/ingest"
    """Clip table (captions, splits)."""
    tokens_dir: str = "data/tokens"
    """Tokenizer stage export: ``human/<clip_id>.npy`` ids ``(S, N)`` and ``vocab.json``."""
    annotate_dir: str = "data/annotate"
    """``annotations.parquet`` (kind, CoT per caption); absent = every caption atomic."""
    tokenizer_model_dir: str = "models/tokenizer"
    """Tokenizer model (``config.yaml`` gives N and K when ``vocab.json`` is absent)."""
    out_dir: str = "models/lla-sft"
    """``model/`` (final: weights + tokenizer + ``sft_config.yaml``) and ``checkpoint/``."""
    reports_dir: str = "reports"
    """``sft.json``, ``sft_loss.csv``, ``sft_loss.png``."""
    base_model: str = ""
    """``""`` = build the default from ``model``; else a local Hugging Face checkpoint dir."""
    model: ModelConfig = field(default_factory=ModelConfig)
    """The default base model (ignored when ``base_model`` is set)."""
    prompt_template: str = DEFAULT_TEMPLATE
    """User turn; must contain ``{caption}``."""
    chat_template: bool = True
    """Wrap the prompt in the tokenizer's chat template (user turn + generation prompt)."""
    use_cot: bool = True
    """Put the annotated CoT in ``<think>`` for abstract/compositional captions (ablation
    "w/o CoT": false = every think block empty)."""
    max_prompt_tokens: int = 96
    """Prompts longer than this are cut from the left of the caption (logged)."""
    max_response_tokens: int = 448
    """Examples whose response is longer are dropped (never truncated: that teaches bad form)."""
    lr: float = 2.0e-3
    """AdamW peak learning rate (random-init tiny model; use ~2e-5 for a pretrained Qwen)."""
    weight_decay: float = 0.01
    """AdamW weight decay."""
    warmup_steps: int = 50
    """Linear warm-up, then cosine decay to 10% of ``lr``."""
    steps: int = 800
    """Optimiser steps (the default: ~60 epochs of the 216 training examples)."""
    batch_size: int = 16
    """Examples per step."""
    grad_clip: float = 1.0
    """Gradient-norm clip."""
    motion_input_noise: float = 0.1
    """Share of motion tokens in the *input* replaced by a random code of the same sub-codebook
    (targets stay clean). Our addition, not the paper's: the model then keeps the cyclic order
    from contexts it never saw, which is what a novel prompt produces (0 = plain SFT)."""
    grammar_loss_weight: float = 3.0
    """Weight of the grammar loss (:mod:`lla_tasks.lla.grammar_loss`: unlikelihood of the
    next tokens that would break the response template; our addition, not the paper's);
    0 = plain next-token SFT."""
    eval_every: int = 100
    """Steps between held-out loss evaluations (and loss-curve rows)."""
    checkpoint_every: int = 200
    """Steps between resumable checkpoints (``<out_dir>/checkpoint/``)."""
    seed: int = 0
    """Seeds initialisation, batching and sampling."""
    device: Literal["cpu", "cuda", "auto"] = "auto"
    """``auto`` = CUDA when available."""
    threads: int = 0
    """torch CPU threads (0 = torch's default)."""
    constrained: bool = True
    """Decoding mode stored with the model for its users (GRPO sampling, evaluation); the
    stage's own check reports both modes and ``lla command`` has ``command.constrained``."""
    generation: GenerationSettings = field(default_factory=GenerationSettings)
    """Sampling settings."""
    eval_max_prompts: int = 0
    """Held-out prompts (val + test captions) for the well-formedness check (0 = all)."""
    eval_samples: int = 3
    """Samples per held-out prompt in that check (72 prompts × 3 = 216 responses per mode)."""

    def __post_init__(self) -> None:
        if "{caption}" not in self.prompt_template:
            raise ValueError("`prompt_template` must contain {caption}")
        if self.lr <= 0 or self.steps < 1 or self.batch_size < 1:
            raise ValueError("`lr` must be > 0, `steps` and `batch_size` >= 1")
        if self.eval_every < 1 or self.checkpoint_every < 1:
            raise ValueError("`eval_every` and `checkpoint_every` must be >= 1")
        if self.max_prompt_tokens < 8 or self.max_response_tokens < 8:
            raise ValueError("`max_prompt_tokens` and `max_response_tokens` must be >= 8")
        if self.eval_max_prompts < 0 or self.eval_samples < 1:
            raise ValueError("`eval_max_prompts` must be >= 0 and `eval_samples` >= 1")
        budget = self.max_prompt_tokens + max(self.max_response_tokens,
                                              self.generation.max_new_tokens)
        if not self.base_model and budget > self.model.max_positions:
            raise ValueError(f"`model.max_positions` {self.model.max_positions} < "
                             f"max_prompt_tokens + max response/new tokens = {budget}")
        if self.grammar_loss_weight < 0:
            raise ValueError("`grammar_loss_weight` must be >= 0")
        if not 0 <= self.motion_input_noise < 1:
            raise ValueError("`motion_input_noise` must be in [0, 1)")
        if self.warmup_steps < 0 or self.grad_clip <= 0 or self.threads < 0:
            raise ValueError("`warmup_steps` and `threads` must be >= 0, `grad_clip` > 0")


@dataclass(frozen=True)
class CommandConfig:
    """The ``command`` block: how ``lla command "<text>"`` runs and where it writes."""

    model_dir: str = "models/lla-sft/model"
    """The language-action model (an SFT or GRPO ``model/`` folder)."""
    tokenizer_model_dir: str = "models/tokenizer"
    """Motion tokenizer (decodes tokens to the reference motion)."""
    student_dir: str = "models/student"
    """Token-driven controller ``<robot>/`` (issue 7; used when present)."""
    teacher_dir: str = "models/teacher"
    """Tracking teacher ``<robot>/policy.pt`` (decode-then-track when no student)."""
    out_root: str = "outputs/command"
    """Each command writes ``<out_root>/<timestamp>-<slug>/``."""
    robot: str = "unitree_g1"
    """Default robot (``--robot``)."""
    samples: int = 1
    """Default samples (``--samples``); every sample is executed, the best is the verdict's."""
    seed: int = 0
    """Default seed (``--seed``)."""
    constrained: bool = True
    """Constrained decoding (well-formed by construction)."""
    device: Literal["cpu", "cuda", "auto"] = "auto"
    """Where the language model runs."""
    width: int = 480
    """Video width (pixels)."""
    height: int = 360
    """Video height (pixels)."""
    video_fps: float = 25.0
    """Video frame rate (every second 50 Hz control step)."""
    fall_height_fraction: float = 0.5
    """Kinematic executor: the robot counts as fallen when its root drops below this fraction
    of the nominal standing root height."""
    menagerie_root: str | None = None
    """Robot models (``None`` = ``MENAGERIE_ROOT`` or the package cache)."""

    def __post_init__(self) -> None:
        if self.samples < 1:
            raise ValueError("`samples` must be >= 1")
        if self.width < 16 or self.height < 16 or self.video_fps <= 0:
            raise ValueError("`width`/`height` must be >= 16 and `video_fps` > 0")
        if not 0 < self.fall_height_fraction < 1:
            raise ValueError("`fall_height_fraction` must be in (0, 1)")
