"""Motion sets: what a method produced for the evaluation prompts, as the evaluate stage reads it.

A *motion set* is the contract between the methods of the result tables (decode-then-track
baseline, LLA-SFT, LLA-GRPO, ablations) and the evaluate stage. Whoever runs a method writes,
with :func:`write_motion_set`::

    <root>/<robot>/samples.parquet            one row per generated-and-executed sample
    <root>/<robot>/qpos/<sample_id>.npy       (S, nq) float64 simulated robot qpos at ``fps``
                                              (root position m, root quaternion wxyz, joints
                                              rad), as long as the rollout survived
    <root>/<robot>/ref_qpos/<sample_id>.npy   (S', nq) float64 the kinematic motion the
                                              controller tracked, same rate (optional: without
                                              it MPJPE / E_vel / E_acc are not computed)
    <root>/<robot>/rollouts/<sample_id>.mcap  optional Foxglove rollout logs

``samples.parquet`` columns: ``sample_id`` str (file stem), ``clip_id`` str (the evaluation
clip whose caption was the prompt), ``sample`` int32 (0, 1, … for several samples per prompt;
repeat r uses sample r mod count), ``text`` str (the prompt), ``success`` bool (no fall /
termination and tracking within the threshold), ``fps`` float64 (qpos rate), ``controller``
str (teacher | student | …).

:func:`tracking_errors` gives the physics metrics of one sample (key-body FK of both qpos).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lla_tasks.errors import ConfigError
from lla_tasks.evaluate.metrics import (
    e_acc_mm_per_frame2,
    e_vel_mm_per_frame,
    mpjpe_mm,
    root_relative,
)
from lla_tasks.io.atomic import atomic_save_npy, atomic_write_parquet

__all__ = [
    "SAMPLES_TABLE",
    "SAMPLE_COLUMNS",
    "MotionSample",
    "motion_set_dir",
    "motion_set_exists",
    "write_motion_set",
    "read_motion_set",
    "key_body_positions",
    "tracking_errors",
]

SAMPLES_TABLE = "samples.parquet"
SAMPLE_COLUMNS: tuple[tuple[str, str], ...] = (
    ("sample_id", "string"), ("clip_id", "string"), ("sample", "int32"), ("text", "string"),
    ("success", "bool_"), ("fps", "float64"), ("controller", "string"),
)


@dataclass(frozen=True)
class MotionSample:
    """One executed sample of a method (see the module docstring for units)."""

    sample_id: str
    clip_id: str
    sample: int
    text: str
    success: bool
    fps: float
    controller: str
    qpos: np.ndarray
    """``(S, nq)`` simulated qpos."""
    ref_qpos: np.ndarray | None = None
    """``(S', nq)`` tracked kinematic reference, or None."""


def motion_set_dir(root: str | Path, robot: str) -> Path:
    return Path(root) / robot


def motion_set_exists(root: str | Path, robot: str) -> bool:
    """True when ``<root>/<robot>/samples.parquet`` exists."""
    return bool(str(root)) and (motion_set_dir(root, robot) / SAMPLES_TABLE).is_file()


def write_motion_set(root: str | Path, robot: str, samples: Sequence[MotionSample]) -> Path:
    """Write a motion set atomically (arrays first, the table last as the completion marker)."""
    import pyarrow as pa

    folder = motion_set_dir(root, robot)
    for s in samples:
        atomic_save_npy(folder / "qpos" / f"{s.sample_id}.npy", np.asarray(s.qpos, np.float64))
        if s.ref_qpos is not None:
            atomic_save_npy(folder / "ref_qpos" / f"{s.sample_id}.npy",
                            np.asarray(s.ref_qpos, np.float64))
    rows = sorted(samples, key=lambda s: s.sample_id)
    schema = pa.schema([(n, getattr(pa, t)()) for n, t in SAMPLE_COLUMNS])
    table = pa.Table.from_pydict({n: [getattr(s, n) for s in rows] for n, _ in SAMPLE_COLUMNS},
                                 schema=schema)
    out = folder / SAMPLES_TABLE
    atomic_write_parquet(out, table)
    return out


def read_motion_set(root: str | Path, robot: str) -> list[MotionSample]:
    """Read a motion set written by :func:`write_motion_set` (samples sorted by id).

    Raises:
        ConfigError: the table is missing, lacks a column, or names a missing qpos file.
    """
    import pyarrow.parquet as pq

    folder = motion_set_dir(root, robot)
    path = folder / SAMPLES_TABLE
    if not path.is_file():
        raise ConfigError(f"no motion set at {path}")
    data = pq.read_table(path).to_pydict()
    missing = [n for n, _ in SAMPLE_COLUMNS if n not in data]
    if missing:
        raise ConfigError(f"{path}: missing columns {missing}")
    out = []
    for i, sid in enumerate(data["sample_id"]):
        q = folder / "qpos" / f"{sid}.npy"
        if not q.is_file():
            raise ConfigError(f"{path}: sample {sid!r} has no {q}")
        r = folder / "ref_qpos" / f"{sid}.npy"
        out.append(MotionSample(
            sample_id=sid, clip_id=data["clip_id"][i], sample=int(data["sample"][i]),
            text=data["text"][i], success=bool(data["success"][i]), fps=float(data["fps"][i]),
            controller=data["controller"][i], qpos=np.load(q, allow_pickle=False),
            ref_qpos=np.load(r, allow_pickle=False) if r.is_file() else None,
        ))
    return sorted(out, key=lambda s: s.sample_id)


def key_body_positions(qpos: np.ndarray, robot: str, menagerie_root: str | None = None
                       ) -> np.ndarray:
    """World positions ``(S, K, 3)`` (m) of the robot's key bodies along ``qpos (S, nq)``."""
    from lla_tasks.evaluate.data import robot_model
    from lla_tasks.robots.geometry import body_poses
    from lla_tasks.robots.registry import get_robot

    model = robot_model(robot, menagerie_root)
    ids = [model.body(b).id for b in get_robot(robot).key_bodies]
    pos, _ = body_poses(model, np.asarray(qpos, np.float64), ids)
    return pos


def tracking_errors(qpos: np.ndarray, ref_qpos: np.ndarray, robot: str,
                    menagerie_root: str | None = None) -> dict[str, float]:
    """MPJPE (mm, root-relative), E_vel (mm/frame), E_acc (mm/frame²) of key bodies.

    Both trajectories are compared over their common first ``min(S, S')`` frames (a rollout
    that ended early is scored on what it executed), at their own frame rate.
    """
    n = min(len(qpos), len(ref_qpos))
    if n < 3:
        return {"mpjpe_mm": float("nan"), "e_vel_mm_per_frame": float("nan"),
                "e_acc_mm_per_frame2": float("nan"), "frames": float(n)}
    q, r = np.asarray(qpos[:n], np.float64), np.asarray(ref_qpos[:n], np.float64)
    p_sim = key_body_positions(q, robot, menagerie_root)  # (n, K, 3)
    p_ref = key_body_positions(r, robot, menagerie_root)
    return {
        "mpjpe_mm": mpjpe_mm(root_relative(p_sim, q[:, :3]), root_relative(p_ref, r[:, :3])),
        "e_vel_mm_per_frame": e_vel_mm_per_frame(p_sim, p_ref),
        "e_acc_mm_per_frame2": e_acc_mm_per_frame2(p_sim, p_ref),
        "frames": float(n),
    }
