"""The base causal LM: a local Hugging Face checkpoint, or the small default built from a config.

Default (``base_model: ""``): a byte-level BPE tokenizer trained with Hugging Face
``tokenizers`` on the corpus text (captions + CoT), wrapped as ``PreTrainedTokenizerFast`` with
``<|endoftext|>`` (eos), ``<|pad|>`` and a ChatML-style chat template (Qwen's turn markers);
and a randomly initialised ``Qwen3ForCausalLM`` (or ``Qwen2ForCausalLM``) of
:class:`~lla_tasks.lla.config.ModelConfig` size. Everything runs offline.

Checkpoint (``base_model: <dir>``): ``AutoTokenizer`` / ``AutoModelForCausalLM`` with
``local_files_only=True`` (a Qwen2.5/Qwen3 folder at paper scale, or a saved SFT model).

Either way :func:`prepare_base` then extends the tokenizer with the motion vocabulary and
resizes the embeddings (:mod:`lla_tasks.lla.vocab`).
"""

from __future__ import annotations

import logging
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from lla_tasks.errors import LlaError
from lla_tasks.lla.config import ModelConfig
from lla_tasks.lla.vocab import extend_tokenizer, resize_embeddings

__all__ = [
    "EOS",
    "PAD",
    "CHAT_TEMPLATE",
    "BaseModel",
    "train_bpe_tokenizer",
    "build_default_model",
    "load_checkpoint",
    "prepare_base",
    "count_parameters",
]

log = logging.getLogger(__name__)

EOS, PAD = "<|endoftext|>", "<|pad|>"
IM_START, IM_END = "<|im_start|>", "<|im_end|>"
CHAT_TEMPLATE = (
    "{% for m in messages %}" + IM_START + "{{ m['role'] }}\n{{ m['content'] }}" + IM_END
    + "\n{% endfor %}{% if add_generation_prompt %}" + IM_START + "assistant\n{% endif %}"
)
"""ChatML turns, as Qwen's templates (without system prompt or tool handling)."""


@dataclass
class BaseModel:
    """A causal LM and its tokenizer, extended with the motion vocabulary."""

    model: Any
    """``PreTrainedModel`` (causal LM)."""
    tokenizer: Any
    """``PreTrainedTokenizerFast`` with pad and eos tokens."""
    source: str
    """``"default"`` or the checkpoint directory."""
    added_tokens: int
    """Tokens added by :func:`~lla_tasks.lla.vocab.extend_tokenizer`."""


def train_bpe_tokenizer(texts: Iterable[str], vocab_size: int) -> Any:
    """Train a byte-level BPE tokenizer on ``texts``; returns a ``PreTrainedTokenizerFast``.

    Args:
        texts: Corpus text (captions and CoT).
        vocab_size: Target vocabulary (256 byte symbols + specials + merges); a small corpus
            may stop below it.
    """
    from tokenizers import Tokenizer, decoders, models, pre_tokenizers, trainers
    from transformers import PreTrainedTokenizerFast

    core = Tokenizer(models.BPE())
    core.pre_tokenizer = pre_tokenizers.ByteLevel(add_prefix_space=False)
    core.decoder = decoders.ByteLevel()
    trainer = trainers.BpeTrainer(vocab_size=vocab_size, special_tokens=[EOS, PAD, IM_START,
                                                                         IM_END],
                                  initial_alphabet=pre_tokenizers.ByteLevel.alphabet(),
                                  show_progress=False)
    core.train_from_iterator(list(texts), trainer=trainer)
    tok = PreTrainedTokenizerFast(tokenizer_object=core, eos_token=EOS, pad_token=PAD,
                                  additional_special_tokens=[IM_START, IM_END])
    tok.chat_template = CHAT_TEMPLATE
    tok.padding_side = "right"
    return tok


def build_default_model(cfg: ModelConfig, vocab_size: int, pad_token_id: int,
                        eos_token_id: int, seed: int) -> Any:
    """A randomly initialised Qwen3 (or Qwen2) causal LM of ``cfg``'s size, float32."""
    import torch
    from transformers import Qwen2Config, Qwen2ForCausalLM, Qwen3Config, Qwen3ForCausalLM

    kwargs = dict(vocab_size=vocab_size, hidden_size=cfg.hidden_size,
                  intermediate_size=cfg.intermediate_size, num_hidden_layers=cfg.num_layers,
                  num_attention_heads=cfg.num_heads, num_key_value_heads=cfg.num_kv_heads,
                  max_position_embeddings=cfg.max_positions, tie_word_embeddings=True,
                  pad_token_id=pad_token_id, eos_token_id=eos_token_id, bos_token_id=None,
                  rope_theta=cfg.rope_theta)
    torch.manual_seed(seed)
    if cfg.architecture == "qwen3":
        config = Qwen3Config(head_dim=cfg.hidden_size // cfg.num_heads, **kwargs)
        return Qwen3ForCausalLM(config).float()
    return Qwen2ForCausalLM(Qwen2Config(**kwargs)).float()


def load_checkpoint(path: str | Path) -> tuple[Any, Any]:
    """Tokenizer and causal LM from a local Hugging Face directory (no downloads).

    A tokenizer without a pad token gets ``pad = eos``.

    Raises:
        LlaError: the directory is missing or not a loadable checkpoint.
    """
    from transformers import AutoModelForCausalLM, AutoTokenizer

    path = Path(path)
    if not (path / "config.json").exists():
        raise LlaError(f"{path}: not a Hugging Face checkpoint directory (no config.json)")
    try:
        tok = AutoTokenizer.from_pretrained(path, local_files_only=True)
        model = AutoModelForCausalLM.from_pretrained(path, local_files_only=True)
    except (OSError, ValueError) as exc:
        raise LlaError(f"{path}: cannot load the checkpoint ({exc})") from exc
    if tok.pad_token is None:
        tok.pad_token = tok.eos_token
    return tok, model.float()


def prepare_base(base_model: str, model_cfg: ModelConfig, corpus: Iterable[str],
                 num_codebooks: int, codebook_size: int, seed: int) -> BaseModel:
    """Build or load the base model and add the motion vocabulary.

    Args:
        base_model: ``""`` for the default, else a local checkpoint directory.
        model_cfg: Size of the default model.
        corpus: Text the default BPE tokenizer is trained on (ignored for a checkpoint).
        num_codebooks, codebook_size: N and K of the motion tokenizer.
        seed: Initialisation seed of the default model.
    """
    if base_model:
        tok, model = load_checkpoint(base_model)
        added = extend_tokenizer(tok, num_codebooks, codebook_size)
        resize_embeddings(model, len(tok))
        source = str(base_model)
    else:
        tok = train_bpe_tokenizer(corpus, model_cfg.bpe_vocab_size)
        added = extend_tokenizer(tok, num_codebooks, codebook_size)
        model = build_default_model(model_cfg, len(tok), tok.pad_token_id, tok.eos_token_id,
                                    seed)
        source = "default"
    model.generation_config.pad_token_id = tok.pad_token_id
    model.generation_config.eos_token_id = tok.eos_token_id
    log.info("base model %s: %.2f M parameters, vocabulary %d (+%d motion/structure tokens)",
             source, count_parameters(model) / 1e6, len(tok), added)
    return BaseModel(model, tok, source, added)


def count_parameters(model: Any) -> int:
    """Distinct trainable parameters (tied embeddings counted once)."""
    seen, total = set(), 0
    for p in model.parameters():
        if p.data_ptr() not in seen:
            seen.add(p.data_ptr())
            total += p.numel()
    return total
