"""Stage ``evaluator``: train the contrastive motion/text encoders → ``models/evaluator/``.

Reads the physical motion set (:func:`lla_tasks.evaluate.data.load_motion_set`: the teacher
rollouts of the executable clips when the filter kept at least ``data.min_physical_clips``,
else the kinematic retarget of every clip — ``training_set_kind`` says ``physical`` or
``kinematic fallback``, ``training_set_reason`` why), trains on the ``train`` split,
validates on ``val``, and writes atomically::

    <out_dir>/evaluator.pt    checkpoint (weights, normaliser, backbone name, resolved config)
    <out_dir>/config.yaml     the resolved ``evaluator`` block
    <out_dir>/history.csv     step, train_loss, val_loss, val_top1..3, val_pool (dvc plots)
    <out_dir>/report.json     training-set source, backbone, clip counts, final figures
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

import torch
import yaml

from lla_tasks.config import to_mapping
from lla_tasks.evaluate.config import EvaluatorConfig
from lla_tasks.evaluate.data import load_motion_set
from lla_tasks.evaluate.text_encoder import load_backbone
from lla_tasks.evaluate.train import train_evaluator
from lla_tasks.io.atomic import atomic_write_json, atomic_write_text, remove_stale_temporaries

__all__ = ["EvaluatorConfig", "HISTORY_COLUMNS", "history_csv", "run"]

log = logging.getLogger(__name__)

HISTORY_COLUMNS = ("step", "train_loss", "val_loss", "val_top1", "val_top2", "val_top3",
                   "val_pool")


def history_csv(history: list[dict]) -> str:
    """CSV text of the training history (empty cells for missing validation figures)."""
    lines = [",".join(HISTORY_COLUMNS)]
    for row in history:
        cells = []
        for k in HISTORY_COLUMNS:
            v = row.get(k, "")
            cells.append(f"{v:.6g}" if isinstance(v, float) else str(v))
        lines.append(",".join(cells))
    return "\n".join(lines) + "\n"


def run(cfg: EvaluatorConfig) -> dict:
    """Train and save the evaluator; returns the report (also ``<out_dir>/report.json``)."""
    t0 = time.perf_counter()
    if cfg.num_threads:
        torch.set_num_threads(cfg.num_threads)
    out = Path(cfg.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(out)
    motions = load_motion_set(cfg.data)
    train, val = motions.split(["train"]), motions.split(["val"])
    backbone = load_backbone(cfg.text, cfg.device)
    log.info("evaluator: %d train / %d val clips of %s (%s: %s); text backbone %s", len(train),
             len(val), motions.label, motions.kind, motions.reason, backbone.name)
    ev, history = train_evaluator(cfg, train, val if len(val) >= 2 else None, backbone)
    final = history[-1] if history else {}
    ev.meta = {
        "training_set": motions.source, "training_set_label": motions.label,
        "training_set_kind": motions.kind, "training_set_reason": motions.reason,
        "robot": motions.robot, "feature_dim": motions.feature_dim,
        "clips": {s: len(motions.split([s])) for s in ("train", "val", "test")},
        "text_backbone": backbone.name,
    }
    ev.save(out)
    atomic_write_text(out / "config.yaml", yaml.safe_dump(to_mapping(cfg), sort_keys=False))
    atomic_write_text(out / "history.csv", history_csv(history))
    report = {"stage": "evaluator", **ev.meta,
              "final": {k: v for k, v in final.items() if k != "step"}, "steps": cfg.steps}
    atomic_write_json(out / "report.json", report)
    return {**report, "seconds": round(time.perf_counter() - t0, 1)}
