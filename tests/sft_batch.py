"""The first global SFT batch of a config, built from a fresh base model (shared by the
data-parallel worker ``tests/dist_worker.py`` and its one-process reference in
``tests/test_distributed.py``, so both start from the same construction)."""

from __future__ import annotations

from typing import Any

import numpy as np


def first_sft_batch(cfg: Any) -> tuple[Any, Any, dict]:
    """``(model in train mode, GrammarTable, batch)``: the base model of ``cfg`` (an
    ``SftConfig``), its response grammar, and global batch 0 with the motion input noise."""
    from lla_tasks.lla.data import MotionNoise, build_examples, read_vocab_size
    from lla_tasks.lla.grammar_loss import GrammarTable
    from lla_tasks.lla.train import _global_batch
    from lla_tasks.lla.vocab import motion_vocab
    from lla_tasks.stages.sft import _encode_all, prepare_model

    n, k = read_vocab_size(cfg.tokens_dir, cfg.tokenizer_model_dir)
    examples = build_examples(cfg)
    model, tok, _, _, _ = prepare_model(cfg, examples, n, k)
    train, _, _ = _encode_all(tok, examples, cfg)
    vocab = motion_vocab(tok, n, k)
    noise = MotionNoise(vocab.code_ids, len(tok), cfg.motion_input_noise)
    grammar = GrammarTable(vocab, tok, model.get_input_embeddings().weight.shape[0])
    lengths = np.array([len(ids) for ids, _ in train])
    batch = _global_batch(0, train, lengths, cfg, tok.pad_token_id, noise)
    return model.train(), grammar, batch
