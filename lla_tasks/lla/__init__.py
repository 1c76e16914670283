"""The large language-action model (paper section 3.3): a causal LM with the motion vocabulary.

- :mod:`~lla_tasks.lla.config`: :class:`SftConfig` (params block ``sft``) and
  :class:`CommandConfig` (block ``command``).
- :mod:`~lla_tasks.lla.vocab`: ``<cb{i}_{j}>`` + ``<think>``/``<motion>`` tokens,
  :func:`~lla_tasks.lla.vocab.extend_tokenizer`, embedding resize.
- :mod:`~lla_tasks.lla.base_model`: a local Hugging Face checkpoint, or the small default
  (BPE tokenizer trained on the corpus + a random-init Qwen3 built from a config).
- :mod:`~lla_tasks.lla.data`: SFT examples (prompt template + caption → CoT + motion tokens),
  response-only labels.
- :mod:`~lla_tasks.lla.train`: the SFT loop (checkpoints, resume, loss curve).
- :mod:`~lla_tasks.lla.response`: THE response parser/validator (generation, format reward,
  evaluation).
- :mod:`~lla_tasks.lla.constrained`: grammar-constrained decoding (a ``LogitsProcessor``).
- :mod:`~lla_tasks.lla.generate`: load a trained model, sample and parse responses.
- :mod:`~lla_tasks.lla.command`: ``lla command "<text>"`` → MCAP + mp4 + verdict.

Torch and transformers are imported only by the modules that need them.
"""

from lla_tasks.lla.config import CommandConfig, GenerationSettings, ModelConfig, SftConfig

__all__ = ["SftConfig", "ModelConfig", "GenerationSettings", "CommandConfig"]
