"""``lla bench <stage>``: throughput figures as JSON (never timed tests).

Each benchmark repeats its measurement and reports the median and range, because these
machines are noisy; compare ratios measured in one run.
"""

from __future__ import annotations

import os
import statistics
import time
from argparse import Namespace
from collections.abc import Callable
from pathlib import Path

from lla_tasks.errors import ConfigError

__all__ = ["bench_ingest", "bench_retarget", "default_mocap_root", "timed_repeats"]


def default_mocap_root() -> Path:
    """``$LLA_SHARED_ROOT/mocap`` (default ``../shared/mocap``)."""
    return Path(os.environ.get("LLA_SHARED_ROOT", "../shared")) / "mocap"


def timed_repeats(fn: Callable[[], int], repeats: int) -> dict:
    """Run ``fn`` (returning a count of units) ``repeats`` times; units/s median and range."""
    rates = []
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        n = fn()
        rates.append(n / max(time.perf_counter() - t0, 1e-9))
    return {"median": statistics.median(rates), "min": min(rates), "max": max(rates),
            "repeats": len(rates)}


def bench_ingest(args: Namespace) -> dict:
    """BVH parsing (clips/s, frames/s) and HumanML3D feature extraction (clips/s, frames/s)."""
    import numpy as np

    from lla_tasks.io.mocap_bvh import load_bvh_motion
    from lla_tasks.motion.clip import resample_joints
    from lla_tasks.motion.humanml3d import joints_to_features

    bvh_dir = Path(args.data) if args.data else default_mocap_root() / "cmu_bvh"
    files = sorted(bvh_dir.glob("*.bvh"))
    if not files:
        raise ConfigError(f"no BVH files under {bvh_dir}; pass --data DIR")
    motions = [load_bvh_motion(f) for f in files]
    frames_src = sum(m.num_frames for m in motions)

    def parse() -> int:
        for f in files:
            load_bvh_motion(f)
        return len(files)

    clips20 = [resample_joints(m.joints, m.fps, 20.0) for m in motions]
    frames20 = sum(len(j) for j in clips20)

    def features() -> int:
        for j in clips20:
            joints_to_features(np.asarray(j))
        return len(clips20)

    parse_rate = timed_repeats(parse, args.repeats)
    feat_rate = timed_repeats(features, args.repeats)
    return {
        "stage": "ingest",
        "data": str(bvh_dir),
        "clips": len(files),
        "bvh_parse": {"clips_per_s": parse_rate["median"],
                      "frames_per_s": parse_rate["median"] * frames_src / len(files),
                      "clips_per_s_range": [parse_rate["min"], parse_rate["max"]],
                      "source_frames": frames_src},
        "features": {"clips_per_s": feat_rate["median"],
                     "frames_per_s": feat_rate["median"] * frames20 / len(clips20),
                     "clips_per_s_range": [feat_rate["min"], feat_rate["max"]],
                     "frames_20fps": frames20},
        "repeats": args.repeats,
    }


def bench_retarget(args: Namespace) -> dict:
    """Retargeting frames/s at the clip's native rate on one process, plus its quality."""
    from lla_tasks.retarget.bench import bench_retarget as _bench

    clip = Path(args.data) if args.data else default_mocap_root() / "cmu_bvh" / "131_01.bvh"
    if not clip.exists():
        raise ConfigError(f"{clip} not found; pass --data FILE.bvh")
    return _bench(clip, robot=args.robot, repeats=args.repeats)
