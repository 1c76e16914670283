"""MCAP rollout logs with Foxglove protobuf schemas.

Channels (protobuf messages of ``foxglove_schemas_protobuf``; one message per control step,
log time = seconds from the episode start in nanoseconds):

- ``/tf`` — ``foxglove.FrameTransforms``: ``world → <root body>`` and ``parent → child`` for
  every other body of the simulated robot (frames named after the MuJoCo bodies);
- ``/reference/tf`` — the same for the reference (the ghost), child frames prefixed ``ref/``;
- ``/joint_states`` — ``foxglove.JointStates``: angle (rad), velocity (rad/s), effort =
  actuator torque (N·m) of every actuated joint;
- ``/joint_targets`` — ``foxglove.JointStates``: PD target angles (rad);
- ``/reference/joint_states`` — ``foxglove.JointStates``: reference angles (rad);
- ``/episode`` — one JSON message at the end: clip, text, robot, controller, success, reason,
  MPJPE (mm), steps. The same fields are the file's ``episode`` metadata record.

Translations in metres, rotations as unit quaternions (Foxglove's x, y, z, w field order);
world Z-up.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.JointState_pb2 import JointState
from foxglove_schemas_protobuf.JointStates_pb2 import JointStates
from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
from google.protobuf import descriptor_pb2
from google.protobuf.timestamp_pb2 import Timestamp
from mcap.writer import Writer

from lla_tasks.io.atomic import atomic_path
from lla_tasks.sim.model import SimModel
from lla_tasks.sim.quat import quat_conj, quat_mul, quat_rotate_inv
from lla_tasks.sim.reference import forward_kinematics
from lla_tasks.sim.rollout import EpisodeRecord

__all__ = ["TOPICS", "REF_PREFIX", "file_descriptor_set", "local_transforms", "write_rollout_mcap"]

REF_PREFIX = "ref/"
"""Prefix of the reference (ghost) frame names."""

TOPICS: dict[str, str] = {
    "/tf": "foxglove.FrameTransforms",
    "/reference/tf": "foxglove.FrameTransforms",
    "/joint_states": "foxglove.JointStates",
    "/joint_targets": "foxglove.JointStates",
    "/reference/joint_states": "foxglove.JointStates",
    "/episode": "lla.Episode",
}
"""Topic → schema name."""


def file_descriptor_set(message_class: type) -> bytes:
    """The serialized ``FileDescriptorSet`` of a protobuf message and its dependencies (the
    MCAP ``protobuf`` schema encoding)."""
    fds = descriptor_pb2.FileDescriptorSet()
    seen: set[str] = set()

    def add(fd: Any) -> None:
        if fd.name in seen:
            return
        seen.add(fd.name)
        for dep in fd.dependencies:
            add(dep)
        fd.CopyToProto(fds.file.add())

    add(message_class.DESCRIPTOR.file)
    return fds.SerializeToString()


def local_transforms(sim: SimModel, pos: np.ndarray, quat: np.ndarray
                     ) -> tuple[list[str], np.ndarray, np.ndarray]:
    """Parent-relative poses of every body from world poses.

    Args:
        sim: The model (body tree).
        pos, quat: ``(S, nbody−1, 3)`` and ``(S, nbody−1, 4)`` world poses of bodies 1….

    Returns:
        Parent frame names (``world`` for bodies attached to the world) and the ``(S, nbody−1,
        3)`` translations / ``(S, nbody−1, 4)`` rotations (wxyz) of each body in its parent.
    """
    model = sim.model
    parent = model.body_parentid[1:] - 1  # index into bodies 1… (−1 = world)
    names = ["world" if p < 0 else model.body(int(p) + 1).name for p in parent]
    ppos = np.where((parent >= 0)[None, :, None], pos[:, np.maximum(parent, 0)], 0.0)
    pquat = np.where((parent >= 0)[None, :, None], quat[:, np.maximum(parent, 0)],
                     np.array([1.0, 0.0, 0.0, 0.0]))
    t = quat_rotate_inv(pquat, pos - ppos)
    q = quat_mul(quat_conj(pquat), quat)
    return names, t, q


def _stamp(seconds: float) -> Timestamp:
    ns = int(round(seconds * 1e9))
    return Timestamp(seconds=ns // 1_000_000_000, nanos=ns % 1_000_000_000)


def _tf_message(stamp: Timestamp, parents: list[str], children: list[str], t: np.ndarray,
                q: np.ndarray) -> bytes:
    msg = FrameTransforms()
    for k, child in enumerate(children):
        msg.transforms.append(FrameTransform(
            timestamp=stamp, parent_frame_id=parents[k], child_frame_id=child,
            translation=Vector3(x=float(t[k, 0]), y=float(t[k, 1]), z=float(t[k, 2])),
            rotation=Quaternion(x=float(q[k, 1]), y=float(q[k, 2]), z=float(q[k, 3]),
                                w=float(q[k, 0]))))
    return msg.SerializeToString()


def _joint_message(stamp: Timestamp, names: tuple[str, ...], position: np.ndarray,
                   velocity: np.ndarray | None = None, effort: np.ndarray | None = None) -> bytes:
    msg = JointStates(timestamp=stamp)
    for k, name in enumerate(names):
        js = JointState(name=name)
        if np.isfinite(position[k]):
            js.position = float(position[k])
        if velocity is not None:
            js.velocity = float(velocity[k])
        if effort is not None:
            js.effort = float(effort[k])
        msg.joints.append(js)
    return msg.SerializeToString()


def _register(writer: Writer) -> dict[str, int]:
    schema_ids = {}
    for cls in (FrameTransforms, JointStates):
        name = cls.DESCRIPTOR.full_name
        schema_ids[name] = writer.register_schema(name, "protobuf", file_descriptor_set(cls))
    episode_schema = {"type": "object", "title": "lla.Episode"}
    schema_ids["lla.Episode"] = writer.register_schema(
        "lla.Episode", "jsonschema", json.dumps(episode_schema).encode())
    return {topic: writer.register_channel(topic, "json" if schema == "lla.Episode" else
                                           "protobuf", schema_ids[schema])
            for topic, schema in TOPICS.items()}


def write_rollout_mcap(path: str | Path, sim: SimModel, record: EpisodeRecord, meta: dict) -> Path:
    """Write one rollout as MCAP (atomically).

    Args:
        path: Output ``.mcap`` file.
        sim: The model the rollout ran on (body tree, joint names).
        record: The recorded episode.
        meta: Episode metadata (clip_id, text, robot, controller, success, reason, mpjpe_mm, …);
            values are stored as strings in the metadata record and as JSON on ``/episode``.
    """
    path = Path(path)
    ref_pos, ref_quat = forward_kinematics(sim, record.ref_qpos)  # (S, nbody-1, ·)
    parents, rt, rq = local_transforms(sim, record.body_pos, record.body_quat)
    _, gt, gq = local_transforms(sim, ref_pos, ref_quat)
    children = sim.body_names()
    ref_parents = [p if p == "world" else REF_PREFIX + p for p in parents]
    ref_children = [REF_PREFIX + c for c in children]
    ref_joints = record.ref_qpos[:, sim.qpos_adr]
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        writer = Writer(fh)
        writer.start(profile="", library="lla_tasks.sim.mcap_log")
        ch = _register(writer)
        for s, t in enumerate(record.time):
            stamp, ns = _stamp(float(t)), int(round(float(t) * 1e9))
            msgs = {
                "/tf": _tf_message(stamp, parents, children, rt[s], rq[s]),
                "/reference/tf": _tf_message(stamp, ref_parents, ref_children, gt[s], gq[s]),
                "/joint_states": _joint_message(stamp, sim.joint_names, record.joint_pos[s],
                                                record.joint_vel[s], record.joint_torque[s]),
                "/joint_targets": _joint_message(stamp, sim.joint_names, record.joint_target[s]),
                "/reference/joint_states": _joint_message(stamp, sim.joint_names, ref_joints[s]),
            }
            for topic, data in msgs.items():
                writer.add_message(ch[topic], log_time=ns, data=data, publish_time=ns, sequence=s)
        end = int(round(float(record.time[-1]) * 1e9))
        info = {k: (v.item() if isinstance(v, np.generic) else v) for k, v in meta.items()}
        writer.add_message(ch["/episode"], log_time=end, publish_time=end,
                           data=json.dumps(info, sort_keys=True).encode())
        writer.add_metadata("episode", {k: str(v) for k, v in info.items()})
        writer.finish()
    return path
