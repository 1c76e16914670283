"""Stage ``ingest``: mocap sources → SMPL-22 joints + HumanML3D-263 features at 20 fps.

``run(cfg)`` discovers the clips of every enabled source, ingests each one (load → validate →
resample to 20 fps → features → atomic per-clip writes), quarantines bad clips with their
reason, and finally writes the clip table (the stage's completion marker) and report.json.
The Prefect flow maps :func:`ingest_item` over :func:`discover` and calls :func:`finalize`.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import numpy as np

from lla_tasks.errors import BadClipError
from lla_tasks.io import clip_store
from lla_tasks.io.atomic import atomic_save_npy, atomic_write_json, remove_stale_temporaries
from lla_tasks.io.sources import (
    AmassSourceConfig,
    BvhSourceConfig,
    DeepMimicSourceConfig,
    SourceItem,
    discover_amass,
    discover_bvh,
    discover_deepmimic,
    load_item,
)
from lla_tasks.motion.clip import resample_joints, validate_joints
from lla_tasks.motion.floor import place_on_floor
from lla_tasks.motion.skeleton import bone_lengths, standing_height
from lla_tasks.motion.synthetic import SyntheticConfig, synthetic_specs
from lla_tasks.stages.runner import ClipOutcome, map_clips

__all__ = [
    "IngestConfig",
    "IngestedClip",
    "discover",
    "process_item",
    "write_clip",
    "ingest_item",
    "finalize",
    "run",
]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class FloorConfig:
    """Floor placement of mocap clips (the synthetic source is on the floor by construction)."""

    enabled: bool = True
    """Shift mocap clips vertically so stance feet rest on z = 0."""
    toe_height: float = 0.03
    """Height (m) of the SMPL toe joint above the sole in stance (the synthetic body's value)."""
    stance_speed: float = 0.3
    """Horizontal speed (m/s) under which the lowest foot joint counts as in stance."""

    def __post_init__(self) -> None:
        if not 0 <= self.toe_height <= 0.1:
            raise ValueError("`toe_height` must be in [0, 0.1] m")
        if self.stance_speed <= 0:
            raise ValueError("`stance_speed` must be > 0")


@dataclass(frozen=True)
class IngestConfig:
    """The ``ingest`` block of params.yaml."""

    out_dir: str = "data/ingest"
    """Output folder (clip table, per-clip arrays, report)."""
    fps: float = 20.0
    """Canonical frame rate (HumanML3D's)."""
    feet_threshold: float = 0.002
    """HumanML3D foot-contact threshold on squared per-frame foot displacement (m²)."""
    min_frames: int = 10
    """Clips shorter than this at ``fps`` are quarantined (``too_short``)."""
    height_range: tuple[float, float] = (1.2, 2.3)
    """Plausible standing height (m); outside it a clip is quarantined (``implausible_height``)."""
    split_seed: int = 0
    """Seed of the per-clip train/val/test split."""
    val_fraction: float = 0.1
    """Share of clips in the validation split."""
    test_fraction: float = 0.1
    """Share of clips in the test split."""
    workers: int = 1
    """Processes for per-clip work (1 = in process)."""
    floor: FloorConfig = field(default_factory=FloorConfig)
    """Floor placement of mocap sources."""
    synthetic: SyntheticConfig = field(default_factory=SyntheticConfig)
    """The embedded procedural source (the default data)."""
    bvh: BvhSourceConfig = field(default_factory=BvhSourceConfig)
    """BVH files (CMU, LAFAN1)."""
    deepmimic: DeepMimicSourceConfig = field(default_factory=DeepMimicSourceConfig)
    """DeepMimic humanoid3d clips."""
    amass: AmassSourceConfig = field(default_factory=AmassSourceConfig)
    """AMASS through smplx (+ HumanML3D texts)."""

    def __post_init__(self) -> None:
        if self.fps <= 0:
            raise ValueError("`fps` must be > 0")
        if not (0 <= self.val_fraction and 0 <= self.test_fraction
                and self.val_fraction + self.test_fraction < 1):
            raise ValueError("`val_fraction` + `test_fraction` must be in [0, 1)")
        if self.workers < 1:
            raise ValueError("`workers` must be >= 1")
        if self.min_frames < 2:
            raise ValueError("`min_frames` must be >= 2 (features need two frames)")


def discover(cfg: IngestConfig) -> list[SourceItem]:
    """All work items of the enabled sources, in a stable order (raises ConfigError early)."""
    items: list[SourceItem] = []
    if cfg.synthetic.enabled:
        for k, spec in enumerate(synthetic_specs(cfg.synthetic)):
            path = f"synthetic:{cfg.synthetic.seed}:{k}"
            items.append(SourceItem(spec.clip_id, "synthetic", path, (),
                                    {"spec": spec, "fps": cfg.fps}))
    if cfg.bvh.enabled:
        items += discover_bvh(cfg.bvh)
    if cfg.deepmimic.enabled:
        items += discover_deepmimic(cfg.deepmimic)
    if cfg.amass.enabled:
        items += discover_amass(cfg.amass)
    seen: set[str] = set()
    for it in items:
        if it.clip_id in seen:
            raise BadClipError(it.path, "duplicate_id", f"clip id {it.clip_id} appears twice")
        seen.add(it.clip_id)
    return items


def _default_caption(item: SourceItem) -> str:
    stem = Path(item.path).stem.removeprefix("humanoid3d_")
    return " ".join(stem.replace("-", " ").replace("_", " ").split())


@dataclass(frozen=True)
class IngestedClip:
    """One ingested clip in memory: its table row and its three arrays."""

    row: dict
    native_joints: np.ndarray  # (T_src, 22, 3) float32, m, Z-up, at row["native_fps"]
    joints: np.ndarray  # (T, 22, 3) float32, m, Z-up, at row["fps"]
    features: np.ndarray  # (T - 1, 263) float32


def process_item(item: SourceItem, cfg: IngestConfig) -> IngestedClip:
    """Load, validate, resample and featurise one clip (no file writes).

    Raises:
        BadClipError: unreadable, malformed, too short, or implausible input.
    """
    from lla_tasks.motion.humanml3d import joints_to_features

    motion = load_item(item)
    problem = validate_joints(motion.joints)
    if problem:
        reason = "zero_frames" if "zero frames" in problem else "nan_values"
        if "shape" in problem:
            reason = "bad_shape"
        raise BadClipError(item.path, reason, problem)
    native, shift = motion.joints.astype(np.float32), 0.0
    if cfg.floor.enabled and item.source != "synthetic":
        native, shift = place_on_floor(native, motion.fps, cfg.floor.toe_height,
                                       cfg.floor.stance_speed)
    joints = resample_joints(native, motion.fps, cfg.fps)
    if joints.shape[0] < cfg.min_frames:
        raise BadClipError(item.path, "too_short",
                           f"{joints.shape[0]} frames at {cfg.fps:g} fps < {cfg.min_frames}")
    height = standing_height(joints)
    lo, hi = cfg.height_range
    if not lo <= height <= hi:
        raise BadClipError(item.path, "implausible_height",
                           f"standing height {height:.2f} m outside [{lo}, {hi}] (units?)")
    features = joints_to_features(joints, feet_threshold=cfg.feet_threshold).astype(np.float32)
    if not np.isfinite(features).all():
        raise BadClipError(item.path, "nan_values", "features are not finite")
    texts = tuple(t for t in (motion.texts or item.texts) if t.strip()) or (_default_caption(item),)
    record = clip_store.ClipRecord(
        clip_id=item.clip_id, source=item.source, path=item.path, fps=cfg.fps,
        frames=int(joints.shape[0]), native_fps=float(motion.fps),
        native_frames=int(motion.joints.shape[0]), texts=texts,
        split=clip_store.assign_split(item.clip_id, cfg.split_seed, cfg.val_fraction,
                                      cfg.test_fraction),
        height_m=round(float(height), 4), content_sha256=clip_store.array_sha256(joints),
        floor_shift_m=round(shift, 5), bone_dev_mm=round(_bone_deviation_mm(native), 4),
        roundtrip_mm=round(_roundtrip_mm(joints, features), 6),
    )
    return IngestedClip(clip_store.record_as_dict(record), native, joints, features)


def _bone_deviation_mm(joints: np.ndarray) -> float:
    """Largest change of any bone's length over the clip (mm)."""
    bl = bone_lengths(joints.astype(np.float64))  # (T, 21)
    return float((bl.max(axis=0) - bl.min(axis=0)).max() * 1000.0)


def _roundtrip_mm(joints: np.ndarray, features: np.ndarray) -> float:
    """Mean joint error (mm) of positions → features → positions, in the features' frame."""
    from lla_tasks.motion.humanml3d import canonicalize_joints, features_to_joints

    rec = features_to_joints(features)
    ref = canonicalize_joints(joints.astype(np.float64))[: len(rec)]
    return float(np.linalg.norm(rec - ref, axis=-1).mean() * 1000.0)


def write_clip(clip: IngestedClip, out_dir: Path) -> dict:
    """Write one clip's arrays atomically; return its table row."""
    clip_id = clip.row["clip_id"]
    atomic_save_npy(clip_store.native_joints_path(out_dir, clip_id), clip.native_joints)
    atomic_save_npy(clip_store.joints_path(out_dir, clip_id), clip.joints)
    atomic_save_npy(clip_store.features_path(out_dir, clip_id), clip.features)
    return dict(clip.row)


def ingest_item(item: SourceItem, cfg: IngestConfig, out_dir: Path) -> dict:
    """:func:`process_item` then :func:`write_clip`; returns the clip-table row."""
    return write_clip(process_item(item, cfg), out_dir)


def _prune_stale(out_dir: Path, keep: set[str]) -> None:
    for sub in ("joints", "joints_native", "features"):
        folder = out_dir / sub
        if folder.is_dir():
            for f in folder.glob("*.npy"):
                if f.stem not in keep:
                    f.unlink()


def finalize(cfg: IngestConfig, outcome: ClipOutcome, out_dir: Path, seconds: float) -> dict:
    """Write clips.parquet and report.json; drop arrays of clips not in this run."""
    records = [
        clip_store.ClipRecord(**{**{k: v for k, v in r.items() if k != "quarantined"},
                                 "texts": tuple(r["texts"])})
        for r in outcome.rows
    ]
    _prune_stale(out_dir, {r.clip_id for r in records})
    clip_store.write_clip_table(out_dir, records)
    by_source: dict[str, int] = {}
    for r in records:
        by_source[r.source] = by_source.get(r.source, 0) + 1
    report = {
        "stage": "ingest",
        "clips": len(records),
        "frames": int(sum(r.frames for r in records)),
        "by_source": dict(sorted(by_source.items())),
        "splits": {s: sum(r.split == s for r in records) for s in ("train", "val", "test")},
        "sanity": _sanity_summary(records),
        "quarantined": len(outcome.quarantined),
        "quarantine_reasons": outcome.reason_counts(),
        "quarantine": sorted(outcome.quarantined, key=lambda q: q["clip_id"]),
        "seconds": round(seconds, 2),
    }
    atomic_write_json(out_dir / "report.json", {k: v for k, v in report.items() if k != "seconds"})
    return report


def _sanity_summary(records: list[clip_store.ClipRecord]) -> dict:
    """Worst-case sanity figures over the ingested clips (see the clip-table schema)."""
    if not records:
        return {}
    return {
        "max_bone_dev_mm": max(r.bone_dev_mm for r in records),
        "max_roundtrip_mm": max(r.roundtrip_mm for r in records),
        "height_m_range": [min(r.height_m for r in records), max(r.height_m for r in records)],
    }


def _describe(item: SourceItem) -> tuple[str, str]:
    return item.clip_id, item.path


def run(cfg: IngestConfig) -> dict:
    """Run the whole stage; returns the report (also written to ``<out_dir>/report.json``)."""
    t0 = time.perf_counter()
    out_dir = Path(cfg.out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    removed = remove_stale_temporaries(out_dir)
    if removed:
        log.info("removed %d temporaries of an interrupted run", removed)
    (out_dir / clip_store.TABLE_NAME).unlink(missing_ok=True)  # not done until rewritten
    items = discover(cfg)
    outcome = map_clips(partial(ingest_item, cfg=cfg, out_dir=out_dir), items, _describe,
                        workers=cfg.workers, desc="ingest")
    return finalize(cfg, outcome, out_dir, time.perf_counter() - t0)
