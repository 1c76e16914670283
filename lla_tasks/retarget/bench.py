"""``lla bench retarget``: retarget one BVH clip at its native rate, time it, report quality.

Timing covers the whole of :func:`~lla_tasks.retarget.retarget.retarget_motion` (targets, IK
on every input frame, resampling, floor lift, quality, features) in this one process, repeated
``repeats`` times on a robot context built once (its setup time is reported separately, as
GMR's figure excludes loading its model too). ``frames_per_s`` counts input frames.
"""

from __future__ import annotations

import hashlib
import statistics
import time
from pathlib import Path

import numpy as np

from lla_tasks.retarget.config import RetargetConfig
from lla_tasks.retarget.quality import clip_quality
from lla_tasks.retarget.retarget import retarget_motion, robot_context
from lla_tasks.robots.registry import get_robot

__all__ = ["bench_retarget"]


def bench_retarget(
    bvh_path: str | Path,
    robot: str = "unitree_g1",
    repeats: int = 3,
    cfg: RetargetConfig | None = None,
) -> dict:
    """Retarget ``bvh_path`` ``repeats`` times onto ``robot``; frames/s and quality as a dict.

    Returns:
        JSON-serialisable dict: ``frames_per_s`` (median), ``frames_per_s_range`` [min, max],
        ``frames_per_s_runs``, ``input_frames``, ``input_fps``, ``setup_s``, ``deterministic``
        (identical qpos bytes in every run), ``ik_iterations_mean``, ``quality`` (the
        :func:`~lla_tasks.retarget.quality.clip_quality` figures against the human stance) and
        ``stance_foot_height_median_cm_robot_stance`` (the same median with the robot-only
        stance of :func:`~lla_tasks.retarget.quality.stance_like`).
    """
    from lla_tasks.io.mocap_bvh import load_bvh_motion

    if repeats < 1:
        raise ValueError("repeats must be >= 1")
    cfg = cfg or RetargetConfig()
    motion = load_bvh_motion(bvh_path)
    t0 = time.perf_counter()
    ctx = robot_context(get_robot(robot), cfg.menagerie_root)
    setup = time.perf_counter() - t0
    seconds, digests = [], []
    result = None
    for _ in range(repeats):
        t = time.perf_counter()
        result = retarget_motion(motion.joints, motion.fps, ctx, cfg)
        seconds.append(time.perf_counter() - t)
        digests.append(hashlib.sha256(result.qpos_50hz.tobytes()).hexdigest())
    assert result is not None
    n = motion.num_frames
    rates = [n / s for s in seconds]
    robot_stance = clip_quality(
        ctx.model, ctx.spec, result.qpos_50hz, cfg.output_fps, geometry=ctx.skeleton.foot
    )["stance_foot_height_median_cm"]
    quality = {
        k: (round(v, 4) if isinstance(v, float) and np.isfinite(v) else v)
        for k, v in result.quality.items()
    }
    return {
        "clip": Path(bvh_path).name,
        "robot": robot,
        "input_frames": n,
        "input_fps": motion.fps,
        "repeats": repeats,
        "frames_per_s": round(statistics.median(rates), 1),
        "frames_per_s_range": [round(min(rates), 1), round(max(rates), 1)],
        "frames_per_s_runs": [round(r, 1) for r in rates],
        "setup_s": round(setup, 3),
        "deterministic": len(set(digests)) == 1,
        "qpos_sha256": digests[0],
        "ik_iterations_mean": round(result.info["ik_iterations_mean"], 3),
        "output_frames": int(len(result.qpos_50hz)),
        "feature_frames": int(len(result.features_20fps)),
        "quality": quality,
        "stance_foot_height_median_cm_robot_stance": round(float(robot_stance), 4),
    }
