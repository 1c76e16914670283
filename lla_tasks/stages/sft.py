"""Stage ``sft``: supervised fine-tuning of the language-action model (paper section 3.3).

``run(cfg)``: read N, K and every clip's human tokens → SFT examples (captions + CoT) → build
or load the base model, extend its vocabulary → train (resuming from ``<out_dir>/checkpoint``
when the config matches) → save ``<out_dir>/model/`` → measure well-formedness on the held-out
prompts (val + test captions) with and without constrained decoding → write
``<reports_dir>/sft.json`` (metrics), ``sft_loss.csv`` and ``sft_loss.png`` (train + held-out
loss curve).

Data-parallel under ``torchrun`` (``lla sft --nproc W``): every rank builds the same examples,
tokenizer and base model (checked by hash across ranks) and trains its shard of each global
batch (DDP, :mod:`lla_tasks.lla.train`); rank 0 alone writes the model, curve and report and
runs the well-formedness evaluation; the other ranks return ``{"rank": r, ...}``.
"""

from __future__ import annotations

import hashlib
import logging
import time
from collections import Counter
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from lla_tasks import distributed
from lla_tasks.io.atomic import atomic_path, atomic_write_json, remove_stale_temporaries
from lla_tasks.lla.config import SftConfig
from lla_tasks.lla.data import (
    MotionNoise,
    SftExample,
    build_examples,
    corpus_text,
    encode_example,
    read_vocab_size,
)
from lla_tasks.lla.generate import LanguageActionModel, generate_batch
from lla_tasks.lla.grammar_loss import GrammarTable
from lla_tasks.lla.response import ParsedResponse

__all__ = ["run", "prepare_model", "heldout_prompts", "well_formedness", "write_curve"]

log = logging.getLogger(__name__)

HELDOUT = ("val", "test")


def prepare_model(cfg: SftConfig, examples: Sequence[SftExample], n: int, k: int
                  ) -> tuple[object, object, int, str, int]:
    """Model and tokenizer to train: the matching checkpoint's, or a fresh base.

    Returns:
        ``(model, tokenizer, resume_step, source, added_tokens)``.
    """
    from lla_tasks.lla.base_model import load_checkpoint, prepare_base
    from lla_tasks.lla.train import CHECKPOINT, config_fingerprint, read_checkpoint_state

    state = read_checkpoint_state(cfg.out_dir)
    if state and state["fingerprint"] == config_fingerprint(cfg) and state["step"] <= cfg.steps:
        tok, model = load_checkpoint(Path(cfg.out_dir) / CHECKPOINT)
        log.info("resuming SFT from step %d", state["step"])
        return model, tok, int(state["step"]), cfg.base_model or "default", 0
    base = prepare_base(cfg.base_model, cfg.model, corpus_text(examples, cfg.prompt_template),
                        n, k, cfg.seed)
    return base.model, base.tokenizer, 0, base.source, base.added_tokens


def heldout_prompts(examples: Sequence[SftExample], limit: int = 0) -> list[SftExample]:
    """One example per distinct held-out caption (val + test clips), at most ``limit``."""
    seen: dict[str, SftExample] = {}
    for e in examples:
        if e.split in HELDOUT and e.caption not in seen:
            seen[e.caption] = e
    out = list(seen.values())
    return out[:limit] if limit else out


def well_formedness(lla: LanguageActionModel, prompts: Sequence[SftExample], samples: int,
                    seed: int, constrained: bool, batch_size: int = 64) -> dict:
    """Well-formed rate, reasons and lengths of sampled responses to ``prompts``."""
    t0 = time.perf_counter()
    parsed: list[tuple[SftExample, ParsedResponse]] = []
    for lo in range(0, len(prompts), batch_size):
        chunk = prompts[lo:lo + batch_size]
        out = generate_batch(lla, [e.caption for e in chunk], samples, seed + lo, constrained)
        parsed += [(e, r) for e, rs in zip(chunk, out, strict=True) for r in rs]
    ok = [(e, r) for e, r in parsed if r.ok]
    return {
        "responses": len(parsed),
        "well_formed": len(ok),
        "well_formed_rate": len(ok) / max(len(parsed), 1),
        "reasons": dict(sorted(Counter(r.reason for _, r in parsed).items())),
        "mean_steps": float(np.mean([r.num_steps for _, r in ok])) if ok else 0.0,
        "mean_ref_steps": float(np.mean([len(e.token_ids) for e, _ in ok])) if ok else 0.0,
        "cot_nonempty_rate": float(np.mean([bool(r.cot) for _, r in ok])) if ok else 0.0,
        "seconds_per_response": (time.perf_counter() - t0) / max(len(parsed), 1),
        "examples": [{"prompt": e.caption, "ok": r.ok, "reason": r.reason,
                      "text": r.text[:300]} for e, r in parsed[:3]],
    }


def write_curve(history: Sequence[dict], reports_dir: Path) -> tuple[Path, Path]:
    """``sft_loss.csv`` and ``sft_loss.png`` (train, train-subset eval and held-out loss)."""
    import csv
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = ["step", "lr", "train_loss", "train_eval_loss", "heldout_loss", "seconds"]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols)
    w.writeheader()
    w.writerows({c: row[c] for c in cols} for row in history)
    csv_path, png_path = reports_dir / "sft_loss.csv", reports_dir / "sft_loss.png"
    with atomic_path(csv_path) as tmp:
        tmp.write_text(buf.getvalue())
    fig, ax = plt.subplots(figsize=(6, 4))
    steps = [r["step"] for r in history]
    for key, label in (("train_loss", "train (running mean)"),
                       ("train_eval_loss", "train (64 fixed examples)"),
                       ("heldout_loss", "held-out (val + test)")):
        ax.plot(steps, [r[key] for r in history], marker=".", label=label)
    ax.set(xlabel="optimiser step", ylabel="NLL per response token", title="LLA SFT loss")
    ax.grid(alpha=0.3)
    ax.legend()
    with atomic_path(png_path) as tmp:
        fig.savefig(tmp, format="png", dpi=120, bbox_inches="tight")
    plt.close(fig)
    return csv_path, png_path


def _encode_all(tok: object, examples: Sequence[SftExample], cfg: SftConfig
                ) -> tuple[list, list, int]:
    train, heldout, dropped = [], [], 0
    for e in examples:
        enc = encode_example(tok, e, cfg)
        if enc is None:
            dropped += 1
        elif e.split == "train":
            train.append(enc)
        elif e.split in HELDOUT:
            heldout.append(enc)
    return train, heldout, dropped


def _data_digest(tok: object, train: Sequence, heldout: Sequence) -> str:
    """Hash of the vocabulary and the encoded examples (ranks must train on the same data)."""
    h = hashlib.sha1(repr(sorted(tok.get_vocab().items())).encode())  # type: ignore[attr-defined]
    h.update(repr((list(train), list(heldout))).encode())
    return h.hexdigest()


def run(cfg: SftConfig, progress: bool = True) -> dict:
    """Train + save + evaluate; returns the report (also ``<reports_dir>/sft.json``)."""
    with distributed.session(cfg.device) as dist:
        return _run(cfg, progress, dist)


def _run(cfg: SftConfig, progress: bool, dist: distributed.DistContext) -> dict:
    import torch

    from lla_tasks.lla.base_model import count_parameters
    from lla_tasks.lla.train import train_sft
    from lla_tasks.lla.vocab import motion_vocab

    t0 = time.perf_counter()
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    n, k = read_vocab_size(cfg.tokens_dir, cfg.tokenizer_model_dir)
    examples = build_examples(cfg)
    if dist.is_main:
        Path(cfg.out_dir).mkdir(parents=True, exist_ok=True)
        remove_stale_temporaries(cfg.out_dir)
    dist.barrier()  # no rank reads the checkpoint while rank 0 cleans the folder
    model, tok, resume, source, added = prepare_model(cfg, examples, n, k)
    train, heldout, dropped = _encode_all(tok, examples, cfg)
    if dist.distributed:
        dist.check_same(_data_digest(tok, train, heldout), "SFT vocabulary and examples")
    meta = {"num_codebooks": n, "codebook_size": k, "base_model": source,
            "parameters": count_parameters(model)}
    vocab = motion_vocab(tok, n, k)
    noise = (MotionNoise(vocab.code_ids, len(tok), cfg.motion_input_noise)
             if cfg.motion_input_noise > 0 else None)
    grammar = (GrammarTable(vocab, tok, model.get_input_embeddings().weight.shape[0])
               if cfg.grammar_loss_weight > 0 else None)
    result = train_sft(cfg, model, tok, train, heldout, meta, resume, progress, noise, dist,
                       grammar)
    if not dist.is_main:
        return {"stage": "sft", "rank": dist.rank, "world_size": dist.world_size,
                "steps": result.step, "note": "rank 0 writes the model and reports"}
    lla = LanguageActionModel(result.model.eval(), tok, vocab, cfg)
    prompts = heldout_prompts(examples, cfg.eval_max_prompts)
    wf = {mode: well_formedness(lla, prompts, cfg.eval_samples, cfg.seed, mode == "constrained")
          for mode in ("unconstrained", "constrained")}
    reports = Path(cfg.reports_dir)
    csv_path, png_path = write_curve(result.history, reports)
    first, last = result.history[0], result.history[-1]
    report = {
        "stage": "sft", "base_model": source, "parameters": meta["parameters"],
        "vocab_size": len(tok), "added_tokens": added, "num_codebooks": n, "codebook_size": k,
        "examples": {"train": len(train), "heldout": len(heldout), "dropped_too_long": dropped,
                     "compositional_with_cot": sum(bool(e.cot) for e in examples),
                     "heldout_prompts": len(prompts)},
        "training": {"steps": result.step, "resumed_from": resume,
                     "train_seconds": round(result.seconds, 1),
                     "seconds_per_step": result.seconds / max(result.step - resume, 1),
                     "device": str(lla.device), "world_size": dist.world_size,
                     "objective": {"nll": 1.0, "grammar_loss_weight": cfg.grammar_loss_weight,
                                   "motion_input_noise": cfg.motion_input_noise}},
        "loss": {"train_start": first["train_eval_loss"], "train_end": last["train_eval_loss"],
                 "heldout_start": first["heldout_loss"], "heldout_end": last["heldout_loss"],
                 "heldout_best": min(r["heldout_loss"] for r in result.history)},
        "well_formed": wf, "curve_csv": str(csv_path), "curve_png": str(png_path),
        "seconds": round(time.perf_counter() - t0, 1),
    }
    atomic_write_json(reports / "sft.json", report)
    return report
