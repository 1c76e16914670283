"""SFT data, the training loop (loss falls, exact resume) and the checkpoint-directory path.

The fixture dataset: a hand-written clip table (captions + splits; SFT needs no joint arrays),
random human tokens per clip (N=2, K=8) and an annotations table with one compositional
caption (and one whose CoT the annotate stage rejected), written in the layouts of the ingest,
tokenizer and annotate stages.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
import torch

os.environ.setdefault("HF_HUB_OFFLINE", "1")
torch.set_num_threads(1)

from lla_tasks.config import from_mapping  # noqa: E402
from lla_tasks.lla.config import SftConfig  # noqa: E402

N, K = 2, 8
CAPTIONS = {
    "c0": ("a person waves the right hand", "someone waves hello"),
    "c1": ("a man walks forward, then turns left", "the person walks and turns"),
    "c2": ("a woman jumps twice", "someone hops two times"),
    "c3": ("a person kicks with the left foot", "a human kicks forward"),
    "c4": ("the person squats down", "someone crouches"),
    "c5": ("a person claps the hands", "someone applauds"),
}
SPLITS = {"c0": "train", "c1": "train", "c2": "train", "c3": "train", "c4": "val", "c5": "test"}
COT = "1. walk forward a few steps\n2. turn to the left"
TINY_MODEL = {"hidden_size": 32, "num_layers": 2, "num_heads": 2, "num_kv_heads": 1,
              "intermediate_size": 64, "max_positions": 640, "bpe_vocab_size": 320}


def write_fixture(root: Path) -> Path:
    """Clip table, tokens and annotations under ``root``; returns ``root``."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from lla_tasks.io.clip_store import ClipRecord, write_clip_table

    rng = np.random.default_rng(0)
    recs = [ClipRecord(cid, "synthetic", f"synthetic:0:{k}", 20.0, 20, 20.0, 20, caps,
                       SPLITS[cid], 1.7, "0") for k, (cid, caps) in enumerate(CAPTIONS.items())]
    write_clip_table(root / "ingest", recs)
    (root / "tokens" / "human").mkdir(parents=True)
    for k, cid in enumerate(CAPTIONS):
        np.save(root / "tokens" / "human" / f"{cid}.npy",
                rng.integers(0, K, (3 + k % 3, N)).astype(np.int16))
    (root / "tokens" / "vocab.json").write_text(json.dumps({"num_codebooks": N,
                                                           "codebook_size": K}))
    (root / "annotate").mkdir()
    rows = [{"clip_id": cid, "caption": c,
             "kind": "compositional" if cid in ("c1", "c2") else "atomic",
             "cot": COT if cid == "c1" else "", "steps": ["jump"] if cid == "c2" else [],
             "valid": cid != "c2", "backend": "fixture"}  # c2: a rejected CoT
            for cid, caps in CAPTIONS.items() for c in caps]
    pq.write_table(pa.Table.from_pylist(rows), root / "annotate" / "annotations.parquet")
    return root


def sft_cfg(root: Path, name: str, **over: object) -> SftConfig:
    return from_mapping(SftConfig, {
        "ingest_dir": str(root / "ingest"), "tokens_dir": str(root / "tokens"),
        "annotate_dir": str(root / "annotate"), "tokenizer_model_dir": str(root / "none"),
        "out_dir": str(root / name / "sft"), "reports_dir": str(root / name / "reports"),
        "model": TINY_MODEL, "lr": 5e-3, "warmup_steps": 5, "steps": 40, "batch_size": 4,
        "eval_every": 10, "checkpoint_every": 20, "device": "cpu", "eval_max_prompts": 3,
        "generation": {"max_new_tokens": 40, "max_cot_tokens": 16, "min_motion_steps": 1,
                       "max_motion_steps": 6}, **over})


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_fixture(tmp_path_factory.mktemp("sft"))


def test_examples_carry_cot_only_for_compositional_captions(data: Path) -> None:
    """Compositional captions get the CoT in <think>; atomic ones an empty think block."""
    from lla_tasks.lla.data import build_examples

    ex = build_examples(sft_cfg(data, "x"))
    assert len(ex) == 12
    comp = [e for e in ex if e.clip_id == "c1"]
    assert all(e.kind == "compositional" and e.response.startswith(f"<think>{COT}</think>")
               for e in comp)
    assert all(e.response.startswith("<think></think><motion><cb0_") for e in ex
               if e.clip_id != "c1")
    assert all(e.kind == "compositional" and not e.cot for e in ex if e.clip_id == "c2")
    no_cot = build_examples(sft_cfg(data, "x", use_cot=False))
    assert all(e.response.startswith("<think></think>") for e in no_cot)


def test_missing_annotations_means_atomic(data: Path, tmp_path: Path) -> None:
    """Without annotations.parquet every caption is atomic (empty think block)."""
    from lla_tasks.lla.data import build_examples

    ex = build_examples(sft_cfg(data, "x", annotate_dir=str(tmp_path)))
    assert all(e.kind == "atomic" and not e.cot for e in ex)


def test_labels_cover_the_response_only(data: Path) -> None:
    """Prompt positions are -100; the response (ending in eos) is supervised as is."""
    from lla_tasks.lla.base_model import train_bpe_tokenizer
    from lla_tasks.lla.data import build_examples, encode_example, encode_prompt
    from lla_tasks.lla.vocab import extend_tokenizer

    cfg = sft_cfg(data, "x")
    ex = build_examples(cfg)[0]
    tok = train_bpe_tokenizer([ex.caption], 300)
    extend_tokenizer(tok, N, K)
    ids, labels = encode_example(tok, ex, cfg)
    prompt = encode_prompt(tok, ex.caption, cfg)
    assert ids[:len(prompt)] == prompt and labels[:len(prompt)] == [-100] * len(prompt)
    assert labels[len(prompt):] == ids[len(prompt):] and ids[-1] == tok.eos_token_id
    assert tok.decode(ids[len(prompt):-1]) == ex.response


def test_loss_falls_and_stage_writes_everything(data: Path) -> None:
    """40 steps lower the train and held-out loss; model, curve and report are written."""
    from lla_tasks.stages.sft import run

    cfg = sft_cfg(data, "run")
    report = run(cfg, progress=False)
    loss = report["loss"]
    assert loss["train_end"] < loss["train_start"] - 0.5
    assert loss["heldout_end"] < loss["heldout_start"]
    model_dir = Path(cfg.out_dir) / "model"
    for f in ("config.json", "model.safetensors", "tokenizer.json", "sft_config.yaml",
              "lla.json"):
        assert (model_dir / f).exists(), f
    for f in ("sft.json", "sft_loss.csv", "sft_loss.png"):
        assert (Path(cfg.reports_dir) / f).exists(), f
    assert report["well_formed"]["constrained"]["well_formed_rate"] == 1.0
    assert report["examples"] == {"train": 8, "heldout": 4, "dropped_too_long": 0,
                                  "compositional_with_cot": 2, "heldout_prompts": 3}


def test_resume_after_a_crash_matches_an_uninterrupted_run(data: Path, monkeypatch) -> None:
    """A run killed after its step-10 checkpoint resumes there and ends with the same weights."""
    import lla_tasks.lla.train as train_mod
    from lla_tasks.lla.base_model import load_checkpoint
    from lla_tasks.stages.sft import run

    over = {"steps": 16, "eval_every": 4, "checkpoint_every": 10, "eval_max_prompts": 1}
    run(sft_cfg(data, "straight", **over), progress=False)
    crash_cfg = sft_cfg(data, "crash", **over)
    real_row = train_mod._curve_row

    def crash(step: int, *args: object, **kw: object) -> dict:
        if step == 12:
            raise KeyboardInterrupt
        return real_row(step, *args, **kw)

    monkeypatch.setattr(train_mod, "_curve_row", crash)
    with pytest.raises(KeyboardInterrupt):
        run(crash_cfg, progress=False)
    monkeypatch.setattr(train_mod, "_curve_row", real_row)
    report = run(crash_cfg, progress=False)
    assert report["training"]["resumed_from"] == 10
    _, a = load_checkpoint(data / "straight" / "sft" / "model")
    _, b = load_checkpoint(data / "crash" / "sft" / "model")
    for (name, pa), (_, pb) in zip(a.state_dict().items(), b.state_dict().items(), strict=True):
        torch.testing.assert_close(pa, pb, rtol=0, atol=1e-6, msg=name)


def test_checkpoint_directory_round_trip(tmp_path: Path) -> None:
    """A tiny random Qwen saved with save_pretrained reloads through the base-model path with
    identical logits, and extension keeps the old vocabulary's logits."""
    from lla_tasks.lla.base_model import build_default_model, prepare_base, train_bpe_tokenizer
    from lla_tasks.lla.config import ModelConfig

    tok = train_bpe_tokenizer(["a person waves", "someone walks forward"], 300)
    model = build_default_model(from_mapping(ModelConfig, TINY_MODEL), len(tok),
                                tok.pad_token_id, tok.eos_token_id, seed=3).eval()
    model.save_pretrained(tmp_path / "qwen")
    tok.save_pretrained(tmp_path / "qwen")
    ids = torch.tensor([tok("a person walks")["input_ids"]])
    base = prepare_base(str(tmp_path / "qwen"), ModelConfig(), [], N, K, seed=0)
    assert base.source == str(tmp_path / "qwen") and base.added_tokens == 4 + N * K
    assert len(base.tokenizer) == len(tok) + 4 + N * K
    with torch.no_grad():
        ref = model(ids).logits
        got = base.model.eval()(ids).logits
    assert got.shape[-1] == len(base.tokenizer)
    torch.testing.assert_close(got[..., :len(tok)], ref, rtol=0, atol=1e-6)


def test_sft_from_a_checkpoint_directory(data: Path, tmp_path: Path) -> None:
    """``base_model: <dir>`` trains a saved Qwen checkpoint instead of the default."""
    from lla_tasks.lla.base_model import build_default_model, train_bpe_tokenizer
    from lla_tasks.lla.config import ModelConfig
    from lla_tasks.stages.sft import run

    tok = train_bpe_tokenizer([c for caps in CAPTIONS.values() for c in caps], 320)
    model = build_default_model(from_mapping(ModelConfig, {**TINY_MODEL, "architecture":
                                                           "qwen2"}),
                                len(tok), tok.pad_token_id, tok.eos_token_id, seed=1)
    model.save_pretrained(tmp_path / "qwen2")
    tok.save_pretrained(tmp_path / "qwen2")
    report = run(sft_cfg(data, "ckpt", base_model=str(tmp_path / "qwen2"), steps=10,
                         eval_every=5), progress=False)
    assert report["base_model"] == str(tmp_path / "qwen2")
    assert report["loss"]["train_end"] < report["loss"]["train_start"]


def test_motion_input_noise_keeps_each_token_in_its_sub_codebook() -> None:
    """Noise replaces only motion tokens, each by a code of the same sub-codebook."""
    from lla_tasks.lla.data import MotionNoise

    codes = [[10, 11, 12], [20, 21, 22]]  # N=2, K=3
    noise = MotionNoise(codes, 30, rate=0.5)
    ids = torch.tensor([[1, 2, 10, 20, 11, 21, 12, 22] * 50])
    out = noise(ids, torch.Generator().manual_seed(0))
    book = {t: i for i, row in enumerate(codes) for t in row}
    assert out.shape == ids.shape and (out[ids < 10] == ids[ids < 10]).all()
    assert all(book[int(a)] == book[int(b)] for a, b in zip(ids[0], out[0], strict=True)
               if int(a) in book)
    changed = float((out != ids).float().sum() / (ids >= 10).sum())
    assert 0.2 < changed < 0.5  # rate 0.5, minus replacements that drew the same code
    assert noise(ids, torch.Generator().manual_seed(0)).equal(out)


def test_changing_only_generation_settings_reuses_the_finished_run(data: Path) -> None:
    """A rerun that changes sampling settings only re-evaluates; it does not retrain."""
    from lla_tasks.stages.sft import run

    over = {"steps": 6, "eval_every": 3, "checkpoint_every": 3, "eval_max_prompts": 1}
    assert run(sft_cfg(data, "reuse", **over), progress=False)["training"]["resumed_from"] == 0
    gen = {"max_new_tokens": 40, "max_cot_tokens": 16, "min_motion_steps": 1,
           "max_motion_steps": 6, "temperature": 1.0}
    report = run(sft_cfg(data, "reuse", generation=gen, **over), progress=False)
    assert report["training"]["resumed_from"] == 6
    changed = run(sft_cfg(data, "reuse", lr=1e-3, **over), progress=False)
    assert changed["training"]["resumed_from"] == 0
