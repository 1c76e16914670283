"""Tests of the HumanML3D 263-d features against HumanML3D's own output and analytic motions."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from lla_tasks.motion import humanml3d as hml
from lla_tasks.motion import rotations as rot
from lla_tasks.motion.skeleton import PARENTS, yup_to_zup

FPS = 20.0

# A standing SMPL-22 rest pose, Z-up metres (x forward, y left, z up), facing +x.
REST_ZUP = np.array(
    [
        [0.00, 0.00, 0.93],  # pelvis
        [0.00, 0.09, 0.85],  # left_hip
        [0.00, -0.09, 0.85],  # right_hip
        [-0.01, 0.00, 1.05],  # spine1
        [0.01, 0.10, 0.48],  # left_knee
        [0.01, -0.10, 0.48],  # right_knee
        [0.00, 0.00, 1.18],  # spine2
        [-0.03, 0.11, 0.08],  # left_ankle
        [-0.03, -0.11, 0.08],  # right_ankle
        [0.01, 0.00, 1.24],  # spine3
        [0.10, 0.12, 0.02],  # left_foot
        [0.10, -0.12, 0.02],  # right_foot
        [0.00, 0.00, 1.45],  # neck
        [0.00, 0.08, 1.38],  # left_collar
        [0.00, -0.08, 1.38],  # right_collar
        [0.04, 0.00, 1.55],  # head
        [0.00, 0.18, 1.40],  # left_shoulder
        [0.00, -0.18, 1.40],  # right_shoulder
        [0.00, 0.20, 1.12],  # left_elbow
        [0.00, -0.20, 1.12],  # right_elbow
        [0.02, 0.21, 0.88],  # left_wrist
        [0.02, -0.21, 0.88],  # right_wrist
    ]
)  # (22, 3)

# Golden-sample tolerances per block (max abs error). Measured: root_rot_vel 1.3e-7,
# root_lin_vel 4.1e-8, root_y 0, ric 2.1e-7, rot6d 7.7e-6, local_vel 3.4e-7, contacts 0.
# rot6d is looser only because the golden joints are float32: perturbing them by 1e-7 m
# already moves the wrist's 6D rotation by ~2e-5 (short bones, errors compound down the arm).
GOLDEN_TOL = {
    "root_rot_vel": 1e-6,
    "root_lin_vel": 1e-6,
    "root_y": 1e-6,
    "ric": 1e-6,
    "rot6d": 2e-5,
    "local_vel": 1e-6,
    "foot_contact": 0.0,
}


def _clip(
    yaw: np.ndarray, root_xy: np.ndarray, swing: np.ndarray | None = None, bob: float = 0.0
) -> np.ndarray:
    """Forward kinematics of ``REST_ZUP``: ``(T,)`` yaw (rad), ``(T, 2)`` root path (m).

    ``swing`` ``(T, 22, 3)`` are per-joint axis-angle local rotations (rad) of each joint's
    children; ``bob`` adds a vertical root oscillation of that amplitude (m).
    """
    t = len(yaw)
    local = rot.quat_identity((t, 22))
    if swing is not None:
        angle = np.linalg.norm(swing, axis=-1)
        axis = np.where(angle[..., None] > 0, swing, [1.0, 0.0, 0.0])
        local = rot.quat_from_axis_angle(axis, angle)
    pos = np.zeros((t, 22, 3))
    pos[:, 0, :2] = root_xy
    pos[:, 0, 2] = REST_ZUP[0, 2] + bob * np.sin(np.arange(t) / FPS * 2 * np.pi)
    world = [rot.quat_mul(rot.quat_from_axis_angle([0.0, 0.0, 1.0], yaw), local[:, 0])]
    for j in range(1, 22):
        p = PARENTS[j]
        pos[:, j] = pos[:, p] + rot.quat_rotate(world[p], REST_ZUP[j] - REST_ZUP[p])
        world.append(rot.quat_mul(world[p], local[:, j]))
    return pos.astype(np.float32)


def _random_walk(seed: int, frames: int = 150) -> np.ndarray:
    """A wandering, turning walk with swinging limbs, starting at a random place and heading."""
    rng = np.random.default_rng(seed)
    yaw = rng.uniform(-np.pi, np.pi) + np.cumsum(rng.normal(0.0, 0.04, frames))
    speed = 1.2 + 0.3 * np.sin(np.arange(frames) / 15.0)  # m/s
    step = speed[:, None] / FPS * np.stack((np.cos(yaw), np.sin(yaw)), axis=-1)
    root_xy = rng.uniform(-5, 5, 2) + np.cumsum(step, axis=0)
    time = np.arange(frames)[:, None, None] / FPS
    freq, phase = rng.uniform(0.3, 2.0, (1, 22, 3)), rng.uniform(0, 2 * np.pi, (1, 22, 3))
    swing = 0.4 * np.sin(2 * np.pi * freq * time + phase)  # (T, 22, 3) rad
    return _clip(yaw, root_xy, swing, bob=0.03)


def _append_encoded_last_frame(joints_yup: np.ndarray, features: np.ndarray) -> np.ndarray:
    """Append the frame after the last feature row, which that row encodes in ``local_vel``.

    HumanML3D computed ``features`` from ``T + 1`` frames but saved ``T`` recovered poses; the
    last pose plus the last row's joint displacement (rotated back out of the heading frame of
    that row, recovered by integrating ``root_rot_vel``) is the missing frame. ``(T, 22, 3)``
    Y-up → ``(T + 1, 22, 3)`` Y-up.
    """
    sl = hml.feature_slices()
    half_yaw = np.sum(features[:-1, sl["root_rot_vel"]].astype(np.float64))
    heading = np.array([np.cos(half_yaw), 0.0, np.sin(half_yaw), 0.0])
    step = features[-1, sl["local_vel"]].reshape(22, 3)
    last = joints_yup[-1] + rot.quat_rotate(rot.quat_conjugate(heading), step)
    return np.concatenate((joints_yup, last[None]), axis=0)


@pytest.fixture(scope="module")
def golden(mocap: Path) -> tuple[np.ndarray, np.ndarray]:
    """HumanML3D sample 012314: ``(170, 22, 3)`` Y-up joints and ``(170, 263)`` features."""
    folder = mocap / "humanml3d_sample"
    joints = np.load(folder / "new_joints_012314.npy")
    features = np.load(folder / "new_joint_vecs_012314.npy")
    return joints, features


def test_feature_slices_tile_the_263_dims_in_order() -> None:
    """The named blocks are contiguous, in HumanML3D's order, and cover exactly 263 dims."""
    sl = hml.feature_slices()
    assert list(sl) == [
        "root_rot_vel",
        "root_lin_vel",
        "root_y",
        "ric",
        "rot6d",
        "local_vel",
        "foot_contact",
    ]
    sizes = [s.stop - s.start for s in sl.values()]
    assert sizes == [1, 2, 1, 63, 126, 66, 4]
    assert [s.start for s in sl.values()] == [0, 1, 3, 4, 67, 193, 259]
    assert sum(sizes) == hml.FEATURE_DIM == 263


def test_golden_joints_are_recover_from_ric_of_golden_features(golden) -> None:
    """Joints recovered from HumanML3D's features equal its saved joints (one pose per row)."""
    joints, features = golden
    recovered = hml.features_to_joints(features)
    assert recovered.shape == (170, 22, 3) and recovered.dtype == np.float32
    assert np.abs(recovered - yup_to_zup(joints)).max() < 1e-6  # measured 2.4e-7


@pytest.mark.parametrize("block", list(GOLDEN_TOL))
def test_golden_features_match_block_by_block(golden, block: str) -> None:
    """Features of the golden joints (plus the frame the last row encodes) match HumanML3D's."""
    joints, features = golden
    clip = yup_to_zup(_append_encoded_last_frame(joints, features))  # (171, 22, 3)
    ours = hml.joints_to_features(clip)
    assert ours.shape == features.shape and ours.dtype == np.float32
    sl = hml.feature_slices()[block]
    assert np.abs(ours[:, sl] - features[:, sl]).max() <= GOLDEN_TOL[block]


def test_golden_features_without_the_encoded_frame_differ_only_near_the_end(golden) -> None:
    """Without frame 171 only the last 80 rows (the heading smoothing radius) can differ."""
    joints, features = golden
    ours = hml.joints_to_features(yup_to_zup(joints))  # (169, 263)
    assert ours.shape == (169, 263)
    interior = len(ours) - 80  # rows whose smoothing window never reaches the missing frame
    assert np.abs(ours[:interior] - features[:interior]).max() < 2e-5
    assert np.abs(ours[-1] - features[-2]).max() > 1e-3  # the boundary effect is real


def test_golden_round_trip_recovers_the_canonical_clip(golden) -> None:
    """Positions → features → positions on the golden clip reproduces it to float precision."""
    joints, features = golden
    clip = yup_to_zup(_append_encoded_last_frame(joints, features))
    back = hml.features_to_joints(hml.joints_to_features(clip))
    err = np.linalg.norm(back - hml.canonicalize_joints(clip)[:-1], axis=-1)
    assert err.mean() <= 1e-3
    assert err.max() < 1e-5  # measured 1.6e-8 mean, 1.2e-7 max


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_synthetic_round_trip_recovers_the_canonical_clip(seed: int) -> None:
    """A turning random walk with swinging limbs survives positions → features → positions."""
    clip = _random_walk(seed)
    back = hml.features_to_joints(hml.joints_to_features(clip))
    assert back.shape == (len(clip) - 1, 22, 3)
    err = np.linalg.norm(back - hml.canonicalize_joints(clip)[:-1], axis=-1)
    assert err.mean() <= 1e-3
    assert err.max() < 1e-5


def test_canonicalize_puts_clip_on_floor_at_origin_facing_plus_x() -> None:
    """The canonical clip has its lowest joint at z = 0, root 0 above the origin, facing +x."""
    canon = hml.canonicalize_joints(_random_walk(3)).astype(np.float64)
    assert abs(canon[..., 2].min()) < 1e-6
    np.testing.assert_allclose(canon[0, 0, :2], 0.0, atol=1e-6)
    across = canon[0, 2] - canon[0, 1] + canon[0, 17] - canon[0, 16]  # points to the right
    assert abs(across[0]) < 1e-6 and across[1] < 0  # right is -y, so forward is +x


def test_canonicalize_is_a_rigid_motion() -> None:
    """Canonicalisation preserves every pairwise joint distance across the whole clip."""
    clip = _random_walk(4, frames=40).astype(np.float64)
    canon = hml.canonicalize_joints(clip).astype(np.float64)
    flat, flat_c = clip.reshape(-1, 3), canon.reshape(-1, 3)
    d = np.linalg.norm(flat[:, None] - flat[None], axis=-1)
    d_c = np.linalg.norm(flat_c[:, None] - flat_c[None], axis=-1)
    assert np.abs(d - d_c).max() < 1e-5


@pytest.mark.parametrize(
    ("heading_offset", "expected"),
    [(0.0, (0.0, 1.0)), (np.pi / 2, (1.0, 0.0)), (np.pi, (0.0, -1.0))],
    ids=["forward", "leftward", "backward"],
)
def test_constant_velocity_gives_constant_root_linear_velocity(
    heading_offset: float, expected: tuple[float, float]
) -> None:
    """Moving at v m/s gives root_lin_vel v/20 per frame as (left, forward) and no rotation."""
    speed, facing, frames = 1.5, 2.0, 60  # m/s, rad (any world heading), frames
    direction = np.array([np.cos(facing + heading_offset), np.sin(facing + heading_offset)])
    root_xy = np.arange(frames)[:, None] / FPS * speed * direction
    feats = hml.joints_to_features(_clip(np.full(frames, facing), root_xy))
    sl = hml.feature_slices()
    lin = feats[:, sl["root_lin_vel"]]
    np.testing.assert_allclose(
        lin, np.broadcast_to(np.array(expected) * speed / FPS, lin.shape), atol=1e-6
    )
    np.testing.assert_allclose(feats[:, sl["root_rot_vel"]], 0.0, atol=1e-6)


def test_turning_in_place_gives_constant_root_rotation_velocity() -> None:
    """Turning left at a constant yaw rate gives root_rot_vel = -(half the yaw per frame)."""
    rate, frames = 1.0, 240  # rad/s, frames
    yaw = 0.3 + rate * np.arange(frames) / FPS
    feats = hml.joints_to_features(_clip(yaw, np.zeros((frames, 2))))
    sl = hml.feature_slices()
    # The heading is smoothed over +-80 frames; away from both ends it turns exactly as the body.
    interior = feats[80 : frames - 81]
    np.testing.assert_allclose(interior[:, sl["root_rot_vel"]], -rate / FPS / 2, atol=1e-6)
    np.testing.assert_allclose(feats[:, sl["root_lin_vel"]], 0.0, atol=1e-6)


def test_standing_still_has_all_four_feet_in_contact() -> None:
    """A motionless skeleton has every foot contact flag set and zero joint velocities."""
    frames = 30
    feats = hml.joints_to_features(_clip(np.full(frames, 0.7), np.full((frames, 2), 3.0)))
    sl = hml.feature_slices()
    assert feats.shape == (frames - 1, 263)
    np.testing.assert_array_equal(feats[:, sl["foot_contact"]], 1.0)
    np.testing.assert_allclose(feats[:, sl["local_vel"]], 0.0, atol=1e-7)


def test_facing_exactly_backwards_gives_finite_features() -> None:
    """A clip facing exactly -x (where HumanML3D's qbetween divides by zero) stays finite."""
    frames = 20
    root_xy = -np.arange(frames)[:, None] / FPS * np.array([[1.0, 0.0]])  # walking along -x
    clip = _clip(np.full(frames, np.pi), root_xy)
    feats = hml.joints_to_features(clip)
    assert np.isfinite(feats).all()
    np.testing.assert_allclose(
        feats[:, hml.feature_slices()["root_lin_vel"]][:, 1], 1 / FPS, atol=1e-6
    )
    np.testing.assert_allclose(
        hml.features_to_joints(feats), hml.canonicalize_joints(clip)[:-1], atol=1e-5
    )


def test_fast_moving_feet_are_not_in_contact() -> None:
    """Feet moving faster than sqrt(threshold) metres per frame are flagged off the ground."""
    frames, speed = 30, 2.0  # 0.1 m per frame: squared 0.01 > 0.002
    root_xy = np.arange(frames)[:, None] / FPS * speed * np.array([[1.0, 0.0]])
    feats = hml.joints_to_features(_clip(np.zeros(frames), root_xy))
    np.testing.assert_array_equal(feats[:, hml.feature_slices()["foot_contact"]], 0.0)


def test_features_to_joints_accepts_batches() -> None:
    """A batch of feature clips recovers the same joints as each clip on its own."""
    feats = np.stack([hml.joints_to_features(_random_walk(s, frames=30)) for s in (5, 6)])
    batch = hml.features_to_joints(feats)
    assert batch.shape == (2, 29, 22, 3)
    np.testing.assert_array_equal(batch[1], hml.features_to_joints(feats[1]))


@pytest.mark.parametrize("shape", [(10, 21, 3), (10, 22), (1, 22, 3), (0, 22, 3)], ids=str)
def test_joints_to_features_rejects_bad_shapes(shape: tuple[int, ...]) -> None:
    """Inputs that are not (T >= 2, 22, 3) raise a ValueError naming the problem."""
    with pytest.raises(ValueError, match="joints"):
        hml.joints_to_features(np.zeros(shape))


def test_features_to_joints_rejects_wrong_width() -> None:
    """Feature arrays whose last axis is not 263 raise a ValueError."""
    with pytest.raises(ValueError, match="263"):
        hml.features_to_joints(np.zeros((5, 262)))
