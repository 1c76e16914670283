"""``lla bench render``: rendered frames/s on the CPU (MuJoCo off-screen, software GL).

Measures the steady-state frame loop (pose + scene update + render + read-back) of the human
capsule skeleton and of the robot (visual meshes and collision geoms), after a warm-up that
builds the scene and its GL context; the one-time set-up is reported separately. The machines
are shared and noisy: the median of ``repeats`` and the load average are reported.
"""

from __future__ import annotations

import os
import time
from argparse import Namespace
from pathlib import Path

import numpy as np

from lla_tasks.bench import timed_repeats

__all__ = ["bench_render", "bench_render_cli", "demo_human_clip", "demo_robot_qpos"]


def demo_human_clip(ingest_dir: str | Path | None = None) -> tuple[np.ndarray, float, str]:
    """Joints ``(T, 22, 3)`` (m, 20 fps), height (m) and a name: the first clip of an ingest
    folder, or else the first embedded synthetic clip."""
    if ingest_dir is not None and (Path(ingest_dir) / "clips.parquet").exists():
        from lla_tasks.io.clip_store import load_clip_joints, read_clip_table

        rec = sorted(read_clip_table(Path(ingest_dir)), key=lambda r: r.clip_id)[0]
        return load_clip_joints(Path(ingest_dir), rec.clip_id), rec.height_m, rec.clip_id
    from lla_tasks.motion.synthetic import SyntheticConfig, generate_clip, synthetic_specs

    spec = synthetic_specs(SyntheticConfig(num_clips=1))[0]
    return generate_clip(spec).joints, spec.height_m, spec.clip_id


def demo_robot_qpos(robot: str, frames: int, menagerie_root: str | None = None) -> np.ndarray:
    """``(frames, nq)`` 50 Hz qpos: the nominal pose walking forward at 0.5 m/s while every
    hinge swings ±0.3 rad around its nominal angle (so every link moves)."""
    from lla_tasks.robots import get_robot, load_robot_model, nominal_qpos

    spec = get_robot(robot)
    q0 = nominal_qpos(load_robot_model(spec, menagerie_root=menagerie_root), spec)
    t = np.arange(frames) / 50.0  # (T,) s
    q = np.tile(q0, (frames, 1))  # (T, nq)
    q[:, 0] += 0.5 * t
    phase = np.arange(q.shape[1] - 7)
    q[:, 7:] += 0.3 * np.sin(2 * np.pi * 0.8 * t[:, None] + phase[None, :])
    return q


def bench_render(ingest_dir: str | Path | None = None, robot: str = "unitree_g1",
                 width: int = 320, height: int = 240, frames: int = 40, repeats: int = 3,
                 menagerie_root: str | None = None) -> dict:
    """Frames/s of the human and robot frame loops at ``width × height``.

    Args:
        ingest_dir: Take the human clip from here (first clip), else a synthetic clip.
        robot: Registered robot to render.
        width, height: Image size (pixels).
        frames: Frames per measurement.
        repeats: Measurements per subject (median and range reported).
        menagerie_root: Robot model folder (``None`` = ``MENAGERIE_ROOT`` or the package cache).
    """
    from lla_tasks.render.scene import gl_backend, render_human_frames, render_robot_frames

    joints, height_m, name = demo_human_clip(ingest_dir)
    joints = np.concatenate([joints] * (frames // len(joints) + 1))[:frames]
    qpos = demo_robot_qpos(robot, int(np.ceil(frames / 20.0 * 50.0)) + 1, menagerie_root)
    times = np.arange(frames) / 20.0

    def human() -> int:
        return len(render_human_frames(joints, 20.0, height_m, width, height))

    def robot_run(meshes: bool) -> int:
        return len(render_robot_frames(robot, qpos, 50.0, times, width, height, meshes=meshes,
                                       menagerie_root=menagerie_root))

    setup = {}
    for key, fn in (("human", human), ("robot_meshes", lambda: robot_run(True)),
                    ("robot_collision", lambda: robot_run(False))):
        t0 = time.perf_counter()
        fn()  # warm-up: builds the scene and its GL context once per thread
        setup[key] = time.perf_counter() - t0
    out = {"stage": "render", "gl_backend": gl_backend(), "size": [width, height],
           "frames_per_measurement": frames, "human_clip": name, "robot": robot,
           "cpu_count": os.cpu_count(), "load_avg_1min": round(os.getloadavg()[0], 2),
           "first_call_s": {k: round(v, 3) for k, v in setup.items()}}
    for key, fn in (("human", human), ("robot_meshes", lambda: robot_run(True)),
                    ("robot_collision", lambda: robot_run(False))):
        rate = timed_repeats(fn, repeats)
        out[key] = {"frames_per_s": round(rate["median"], 2),
                    "range": [round(rate["min"], 2), round(rate["max"], 2)],
                    "repeats": rate["repeats"]}
    return out


def bench_render_cli(args: Namespace) -> dict:
    """Entry of ``lla bench render`` (``--data`` = an ingest folder, ``--robot``, ``--repeats``)."""
    data = args.data or ("data/ingest" if Path("data/ingest/clips.parquet").exists() else None)
    return bench_render(data, robot=args.robot, repeats=args.repeats,
                        menagerie_root=os.environ.get("MENAGERIE_ROOT"))
