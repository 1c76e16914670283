"""``lla filter``: which retargeted clips the teacher can execute in physics.

Every clip of ``<retarget_dir>/<robot>/qpos/`` is rolled out deterministically from frame 0
(no randomisation, no reset noise) by the teacher (``models/teacher/<robot>/policy.pt``) —
or by open-loop PD replay, the baseline. Success = no termination over the whole clip and
root-relative MPJPE below ``mpjpe_threshold_mm``. Writes under ``<out_dir>/<robot>/``::

    executable.parquet    one row per clip (schema below), quarantined clips included
    report.json           counts, retention rate, per-reason counts, MPJPE statistics
    qpos/<clip>.npy       the simulated qpos of every rollout, ``(S, nq)`` float32 at the
                          control rate (``qpos_fps`` in the report, 50 Hz by default): root
                          position (m, world, Z-up), root quaternion (wxyz), joint angles
                          (rad); S = survived steps + 1 (the whole clip when executable)
    rollouts/<clip>.mcap  Foxglove rollout logs of the first ``log_rollouts`` clips

Table schema: ``clip_id`` str, ``executable`` bool, ``reason`` str (``ok`` | ``mpjpe`` | a
termination reason | a quarantine reason), ``reasons`` str (every termination check that
fired, comma-separated), ``mpjpe_mm`` / ``g_mpjpe_mm`` float64 (NaN when not rolled out),
``steps`` / ``frames`` int32, ``survival`` float64 (share of the clip survived),
``controller`` str, ``text`` str, ``qpos_file`` str (``qpos/<clip>.npy`` relative to
``<out_dir>/<robot>/``; empty when the clip was not rolled out). The evaluator trains on the
``qpos`` of the executable rows: the physically simulated humanoid motion set.

``filter_clip`` is the same computation for one clip (the Prefect task map unit).
"""

from __future__ import annotations

import functools
import logging
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from lla_tasks.errors import ConfigError
from lla_tasks.io.atomic import (
    atomic_save_npy,
    atomic_write_json,
    atomic_write_parquet,
    remove_stale_temporaries,
)
from lla_tasks.sim.config import FilterConfig, SimConfig

__all__ = ["FilterConfig", "FilterItem", "filter_clip", "filter_batch", "run", "TABLE_COLUMNS",
           "QPOS_SUBDIR"]

log = logging.getLogger(__name__)

TABLE_COLUMNS = ("clip_id", "executable", "reason", "reasons", "mpjpe_mm", "g_mpjpe_mm", "steps",
                 "frames", "survival", "controller", "text", "qpos_file")
QPOS_SUBDIR = "qpos"
"""Sub-folder of ``<out_dir>/<robot>/`` with the simulated qpos of every rollout."""


@dataclass(frozen=True)
class FilterItem:
    """One unit of work: a batch of clips (one clip for ``filter_clip``)."""

    clip_ids: tuple[str, ...]
    paths: tuple[str, ...]
    texts: tuple[str, ...]
    log_dir: str = ""
    """Write an MCAP for every clip of the batch into this folder (empty: none)."""
    qpos_dir: str = ""
    """Write the simulated qpos ``(S, nq)`` of every rolled-out clip into this folder as
    ``<clip>.npy`` (empty: none)."""


def _policy_path(cfg: FilterConfig) -> Path:
    return Path(cfg.teacher_dir) / cfg.robot / "policy.pt"


def _controller(cfg: FilterConfig) -> tuple[Any, SimConfig, Any]:
    """(SimModel, SimConfig, controller) of a filter config, built once per process and
    policy file version."""
    path = _policy_path(cfg)
    mtime = path.stat().st_mtime_ns if cfg.controller == "teacher" and path.is_file() else 0
    return _cached_controller(cfg, mtime)


@functools.lru_cache(maxsize=4)
def _cached_controller(cfg: FilterConfig, mtime: int) -> tuple[Any, SimConfig, Any]:
    from lla_tasks.sim.model import build_sim_model
    from lla_tasks.sim.rollout import PDReplay, PolicyController

    if cfg.controller == "pd_replay":
        sim_cfg: SimConfig = cfg.sim
        ctrl = PDReplay()
    else:
        from lla_tasks.sim.teacher import load_policy  # imports torch: only when needed

        path = _policy_path(cfg)
        if not path.is_file():
            raise ConfigError(f"no teacher policy at {path} (run `lla teacher` first)")
        policy = load_policy(path)
        sim_cfg, ctrl = policy.sim_config, PolicyController(policy)
        if sim_cfg.robot != cfg.robot:
            raise ConfigError(f"{path} is a {sim_cfg.robot} policy, filter.robot is {cfg.robot}")
    return build_sim_model(sim_cfg), sim_cfg, ctrl


def _empty_row(clip_id: str, reason: str, controller: str, text: str) -> dict:
    return {"clip_id": clip_id, "executable": False, "reason": reason, "reasons": "",
            "mpjpe_mm": float("nan"), "g_mpjpe_mm": float("nan"), "steps": 0, "frames": 0,
            "survival": 0.0, "controller": controller, "text": text, "qpos_file": ""}


def filter_batch(item: FilterItem, cfg: FilterConfig) -> list[dict]:
    """Roll out a batch of clips; one table row per clip (unloadable clips quarantined)."""
    from lla_tasks.errors import BadClipError
    from lla_tasks.sim.mcap_log import write_rollout_mcap
    from lla_tasks.sim.reference import load_reference
    from lla_tasks.sim.rollout import rollout_clips

    sim, sim_cfg, ctrl = _controller(cfg)
    rows: dict[str, dict] = {}
    refs = []
    for clip_id, path, text in zip(item.clip_ids, item.paths, item.texts, strict=True):
        try:
            refs.append(load_reference(sim, path, clip_id))
        except BadClipError as exc:
            rows[clip_id] = _empty_row(clip_id, exc.reason, ctrl.name, text)
    record = [r.clip_id for r in refs] if item.log_dir or item.qpos_dir else []
    texts = dict(zip(item.clip_ids, item.texts, strict=True))
    for res in rollout_clips(sim, sim_cfg, refs, ctrl, cfg.mpjpe_threshold_mm,
                             batch_size=cfg.batch_size, seed=cfg.seed, record=record):
        row = res.row()
        row.update(executable=res.success, text=texts[res.clip_id],
                   survival=res.steps / max(res.frames - 1, 1), qpos_file="")
        for k in ("success", "episode"):
            row.pop(k)
        rows[res.clip_id] = row
        if item.qpos_dir and res.record is not None and res.record.qpos is not None:
            qpos = res.record.qpos.astype(np.float32)  # (S, nq) at the control rate
            atomic_save_npy(Path(item.qpos_dir) / f"{res.clip_id}.npy", qpos)
            row["qpos_file"] = f"{QPOS_SUBDIR}/{res.clip_id}.npy"
        if item.log_dir and res.record is not None:
            meta = {"clip_id": res.clip_id, "text": texts[res.clip_id], "robot": cfg.robot,
                    "controller": ctrl.name, "success": res.success, "reason": res.reason,
                    "mpjpe_mm": round(res.mpjpe_mm, 2), "steps": res.steps, "frames": res.frames}
            write_rollout_mcap(Path(item.log_dir) / f"{res.clip_id}.mcap", sim, res.record, meta)
    return [rows[c] for c in item.clip_ids]


def filter_clip(clip_id: str, path: str, cfg: FilterConfig, text: str = "",
                log_dir: str = "", qpos_dir: str = "") -> dict:
    """The executability row of one clip (same logic as the stage; for Prefect task maps);
    its simulated qpos goes to ``qpos_dir/<clip_id>.npy`` when ``qpos_dir`` is given."""
    return filter_batch(FilterItem((clip_id,), (str(path),), (text,), log_dir, qpos_dir),
                        cfg)[0]


def _texts(cfg: FilterConfig) -> dict[str, str]:
    """First caption per clip id from the ingest clip table (empty when absent)."""
    table = Path(cfg.ingest_dir) / "clips.parquet"
    if not table.is_file():
        return {}
    import pyarrow.parquet as pq

    t = pq.read_table(table, columns=["clip_id", "texts"]).to_pydict()
    return {c: (tx[0] if tx else "") for c, tx in zip(t["clip_id"], t["texts"], strict=True)}


def _items(cfg: FilterConfig, clips: list[tuple[str, Path]], texts: dict[str, str],
           log_dir: Path, qpos_dir: Path) -> list[FilterItem]:
    """Batches of ``batch_size`` clips; the first ``log_rollouts`` clips get their own batch
    with MCAP logging. Every batch stores its simulated qpos in ``qpos_dir``."""
    k = min(cfg.log_rollouts, len(clips))
    groups = [clips[:k]] if k else []
    groups += [clips[i:i + cfg.batch_size] for i in range(k, len(clips), cfg.batch_size)]
    return [FilterItem(tuple(c for c, _ in g), tuple(str(p) for _, p in g),
                       tuple(texts.get(c, "") for c, _ in g),
                       str(log_dir) if n == 0 and k else "", str(qpos_dir))
            for n, g in enumerate(groups)]


def _write(cfg: FilterConfig, rows: list[dict], out_dir: Path, seconds: float,
           qpos_fps: float) -> dict:
    import pyarrow as pa

    cols = {c: [r[c] for r in rows] for c in TABLE_COLUMNS}
    table = pa.table({**cols, "steps": pa.array(cols["steps"], pa.int32()),
                      "frames": pa.array(cols["frames"], pa.int32())})
    atomic_write_parquet(out_dir / "executable.parquet", table)
    counts: dict[str, int] = {}
    for r in rows:
        counts[r["reason"]] = counts.get(r["reason"], 0) + 1
    ok = [r for r in rows if r["executable"]]
    mp = [r["mpjpe_mm"] for r in rows if np.isfinite(r["mpjpe_mm"])]
    report = {
        "robot": cfg.robot, "controller": cfg.controller, "clips": len(rows),
        "executable": len(ok), "retention_rate": len(ok) / len(rows) if rows else 0.0,
        "reasons": dict(sorted(counts.items())), "mpjpe_threshold_mm": cfg.mpjpe_threshold_mm,
        "mpjpe_mm_mean": float(np.mean(mp)) if mp else None,
        "mpjpe_mm_executable_mean": float(np.mean([r["mpjpe_mm"] for r in ok])) if ok else None,
        "rollout_logs": sorted(p.name for p in (out_dir / "rollouts").glob("*.mcap")),
        "qpos_dir": QPOS_SUBDIR, "qpos_fps": qpos_fps,
        "qpos_stored": sum(bool(r["qpos_file"]) for r in rows),
        "qpos_stored_executable": sum(bool(r["qpos_file"]) for r in ok),
    }
    atomic_write_json(out_dir / "report.json", report)
    return {**report, "seconds": round(seconds, 1)}


def prepare(cfg: FilterConfig) -> tuple[list[FilterItem], Path]:
    """Check the inputs, clear the previous outputs; the clip batches to roll out and the
    stage's output folder (``run`` = ``prepare`` → :func:`filter_batch` per item → ``finish``;
    the Prefect flow maps ``filter_batch`` over the items as tasks)."""
    qpos_dir = Path(cfg.retarget_dir) / cfg.robot / "qpos"
    clips = [(p.stem, p) for p in sorted(qpos_dir.glob("*.npy")) if not p.name.startswith(".")]
    if not clips:
        raise ConfigError(f"no retargeted clips under {qpos_dir} (run `lla retarget` first)")
    if cfg.controller == "teacher" and not _policy_path(cfg).is_file():
        raise ConfigError(f"no teacher policy at {_policy_path(cfg)} (run `lla teacher` first)")
    out_dir = Path(cfg.out_dir) / cfg.robot
    remove_stale_temporaries(out_dir)
    for sub, pattern in (("rollouts", "*.mcap"), (QPOS_SUBDIR, "*.npy")):
        (out_dir / sub).mkdir(parents=True, exist_ok=True)
        for stale in (out_dir / sub).glob(pattern):
            stale.unlink()
    return _items(cfg, clips, _texts(cfg), out_dir / "rollouts", out_dir / QPOS_SUBDIR), out_dir


def finish(cfg: FilterConfig, batches: list[list[dict]], out_dir: Path, seconds: float) -> dict:
    """Write the table and report from every batch's rows (in item order)."""
    rows = [r for b in batches for r in b]
    qpos_fps = 1.0 / _controller(cfg)[1].control_dt  # the rollouts' control rate (Hz)
    return _write(cfg, rows, out_dir, seconds, qpos_fps)


def run(cfg: FilterConfig) -> dict:
    """Run the whole stage; returns the report (also ``<out_dir>/<robot>/report.json``)."""
    t0 = time.perf_counter()
    items, out_dir = prepare(cfg)
    if cfg.workers > 1 and len(items) > 1:
        with ProcessPoolExecutor(max_workers=cfg.workers) as pool:
            batches = list(pool.map(filter_batch, items, [cfg] * len(items)))
    else:
        batches = [filter_batch(it, cfg) for it in items]
    return finish(cfg, batches, out_dir, time.perf_counter() - t0)
