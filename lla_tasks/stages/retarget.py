"""Stage ``retarget``: ingested human clips → robot qpos (50 Hz), features (20 fps), quality.

For every robot of ``cfg.robots`` and every clip of the ingest clip table, the source-rate
joints (``joints_native``) are retargeted (:func:`lla_tasks.retarget.retarget_motion`, IK on
every native frame) and written atomically::

    <out_dir>/<robot>/qpos/<clip_id>.npy       (T50, nq) float64, 50 Hz
    <out_dir>/<robot>/features/<clip_id>.npy   (T20, D) float32, 20 fps (feature_slices layout)
    <out_dir>/<robot>/quality.parquet          one row per retargeted clip (QUALITY_SCHEMA)
    <out_dir>/<robot>/report.json              counts, quarantine (reason per clip), medians
    <report_md>                                 median quality per robot, real and synthetic clips

A clip that fails (``BadClipError``, IK failure, anything else) becomes a quarantine row and
the stage goes on. No timings are written, so identical inputs give identical bytes.
The Prefect flow maps :func:`retarget_clip` over the clip ids and calls :func:`finalize`.
"""

from __future__ import annotations

import functools
import logging
import math
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np

from lla_tasks.errors import BadClipError
from lla_tasks.io import clip_store
from lla_tasks.io.atomic import (
    atomic_save_npy,
    atomic_write_json,
    atomic_write_parquet,
    atomic_write_text,
    remove_stale_temporaries,
)
from lla_tasks.retarget.config import RetargetConfig
from lla_tasks.retarget.ik import IKFailedError
from lla_tasks.retarget.quality import QUALITY_KEYS
from lla_tasks.retarget.retarget import RobotContext, retarget_motion, robot_context
from lla_tasks.robots.registry import get_robot
from lla_tasks.stages.runner import map_clips, run_guarded

__all__ = [
    "QUALITY_SCHEMA",
    "RetargetedClip",
    "qpos_path",
    "features_path",
    "compute_record",
    "write_retargeted",
    "retarget_clip",
    "finalize",
    "run",
]

log = logging.getLogger(__name__)

#: Columns of quality.parquet: (name, pyarrow type name).
QUALITY_SCHEMA: tuple[tuple[str, str], ...] = (
    ("clip_id", "string"),
    ("source", "string"),
    ("split", "string"),
    ("robot", "string"),
    ("input_frames", "int32"),
    ("input_fps", "float64"),
    ("frames_50hz", "int32"),
    ("frames_20fps", "int32"),
    ("root_scale", "float64"),
    ("ik_iterations_mean", "float64"),
    *((k, "int32" if k == "frames_outside_limits" else "float64") for k in QUALITY_KEYS),
)


def qpos_path(out_dir: str | Path, robot: str, clip_id: str) -> Path:
    return Path(out_dir) / robot / "qpos" / f"{clip_id}.npy"


def features_path(out_dir: str | Path, robot: str, clip_id: str) -> Path:
    return Path(out_dir) / robot / "features" / f"{clip_id}.npy"


@functools.lru_cache(maxsize=8)
def _context(robot: str, menagerie_root: str | None) -> RobotContext:
    """Per-process cache of the read-only robot context (compiling the G1 takes ~0.7 s)."""
    return robot_context(get_robot(robot), menagerie_root)


def _record(ingest_dir: str | Path, clip_id: str) -> clip_store.ClipRecord:
    for rec in clip_store.read_clip_table(Path(ingest_dir)):
        if rec.clip_id == clip_id:
            return rec
    raise BadClipError(clip_id, "not_in_clip_table", f"{clip_id} is not in {ingest_dir}")


@dataclass(frozen=True)
class RetargetedClip:
    """One retargeted clip in memory: its quality row and its two arrays."""

    row: dict
    qpos: np.ndarray  # (T50, nq) float64 at cfg.output_fps, MuJoCo qpos layout
    features: np.ndarray  # (T20, D) float32 robot canonical features at cfg.feature_fps


def compute_record(
    rec: clip_store.ClipRecord, cfg: RetargetConfig, robot: str, ingest_dir: str | Path
) -> RetargetedClip:
    """Retarget one clip-table record (no file writes); raises ``BadClipError`` on failure."""
    clip_id = rec.clip_id
    joints = clip_store.load_clip_joints(Path(ingest_dir), clip_id, native=True)
    ctx = _context(robot, cfg.menagerie_root)
    try:
        res = retarget_motion(joints, rec.native_fps, ctx, cfg)
    except BadClipError as exc:
        raise BadClipError(rec.path, exc.reason, exc.detail) from exc
    except IKFailedError as exc:
        raise BadClipError(rec.path, "ik_failed", str(exc)) from exc
    row = {
        "clip_id": clip_id,
        "source": rec.source,
        "split": rec.split,
        "robot": robot,
        "input_frames": int(len(joints)),
        "input_fps": float(rec.native_fps),
        "frames_50hz": int(len(res.qpos_50hz)),
        "frames_20fps": int(len(res.features_20fps)),
        "root_scale": float(res.info["root_scale"]),
        "ik_iterations_mean": float(res.info["ik_iterations_mean"]),
    }
    row.update({k: res.quality[k] for k in QUALITY_KEYS})
    return RetargetedClip(row, res.qpos_50hz, res.features_20fps)


def write_retargeted(clip: RetargetedClip, out_dir: str | Path) -> dict:
    """Write one retargeted clip's arrays atomically; return its quality row."""
    robot, clip_id = clip.row["robot"], clip.row["clip_id"]
    atomic_save_npy(qpos_path(out_dir, robot, clip_id), clip.qpos)
    atomic_save_npy(features_path(out_dir, robot, clip_id), clip.features)
    return dict(clip.row)


def _retarget_record(
    rec: clip_store.ClipRecord,
    cfg: RetargetConfig,
    robot: str,
    ingest_dir: str | Path,
    out_dir: str | Path,
) -> dict:
    """:func:`compute_record` then :func:`write_retargeted`."""
    return write_retargeted(compute_record(rec, cfg, robot, ingest_dir), out_dir)


def retarget_clip(
    cfg: RetargetConfig, robot_name: str, ingest_dir: str | Path, clip_id: str, out_dir: str | Path
) -> dict:
    """Retarget one clip onto one robot and write its arrays.

    Returns:
        The clip's quality.parquet row (``quarantined`` False), or a quarantine row
        ``{clip_id, path, reason, detail, quarantined: True}`` if it failed.
    """
    fn = partial(
        _retarget_record, cfg=cfg, robot=robot_name, ingest_dir=ingest_dir, out_dir=out_dir
    )

    def one(cid: str) -> dict:
        return fn(_record(ingest_dir, cid))

    return run_guarded(one, clip_id, clip_id, clip_id)


def _median(rows: list[dict], key: str) -> float | None:
    vals = [float(r[key]) for r in rows if r.get(key) is not None and math.isfinite(float(r[key]))]
    return round(float(np.median(vals)), 4) if vals else None


def _medians(rows: list[dict]) -> dict:
    return {k: _median(rows, k) for k in QUALITY_KEYS}


def _write_table(path: Path, rows: list[dict]) -> None:
    import pyarrow as pa

    schema = pa.schema([(name, getattr(pa, kind)()) for name, kind in QUALITY_SCHEMA])
    cols = {name: [r[name] for r in rows] for name, _ in QUALITY_SCHEMA}
    atomic_write_parquet(path, pa.Table.from_pydict(cols, schema=schema))


def _prune_stale(folder: Path, keep: set[str]) -> None:
    for sub in ("qpos", "features"):
        for f in (folder / sub).glob("*.npy") if (folder / sub).is_dir() else ():
            if f.stem not in keep:
                f.unlink()


def finalize(cfg: RetargetConfig, robot_name: str, rows: list[dict], out_dir: str | Path) -> dict:
    """Write quality.parquet and report.json of one robot, then refresh ``cfg.report_md``.

    Args:
        rows: Rows of :func:`retarget_clip` (good and quarantined), any order.

    Returns:
        The report (also written to ``<out_dir>/<robot>/report.json``).
    """
    folder = Path(out_dir) / robot_name
    good = sorted((r for r in rows if not r.get("quarantined")), key=lambda r: r["clip_id"])
    bad = sorted((r for r in rows if r.get("quarantined")), key=lambda r: r["clip_id"])
    _prune_stale(folder, {r["clip_id"] for r in good})
    _write_table(folder / "quality.parquet", good)
    real = [r for r in good if r["source"] != "synthetic"]
    reasons: dict[str, int] = {}
    for q in bad:
        reasons[q["reason"]] = reasons.get(q["reason"], 0) + 1
    report = {
        "stage": "retarget",
        "robot": robot_name,
        "clips": len(good),
        "clips_real": len(real),
        "quarantined": len(bad),
        "quarantine_reasons": dict(sorted(reasons.items())),
        "quarantine": [{k: q[k] for k in ("clip_id", "path", "reason", "detail")} for q in bad],
        "median_all": _medians(good),
        "median_real": _medians(real),
        "median_synthetic": _medians([r for r in good if r["source"] == "synthetic"]),
        "output_fps": cfg.output_fps,
        "feature_fps": cfg.feature_fps,
    }
    atomic_write_json(folder / "report.json", report)
    write_report_md(cfg, out_dir)
    return report


_MD_COLUMNS = (
    ("key_body_error_mean_cm", "key-body err mean (cm)"),
    ("key_body_error_p95_cm", "key-body err p95 (cm)"),
    ("frames_outside_limits", "frames out of limits"),
    ("max_foot_penetration_cm", "max penetration (cm)"),
    ("stance_foot_height_median_cm", "stance sole height median (cm)"),
    ("foot_skating_cm_s", "foot skating (cm/s)"),
    ("foot_target_error_cm", "foot target err (cm)"),
)


def write_report_md(cfg: RetargetConfig, out_dir: str | Path) -> Path:
    """Markdown table of the per-robot medians from every robot's report.json under ``out_dir``."""
    import json

    lines = [
        "# Retargeting quality (median over clips)",
        "",
        "Figures defined in `lla_tasks/retarget/quality.py`; written by `lla retarget`.",
        "",
        "| robot | clips | quarantined | set | " + " | ".join(h for _, h in _MD_COLUMNS) + " |",
        "|" + "---|" * (4 + len(_MD_COLUMNS)),
    ]
    for robot in cfg.robots:
        path = Path(out_dir) / robot / "report.json"
        if not path.exists():
            continue
        rep = json.loads(path.read_text())
        for name, key, n in (
            ("real", "median_real", rep["clips_real"]),
            ("synthetic", "median_synthetic", rep["clips"] - rep["clips_real"]),
        ):
            vals = [rep[key].get(k) for k, _ in _MD_COLUMNS]
            cells = ["–" if v is None else f"{v:g}" for v in vals]
            lines.append(
                f"| {robot} | {n} | {rep['quarantined']} | {name} | " + " | ".join(cells) + " |"
            )
    out = Path(cfg.report_md)
    atomic_write_text(out, "\n".join(lines) + "\n")
    return out


def _describe(rec: clip_store.ClipRecord) -> tuple[str, str]:
    return rec.clip_id, rec.path


def run(
    cfg: RetargetConfig, ingest_dir: str | Path | None = None, out_dir: str | Path | None = None
) -> dict:
    """Run the stage for every robot; returns ``{robot: report}`` plus totals.

    Args:
        cfg: Stage config.
        ingest_dir: Ingest output folder (default ``cfg.ingest_dir``).
        out_dir: Output folder (default ``cfg.out_dir``).
    """
    ingest_dir = Path(ingest_dir or cfg.ingest_dir)
    out_dir = Path(out_dir or cfg.out_dir)
    records = clip_store.read_clip_table(ingest_dir)
    summary: dict = {"stage": "retarget", "robots": list(cfg.robots)}
    for robot in cfg.robots:
        folder = out_dir / robot
        folder.mkdir(parents=True, exist_ok=True)
        remove_stale_temporaries(folder)
        (folder / "quality.parquet").unlink(missing_ok=True)  # not done until rewritten
        fn = partial(_retarget_record, cfg=cfg, robot=robot, ingest_dir=ingest_dir, out_dir=out_dir)
        outcome = map_clips(fn, records, _describe, workers=cfg.workers, desc=f"retarget {robot}")
        report = finalize(cfg, robot, outcome.rows + outcome.quarantined, out_dir)
        summary[robot] = {k: v for k, v in report.items() if k != "quarantine"}
    summary["clips"] = len(records)
    return summary
