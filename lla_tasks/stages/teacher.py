"""``lla teacher``: train the PPO tracking teacher on the retargeted clips of one robot.

Reads ``<retarget_dir>/<robot>/qpos/<clip_id>.npy`` ((T, nq) float64 at 50 Hz), trains
(resuming from the newest checkpoint when ``resume``), evaluates the policy and the open-loop
PD replay baseline on the training clips, and writes under ``<out_dir>/<robot>/``::

    policy.pt                 the teacher (actor weights, observation layout, sim config)
    checkpoints/model_<it>.pt every save_interval iterations (resume points)
    curves.csv, tb/           one row / scalar set per iteration
    config.yaml               the resolved teacher config
    report.json               clips, iterations, last curve row, evaluation (teacher vs PD)
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import TYPE_CHECKING

import yaml

from lla_tasks.config import to_mapping
from lla_tasks.errors import BadClipError, ConfigError
from lla_tasks.io.atomic import (
    atomic_write_json,
    atomic_write_text,
    json_safe,
    remove_stale_temporaries,
)
from lla_tasks.sim.config import SimConfig, TeacherConfig

if TYPE_CHECKING:
    from lla_tasks.sim.model import SimModel
    from lla_tasks.sim.reference import ReferenceMotion
    from lla_tasks.sim.teacher import TeacherPolicy

__all__ = ["TeacherConfig", "discover_clips", "load_clips", "evaluate", "run"]

log = logging.getLogger(__name__)


def discover_clips(cfg: TeacherConfig) -> list[tuple[str, Path]]:
    """``(clip_id, qpos path)`` of the clips to train on, sorted by id.

    Raises:
        ConfigError: no retargeted clips, or a requested clip id is missing.
    """
    qpos_dir = Path(cfg.retarget_dir) / cfg.robot / "qpos"
    available = {p.stem: p for p in sorted(qpos_dir.glob("*.npy")) if not p.name.startswith(".")}
    if not available:
        raise ConfigError(f"no retargeted clips under {qpos_dir} (run `lla retarget` first)")
    ids = list(cfg.clips) if cfg.clips else sorted(available)
    missing = [c for c in ids if c not in available]
    if missing:
        raise ConfigError(f"teacher.clips not retargeted for {cfg.robot}: {missing[:5]}")
    if cfg.max_clips:
        ids = ids[: cfg.max_clips]
    return [(c, available[c]) for c in ids]


def load_clips(sim: SimModel, items: list[tuple[str, Path]]
               ) -> tuple[list[ReferenceMotion], list[dict]]:
    """Load and validate clips as references; bad ones become quarantine rows."""
    from lla_tasks.sim.reference import load_reference

    refs, quarantined = [], []
    for clip_id, path in items:
        try:
            refs.append(load_reference(sim, path, clip_id))
        except BadClipError as exc:
            quarantined.append({"clip_id": clip_id, "path": str(path), "reason": exc.reason,
                                "detail": exc.detail})
    return refs, quarantined


def evaluate(policy: TeacherPolicy, sim: SimModel, cfg: SimConfig,
             refs: list[ReferenceMotion], threshold_mm: float, episodes: int, seed: int) -> dict:
    """Teacher vs open-loop PD replay on ``refs``: one deterministic episode per clip (frame 0,
    no randomisation) and ``episodes`` randomised ones in total, round-robin over the clips
    (domain randomisation as trained + reset noise, each with its own seed)."""
    from lla_tasks.sim.rollout import (
        PDReplay,
        PolicyController,
        rollout_clips,
        summarize,
        summarize_per_clip,
    )

    out: dict = {"threshold_mm": threshold_mm}
    jobs = [refs[i % len(refs)] for i in range(episodes)]
    for name, ctrl in (("teacher", PolicyController(policy)), ("pd_replay", PDReplay())):
        det = rollout_clips(sim, cfg, refs, ctrl, threshold_mm, seed=seed)
        out[name] = {"deterministic": summarize(det),
                     "per_clip": {r.clip_id: {"success": r.success, "reason": r.reason,
                                              "mpjpe_mm": round(r.mpjpe_mm, 2)} for r in det}}
        if jobs:
            rnd = rollout_clips(sim, cfg, jobs, ctrl, threshold_mm, batch_size=32,
                                randomize=True, seed=seed + 1)
            out[name]["randomized"] = summarize(rnd)
            out[name]["randomized_per_clip"] = summarize_per_clip(rnd)
    return out


def run(cfg: TeacherConfig) -> dict:
    """Run the whole stage; returns the report (also ``<out_dir>/<robot>/report.json``)."""
    from lla_tasks.sim.model import build_sim_model
    from lla_tasks.sim.teacher import load_policy, train_teacher

    t0 = time.perf_counter()
    items = discover_clips(cfg)  # fail fast before building anything
    out_dir = Path(cfg.out_dir) / cfg.robot
    out_dir.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(out_dir)
    atomic_write_text(out_dir / "config.yaml", yaml.safe_dump(to_mapping(cfg), sort_keys=False))
    sim = build_sim_model(cfg.sim)
    refs, quarantined = load_clips(sim, items)
    if not refs:
        raise ConfigError(f"every clip of {cfg.robot} is unusable: {quarantined[:3]}")
    train = train_teacher(cfg, [(r.clip_id, r.qpos) for r in refs], out_dir)
    report = {"robot": cfg.robot, "clips": len(refs), "clip_ids": [r.clip_id for r in refs],
              "quarantined": quarantined, **train}
    if cfg.eval_episodes:
        policy = load_policy(out_dir / "policy.pt")
        report["evaluation"] = evaluate(policy, sim, cfg.sim, refs, cfg.eval_threshold_mm,
                                        cfg.eval_episodes, cfg.seed)
    report["seconds"] = round(time.perf_counter() - t0, 1)
    atomic_write_json(out_dir / "report.json", json_safe(report))
    return report
