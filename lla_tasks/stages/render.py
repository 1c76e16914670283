"""Stage ``render``: clips (human skeleton) and retargeted motion (robot) → mp4 + frame grid.

For every clip of the ingest clip table (the first ``max_clips`` by id, or all), off-screen
MuJoCo rendering on the CPU (``MUJOCO_GL=egl``) writes::

    <out_dir>/<clip_id>/human.mp4     capsule skeleton, every ``frame_stride``-th 20 fps frame
    <out_dir>/<clip_id>/robot.mp4     the retargeted robot at the same times (if its qpos exists)
    <out_dir>/<clip_id>/grid.png      rows × cols frames evenly spaced over the clip (VLM input)
    <out_dir>/index.parquet           one row per rendered clip (INDEX_SCHEMA); completion marker
    <out_dir>/report.json             counts, quarantine

Robot qpos is read from ``<retarget_dir>/<robot>/qpos/<clip_id>.npy`` — ``(T50, nq)`` float64
at 50 Hz, free joint position + quaternion (w, x, y, z), then hinges — the retarget stage's
layout. The camera follows the smoothed root at a fixed azimuth relative to the initial facing.
No timings are written to files, so identical inputs give identical index and report bytes.
The Prefect flow maps :func:`render_clip` over :func:`discover` and calls :func:`finalize`.
"""

from __future__ import annotations

import logging
import time
from functools import partial
from pathlib import Path

import numpy as np

from lla_tasks.errors import BadClipError
from lla_tasks.io import clip_store
from lla_tasks.io.atomic import atomic_write_json, atomic_write_parquet, remove_stale_temporaries
from lla_tasks.render.config import RenderConfig
from lla_tasks.stages.runner import ClipOutcome, map_clips

__all__ = ["INDEX_SCHEMA", "INDEX_NAME", "RenderConfig", "robot_qpos_path", "clip_dir",
           "discover", "render_clip", "read_index", "finalize", "run"]

log = logging.getLogger(__name__)

INDEX_NAME = "index.parquet"
ROBOT_QPOS_FPS = 50.0
#: Columns of index.parquet (paths are relative to the render out_dir; "" when absent).
INDEX_SCHEMA: tuple[tuple[str, str], ...] = (
    ("clip_id", "string"),
    ("source", "string"),
    ("content_sha256", "string"),
    ("frames", "int32"),
    ("frames_rendered", "int32"),
    ("video_fps", "float64"),
    ("width", "int32"),
    ("height", "int32"),
    ("human_mp4", "string"),
    ("robot_mp4", "string"),
    ("grid_png", "string"),
    ("grid_subject", "string"),
)


def robot_qpos_path(retarget_dir: str | Path, robot: str, clip_id: str) -> Path:
    """Where the retarget stage writes a clip's 50 Hz qpos."""
    return Path(retarget_dir) / robot / "qpos" / f"{clip_id}.npy"


def clip_dir(out_dir: str | Path, clip_id: str) -> Path:
    """The render folder of one clip."""
    return Path(out_dir) / clip_id


def discover(cfg: RenderConfig) -> list[clip_store.ClipRecord]:
    """The clips to render: the clip table sorted by id, cut to ``max_clips`` (0 = all)."""
    records = sorted(clip_store.read_clip_table(Path(cfg.ingest_dir)), key=lambda r: r.clip_id)
    return records[: cfg.max_clips] if cfg.max_clips else records


def _camera_kwargs(cfg: RenderConfig) -> dict:
    return {"distance": cfg.camera_distance, "azimuth": cfg.camera_azimuth,
            "elevation": cfg.camera_elevation, "smoothing_s": cfg.camera_smoothing_s}


def _render_robot(cfg: RenderConfig, clip_id: str, times: np.ndarray) -> list[np.ndarray]:
    """Robot frames at ``times`` (s), or ``[]`` when the clip has no retargeted qpos."""
    from lla_tasks.render.scene import render_robot_frames

    path = robot_qpos_path(cfg.retarget_dir, cfg.robot, clip_id)
    if not path.exists():
        return []
    qpos = np.load(path, allow_pickle=False)
    if qpos.ndim != 2 or not np.isfinite(qpos).all():
        raise BadClipError(path, "bad_qpos", f"expected finite (T, nq), got {qpos.shape}")
    try:
        return render_robot_frames(cfg.robot, qpos, ROBOT_QPOS_FPS, times, cfg.width,
                                   cfg.height, cfg.shadows, cfg.robot_meshes,
                                   menagerie_root=cfg.menagerie_root or None,
                                   **_camera_kwargs(cfg))
    except ValueError as exc:
        raise BadClipError(path, "bad_qpos", str(exc)) from exc


def render_clip(cfg: RenderConfig, clip_id: str) -> dict:
    """Render one clip (human, robot if retargeted, grid); returns its index row.

    Raises:
        BadClipError: the clip's joints or qpos are missing or malformed.
    """
    from lla_tasks.render.scene import render_human_frames
    from lla_tasks.render.video import frame_grid, write_mp4, write_png

    rec = next((r for r in clip_store.read_clip_table(Path(cfg.ingest_dir))
                if r.clip_id == clip_id), None)
    if rec is None:
        raise BadClipError(clip_id, "missing_clip", "not in the clip table")
    jpath = clip_store.joints_path(Path(cfg.ingest_dir), clip_id)
    try:
        joints = clip_store.load_clip_joints(Path(cfg.ingest_dir), clip_id)
    except (OSError, ValueError) as exc:
        raise BadClipError(jpath, "unreadable", str(exc)) from exc
    if joints.ndim != 3 or joints.shape[1:] != (22, 3) or not np.isfinite(joints).all():
        raise BadClipError(jpath, "bad_shape", f"expected finite (T, 22, 3), got {joints.shape}")
    out = clip_dir(cfg.out_dir, clip_id)
    times = np.arange(0, len(joints), cfg.frame_stride) / rec.fps  # (N,) s
    video_fps = rec.fps / cfg.frame_stride
    robot = _render_robot(cfg, clip_id, times) if "robot" in cfg.subjects else []
    grid_subject = "robot" if cfg.grid_subject == "robot" and robot else "human"
    human = []
    if "human" in cfg.subjects or grid_subject == "human":
        human = render_human_frames(joints, rec.fps, rec.height_m, cfg.width, cfg.height,
                                    cfg.frame_stride, cfg.shadows, **_camera_kwargs(cfg))
    row = {"clip_id": clip_id, "source": rec.source, "content_sha256": rec.content_sha256,
           "frames": rec.frames, "frames_rendered": len(times), "video_fps": video_fps,
           "width": cfg.width, "height": cfg.height, "human_mp4": "", "robot_mp4": "",
           "grid_png": f"{clip_id}/grid.png", "grid_subject": grid_subject}
    if "human" in cfg.subjects:
        write_mp4(out / "human.mp4", human, video_fps)
        row["human_mp4"] = f"{clip_id}/human.mp4"
    if robot:
        write_mp4(out / "robot.mp4", robot, video_fps)
        row["robot_mp4"] = f"{clip_id}/robot.mp4"
    labels = [f"t={t:.1f}s" for t in times]
    grid = frame_grid(robot if grid_subject == "robot" else human, cfg.grid_rows, cfg.grid_cols,
                      labels)
    write_png(out / "grid.png", grid)
    for name in ("human.mp4", "robot.mp4"):  # drop a video of an earlier run this one lacks
        if not row[name.replace(".", "_")]:
            (out / name).unlink(missing_ok=True)
    return row


def _write_index(path: Path, rows: list[dict]) -> None:
    import pyarrow as pa

    schema = pa.schema([(name, getattr(pa, kind)()) for name, kind in INDEX_SCHEMA])
    rows = sorted(rows, key=lambda r: r["clip_id"])
    cols = {name: [r[name] for r in rows] for name, _ in INDEX_SCHEMA}
    atomic_write_parquet(path, pa.Table.from_pydict(cols, schema=schema))


def read_index(out_dir: str | Path) -> list[dict]:
    """Rows of ``index.parquet`` (raises ``FileNotFoundError`` before the stage has run)."""
    import pyarrow.parquet as pq

    return pq.read_table(Path(out_dir) / INDEX_NAME).to_pylist()


def finalize(cfg: RenderConfig, outcome: ClipOutcome, seconds: float) -> dict:
    """Write index.parquet and report.json; returns the report plus timings (not written)."""
    out_dir = Path(cfg.out_dir)
    rows = [{k: v for k, v in r.items() if k != "quarantined"} for r in outcome.rows]
    _write_index(out_dir / INDEX_NAME, rows)
    report = {
        "stage": "render",
        "clips": len(rows),
        "robot": cfg.robot,
        "robot_videos": sum(bool(r["robot_mp4"]) for r in rows),
        "frames_rendered": int(sum(r["frames_rendered"] for r in rows)),
        "size": [cfg.width, cfg.height],
        "quarantined": len(outcome.quarantined),
        "quarantine_reasons": outcome.reason_counts(),
        "quarantine": sorted(outcome.quarantined, key=lambda q: q["clip_id"]),
    }
    atomic_write_json(out_dir / "report.json", report)
    video_frames = sum(r["frames_rendered"] * (bool(r["human_mp4"]) + bool(r["robot_mp4"]))
                       for r in rows)
    return {**report, "seconds": round(seconds, 2), "video_frames": int(video_frames),
            "video_frames_per_s": round(video_frames / max(seconds, 1e-9), 2)}


_RENDER_FILES = frozenset({"human.mp4", "robot.mp4", "grid.png"})


def _prune_stale(out_dir: Path, keep: set[str]) -> None:
    """Remove clip folders of earlier runs (only folders holding nothing but render files)."""
    for d in out_dir.iterdir():
        if d.is_dir() and d.name not in keep:
            files = list(d.iterdir())
            if files and all(f.is_file() and f.name in _RENDER_FILES for f in files):
                for f in files:
                    f.unlink()
                d.rmdir()


def _describe(rec: clip_store.ClipRecord) -> tuple[str, str]:
    return rec.clip_id, rec.path


def _render_record(rec: clip_store.ClipRecord, cfg: RenderConfig) -> dict:
    return render_clip(cfg, rec.clip_id)


def run(cfg: RenderConfig) -> dict:
    """Run the whole stage; returns the report (also written to ``<out_dir>/report.json``)."""
    t0 = time.perf_counter()
    out_dir = Path(cfg.out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(out_dir)
    (out_dir / INDEX_NAME).unlink(missing_ok=True)  # not done until rewritten
    records = discover(cfg)
    outcome = map_clips(partial(_render_record, cfg=cfg), records, _describe,
                        workers=cfg.workers, desc="render")
    _prune_stale(out_dir, {r["clip_id"] for r in outcome.rows})
    return finalize(cfg, outcome, time.perf_counter() - t0)
