"""Physics rollouts of motion tokens in a process pool (both cores work during a round).

Each worker builds the preferred executor once (:func:`lla_tasks.lla.command.make_executor`:
the token-driven student when present, else decode-then-track with the teacher, else a
kinematic replay) and turns a :class:`PhysicsJob` into a :class:`PhysicsOutcome`: the executed
and reference qpos, tracking errors against the reference (key-body MPJPE, E_vel, E_acc via
:func:`lla_tasks.evaluate.motion_set.tracking_errors`), the share of the reference executed
before a fall, and the executed motion's canonical robot features (φm's input for r_dist).
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import os
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["PhysicsJob", "PhysicsOutcome", "PhysicsPool", "execute_job", "init_worker"]

log = logging.getLogger(__name__)

MIN_FEATURE_FRAMES = 8
"""φm needs ≥ 8 feature frames (two stride-2 convolutions); shorter rollouts hold their last
pose."""


@dataclass(frozen=True)
class PhysicsJob:
    """One token sequence to execute."""

    index: int
    """Caller's index (results come back in job order anyway)."""
    tokens: np.ndarray  # (S, N) int64 motion token ids
    seed: int


@dataclass(frozen=True)
class PhysicsOutcome:
    """What a rollout gave (``error`` set = it could not be executed; other fields empty)."""

    index: int
    executor: str
    fell: bool
    coverage: float
    """Executed frames / reference frames, in [0, 1]."""
    mpjpe_mm: float
    e_vel: float
    """E_vel (mm/frame)."""
    e_acc: float
    """E_acc (mm/frame²)."""
    features: np.ndarray | None  # (T20, D) float32 robot features of the executed motion
    qpos: np.ndarray | None  # (T, nq) executed qpos at fps
    ref_qpos: np.ndarray | None  # (T_ref, nq) decoded reference at fps
    fps: float = 50.0
    error: str = ""

    @property
    def ok(self) -> bool:
        return not self.error


_STATE: dict[str, Any] = {}


def init_worker(command_cfg: dict, robot: str, threads: int = 1) -> None:
    """Build the executor of this process (pool initializer; also used in-process)."""
    import torch

    from lla_tasks.config import from_mapping
    from lla_tasks.lla.command import make_executor
    from lla_tasks.lla.config import CommandConfig

    if threads:
        torch.set_num_threads(threads)
    cfg = from_mapping(CommandConfig, command_cfg, "command (grpo physics)")
    if cfg.menagerie_root:
        os.environ["MENAGERIE_ROOT"] = str(cfg.menagerie_root)
    _STATE.update(executor=make_executor(cfg), robot=robot, menagerie=cfg.menagerie_root)


def execute_job(job: PhysicsJob) -> PhysicsOutcome:
    """Execute one job with this process's executor (see the module docstring)."""
    from lla_tasks.errors import BadClipError
    from lla_tasks.evaluate.data import qpos_to_features
    from lla_tasks.evaluate.motion_set import tracking_errors
    from lla_tasks.retarget.ik import IKFailedError

    ex, robot, root = _STATE["executor"], _STATE["robot"], _STATE["menagerie"]
    try:
        res = ex.execute_tokens(np.asarray(job.tokens, np.int64), robot, job.seed)
    except (BadClipError, IKFailedError, ValueError) as exc:
        return PhysicsOutcome(job.index, getattr(ex, "name", "?"), True, 0.0, float("nan"),
                              float("nan"), float("nan"), None, None, None,
                              error=f"{type(exc).__name__}: {exc}")
    qpos, ref = np.asarray(res.qpos, np.float64), np.asarray(res.reference_qpos, np.float64)
    err = tracking_errors(qpos, ref, robot, root)
    feats = qpos_to_features(qpos, robot, res.fps, 20.0, root)  # (T20, D)
    pad = max(0, MIN_FEATURE_FRAMES - len(feats))
    feats = np.concatenate([feats, np.repeat(feats[-1:], pad, axis=0)]).astype(np.float32)
    return PhysicsOutcome(job.index, res.executor, bool(res.fell),
                          min(1.0, len(qpos) / max(len(ref), 1)), err["mpjpe_mm"],
                          err["e_vel_mm_per_frame"], err["e_acc_mm_per_frame2"], feats, qpos,
                          ref, float(res.fps))


class PhysicsPool:
    """``workers`` spawned processes (0 = run in this process), each with its own executor.

    Args:
        command_cfg: A ``command`` params mapping (tokenizer, student, teacher folders).
        robot: Robot name.
        workers: Processes; 2 on the default 2-core machine.
    """

    def __init__(self, command_cfg: dict, robot: str, workers: int = 2) -> None:
        self.workers = workers
        self._pool = None
        if workers:
            ctx = mp.get_context("spawn")  # fresh interpreters: no forked torch/MuJoCo state
            self._pool = ctx.Pool(workers, initializer=init_worker,
                                  initargs=(command_cfg, robot, 1))
        else:
            init_worker(command_cfg, robot, 0)

    def run(self, jobs: Sequence[PhysicsJob]) -> list[PhysicsOutcome]:
        """Outcomes in job order."""
        if not jobs:
            return []
        if self._pool is None:
            return [execute_job(j) for j in jobs]
        return self._pool.map(execute_job, jobs, chunksize=1)

    def close(self) -> None:
        if self._pool is not None:
            self._pool.close()
            self._pool.join()
            self._pool = None

    def __enter__(self) -> PhysicsPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
