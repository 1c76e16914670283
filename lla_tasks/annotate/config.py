"""``AnnotateConfig``: the ``annotate`` block of params.yaml (with its backend sub-blocks)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from lla_tasks.annotate.kinematic import KinematicConfig
from lla_tasks.annotate.prompts import PromptConfig

__all__ = ["AnnotateConfig", "TransformersConfig", "OpenAIConfig", "BACKENDS"]

BACKENDS: tuple[str, ...] = ("kinematic", "transformers", "openai")


@dataclass(frozen=True)
class TransformersConfig:
    """``annotate.transformers``: a local VLM checkpoint (Qwen2.5-VL class)."""

    checkpoint_dir: str = ""
    """Folder with config.json, weights, tokenizer, image processor (no downloads)."""
    max_new_tokens: int = 256
    """Generation budget per caption."""
    device: str = "cpu"
    """Torch device (``cpu``, ``cuda``, ``cuda:0``)."""
    dtype: Literal["float32", "bfloat16", "float16", "auto"] = "float32"
    """Weights dtype (bfloat16 on GPUs)."""
    visual: Literal["images", "video"] = "images"
    """Frames as separate images, or as one video (needs the video processor: torchvision)."""

    def __post_init__(self) -> None:
        if self.max_new_tokens < 1:
            raise ValueError("`max_new_tokens` must be >= 1")


@dataclass(frozen=True)
class OpenAIConfig:
    """``annotate.openai``: an OpenAI-compatible chat endpoint (e.g. vLLM)."""

    base_url: str = "http://127.0.0.1:8000/v1"
    """Server root including ``/v1``."""
    model: str = "Qwen/Qwen2.5-VL-7B-Instruct"
    """Model name the server serves."""
    api_key_env: str = "OPENAI_API_KEY"
    """Environment variable with the API key (optional for a local server)."""
    timeout_s: float = 120.0
    """Per-request timeout (s)."""
    max_tokens: int = 512
    """Generation budget per caption."""
    temperature: float = 0.0
    """0 = greedy (reproducible answers, so the cache stays meaningful)."""
    retries: int = 2
    """Extra attempts on connection errors and HTTP 5xx."""

    def __post_init__(self) -> None:
        if not self.base_url.startswith(("http://", "https://")):
            raise ValueError("`base_url` must start with http:// or https://")
        if self.timeout_s <= 0 or self.max_tokens < 1 or self.retries < 0:
            raise ValueError("`timeout_s` > 0, `max_tokens` >= 1 and `retries` >= 0 required")
        if not 0.0 <= self.temperature <= 2.0:
            raise ValueError("`temperature` must be in [0, 2]")


@dataclass(frozen=True)
class AnnotateConfig:
    """The ``annotate`` block of params.yaml."""

    ingest_dir: str = "data/ingest"
    """Ingest output (clip table with captions + joints)."""
    render_dir: str = "data/render"
    """Render output (``<clip_id>/grid.png``, ``<clip_id>/human.mp4``) for the VLM backends."""
    out_dir: str = "data/annotate"
    """Output folder: annotations.parquet, report.json."""
    cache_dir: str = ""
    """Backend answer cache ("" = ``<out_dir>/cache``); a persistent DVC out, so reruns reuse it."""
    backend: Literal["kinematic", "transformers", "openai"] = "kinematic"
    """Which backend writes the CoT of compositional captions."""
    visual: Literal["grid", "frames"] = "grid"
    """What the VLM backends see: the frame grid PNG, or ``num_frames`` frames of human.mp4."""
    num_frames: int = 8
    """Frames sampled from human.mp4 when ``visual`` is ``frames``."""
    max_clips: int = 0
    """Annotate only the first N clips by id (0 = all)."""
    max_steps: int = 8
    """A CoT has at most this many steps."""
    max_step_chars: int = 300
    """A step has at most this many characters."""
    max_chars: int = 2000
    """A whole CoT has at most this many characters."""
    prompts: PromptConfig = field(default_factory=PromptConfig)
    """System and user templates of the VLM backends."""
    kinematic: KinematicConfig = field(default_factory=KinematicConfig)
    """Thresholds of the offline kinematic backend."""
    transformers: TransformersConfig = field(default_factory=TransformersConfig)
    """The local-checkpoint backend."""
    openai: OpenAIConfig = field(default_factory=OpenAIConfig)
    """The HTTP backend."""

    def __post_init__(self) -> None:
        if self.num_frames < 1 or self.max_clips < 0:
            raise ValueError("`num_frames` must be >= 1 and `max_clips` >= 0")
        if self.max_steps < 1 or self.max_step_chars < 10 or self.max_chars < self.max_step_chars:
            raise ValueError("need `max_steps` >= 1, `max_step_chars` >= 10 and "
                             "`max_chars` >= `max_step_chars`")
        if self.backend == "transformers" and not self.transformers.checkpoint_dir:
            raise ValueError("backend 'transformers' needs `transformers.checkpoint_dir`")

    @property
    def cache_root(self) -> str:
        """The cache folder actually used."""
        return self.cache_dir or f"{self.out_dir}/cache"
