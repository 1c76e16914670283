"""MCAP rollout logs: they read back, decode with the Foxglove schemas, hold every body."""

from __future__ import annotations

import os

import numpy as np
import pytest
from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.JointStates_pb2 import JointStates
from mcap.reader import make_reader

from lla_tasks.sim.config import SimConfig
from lla_tasks.sim.inspect import export_mp4, format_summary, read_trajectories, summarize_mcap
from lla_tasks.sim.mcap_log import REF_PREFIX, write_rollout_mcap
from lla_tasks.sim.model import build_sim_model
from lla_tasks.sim.reference import ReferenceMotion, arm_wave_qpos
from lla_tasks.sim.rollout import PDReplay, rollout_clips

META = {"clip_id": "wave", "text": "a person waves both arms", "robot": "unitree_g1",
        "controller": "pd_replay", "success": False, "reason": "end_effector_height",
        "mpjpe_mm": 42.5, "steps": 30}


@pytest.fixture(scope="module")
def rollout(menagerie_root, tmp_path_factory):
    sim = build_sim_model(SimConfig())
    ref = ReferenceMotion.from_qpos(sim, arm_wave_qpos(sim, 0.6), 50.0, "wave")
    res = rollout_clips(sim, SimConfig(), [ref], PDReplay(), 100.0, record=["wave"])[0]
    path = write_rollout_mcap(tmp_path_factory.mktemp("mcap") / "wave.mcap", sim, res.record, META)
    return sim, res, path


def test_mcap_decodes_with_foxglove_schemas_and_has_every_body(rollout) -> None:
    """Every /tf and /reference/tf message decodes as foxglove.FrameTransforms and names each
    robot body (the reference's prefixed ``ref/``)."""
    sim, res, path = rollout
    bodies = set(sim.body_names())
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        for schema, channel, message in reader.iter_messages(topics=["/tf", "/reference/tf"]):
            assert schema.name == "foxglove.FrameTransforms" and schema.encoding == "protobuf"
            frames = {t.child_frame_id for t in FrameTransforms.FromString(message.data).transforms}
            want = bodies if channel.topic == "/tf" else {REF_PREFIX + b for b in bodies}
            assert frames == want


def test_joint_states_carry_torques_and_targets(rollout) -> None:
    """/joint_states has angle, velocity and torque per joint; /joint_targets the PD targets."""
    sim, res, path = rollout
    with open(path, "rb") as fh:
        msgs = {c.topic: JointStates.FromString(m.data)
                for _, c, m in make_reader(fh).iter_messages(topics=["/joint_states",
                                                                    "/joint_targets"])}
    js = msgs["/joint_states"].joints
    assert [j.name for j in js] == list(sim.joint_names)
    assert all(j.HasField("effort") and j.HasField("velocity") for j in js)
    assert len(msgs["/joint_targets"].joints) == sim.num_joints


def test_root_transform_matches_simulated_pose(rollout) -> None:
    """The world → root transform of step s is the simulated root position of step s."""
    sim, res, path = rollout
    traj = read_trajectories(path)
    np.testing.assert_allclose(traj["robot"][:, :3], res.record.body_pos[:, sim.root_body - 1],
                               atol=1e-6)
    assert traj["robot"].shape == (len(res.record.time), 7 + sim.num_joints)


def test_inspect_summary_counts_topics_and_gives_verdict(rollout) -> None:
    """The summary lists the six topics with one message per step and the episode verdict."""
    _, res, path = rollout
    s = summarize_mcap(path)
    steps = len(res.record.time)
    assert s["topics"]["/tf"]["messages"] == steps and s["topics"]["/episode"]["messages"] == 1
    assert s["topics"]["/tf"]["frames"] == 30
    assert s["duration_s"] == pytest.approx((steps - 1) * 0.02)
    assert s["verdict"].startswith("FAILED (end_effector_height)")
    assert "verdict:" in format_summary(s) and "a person waves both arms" in format_summary(s)


@pytest.mark.slow
def test_mp4_export_writes_frames(rollout, tmp_path) -> None:
    """The mp4 export renders robot and ghost to a playable file (EGL offscreen)."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    import cv2

    _, _, path = rollout
    out = export_mp4(path, tmp_path / "wave.mp4", width=96, height=72, stride=10)
    cap = cv2.VideoCapture(str(out))
    ok, frame = cap.read()
    assert ok and frame.shape == (72, 96, 3)
