"""Chain-of-thought backends: one protocol, three implementations, every call counted.

- :class:`KinematicBackend` — offline and deterministic: the clip's joints through
  :func:`lla_tasks.annotate.kinematic.kinematic_steps`; never looks at the caption or images.
- :class:`TransformersBackend` — a local VLM checkpoint folder (Qwen2.5-VL class) through
  ``AutoProcessor`` + ``AutoModelForImageTextToText``; the frames go in as images (or, with
  ``visual="video"``, as one video). Loaded on the first call. Where ``AutoProcessor`` cannot be
  built because the checkpoint's video processor needs torchvision (absent on CPU-only
  installs), images still work through the checkpoint's own tokenizer and image processor
  composed the way the Qwen2-VL processor does it (:class:`_ImageTextProcessor`).
- :class:`OpenAIBackend` — an OpenAI-compatible ``/chat/completions`` endpoint (e.g. a vLLM
  server), frames as base64 PNG ``image_url`` parts, over ``requests``.

``backend.calls`` counts requests actually sent to the model (cache hits never reach a backend),
``backend.name`` / ``backend.model_id`` name it in every output row and cache key.
"""

from __future__ import annotations

import base64
import dataclasses
import hashlib
import io
import json
import logging
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from lla_tasks.annotate.cot import format_steps
from lla_tasks.annotate.kinematic import KinematicConfig, kinematic_steps
from lla_tasks.errors import ConfigError, LlaError

__all__ = [
    "BackendError",
    "CotRequest",
    "CotBackend",
    "KinematicBackend",
    "TransformersBackend",
    "OpenAIBackend",
]

log = logging.getLogger(__name__)


class BackendError(LlaError):
    """A backend could not answer (HTTP error, bad response, model failure)."""


@dataclass(frozen=True)
class CotRequest:
    """Everything a backend may use for one caption of one clip."""

    clip_id: str
    caption: str
    system: str
    """System message (rendered template)."""
    prompt: str
    """User message (rendered template)."""
    images: tuple[bytes, ...] = ()
    """PNG images in time order (the frame grid, or sampled frames)."""
    joints: np.ndarray | None = dataclasses.field(default=None, compare=False)
    """``(T, 22, 3)`` joint positions (m, Z-up) at ``fps`` (the kinematic backend's input)."""
    fps: float = 20.0
    height_m: float | None = None
    """Subject standing height (m)."""


@runtime_checkable
class CotBackend(Protocol):
    """What the annotate stage needs from a backend."""

    name: str
    model_id: str
    uses_images: bool
    calls: int

    def generate(self, request: CotRequest) -> str:
        """Raw CoT text for one request (parsed and validated by the caller)."""
        ...


class KinematicBackend:
    """Offline CoT from the clip's kinematics (see :mod:`lla_tasks.annotate.kinematic`).

    Args:
        cfg: Thresholds; their values are part of ``model_id`` so a change invalidates the cache.
        max_steps: At most this many steps.
    """

    name = "kinematic"
    uses_images = False

    def __init__(self, cfg: KinematicConfig | None = None, max_steps: int = 8) -> None:
        self.cfg = cfg or KinematicConfig()
        self.max_steps = max_steps
        blob = json.dumps({**dataclasses.asdict(self.cfg), "max_steps": max_steps},
                          sort_keys=True)
        self.model_id = f"kinematic-v1:{hashlib.sha256(blob.encode()).hexdigest()[:12]}"
        self.calls = 0

    def generate(self, request: CotRequest) -> str:
        if request.joints is None:
            raise BackendError(f"{request.clip_id}: the kinematic backend needs the joints")
        self.calls += 1
        steps = kinematic_steps(request.joints, request.fps, request.height_m, self.cfg,
                                max_steps=self.max_steps)
        return format_steps(steps)


def _decode_images(images: tuple[bytes, ...]) -> list[Any]:
    from PIL import Image

    return [Image.open(io.BytesIO(b)).convert("RGB") for b in images]


class _ImageTextProcessor:
    """Qwen2-VL-style inputs from a tokenizer and an image processor (images only).

    Each image placeholder token of the chat text is repeated ``grid_t·grid_h·grid_w /
    merge_size²`` times, exactly as ``Qwen2_5_VLProcessor`` does, and ``mm_token_type_ids``
    marks image tokens (1) against text (0).
    """

    def __init__(self, checkpoint_dir: str) -> None:
        from transformers import AutoImageProcessor, AutoTokenizer

        self.tokenizer = AutoTokenizer.from_pretrained(checkpoint_dir)
        self.image_processor = AutoImageProcessor.from_pretrained(checkpoint_dir)
        self.image_token = getattr(self.tokenizer, "image_token", None) or "<|image_pad|>"
        self.image_token_id = self.tokenizer.convert_tokens_to_ids(self.image_token)

    def apply_chat_template(self, messages: list[dict], **kwargs: Any) -> str:
        return self.tokenizer.apply_chat_template(messages, **kwargs)

    def __call__(self, text: list[str], images: list[Any] | None = None,
                 return_tensors: str = "pt") -> dict:
        out: dict = {}
        if images:
            img = self.image_processor(images=images, return_tensors=return_tensors)
            merge = self.image_processor.merge_size ** 2
            counts = [int(g.prod()) // merge for g in img["image_grid_thw"]]
            k, expanded = 0, []
            for t in text:
                parts = t.split(self.image_token)
                s = parts[0]
                for p in parts[1:]:
                    s += "<|placeholder|>" * counts[k] + p
                    k += 1
                expanded.append(s.replace("<|placeholder|>", self.image_token))
            text = expanded
            out.update(img)
        enc = self.tokenizer(text, return_tensors=return_tensors)
        out.update(enc)
        out["mm_token_type_ids"] = (enc["input_ids"] == self.image_token_id).long()
        return out

    def batch_decode(self, ids: Any, **kwargs: Any) -> list[str]:
        return self.tokenizer.batch_decode(ids, **kwargs)


class TransformersBackend:
    """A local image-text-to-text checkpoint (Qwen2.5-VL class), loaded on the first call.

    Args:
        checkpoint_dir: Folder with ``config.json``, weights, tokenizer and image processor.
        max_new_tokens: Generation budget.
        device: ``"cpu"``, ``"cuda"``, ``"cuda:0"`` …
        dtype: ``"float32"``, ``"bfloat16"``, ``"float16"`` or ``"auto"``.
        visual: ``"images"`` (every image a separate image input) or ``"video"`` (the images
            as the frames of one video; needs the checkpoint's video processor).

    Raises:
        ConfigError: the folder has no ``config.json``.
    """

    name = "transformers"
    uses_images = True

    def __init__(self, checkpoint_dir: str | Path, max_new_tokens: int = 256,
                 device: str = "cpu", dtype: str = "float32", visual: str = "images") -> None:
        self.checkpoint_dir = str(checkpoint_dir)
        config = Path(checkpoint_dir) / "config.json"
        if not config.is_file():
            raise ConfigError(f"annotate.transformers.checkpoint_dir {checkpoint_dir!r} has no "
                              f"config.json (a transformers checkpoint folder is needed)")
        if visual not in ("images", "video"):
            raise ConfigError("annotate.transformers.visual must be 'images' or 'video'")
        digest = hashlib.sha256(config.read_bytes()).hexdigest()[:12]
        self.model_id = f"{Path(checkpoint_dir).resolve().name}@{digest}"
        self.max_new_tokens, self.device, self.dtype, self.visual = (max_new_tokens, device,
                                                                     dtype, visual)
        self.calls = 0
        self._model: Any = None
        self._processor: Any = None

    def _load(self) -> None:
        import torch
        from transformers import AutoModelForImageTextToText, AutoProcessor

        try:
            self._processor = AutoProcessor.from_pretrained(self.checkpoint_dir)
        except ImportError as exc:  # the video processor needs torchvision
            if self.visual == "video":
                raise BackendError(f"visual='video' needs the checkpoint's video processor, "
                                   f"which could not be built: {exc}") from exc
            log.warning("AutoProcessor unavailable (%s); composing tokenizer + image processor",
                        str(exc).strip().splitlines()[0])
            self._processor = _ImageTextProcessor(self.checkpoint_dir)
        dtype = self.dtype if self.dtype == "auto" else getattr(torch, self.dtype)
        self._model = AutoModelForImageTextToText.from_pretrained(
            self.checkpoint_dir, dtype=dtype).to(self.device).eval()

    def _inputs(self, request: CotRequest) -> dict:
        images = _decode_images(request.images)
        if self.visual == "video" and images:
            content = [{"type": "video"}]
        else:
            content = [{"type": "image"} for _ in images]
        content.append({"type": "text", "text": request.prompt})
        messages = [{"role": "system", "content": [{"type": "text", "text": request.system}]},
                    {"role": "user", "content": content}]
        text = self._processor.apply_chat_template(messages, add_generation_prompt=True,
                                                   tokenize=False)
        kwargs: dict = {"text": [text], "return_tensors": "pt"}
        if images and self.visual == "video":
            kwargs["videos"] = [np.stack([np.asarray(im) for im in images])]
        elif images:
            kwargs["images"] = images
        return self._processor(**kwargs)

    def generate(self, request: CotRequest) -> str:
        import torch

        if self._model is None:
            self._load()
        inputs = {k: (v.to(self.device) if hasattr(v, "to") else v)
                  for k, v in self._inputs(request).items()}
        self.calls += 1
        with torch.no_grad():
            out = self._model.generate(**inputs, max_new_tokens=self.max_new_tokens,
                                       do_sample=False)
        new = out[:, inputs["input_ids"].shape[1]:]
        return self._processor.batch_decode(new, skip_special_tokens=True)[0]


class OpenAIBackend:
    """An OpenAI-compatible chat completions endpoint (``POST <base_url>/chat/completions``).

    Args:
        base_url: E.g. ``http://127.0.0.1:8000/v1`` (a vLLM server).
        model: Model name the server serves.
        api_key_env: Environment variable holding the API key (sent as a Bearer token if set).
        timeout_s: Per-request timeout.
        max_tokens: Generation budget.
        temperature: Sampling temperature (0 = greedy, reproducible).
        retries: Extra attempts on connection errors and 5xx answers (1 s, 2 s, … apart).
    """

    name = "openai"
    uses_images = True

    def __init__(self, base_url: str, model: str, api_key_env: str = "OPENAI_API_KEY",
                 timeout_s: float = 120.0, max_tokens: int = 512, temperature: float = 0.0,
                 retries: int = 2) -> None:
        if not base_url.startswith(("http://", "https://")):
            raise ConfigError(f"annotate.openai.base_url {base_url!r} must start with http(s)://")
        self.url = base_url.rstrip("/") + "/chat/completions"
        self.model = model
        self.model_id = f"{model}@{base_url.rstrip('/')}"
        self.api_key_env, self.timeout_s = api_key_env, timeout_s
        self.max_tokens, self.temperature, self.retries = max_tokens, temperature, retries
        self.calls = 0

    def payload(self, request: CotRequest) -> dict:
        """The JSON body of one request (images as ``data:image/png;base64`` URLs)."""
        parts: list[dict] = [{"type": "text", "text": request.prompt}]
        parts += [{"type": "image_url", "image_url": {
            "url": "data:image/png;base64," + base64.b64encode(b).decode("ascii")}}
            for b in request.images]
        return {"model": self.model, "max_tokens": self.max_tokens,
                "temperature": self.temperature,
                "messages": [{"role": "system", "content": request.system},
                             {"role": "user", "content": parts}]}

    def _post(self, body: dict) -> dict:
        import requests

        headers = {"Content-Type": "application/json"}
        key = os.environ.get(self.api_key_env, "")
        if key:
            headers["Authorization"] = f"Bearer {key}"
        for attempt in range(self.retries + 1):
            try:
                resp = requests.post(self.url, json=body, headers=headers, timeout=self.timeout_s)
            except requests.RequestException as exc:
                err: str = f"{type(exc).__name__}: {exc}"
            else:
                if resp.status_code < 500:
                    if resp.status_code != 200:
                        raise BackendError(f"{self.url}: HTTP {resp.status_code}: "
                                           f"{resp.text[:300]}")
                    return resp.json()
                err = f"HTTP {resp.status_code}"
            if attempt < self.retries:
                time.sleep(1.0 + attempt)
        raise BackendError(f"{self.url}: no answer after {self.retries + 1} tries ({err})")

    def generate(self, request: CotRequest) -> str:
        self.calls += 1
        data = self._post(self.payload(request))
        try:
            content = data["choices"][0]["message"]["content"]
        except (KeyError, IndexError, TypeError) as exc:
            raise BackendError(f"{self.url}: not a chat completion: {str(data)[:300]}") from exc
        if isinstance(content, list):  # content parts
            content = "".join(p.get("text", "") for p in content if isinstance(p, dict))
        return str(content or "")
