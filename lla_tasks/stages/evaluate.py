"""Stage ``evaluate``: the paper's metrics for every table row whose motions exist → ``reports/``.

Inputs: the trained evaluator (``models/evaluator``; its checkpoint names the physical motion
set it was trained on, which is also the FID reference), the clip table, the filter's
executability table (physics of the ground truth), and one motion set per method row
(:mod:`lla_tasks.evaluate.motion_set`). Evaluation prompts are the captions of the clips of
``splits``. Each of ``repeats`` repeats (seed + r) draws a caption per clip, crops the ground
truth by one unit at random, reshuffles the R-Precision batches and the Diversity pairs;
figures are mean ± 1.96·σ/√repeats. Writes::

    reports/metrics.json        every row's metrics (dvc metrics) + protocol + sanity figures
    reports/evaluation.json     provenance: evaluator training set, text backbone, row status
    reports/results.md          Table 1 (methods) and Table 2 (ablations), paper style
    reports/plots/*.csv, *.png  generation metrics per row, R-Precision per row (dvc plots)
    reports/rollouts/<row>/*.mcap  rollout logs of the first ``mcap_prompts`` prompts per row
    reports/rollouts/index.json    which logs exist, per row
"""

from __future__ import annotations

import logging
import shutil
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import yaml

from lla_tasks.config import from_mapping
from lla_tasks.errors import ConfigError
from lla_tasks.evaluate import metrics as em
from lla_tasks.evaluate.config import (
    GROUND_TRUTH,
    EvaluateConfig,
    EvaluatorConfig,
    MotionDataConfig,
    RowConfig,
)
from lla_tasks.evaluate.data import MotionSet, load_motion_set, qpos_to_features
from lla_tasks.evaluate.model import Evaluator, usable_length
from lla_tasks.evaluate.motion_set import (
    MotionSample,
    motion_set_dir,
    motion_set_exists,
    read_motion_set,
    tracking_errors,
)
from lla_tasks.evaluate.tables import RowResult
from lla_tasks.io import clip_store
from lla_tasks.io.atomic import atomic_write_json, atomic_write_text

__all__ = ["EvaluateConfig", "EvalContext", "generation_metrics", "evaluate_row", "run",
           "produce"]

log = logging.getLogger(__name__)

PHYSICS_KEYS = ("mpjpe_mm", "e_vel_mm_per_frame", "e_acc_mm_per_frame2")


@dataclass
class EvalContext:
    """What every row is measured against."""

    cfg: EvaluateConfig
    ev: Evaluator
    gt: MotionSet
    """The physical motion set of the evaluation splits."""
    ref: np.ndarray
    """``(N, E)`` embeddings of ``gt`` (first usable frames): the FID reference."""
    pool: int
    """R-Precision pool actually used: min(r_precision_batch, N)."""
    eval_ids: tuple[str, ...] = ()
    """Every clip of the evaluation splits (executable or not): the teacher's success rate
    is over these."""


def generation_metrics(ctx: EvalContext, motion_emb: np.ndarray, text_emb: np.ndarray,
                       rng: np.random.Generator) -> dict[str, float]:
    """FID (vs the reference), R-Precision top-1…k, MM-Dist and Diversity of one repeat."""
    pool = min(ctx.pool, len(motion_emb))
    k = min(ctx.cfg.top_k, pool)
    top = em.r_precision(motion_emb, text_emb, pool, k, rng)
    out = {"fid": em.fid(motion_emb, ctx.ref), "mm_dist": em.mm_dist(motion_emb, text_emb),
           "diversity": em.diversity(motion_emb, ctx.cfg.diversity_pairs, rng)}
    out.update({f"r_top{i + 1}": float(v) for i, v in enumerate(top)})
    return out


def _aggregate(per_repeat: Sequence[dict[str, float]]) -> dict[str, tuple[float, float]]:
    keys = sorted({k for d in per_repeat for k in d})
    return {k: em.mean_ci95([d.get(k, np.nan) for d in per_repeat]) for k in keys}


def _gt_crop(x: np.ndarray, rng: np.random.Generator, unit: int, max_frames: int) -> np.ndarray:
    """The protocol's ground-truth crop: usable length, one unit shorter with p = 1/3."""
    n = usable_length(len(x), max_frames)
    if rng.random() < 1 / 3 and n - unit >= 8:
        n -= unit
    start = int(rng.integers(0, len(x) - n + 1))
    return x[start:start + n]


def _ground_truth_generation(ctx: EvalContext) -> list[dict[str, float]]:
    cfg, ev = ctx.cfg, ctx.ev
    out = []
    for r in range(cfg.repeats):
        rng = np.random.default_rng(cfg.seed + r)
        crops = [_gt_crop(c.features, rng, cfg.unit_length, ev.cfg.data.max_frames)
                 for c in ctx.gt.clips]
        texts = [c.texts[int(rng.integers(len(c.texts)))] for c in ctx.gt.clips]
        out.append(generation_metrics(ctx, ev.encode_motions(crops), ev.encode_texts(texts), rng))
    return out


def _filter_table(ctx: EvalContext) -> dict[str, dict] | None:
    data = ctx.ev.cfg.data
    path = Path(data.filter_dir) / data.robot / "executable.parquet"
    if not path.is_file():
        return None
    import pyarrow.parquet as pq

    t = pq.read_table(path).to_pylist()
    return {row["clip_id"]: row for row in t}


def _ground_truth_physics(ctx: EvalContext, clip_ids: Sequence[str]) -> tuple[dict, str]:
    """Success / MPJPE / E_vel / E_acc of the teacher on the evaluation clips (deterministic
    rollouts: one value, interval 0). Returns (metrics, note)."""
    table = _filter_table(ctx)
    if table is None:
        return {}, ""
    data = ctx.ev.cfg.data
    rows = [table[c] for c in clip_ids if c in table]
    per: dict[str, list[float]] = {k: [] for k in PHYSICS_KEYS}
    for row in rows:
        sim = Path(data.filter_dir) / data.robot / data.sim_qpos_subdir / f"{row['clip_id']}.npy"
        ref = Path(data.retarget_dir) / data.robot / "qpos" / f"{row['clip_id']}.npy"
        if sim.is_file() and ref.is_file():
            err = tracking_errors(np.load(sim), np.load(ref), data.robot, data.menagerie_root)
            for k in PHYSICS_KEYS:
                per[k].append(err[k])
        elif row.get("mpjpe_mm") is not None and np.isfinite(row["mpjpe_mm"]):
            per["mpjpe_mm"].append(float(row["mpjpe_mm"]))  # the filter's tracked-body MPJPE
    out = {"success_rate": (em.success_rate([r["executable"] for r in rows]), 0.0)}
    out.update({k: (float(np.nanmean(v)), 0.0) for k, v in per.items() if v})
    note = f"physics: teacher on {len(rows)} evaluation clips (filter)"
    if not per["e_vel_mm_per_frame"]:
        note += "; E_vel/E_acc need stored rollout qpos"
    return out, note


def _sample_features(s: MotionSample, data: MotionDataConfig) -> np.ndarray:
    """Features ``(T, D)`` of a sample's simulated qpos (≥ 8 frames: a rollout that ended at
    once is held at its last pose)."""
    f = qpos_to_features(s.qpos, data.robot, s.fps, data.feature_fps, data.menagerie_root)
    return np.concatenate([f, np.repeat(f[-1:], max(0, 8 - len(f)), axis=0)])  # ≥ 8 frames


def _motion_set_metrics(ctx: EvalContext, row: RowConfig) -> tuple[dict, str]:
    """Generation + physics metrics of one method's motion set over the repeats."""
    cfg, ev, data = ctx.cfg, ctx.ev, ctx.ev.cfg.data
    samples = read_motion_set(row.motions_dir, data.robot)
    by_clip: dict[str, list[MotionSample]] = {}
    for s in samples:
        by_clip.setdefault(s.clip_id, []).append(s)
    if len(by_clip) < 2:  # FID, R-Precision and Diversity need two motions at least
        raise ValueError(f"motion set {row.motions_dir} has {len(samples)} samples for "
                         f"{len(by_clip)} prompts; need at least 2 prompts")
    feats = {s.sample_id: _sample_features(s, data) for s in samples}
    errs = {s.sample_id: tracking_errors(s.qpos, s.ref_qpos, data.robot, data.menagerie_root)
            for s in samples if s.ref_qpos is not None}
    per_repeat = []
    for r in range(cfg.repeats):
        rng = np.random.default_rng(cfg.seed + r)
        chosen = [v[r % len(v)] for _, v in sorted(by_clip.items())]
        m = ev.encode_motions([feats[s.sample_id] for s in chosen])
        d = generation_metrics(ctx, m, ev.encode_texts([s.text for s in chosen]), rng)
        d["success_rate"] = em.success_rate([s.success for s in chosen])
        for k in PHYSICS_KEYS:
            vals = [errs[s.sample_id][k] for s in chosen if s.sample_id in errs]
            d[k] = float(np.nanmean(vals)) if vals else float("nan")
        per_repeat.append(d)
    return _aggregate(per_repeat), f"{len(samples)} samples for {len(by_clip)} prompts"


def evaluate_row(ctx: EvalContext, row: RowConfig) -> RowResult:
    """Metrics of one configured row; "not_run" when its motions are missing."""
    robot = ctx.ev.cfg.data.robot
    try:
        if row.key == GROUND_TRUTH:
            gen = _aggregate(_ground_truth_generation(ctx))
            phys, note = _ground_truth_physics(ctx, ctx.eval_ids)
            return RowResult(row.key, f"{row.name} [{ctx.gt.kind}: {ctx.gt.label}]", "ok", note,
                             {**gen, **phys}, row.tables, "" if phys else "lla filter")
        if not motion_set_exists(row.motions_dir, robot):
            return RowResult(row.key, row.name, "not_run", row.needs, {}, row.tables)
        found, note = _motion_set_metrics(ctx, row)
        return RowResult(row.key, row.name, "ok", note, found, row.tables)
    except Exception as exc:  # noqa: BLE001 - one broken row must not hide the others
        log.exception("row %s failed", row.key)
        return RowResult(row.key, row.name, "failed", f"{type(exc).__name__}: {exc}", {},
                         row.tables)


def _sanity(ctx: EvalContext) -> dict[str, float]:
    """Acceptance-1 checks on the ground truth: R-Precision top-k with the texts shuffled
    (should sit at chance k / pool) next to the chance level itself."""
    cfg, ev = ctx.cfg, ctx.ev
    vals = []
    for r in range(cfg.repeats):
        rng = np.random.default_rng(cfg.seed + 1000 + r)
        texts = [c.texts[int(rng.integers(len(c.texts)))] for c in ctx.gt.clips]
        t = ev.encode_texts(texts)[rng.permutation(len(texts))]
        vals.append(em.r_precision(ctx.ref, t, ctx.pool, min(cfg.top_k, ctx.pool), rng))
    mean, ci = em.mean_ci95([v[-1] for v in vals])
    k = min(cfg.top_k, ctx.pool)
    return {f"shuffled_text_r_top{k}": mean, f"shuffled_text_r_top{k}_ci95": ci,
            f"chance_r_top{k}": k / ctx.pool}


def _build_context(cfg: EvaluateConfig) -> EvalContext:
    ev = Evaluator.load(cfg.evaluator_dir, cfg.device)
    # the set the evaluator was trained on (not a fresh ``auto`` choice over fewer splits)
    data = replace(ev.cfg.data, source=ev.meta.get("training_set") or ev.cfg.data.source)
    gt = load_motion_set(data, cfg.splits)
    if len(gt) < 2:
        raise ValueError(f"only {len(gt)} evaluation clips in splits {cfg.splits}")
    ref = ev.encode_motions([c.features for c in gt.clips])
    pool = min(cfg.r_precision_batch, len(gt))
    if pool < cfg.r_precision_batch:
        log.warning("only %d evaluation clips: R-Precision pool %d instead of %d (chance %.3f)",
                    len(gt), pool, cfg.r_precision_batch, cfg.top_k / pool)
    records = clip_store.read_clip_table(Path(ev.cfg.data.ingest_dir))
    eval_ids = tuple(sorted(r.clip_id for r in records if r.split in cfg.splits))
    return EvalContext(cfg, ev, gt, ref, pool, eval_ids)


def run(cfg: EvaluateConfig) -> dict:
    """Evaluate every row; write the reports; return the whole document (numbers and
    provenance, see :func:`lla_tasks.evaluate.report.metrics_document`)."""
    from lla_tasks.evaluate import report

    ctx = _build_context(cfg)
    rows = [evaluate_row(ctx, row) for row in cfg.rows]
    out = Path(cfg.reports_dir)
    mcaps = _collect_mcaps(ctx, out / "rollouts")
    result = report.metrics_document(ctx, rows, _sanity(ctx), mcaps)
    numbers, info = report.split_numeric(result)
    atomic_write_json(out / "metrics.json", numbers)
    atomic_write_json(out / "evaluation.json", info)
    atomic_write_text(out / "results.md", report.results_markdown(result, rows))
    report.write_plots(rows, ctx.pool, cfg.top_k, out / "plots",
                       Path(cfg.evaluator_dir) / "history.csv")
    return result


def _evaluator_data(cfg: EvaluateConfig) -> MotionDataConfig:
    """The data block the evaluator was trained with (its resolved config.yaml)."""
    path = Path(cfg.evaluator_dir) / "config.yaml"
    if not path.is_file():
        raise ConfigError(f"no evaluator config at {path} (run `lla evaluator` first)")
    return from_mapping(EvaluatorConfig, yaml.safe_load(path.read_text()), str(path)).data


def produce(cfg: EvaluateConfig, key: str) -> dict:
    """``lla evaluate-produce <key>``: run row ``key``'s model on the evaluation prompts and
    write its motion set to the row's ``motions_dir`` (see :mod:`lla_tasks.evaluate.produce`).

    Raises:
        ConfigError: unknown row, a row without a producer, or a missing model.
    """
    row = next((r for r in cfg.rows if r.key == key), None)
    if row is None or not row.producer:
        known = [r.key for r in cfg.rows if r.producer]
        raise ConfigError(f"row {key!r} has no producer; rows with one: {known}")
    data, p = _evaluator_data(cfg), cfg.produce

    from lla_tasks.evaluate.produce import (
        evaluation_prompts,
        human_decode_executor,
        produce_motion_set,
    )
    from lla_tasks.lla.command import make_executor
    from lla_tasks.lla.config import CommandConfig
    from lla_tasks.lla.generate import generate_batch, load_lla

    lla = load_lla(row.model_dir, p.device)
    ccfg = CommandConfig(model_dir=row.model_dir, tokenizer_model_dir=p.tokenizer_dir,
                         student_dir=p.student_dir, teacher_dir=p.teacher_dir, robot=data.robot,
                         samples=p.samples, seed=p.seed, constrained=p.constrained,
                         device=p.device, menagerie_root=data.menagerie_root)
    if row.producer == "decode_track":
        from lla_tasks.tokenizer.tokens import load_tokenizer

        executor = human_decode_executor(load_tokenizer(p.tokenizer_dir, device=p.device), ccfg)
    else:
        executor = make_executor(ccfg, p.device)

    def generate(prompts: Sequence[str], samples: int, seed: int) -> list[list]:
        return generate_batch(lla, list(prompts), samples, seed, p.constrained)

    prompts = evaluation_prompts(data.ingest_dir, cfg.splits)
    return produce_motion_set(generate, executor, prompts, data.robot, row.motions_dir,
                              p.samples, p.seed)


def _copy_or_build(src: Path, dst: Path, build: Callable[[Path], None]) -> bool:
    try:
        if src.is_file():
            dst.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(src, dst)
        else:
            build(dst)
        return True
    except Exception as exc:  # noqa: BLE001 - logs are a convenience, never fatal
        log.warning("no rollout log %s: %s: %s", dst, type(exc).__name__, exc)
        return False


def _gt_mcap(ctx: EvalContext, clip_id: str, dst: Path) -> bool:
    """The ground truth's log of one clip: the filter's own MCAP, else one from its qpos."""
    from lla_tasks.evaluate.report import mcap_from_qpos

    data = ctx.ev.cfg.data
    base = Path(data.filter_dir) / data.robot
    sim = base / data.sim_qpos_subdir / f"{clip_id}.npy"
    ref = Path(data.retarget_dir) / data.robot / "qpos" / f"{clip_id}.npy"
    if not sim.is_file():
        return False

    def build(p: Path) -> None:
        mcap_from_qpos(p, data.robot, np.load(sim), np.load(ref) if ref.is_file() else None,
                       data.sim_fps, {"clip_id": clip_id, "controller": "teacher"})

    return _copy_or_build(base / "rollouts" / f"{clip_id}.mcap", dst, build)


def _sample_mcap(ctx: EvalContext, row: RowConfig, s: MotionSample, dst: Path) -> bool:
    """A method's log of one sample: its own MCAP, else one from its qpos."""
    from lla_tasks.evaluate.report import mcap_from_qpos

    robot = ctx.ev.cfg.data.robot
    meta = {"clip_id": s.clip_id, "text": s.text, "success": s.success,
            "controller": s.controller}

    def build(p: Path) -> None:
        mcap_from_qpos(p, robot, s.qpos, s.ref_qpos, s.fps, meta)

    src = motion_set_dir(row.motions_dir, robot) / "rollouts" / f"{s.sample_id}.mcap"
    return _copy_or_build(src, dst, build)


def _collect_mcaps(ctx: EvalContext, folder: Path) -> dict[str, list[str]]:
    """Rollout logs of the first ``mcap_prompts`` prompts (by clip id) of every row."""
    n, robot = ctx.cfg.mcap_prompts, ctx.ev.cfg.data.robot
    shutil.rmtree(folder, ignore_errors=True)
    done: dict[str, list[str]] = {}
    for cid in sorted(c.clip_id for c in ctx.gt.clips)[:n]:
        if _gt_mcap(ctx, cid, folder / GROUND_TRUTH / f"{cid}.mcap"):
            done.setdefault(GROUND_TRUTH, []).append(f"{cid}.mcap")
    for row in ctx.cfg.rows:
        if row.key == GROUND_TRUTH or not motion_set_exists(row.motions_dir, robot):
            continue
        first = sorted((s for s in read_motion_set(row.motions_dir, robot) if s.sample == 0),
                       key=lambda s: s.clip_id)[:n]
        for s in first:
            if _sample_mcap(ctx, row, s, folder / row.key / f"{s.sample_id}.mcap"):
                done.setdefault(row.key, []).append(f"{s.sample_id}.mcap")
    atomic_write_json(folder / "index.json", done)  # the folder exists even with no logs
    return done
