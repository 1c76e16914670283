"""Stage ``annotate``: caption kind + motion chain-of-thought per caption (paper sec. 3.3).

Every caption of every clip is classified (:mod:`lla_tasks.annotate.classify`): *atomic*
captions pass through (empty CoT, backend ``passthrough``); *compositional* (abstract or
compositional) captions get a CoT from the selected backend, parsed and validated
(:mod:`lla_tasks.annotate.cot`). Answers are cached by content hash
(:mod:`lla_tasks.annotate.cache`), so a rerun with unchanged inputs calls no backend. Writes::

    <out_dir>/annotations.parquet   one row per (clip, caption) (ANNOTATION_SCHEMA)
    <out_dir>/report.json           counts, backend name/model/calls, cache hits, quarantine
    <cache_root>/<xx>/<key>.json    cached backend answers

A clip whose inputs are missing (no joints, no render for an image backend) is quarantined; a
backend failure (HTTP error, model error) quarantines that clip and the stage goes on.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from lla_tasks.annotate.backends import (
    BackendError,
    CotBackend,
    CotRequest,
    KinematicBackend,
    OpenAIBackend,
    TransformersBackend,
)
from lla_tasks.annotate.cache import CotCache, cache_key
from lla_tasks.annotate.classify import classify_caption
from lla_tasks.annotate.config import AnnotateConfig
from lla_tasks.annotate.cot import CotLimits, parse_cot
from lla_tasks.annotate.prompts import render_prompt
from lla_tasks.errors import BadClipError
from lla_tasks.io import clip_store
from lla_tasks.io.atomic import atomic_write_json, atomic_write_parquet
from lla_tasks.stages.runner import ClipOutcome, run_guarded

__all__ = ["ANNOTATION_SCHEMA", "AnnotateConfig", "make_backend", "clip_images",
           "annotate_clip", "finalize", "run"]

log = logging.getLogger(__name__)

#: Columns of annotations.parquet: (name, pyarrow type).
ANNOTATION_SCHEMA: tuple[tuple[str, str], ...] = (
    ("clip_id", "string"),
    ("caption_index", "int32"),
    ("caption", "string"),
    ("kind", "string"),  # atomic | compositional
    ("rule", "string"),  # the classifier rule that decided the kind
    ("cot", "string"),  # canonical "1. …\n2. …"; "" for atomic or invalid
    ("steps", "list<string>"),
    ("valid", "bool"),  # atomic rows are valid
    ("problem", "string"),  # why an answer was rejected ("" when valid)
    ("backend", "string"),  # kinematic | transformers | openai | passthrough
    ("model_id", "string"),
    ("cached", "bool"),  # the answer came from the cache (no backend call)
)


def make_backend(cfg: AnnotateConfig) -> CotBackend:
    """The configured backend (validated now; models load on their first call)."""
    if cfg.backend == "kinematic":
        return KinematicBackend(cfg.kinematic, cfg.max_steps)
    if cfg.backend == "transformers":
        t = cfg.transformers
        return TransformersBackend(t.checkpoint_dir, t.max_new_tokens, t.device, t.dtype,
                                   t.visual)
    o = cfg.openai
    return OpenAIBackend(o.base_url, o.model, o.api_key_env, o.timeout_s, o.max_tokens,
                         o.temperature, o.retries)


def clip_images(cfg: AnnotateConfig, clip_id: str) -> tuple[bytes, ...]:
    """PNG bytes the VLM sees: the frame grid, or ``num_frames`` frames of human.mp4.

    Raises:
        BadClipError: the render output is missing (run ``lla render`` first).
    """
    folder = Path(cfg.render_dir) / clip_id
    if cfg.visual == "grid":
        grid = folder / "grid.png"
        if not grid.is_file():
            raise BadClipError(grid, "missing_render", "no frame grid; run `lla render` first")
        return (grid.read_bytes(),)
    from lla_tasks.render.video import encode_png, read_video_frames

    video = folder / "human.mp4"
    if not video.is_file():
        raise BadClipError(video, "missing_render", "no human.mp4; run `lla render` first")
    return tuple(encode_png(f) for f in read_video_frames(video, cfg.num_frames))


@dataclass
class _Context:
    """What every clip of one run shares."""

    cfg: AnnotateConfig
    backend: CotBackend
    cache: CotCache
    limits: CotLimits


def _answer(ctx: _Context, rec: clip_store.ClipRecord, caption: str,
            images: tuple[bytes, ...], joints: np.ndarray | None) -> tuple[dict, bool]:
    """The (cached or fresh) backend answer for one compositional caption."""
    b = ctx.backend
    system, prompt = render_prompt(ctx.cfg.prompts, caption, rec.frames / rec.fps,
                                   len(images), ctx.cfg.max_steps)
    key = cache_key(b.name, b.model_id, system, prompt, caption, rec.content_sha256, images)
    hit = ctx.cache.get(key)
    if hit is not None:
        return hit, True
    raw = b.generate(CotRequest(rec.clip_id, caption, system, prompt, images, joints,
                                rec.fps, rec.height_m))
    res = parse_cot(raw, ctx.limits)
    entry = {"backend": b.name, "model_id": b.model_id, "raw": raw, "steps": list(res.steps),
             "cot": res.text, "valid": res.valid, "problem": res.problem}
    ctx.cache.put(key, entry)
    return entry, False


def annotate_clip(ctx: _Context, rec: clip_store.ClipRecord) -> dict:
    """Rows of every caption of one clip, as ``{"clip_id", "rows": [...]}``."""
    kinds = [classify_caption(t) for t in rec.texts]
    rows, need = [], any(k.kind == "compositional" for k in kinds)
    joints = images = None
    if need:
        joints = clip_store.load_clip_joints(Path(ctx.cfg.ingest_dir), rec.clip_id)
        images = clip_images(ctx.cfg, rec.clip_id) if ctx.backend.uses_images else ()
    for i, (caption, kind) in enumerate(zip(rec.texts, kinds, strict=True)):
        row = {"clip_id": rec.clip_id, "caption_index": i, "caption": caption,
               "kind": kind.kind, "rule": kind.reasons[0], "cot": "", "steps": [],
               "valid": True, "problem": "", "backend": "passthrough", "model_id": "",
               "cached": False}
        if kind.kind == "compositional":
            try:
                entry, cached = _answer(ctx, rec, caption, images or (), joints)
            except BackendError as exc:
                raise BadClipError(rec.path, "backend_error", str(exc)) from exc
            row.update(cot=entry["cot"], steps=entry["steps"], valid=entry["valid"],
                       problem=entry["problem"], backend=entry["backend"],
                       model_id=entry["model_id"], cached=cached)
        rows.append(row)
    return {"clip_id": rec.clip_id, "rows": rows}


def _write_table(path: Path, rows: list[dict]) -> None:
    import pyarrow as pa

    types = {"string": pa.string(), "int32": pa.int32(), "bool": pa.bool_(),
             "list<string>": pa.list_(pa.string())}
    schema = pa.schema([(n, types[t]) for n, t in ANNOTATION_SCHEMA])
    rows = sorted(rows, key=lambda r: (r["clip_id"], r["caption_index"]))
    atomic_write_parquet(path, pa.Table.from_pydict(
        {n: [r[n] for r in rows] for n, _ in ANNOTATION_SCHEMA}, schema=schema))


def finalize(cfg: AnnotateConfig, outcome: ClipOutcome, backend: CotBackend,
             seconds: float) -> dict:
    """Write annotations.parquet and report.json; returns the report plus timing."""
    rows = [r for clip in outcome.rows for r in clip["rows"]]
    out_dir = Path(cfg.out_dir)
    _write_table(out_dir / "annotations.parquet", rows)
    comp = [r for r in rows if r["kind"] == "compositional"]
    rules: dict[str, int] = {}
    for r in comp:
        name = r["rule"].split(":")[0]
        rules[name] = rules.get(name, 0) + 1
    report = {
        "stage": "annotate",
        "backend": backend.name,
        "model_id": backend.model_id,
        "clips": len(outcome.rows),
        "captions": len(rows),
        "atomic": len(rows) - len(comp),
        "compositional": len(comp),
        "compositional_by_rule": dict(sorted(rules.items())),
        "cot_valid": sum(r["valid"] for r in comp),
        "cot_invalid": sum(not r["valid"] for r in comp),
        "cached": sum(r["cached"] for r in comp),
        "backend_calls": backend.calls,
        "quarantined": len(outcome.quarantined),
        "quarantine_reasons": outcome.reason_counts(),
        "quarantine": sorted(outcome.quarantined, key=lambda q: q["clip_id"]),
    }
    atomic_write_json(out_dir / "report.json", report)
    return {**report, "seconds": round(seconds, 2)}


def run(cfg: AnnotateConfig, backend: CotBackend | None = None) -> dict:
    """Run the stage; returns the report (also written to ``<out_dir>/report.json``).

    Args:
        cfg: The stage config.
        backend: Use this backend instead of building the configured one (tests, notebooks).
    """
    t0 = time.perf_counter()
    records = sorted(clip_store.read_clip_table(Path(cfg.ingest_dir)), key=lambda r: r.clip_id)
    records = records[: cfg.max_clips] if cfg.max_clips else records
    backend = backend or make_backend(cfg)
    ctx = _Context(cfg, backend, CotCache(cfg.cache_root),
                   CotLimits(cfg.max_steps, cfg.max_step_chars, cfg.max_chars))
    Path(cfg.out_dir).mkdir(parents=True, exist_ok=True)
    outcome = ClipOutcome()
    for rec in tqdm(records, desc="annotate", unit="clip"):  # one backend, in process
        row = run_guarded(lambda r: annotate_clip(ctx, r), rec, rec.clip_id, rec.path)
        (outcome.quarantined if row.get("quarantined") else outcome.rows).append(row)
    return finalize(cfg, outcome, backend, time.perf_counter() - t0)
