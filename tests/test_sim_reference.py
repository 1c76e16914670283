"""Reference motions: cached kinematics, finite-difference velocities, validation."""

from __future__ import annotations

import numpy as np
import pytest

from lla_tasks.errors import BadClipError
from lla_tasks.sim.config import SimConfig
from lla_tasks.sim.model import build_sim_model
from lla_tasks.sim.quat import quat_from_axis_angle, quat_mul, quat_rotate
from lla_tasks.sim.reference import (
    ReferenceMotion,
    arm_wave_qpos,
    falling_qpos,
    resample_qpos,
    standing_qpos,
)


@pytest.fixture(scope="module")
def sim(menagerie_root):
    return build_sim_model(SimConfig())


def _spinning(sim, rate: float, speed: float, seconds: float = 1.0) -> np.ndarray:
    """Nominal pose yawing at ``rate`` rad/s while translating along x at ``speed`` m/s."""
    qpos = standing_qpos(sim, seconds)
    t = np.arange(len(qpos)) / 50.0
    qpos[:, 0] += speed * t
    qpos[:, 3:7] = quat_from_axis_angle(np.array([0.0, 0.0, 1.0]), rate * t)
    return qpos


def test_root_velocities_of_uniform_motion(sim) -> None:
    """A root yawing at 1 rad/s and moving at 0.5 m/s has exactly those reference velocities."""
    ref = ReferenceMotion.from_qpos(sim, _spinning(sim, 1.0, 0.5), 50.0)
    r = ref.root_index
    np.testing.assert_allclose(ref.body_ang_vel[:, r], [[0, 0, 1.0]] * ref.num_frames, atol=1e-6)
    np.testing.assert_allclose(ref.body_lin_vel[:, r], [[0.5, 0, 0]] * ref.num_frames, atol=1e-6)


def test_body_velocity_includes_rotation_lever_arm(sim) -> None:
    """A body at lever arm p from a yawing root moves at ω × p (rigid rotation)."""
    ref = ReferenceMotion.from_qpos(sim, _spinning(sim, 1.0, 0.0), 50.0)
    k, r, t = sim.tracked_names.index("left_wrist_yaw_link"), ref.root_index, 25
    arm = ref.body_pos[t, k] - ref.body_pos[t, r]
    expected = np.cross([0.0, 0.0, 1.0], arm)
    np.testing.assert_allclose(ref.body_lin_vel[t, k], expected, atol=2e-3)


def test_qvel_has_root_angular_velocity_in_root_frame(sim) -> None:
    """MuJoCo's free-joint angular velocity is in the root frame: a pitched root spinning
    about world z reports the rotated axis."""
    qpos = _spinning(sim, 1.0, 0.0)
    tilt = quat_from_axis_angle(np.array([0.0, 1.0, 0.0]), 0.5)
    qpos[:, 3:7] = quat_mul(qpos[:, 3:7], tilt)
    ref = ReferenceMotion.from_qpos(sim, qpos, 50.0)
    t = 10
    local = quat_rotate(qpos[t, 3:7] * np.array([1, -1, -1, -1]), np.array([0.0, 0.0, 1.0]))
    np.testing.assert_allclose(ref.qvel(t)[3:6], local, atol=1e-6)


def test_wrong_width_is_a_bad_clip(sim) -> None:
    """A qpos of the wrong width is rejected with reason ``qpos_shape``."""
    with pytest.raises(BadClipError, match="qpos_shape"):
        ReferenceMotion.from_qpos(sim, np.zeros((10, 7)), 50.0)


def test_nan_qpos_is_a_bad_clip(sim) -> None:
    """Non-finite values are rejected with reason ``nan_values``."""
    qpos = standing_qpos(sim, 1.0)
    qpos[3, 10] = np.nan
    with pytest.raises(BadClipError, match="nan_values"):
        ReferenceMotion.from_qpos(sim, qpos, 50.0)


def test_resampling_keeps_span_and_endpoints(sim) -> None:
    """30 → 50 Hz resampling keeps the first and last frames and the duration."""
    qpos = arm_wave_qpos(sim, 2.0, fps=30.0)
    out = resample_qpos(qpos, 30.0, 50.0)
    assert len(out) == 101
    np.testing.assert_allclose(out[0], qpos[0])
    np.testing.assert_allclose(out[-1], qpos[-1], atol=1e-9)


def test_falling_reference_ends_lying(sim) -> None:
    """The synthetic fall ends with the torso pitched 90° and the pelvis near the floor."""
    ref = ReferenceMotion.from_qpos(sim, falling_qpos(sim), 50.0)
    z_axis = quat_rotate(ref.body_quat[-1, sim.anchor_index], np.array([0.0, 0.0, 1.0]))
    assert abs(z_axis[2]) < 1e-6
    assert ref.body_pos[-1, ref.root_index, 2] < 0.3
