"""CoT backends: a tiny random-weight VLM through transformers, and a real local HTTP server."""

from __future__ import annotations

import base64
import json
import threading
from collections.abc import Iterator
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import numpy as np
import pytest

from lla_tasks.annotate.backends import (
    BackendError,
    CotRequest,
    KinematicBackend,
    OpenAIBackend,
    TransformersBackend,
)
from lla_tasks.annotate.cot import parse_cot
from lla_tasks.annotate.kinematic import KinematicConfig
from lla_tasks.render.video import encode_png

PROBLEMS = {"", "empty", "no_steps", "out_of_order", "too_many_steps", "empty_step",
            "step_too_long", "too_long", "not_text"}
SPECIAL = ["<|endoftext|>", "<|im_start|>", "<|im_end|>", "<|vision_start|>", "<|vision_end|>",
           "<|image_pad|>", "<|video_pad|>"]
CHAT_TEMPLATE = (
    "{% for message in messages %}<|im_start|>{{ message['role'] }}\n"
    "{% if message['content'] is string %}{{ message['content'] }}{% else %}"
    "{% for c in message['content'] %}{% if c['type'] == 'image' %}"
    "<|vision_start|><|image_pad|><|vision_end|>{% elif c['type'] == 'video' %}"
    "<|vision_start|><|video_pad|><|vision_end|>{% else %}{{ c['text'] }}{% endif %}"
    "{% endfor %}{% endif %}<|im_end|>\n{% endfor %}"
    "{% if add_generation_prompt %}<|im_start|>assistant\n{% endif %}")


def _png(seed: int = 0, h: int = 56, w: int = 84) -> bytes:
    rng = np.random.default_rng(seed)
    return encode_png(rng.integers(0, 255, (h, w, 3), dtype=np.uint8))


def _request(images: tuple[bytes, ...] = ()) -> CotRequest:
    return CotRequest("clip_0", "a person walks and then waves", "You are a motion analyst.",
                      "Describe the motion as numbered steps.", images)


def build_tiny_vlm(folder: Path) -> Path:
    """A 1-layer Qwen2.5-VL with random weights, tokenizer and image processor, saved offline."""
    import torch
    from tokenizers import Tokenizer, decoders, models, pre_tokenizers, trainers
    from transformers import (
        PreTrainedTokenizerFast,
        Qwen2_5_VLConfig,
        Qwen2_5_VLForConditionalGeneration,
    )
    from transformers.models.qwen2_vl.image_processing_pil_qwen2_vl import (
        Qwen2VLImageProcessorPil,
    )

    tok = Tokenizer(models.BPE())
    tok.pre_tokenizer = pre_tokenizers.ByteLevel(add_prefix_space=False)
    tok.decoder = decoders.ByteLevel()
    corpus = ["1. The person walks forward.", "2. Turns left and waves the right hand.",
              "system user assistant motion analyst steps"] * 4
    tok.train_from_iterator(corpus, trainers.BpeTrainer(
        vocab_size=300, special_tokens=SPECIAL,
        initial_alphabet=pre_tokenizers.ByteLevel.alphabet()))
    fast = PreTrainedTokenizerFast(tokenizer_object=tok, eos_token="<|im_end|>",
                                   pad_token="<|endoftext|>", additional_special_tokens=SPECIAL[1:])
    fast.chat_template = CHAT_TEMPLATE
    ids = {t: fast.convert_tokens_to_ids(t) for t in SPECIAL}
    cfg = Qwen2_5_VLConfig(
        text_config={"vocab_size": len(fast), "hidden_size": 32, "intermediate_size": 64,
                     "num_hidden_layers": 1, "num_attention_heads": 2, "num_key_value_heads": 1,
                     "max_position_embeddings": 1024, "bos_token_id": ids["<|endoftext|>"],
                     "eos_token_id": ids["<|im_end|>"], "pad_token_id": ids["<|endoftext|>"],
                     "rope_parameters": {"rope_type": "default", "rope_theta": 10000.0,
                                         "mrope_section": [2, 3, 3]}},
        vision_config={"depth": 1, "hidden_size": 16, "intermediate_size": 32, "num_heads": 2,
                       "out_hidden_size": 32, "fullatt_block_indexes": [0], "window_size": 56},
        image_token_id=ids["<|image_pad|>"], video_token_id=ids["<|video_pad|>"],
        vision_start_token_id=ids["<|vision_start|>"], vision_end_token_id=ids["<|vision_end|>"])
    torch.manual_seed(0)
    Qwen2_5_VLForConditionalGeneration(cfg).save_pretrained(folder)
    fast.save_pretrained(folder)
    images = Qwen2VLImageProcessorPil(min_pixels=28 * 28 * 4, max_pixels=28 * 28 * 16)
    images.save_pretrained(folder)
    return folder


@pytest.fixture(scope="module")
def tiny_vlm(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return build_tiny_vlm(tmp_path_factory.mktemp("tiny_vlm"))


def test_transformers_backend_returns_parsed_cot(tiny_vlm: Path) -> None:
    """A random-weight VLM runs end to end on two frames; its output parses to a CotResult."""
    backend = TransformersBackend(tiny_vlm, max_new_tokens=12)
    raw = backend.generate(_request((_png(0), _png(1))))
    assert isinstance(raw, str) and backend.calls == 1
    res = parse_cot(raw)
    assert res.problem in PROBLEMS and res.valid == (res.problem == "")
    assert res.raw == raw  # garbage is reported, not raised
    assert backend.model_id.startswith(tiny_vlm.name)


def test_transformers_backend_rejects_missing_checkpoint(tmp_path: Path) -> None:
    """A folder without config.json fails when the backend is built."""
    from lla_tasks.errors import ConfigError

    with pytest.raises(ConfigError):
        TransformersBackend(tmp_path)


class _Server:
    """A real HTTP server on 127.0.0.1 (free port) implementing POST /v1/chat/completions."""

    ANSWER = "1. The person walks forward.\n2. The person waves the right hand."

    def __init__(self, status: int = 200, answer: str = ANSWER) -> None:
        self.requests: list[dict] = []
        self.headers: list[dict] = []
        outer = self

        class Handler(BaseHTTPRequestHandler):
            def do_POST(self) -> None:  # noqa: N802 - http.server API
                body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
                outer.requests.append({"path": self.path, "body": body})
                outer.headers.append(dict(self.headers))
                data = json.dumps({"id": "x", "object": "chat.completion", "choices": [
                    {"index": 0, "finish_reason": "stop",
                     "message": {"role": "assistant", "content": answer}}]}).encode()
                self.send_response(status)
                self.send_header("Content-Type", "application/json")
                self.send_header("Content-Length", str(len(data)))
                self.end_headers()
                self.wfile.write(data)

            def log_message(self, *args: object) -> None:
                pass

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}/v1"
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)

    def __enter__(self) -> _Server:
        self.thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()


@pytest.fixture
def server() -> Iterator[_Server]:
    with _Server() as s:
        yield s


def test_openai_backend_sends_images_and_parses(server: _Server,
                                                monkeypatch: pytest.MonkeyPatch) -> None:
    """The request carries base64 PNG frames and the key; the answer parses to two steps."""
    monkeypatch.setenv("LLA_TEST_KEY", "sekret")
    backend = OpenAIBackend(server.url, "tiny-vl", api_key_env="LLA_TEST_KEY", timeout_s=10)
    frames = (_png(0), _png(1))
    res = parse_cot(backend.generate(_request(frames)))
    assert res.valid and res.steps == ("The person walks forward.",
                                       "The person waves the right hand.")
    assert backend.calls == 1 and len(server.requests) == 1
    req = server.requests[0]
    assert req["path"] == "/v1/chat/completions" and req["body"]["model"] == "tiny-vl"
    parts = req["body"]["messages"][1]["content"]
    urls = [p["image_url"]["url"] for p in parts if p["type"] == "image_url"]
    assert len(urls) == 2 and all(u.startswith("data:image/png;base64,") for u in urls)
    assert base64.b64decode(urls[0].split(",", 1)[1]) == frames[0]
    assert server.headers[0]["Authorization"] == "Bearer sekret"


def test_openai_backend_http_error_raises() -> None:
    """A server error becomes a BackendError (the stage quarantines the clip)."""
    with _Server(status=500) as s:
        backend = OpenAIBackend(s.url, "m", retries=0, timeout_s=5)
        with pytest.raises(BackendError):
            backend.generate(_request())


def test_kinematic_backend_counts_calls_and_versions_its_thresholds() -> None:
    """Calls are counted; different thresholds give a different model id (cache key)."""
    from lla_tasks.motion.synthetic import SkillSegment, SyntheticSpec, generate_clip

    spec = SyntheticSpec("s", (SkillSegment("walk_forward", 2.0),), 1.7, 0)
    req = CotRequest("s", "walks", "", "", (), generate_clip(spec).joints, 20.0, 1.7)
    b = KinematicBackend()
    assert parse_cot(b.generate(req)).valid and b.calls == 1
    assert KinematicBackend(KinematicConfig(walk_speed=0.2)).model_id != b.model_id
