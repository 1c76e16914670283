"""``lla inspect FILE.mcap``: summarise a rollout log and optionally export an mp4.

``summarize_mcap`` reads the file with the mcap reader, decodes the first message of every
protobuf channel with its ``foxglove_schemas_protobuf`` class (a check that the schemas
decode), and reports topics (schema, message count), the time span, frame counts per
transform message and the episode verdict (the ``episode`` metadata record).

``export_mp4`` rebuilds the robot's qpos from ``/tf`` (root pose) and ``/joint_states``
(angles), and the ghost's from ``/reference/tf`` and ``/reference/joint_states``, then renders
both with MuJoCo's offscreen renderer (``MUJOCO_GL=egl``) — the ghost translucent blue — and
writes an mp4 with OpenCV.
"""

from __future__ import annotations

import importlib
from collections import defaultdict
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from mcap.reader import make_reader

from lla_tasks.errors import LlaError

if TYPE_CHECKING:
    from lla_tasks.sim.model import SimModel

__all__ = ["summarize_mcap", "format_summary", "read_trajectories", "export_mp4"]


def _message_class(schema_name: str) -> type | None:
    """The foxglove protobuf class of a schema name like ``foxglove.FrameTransforms``."""
    if not schema_name.startswith("foxglove."):
        return None
    short = schema_name.split(".", 1)[1]
    module = importlib.import_module(f"foxglove_schemas_protobuf.{short}_pb2")
    return getattr(module, short)


def summarize_mcap(path: str | Path) -> dict:
    """Topics, counts, time span, decoded-schema check and episode verdict of a rollout MCAP.

    Raises:
        LlaError: the file is missing or not a readable MCAP.
    """
    path = Path(path)
    if not path.is_file():
        raise LlaError(f"{path}: no such file")
    topics: dict[str, dict] = {}
    t_min, t_max, frames = None, None, defaultdict(set)
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        if summary is None:
            raise LlaError(f"{path}: no MCAP summary section (file truncated?)")
        for schema, channel, message in reader.iter_messages():
            info = topics.setdefault(channel.topic, {
                "schema": schema.name if schema else "", "encoding": channel.message_encoding,
                "messages": 0, "decoded": None})
            info["messages"] += 1
            t_min = message.log_time if t_min is None else min(t_min, message.log_time)
            t_max = message.log_time if t_max is None else max(t_max, message.log_time)
            cls = _message_class(info["schema"])
            if cls is not None and info["decoded"] is None:
                msg = cls.FromString(message.data)
                info["decoded"] = True
                if hasattr(msg, "transforms"):
                    frames[channel.topic] = {t.child_frame_id for t in msg.transforms}
        fh.seek(0)
        episode = {m.name: dict(m.metadata) for m in make_reader(fh).iter_metadata()}
    for topic, names in frames.items():
        topics[topic]["frames"] = len(names)
    ep = episode.get("episode", {})
    return {
        "file": str(path), "topics": dict(sorted(topics.items())),
        "messages": sum(t["messages"] for t in topics.values()),
        "start_s": (t_min or 0) / 1e9, "end_s": (t_max or 0) / 1e9,
        "duration_s": ((t_max or 0) - (t_min or 0)) / 1e9,
        "episode": ep, "verdict": _verdict(ep),
    }


def _verdict(ep: dict) -> str:
    if not ep:
        return "unknown (no episode metadata)"
    ok = ep.get("success") == "True"
    mpjpe = ep.get("mpjpe_mm", "?")
    try:
        mpjpe = f"{float(mpjpe):.1f}"
    except ValueError:
        pass
    head = "SUCCESS" if ok else f"FAILED ({ep.get('reason', '?')})"
    return f"{head}: clip {ep.get('clip_id', '?')}, MPJPE {mpjpe} mm, {ep.get('steps', '?')} steps"


def format_summary(s: dict) -> str:
    """A human-readable multi-line rendering of ``summarize_mcap``'s result."""
    lines = [f"{s['file']}: {s['messages']} messages, {s['duration_s']:.2f} s "
             f"({s['start_s']:.2f} → {s['end_s']:.2f})"]
    for topic, t in s["topics"].items():
        extra = f", {t['frames']} frames" if "frames" in t else ""
        lines.append(f"  {topic:<26} {t['schema']:<26} {t['messages']:>6} msgs{extra}")
    ep = s["episode"]
    if ep.get("text"):
        lines.append(f"  text: {ep['text']}")
    lines.append(f"  verdict: {s['verdict']}")
    return "\n".join(lines)


def read_trajectories(path: str | Path) -> dict:
    """Robot and reference root poses and joint angles per step, plus the episode metadata.

    Returns:
        ``{"robot": (S, 7 + nj) qpos-like, "reference": (S, 7 + nj), "joint_names": [...],
        "root": root frame name, "episode": {...}}``.
    """
    from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
    from foxglove_schemas_protobuf.JointStates_pb2 import JointStates

    roots: dict[str, list] = {"/tf": [], "/reference/tf": []}
    joints: dict[str, list] = {"/joint_states": [], "/reference/joint_states": []}
    names: list[str] = []
    root_name = ""
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        for _, channel, message in reader.iter_messages(topics=[*roots, *joints]):
            if channel.topic in roots:
                tf = next(t for t in FrameTransforms.FromString(message.data).transforms
                          if t.parent_frame_id == "world")
                root_name = root_name or tf.child_frame_id
                r, p = tf.rotation, tf.translation
                roots[channel.topic].append([p.x, p.y, p.z, r.w, r.x, r.y, r.z])
            else:
                js = JointStates.FromString(message.data).joints
                names = names or [j.name for j in js]
                joints[channel.topic].append([j.position for j in js])
        fh.seek(0)
        meta = {m.name: dict(m.metadata) for m in make_reader(fh).iter_metadata()}
    robot = np.hstack([np.asarray(roots["/tf"]), np.asarray(joints["/joint_states"])])
    ref = np.hstack([np.asarray(roots["/reference/tf"]),
                     np.asarray(joints["/reference/joint_states"])])
    return {"robot": robot, "reference": ref, "joint_names": names, "root": root_name,
            "episode": meta.get("episode", {})}


def _qpos(sim: SimModel, row: np.ndarray, names: list[str]) -> np.ndarray:
    qpos = sim.nominal_qpos.copy()
    qpos[:7] = row[:7]
    index = {n: k for k, n in enumerate(sim.joint_names)}
    for k, n in enumerate(names):
        qpos[sim.qpos_adr[index[n]]] = row[7 + k]
    return qpos


def export_mp4(path: str | Path, out: str | Path, width: int = 480, height: int = 360,
               stride: int = 2, robot: str | None = None) -> Path:
    """Render the rollout (robot + translucent ghost) to an mp4 at ``50 / stride`` fps.

    Args:
        path: Rollout MCAP.
        out: Output mp4 path.
        width, height: Frame size (pixels).
        stride: Render every ``stride``-th control step.
        robot: Robot name (default: the file's episode metadata).
    """
    import cv2
    import mujoco

    from lla_tasks.sim.config import SimConfig
    from lla_tasks.sim.model import build_sim_model

    traj = read_trajectories(path)
    name = robot or traj["episode"].get("robot", "unitree_g1")
    sim = build_sim_model(SimConfig(robot=name))
    model = sim.model
    data, ghost = mujoco.MjData(model), mujoco.MjData(model)
    renderer = mujoco.Renderer(model, height=height, width=width)
    cam = mujoco.MjvCamera()
    cam.distance, cam.azimuth, cam.elevation = 3.0, 135.0, -15.0
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fps = max(1.0, 1.0 / sim.control_dt / stride)
    writer = cv2.VideoWriter(str(out), cv2.VideoWriter_fourcc(*"mp4v"), fps, (width, height))
    try:
        for s in range(0, len(traj["robot"]), stride):
            data.qpos[:] = _qpos(sim, traj["robot"][s], traj["joint_names"])
            ghost.qpos[:] = _qpos(sim, traj["reference"][s], traj["joint_names"])
            mujoco.mj_kinematics(model, data)
            mujoco.mj_kinematics(model, ghost)
            cam.lookat[:] = data.qpos[:3]
            renderer.update_scene(data, cam)
            n0 = renderer.scene.ngeom
            mujoco.mjv_addGeoms(model, ghost, mujoco.MjvOption(), mujoco.MjvPerturb(),
                                mujoco.mjtCatBit.mjCAT_DYNAMIC, renderer.scene)
            for g in range(n0, renderer.scene.ngeom):
                renderer.scene.geoms[g].rgba[:] = (0.3, 0.6, 1.0, 0.35)
            writer.write(cv2.cvtColor(renderer.render(), cv2.COLOR_RGB2BGR))
    finally:
        writer.release()
        renderer.close()
    return out
