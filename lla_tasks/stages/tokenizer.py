"""Stage ``tokenizer``: train the unified human–humanoid motion vocabulary, export tokens, measure.

``run(cfg)``: read the ingest clips (human features) and the retarget stage's robot features
(paired clips: the executable subset when the filter has run) → fit normalisation on the train
split → train the dual-branch VQ-VAE (:mod:`lla_tasks.tokenizer.train`) → write
``<model_dir>/model.pt`` (weights + resolved config + normalisation), ``config.yaml``,
``norm_stats.npz``, ``loss.csv`` → encode every clip with both encoders → ``<tokens_dir>``
(ids + ``<cb{i}_{j}>`` text) → metrics on the held-out and training clips →
``<reports_dir>/tokenizer.json`` and ``tokenizer.md`` with plots.

``run_ablations(cfg)``: the same data, budget and seed for (a) the configured model, (b) one
codebook of equal bits, (c) no cross loss → ``<reports_dir>/tokenizer_ablations.{json,md}``.

Both run data-parallel under ``torchrun`` (``lla tokenizer --nproc W``): every rank loads the
data and trains on its shard of each global batch (:mod:`lla_tasks.distributed`); rank 0 alone
writes the model, tokens and reports and runs the evaluation; the other ranks return
``{"rank": r, ...}`` after training.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from lla_tasks import distributed
from lla_tasks.config import to_mapping
from lla_tasks.errors import LlaError
from lla_tasks.io.atomic import atomic_path, atomic_write_text, remove_stale_temporaries
from lla_tasks.tokenizer import report as report_mod
from lla_tasks.tokenizer.config import MAX_SINGLE_CODEBOOK, TokenizerConfig
from lla_tasks.tokenizer.data import (
    ClipData,
    FeatureMirror,
    Normalizer,
    TokenizerData,
    WindowSampler,
    human_mirror,
    load_data,
    robot_features_dir,
    robot_mirror,
)
from lla_tasks.tokenizer.metrics import ClipMetrics, aggregate, clip_metrics, codebook_stats
from lla_tasks.tokenizer.tokens import MODEL_FILE, Tokenizer, export_tokens, load_tokenizer
from lla_tasks.tokenizer.train import normalizer_payload, train

__all__ = ["Prepared", "prepare", "fit", "evaluate", "run", "run_ablations", "ablation_variants"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class Prepared:
    """Data, splits, normalisation, mirrors and robot layout of one tokenizer run."""

    data: TokenizerData
    train_clips: list[ClipData]
    heldout_clips: list[ClipData]
    norms: dict[str, Normalizer]
    human_mirror: FeatureMirror
    robot_mirror: FeatureMirror | None
    robot_mirror_note: str
    slices: dict[str, slice]


def _robot_layout(cfg: TokenizerConfig, robot_dim: int) -> tuple[dict[str, slice], tuple]:
    from lla_tasks.retarget.features import feature_slices
    from lla_tasks.robots import get_robot

    spec = get_robot(cfg.robot)
    slices = feature_slices(spec)
    width = max(s.stop for s in slices.values())
    if width != robot_dim:
        raise LlaError(f"robot features are {robot_dim} wide but {cfg.robot}'s layout is {width}")
    return slices, tuple(spec.key_bodies)


def prepare(cfg: TokenizerConfig) -> Prepared:
    """Load the clips, split them, fit normalisation on train, build the mirrors."""
    data = load_data(cfg)
    train_clips = data.subset(("train",))
    heldout = data.subset(cfg.heldout_splits)
    paired_train = [c.robot for c in train_clips if c.robot is not None]
    if not train_clips or not paired_train:
        raise LlaError("the train split needs clips, some of them with robot features")
    slices, key_bodies = _robot_layout(cfg, data.robot_dim)
    try:
        r_mirror, note = robot_mirror(cfg.robot, slices, key_bodies), "derived from the model"
    except (LlaError, KeyError) as exc:
        r_mirror, note = None, f"off: {exc}"
        log.warning("robot mirroring disabled (%s); mirrored paired windows train the human "
                    "branch only", exc)
    h_mirror = human_mirror()
    human_train = [c.human for c in train_clips]
    # Training sees mirrored windows: fit the statistics on the mirrored frames too.
    if cfg.mirror_prob > 0:
        human_train += [h_mirror.apply(x) for x in human_train]
        if r_mirror is not None:
            paired_train += [r_mirror.apply(x) for x in paired_train]
    norms = {"human": Normalizer.fit(human_train, cfg.std_floor),
             "robot": Normalizer.fit(paired_train, cfg.std_floor)}
    return Prepared(data, train_clips, heldout, norms, h_mirror, r_mirror, note, slices)


def _save_model(cfg: TokenizerConfig, prep: Prepared, state_dict: dict, model_dir: Path,
                info: dict) -> None:
    import torch

    norm = normalizer_payload(prep.norms["human"], prep.norms["robot"])
    payload = {"config": to_mapping(cfg), "model": state_dict, "norm": norm,
               "human_dim": int(prep.norms["human"].mean.shape[0]),
               "robot_dim": int(prep.data.robot_dim), "robot": cfg.robot,
               "robot_slices": {k: [s.start, s.stop] for k, s in prep.slices.items()}, **info}
    with atomic_path(model_dir / MODEL_FILE) as tmp:
        torch.save(payload, tmp)
    with atomic_path(model_dir / "norm_stats.npz") as tmp:
        with open(tmp, "wb") as fh:
            np.savez(fh, **norm)
    atomic_write_text(model_dir / "config.yaml", yaml.safe_dump(to_mapping(cfg), sort_keys=False))


def fit(cfg: TokenizerConfig, prep: Prepared, model_dir: Path, progress: bool = True,
        dist: distributed.DistContext | None = None) -> tuple[Tokenizer | None, dict]:
    """Train (resuming when possible), save the model; return it and training figures.

    Data-parallel: every rank trains; rank 0 saves and returns the tokenizer, the others
    return ``(None, figures)``.
    """
    dist = dist or distributed.DistContext(device=distributed.resolve_device(cfg.device))
    if dist.is_main:
        model_dir.mkdir(parents=True, exist_ok=True)
        remove_stale_temporaries(model_dir)
    dist.barrier()  # no rank reads a checkpoint while rank 0 cleans the folder
    sampler = WindowSampler(prep.train_clips, cfg.window, prep.norms["human"],
                            prep.norms["robot"], prep.human_mirror, prep.robot_mirror,
                            cfg.mirror_prob, cfg.source_balance,
                            cfg.paired_share)
    state = train(cfg, sampler, int(prep.norms["human"].mean.shape[0]), prep.data.robot_dim,
                  model_dir, prep.slices, {"pairing": prep.data.pairing},
                  progress=progress, dist=dist)
    info = {"steps": state.step, "pairing": prep.data.pairing,
            "robot_mirror": prep.robot_mirror is not None, "world_size": dist.world_size}
    last = state.history[-1] if state.history else {}
    figures = {"steps": state.step, "seconds": round(state.seconds, 1),
               "windows_per_s": state.step * cfg.batch_size / max(state.seconds, 1e-9),
               "world_size": dist.world_size,
               "final": {k: v for k, v in last.items() if k not in ("step", "seconds")},
               "history": state.history}
    if not dist.is_main:
        return None, figures
    _save_model(cfg, prep, state.model.state_dict(), model_dir, info)
    return load_tokenizer(model_dir, device="cpu"), figures


def _limits(tok: Tokenizer, rows: list[ClipMetrics], model: object | None) -> dict:
    """Joint-limit violations of robot motions decoded from robot and from human tokens."""
    from lla_tasks.tokenizer.decode import robot_qpos

    out = {}
    for name, pick in (("robot_tokens", lambda r: r.robot_ids), ("human_tokens",
                                                                 lambda r: r.human_ids)):
        total = {"clips": 0, "frames": 0, "violations": 0, "frames_with_violation": 0,
                 "max_excess_rad": 0.0, "per_joint": {}}
        for r in rows:
            ids = pick(r)
            if ids is None:
                continue
            _, rep = robot_qpos(tok.decode(ids, "robot", r.frames), tok.cfg.robot, model)
            total["clips"] += 1
            total["frames"] += r.frames
            total["violations"] += rep.violations
            total["frames_with_violation"] += rep.frames_with_violation
            total["max_excess_rad"] = max(total["max_excess_rad"], rep.max_excess_rad)
            for j, n in rep.per_joint.items():
                total["per_joint"][j] = total["per_joint"].get(j, 0) + n
        total["frame_share"] = total["frames_with_violation"] / max(total["frames"], 1)
        out[name] = total
    return out


def evaluate(tok: Tokenizer, prep: Prepared, eval_sources: tuple[str, ...]
             ) -> tuple[dict, list[ClipMetrics]]:
    """Metrics of every clip, aggregated per group; returns (metrics, per-clip rows)."""
    rows = [clip_metrics(tok, c, prep.slices) for c in prep.data.clips]
    n = tok.num_codebooks
    heldout_ids = {c.clip_id for c in prep.heldout_clips}
    groups = {
        "heldout_real": [r for r in rows if r.clip_id in heldout_ids and r.source in eval_sources],
        "heldout_synthetic": [r for r in rows if r.clip_id in heldout_ids
                              and r.source not in eval_sources],
        "heldout": [r for r in rows if r.clip_id in heldout_ids],
        "train": [r for r in rows if r.split == "train"],
    }
    metrics: dict = {name: aggregate(g, n) for name, g in groups.items() if g}
    metrics["heldout_clips"] = [{"clip_id": r.clip_id, "source": r.source, "frames": r.frames,
                                 **{k: round(v, 4) for k, v in r.values.items()}}
                                for r in groups["heldout"]]
    train = groups["train"]
    k = tok.codebook_size
    metrics["codebooks_train"] = {
        "all": codebook_stats([r.human_ids for r in train]
                              + [r.robot_ids for r in train if r.robot_ids is not None], n, k),
        "human": codebook_stats([r.human_ids for r in train], n, k),
        "robot": codebook_stats([r.robot_ids for r in train if r.robot_ids is not None], n, k),
    }
    try:
        from lla_tasks.robots import get_robot, load_robot_model

        model = load_robot_model(get_robot(tok.cfg.robot))
        metrics["joint_limits"] = _limits(tok, rows, model)
    except LlaError as exc:  # no robot model offline: report why instead of failing the stage
        metrics["joint_limits"] = {"error": str(exc)}
    return metrics, rows


def _export(tok: Tokenizer, rows: list[ClipMetrics], prep: Prepared, tokens_dir: Path,
            robot_dir: Path) -> dict:
    """Human tokens of every clip; robot tokens of every clip with robot features: the paired
    clips (the robot branch trained on them) and, marked ``paired: false``, the retargeted
    clips the executable filter left out (encoded by the trained robot encoder only)."""
    paired = {c.clip_id for c in prep.data.clips if c.paired}
    out = []
    for r in rows:
        base = {"clip_id": r.clip_id, "source": r.source, "split": r.split,
                "paired": r.clip_id in paired, "frames": r.frames}
        out.append({**base, "embodiment": "human", "ids": r.human_ids})
        robot_ids = r.robot_ids
        if robot_ids is None and (robot_dir / f"{r.clip_id}.npy").is_file():
            features = np.load(robot_dir / f"{r.clip_id}.npy", allow_pickle=False)
            robot_ids = tok.encode(features.astype(np.float32), "robot")
            base = {**base, "frames": int(len(features))}
        if robot_ids is not None:
            out.append({**base, "embodiment": "robot", "ids": robot_ids})
    summary = export_tokens(tokens_dir, out)
    vocab = {"num_codebooks": tok.num_codebooks, "codebook_size": tok.codebook_size,
             "downsample": tok.cfg.downsample, "fps": 20.0, "robot": tok.cfg.robot,
             "order": "cyclic: <cb0_j><cb1_j>...<cb(N-1)_j> per latent step"}
    report_mod.write_json(tokens_dir / "vocab.json", vocab)
    return summary


def _data_info(prep: Prepared) -> dict:
    clips = prep.data.clips
    return {"clips": len(clips), "paired": sum(c.paired for c in clips),
            "train": len(prep.train_clips), "heldout": len(prep.heldout_clips),
            "train_paired": sum(c.paired for c in prep.train_clips),
            "pairing": prep.data.pairing, "robot_dim": prep.data.robot_dim,
            "robot_mirror": prep.robot_mirror_note,
            "by_source": {s: sum(c.source == s for c in clips)
                          for s in sorted({c.source for c in clips})}}


def run(cfg: TokenizerConfig, progress: bool = True) -> dict:
    """Train + export + metrics; returns the report (also ``<reports_dir>/tokenizer.json``)."""
    t0 = time.perf_counter()
    prep = prepare(cfg)
    with distributed.session(cfg.device) as dist:
        tok, training = fit(cfg, prep, Path(cfg.model_dir), progress, dist)
    if tok is None:  # a data-parallel rank other than 0: rank 0 evaluates and writes
        return _worker_report(dist, training)
    metrics, rows = evaluate(tok, prep, cfg.eval_sources)
    tokens = _export(tok, rows, prep, Path(cfg.tokens_dir), robot_features_dir(cfg))
    report = report_mod.build_report(cfg, _data_info(prep), training, metrics, tokens,
                                     seconds=time.perf_counter() - t0)
    report_mod.write_stage_report(Path(cfg.reports_dir), report, training["history"], metrics)
    return report


def _worker_report(dist: distributed.DistContext, training: dict) -> dict:
    return {"stage": "tokenizer", "rank": dist.rank, "world_size": dist.world_size,
            "steps": training["steps"], "note": "rank 0 writes the model, tokens and reports"}


def ablation_variants(cfg: TokenizerConfig) -> dict[str, TokenizerConfig]:
    """The ablation configs: as configured, one codebook of equal bits, no cross loss.

    The single codebook has K^N codes (equal bits per step) unless ``single_codebook_size``
    is set; K^N above :data:`MAX_SINGLE_CODEBOOK` is capped there (fewer bits, logged).
    """
    single = cfg.single_codebook_size or cfg.codebook_size**cfg.num_codebooks
    if single > MAX_SINGLE_CODEBOOK:
        log.warning("one codebook of equal bits needs %d codes; using %d (fewer bits)",
                    single, MAX_SINGLE_CODEBOOK)
        single = MAX_SINGLE_CODEBOOK
    return {"partitioned_cross": dataclasses.replace(cfg, partitioned=True, cross_loss=True),
            "single_codebook": dataclasses.replace(cfg, partitioned=False, cross_loss=True,
                                                   single_codebook_size=single),
            "no_cross_loss": dataclasses.replace(cfg, partitioned=True, cross_loss=False)}


def run_ablations(cfg: TokenizerConfig, progress: bool = True) -> dict:
    """Train every ablation variant with the same budget and seed and compare them.

    Models go to ``<model_dir>_ablations/<variant>/`` (a finished variant is reused when its
    checkpoint has the same config). Writes ``<reports_dir>/tokenizer_ablations.{json,md}``.
    """
    prep = prepare(cfg)
    root = Path(cfg.model_dir).with_name(Path(cfg.model_dir).name + "_ablations")
    results = {}
    with distributed.session(cfg.device) as dist:
        for name, vcfg in ablation_variants(cfg).items():
            log.info("ablation %s", name)
            tok, training = fit(vcfg, prep, root / name, progress, dist)
            if tok is not None:
                results[name] = (vcfg, tok, training)
    if not dist.is_main:
        return _worker_report(dist, training)
    for name, (vcfg, tok, training) in list(results.items()):
        metrics, _ = evaluate(tok, prep, cfg.eval_sources)
        results[name] = {"config": {"partitioned": vcfg.partitioned,
                                    "cross_loss": vcfg.cross_loss,
                                    "quantizer": list(vcfg.quantizer_layout()),
                                    "bits_per_step": vcfg.bits_per_step},
                         "training": {k: v for k, v in training.items() if k != "history"},
                         "metrics": metrics}
    return report_mod.write_ablation_report(Path(cfg.reports_dir), cfg, results)
