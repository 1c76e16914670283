"""Retargeting: scaling, ground handling, IK, quality figures, features and the stage."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from lla_tasks.config import from_mapping
from lla_tasks.errors import BadClipError, ConfigError
from lla_tasks.motion.skeleton import JOINT_INDEX, JOINT_NAMES, yup_to_zup
from lla_tasks.retarget import RetargetConfig, ground, retarget_motion, robot_context
from lla_tasks.retarget.config import IKConfig
from lla_tasks.retarget.features import feature_dim, features_to_qpos, robot_features
from lla_tasks.retarget.ik import posture_costs
from lla_tasks.retarget.quality import (
    clip_quality,
    foot_skating_cm_s,
    foot_track,
    frames_outside_limits,
    max_penetration_cm,
)
from lla_tasks.retarget.scaling import heading_yaw, rotate_about_z
from lla_tasks.robots import get_robot, nominal_qpos

ROBOTS = ("unitree_g1", "booster_t1")

#: A standing subject (~1.75 m), arms out to the sides (T-pose-ish), Z-up, x forward.
_STAND = {
    "pelvis": (0.0, 0.0, 0.93),
    "left_hip": (0.0, 0.09, 0.86),
    "right_hip": (0.0, -0.09, 0.86),
    "spine1": (-0.01, 0.0, 1.05),
    "left_knee": (0.01, 0.1, 0.48),
    "right_knee": (0.01, -0.1, 0.48),
    "spine2": (-0.01, 0.0, 1.18),
    "left_ankle": (-0.02, 0.1, 0.08),
    "right_ankle": (-0.02, -0.1, 0.08),
    "spine3": (-0.01, 0.0, 1.24),
    "left_foot": (0.11, 0.11, 0.02),
    "right_foot": (0.11, -0.11, 0.02),
    "neck": (0.0, 0.0, 1.45),
    "left_collar": (0.0, 0.08, 1.39),
    "right_collar": (0.0, -0.08, 1.39),
    "head": (0.02, 0.0, 1.55),
    "left_shoulder": (0.0, 0.18, 1.4),
    "right_shoulder": (0.0, -0.18, 1.4),
    "left_elbow": (0.0, 0.45, 1.38),
    "right_elbow": (0.0, -0.45, 1.38),
    "left_wrist": (0.0, 0.7, 1.37),
    "right_wrist": (0.0, -0.7, 1.37),
}


def standing_clip(frames: int = 40) -> np.ndarray:
    """``(frames, 22, 3)`` a still standing subject."""
    pose = np.array([_STAND[n] for n in JOINT_NAMES], dtype=np.float32)
    return np.repeat(pose[None], frames, axis=0)


@pytest.fixture(scope="module")
def contexts(menagerie_root):
    return {name: robot_context(get_robot(name)) for name in ROBOTS}


@pytest.fixture(scope="module")
def cfg() -> RetargetConfig:
    return RetargetConfig()


@pytest.fixture(scope="module")
def real_clip(mocap) -> tuple[np.ndarray, float]:
    """40 frames (2 s) of the HumanML3D reference sample, Z-up, 20 fps."""
    joints = np.load(mocap / "humanml3d_sample" / "new_joints_012314.npy")
    return yup_to_zup(joints[:40]).astype(np.float32), 20.0


def _soles(ctx, qpos: np.ndarray) -> np.ndarray:
    return foot_track(ctx.model, ctx.spec, qpos, ctx.skeleton.foot).lowest


@pytest.mark.parametrize("name", ROBOTS)
def test_standing_human_gives_standing_robot_on_its_soles(contexts, cfg, name) -> None:
    """A still T-pose-ish subject retargets to an upright robot with both soles at 0 ± 1 cm."""
    ctx = contexts[name]
    res = retarget_motion(standing_clip(), 20.0, ctx, cfg)
    soles = _soles(ctx, res.qpos_50hz)
    assert np.all(np.abs(soles) <= 0.01)
    nominal_root_z = nominal_qpos(ctx.model, ctx.spec)[2]
    assert res.qpos_50hz[:, 2].min() > 0.85 * nominal_root_z  # standing, not crouching
    assert res.quality["frames_outside_limits"] == 0
    assert res.quality["foot_target_error_cm"] < 1.0


@pytest.mark.parametrize("name", ROBOTS)
def test_clip_facing_away_retargets_as_well(contexts, cfg, real_clip, name) -> None:
    """Rotating the clip 180° about z changes neither the errors nor the leg joint angles.

    (Arm joints may settle in another IK branch with the same error: positions alone do not
    fix the twist of a near-straight arm.)
    """
    joints, fps = real_clip
    turned = rotate_about_z(joints, np.pi, origin=joints[0, 0])
    assert abs(abs(heading_yaw(turned)[0] - heading_yaw(joints)[0]) - np.pi) < 1e-4
    spec = contexts[name].spec
    a = retarget_motion(joints, fps, contexts[name], cfg)
    b = retarget_motion(turned, fps, contexts[name], cfg)
    for key in ("key_body_error_mean_cm", "foot_target_error_cm"):
        assert abs(a.quality[key] - b.quality[key]) < 0.3
    legs = [
        7 + i
        for i, n in enumerate(spec.joint_names)
        if any(p in n.lower() for p in ("hip", "knee", "ankle"))
    ]
    assert np.abs(a.qpos_50hz[:, legs] - b.qpos_50hz[:, legs]).max() < 0.15


@pytest.mark.parametrize("name", ROBOTS)
def test_joint_limits_never_exceeded(contexts, cfg, real_clip, name) -> None:
    """Even with wild arm targets (wrists flung overhead and behind), no joint leaves its range."""
    joints, fps = real_clip
    wild = joints.copy()
    t = np.linspace(0, 4 * np.pi, len(wild))
    for side, sign in (("left", 1), ("right", -1)):
        wild[:, JOINT_INDEX[f"{side}_wrist"]] += np.stack(
            [-0.6 * np.cos(t), sign * 0.3 * np.sin(t), 0.5 + 0.0 * t], axis=1
        )
    ctx = contexts[name]
    res = retarget_motion(wild, fps, ctx, cfg)
    assert frames_outside_limits(ctx.model, res.qpos_ik) == 0
    assert res.quality["frames_outside_limits"] == 0


def test_deterministic_bytes(contexts, cfg, real_clip) -> None:
    """The same clip and params give byte-identical qpos and features."""
    joints, fps = real_clip
    a = retarget_motion(joints, fps, contexts["unitree_g1"], cfg)
    b = retarget_motion(joints, fps, contexts["unitree_g1"], cfg)
    assert a.qpos_50hz.tobytes() == b.qpos_50hz.tobytes()
    assert a.features_20fps.tobytes() == b.features_20fps.tobytes()


def test_output_rates_and_shapes(contexts, cfg, real_clip) -> None:
    """2 s at 20 fps in: 101 frames of qpos at 50 Hz and 40 feature frames at 20 fps out."""
    joints, fps = real_clip
    ctx = contexts["booster_t1"]
    res = retarget_motion(joints, fps, ctx, cfg)
    assert res.qpos_50hz.shape == (int(np.floor(39 / 20 * 50)) + 1, ctx.model.nq)
    assert res.features_20fps.shape == (40, feature_dim(ctx.spec))
    assert res.features_20fps.dtype == np.float32 and res.qpos_50hz.dtype == np.float64


def test_stance_feet_rest_and_airborne_feet_stay_up(contexts, cfg) -> None:
    """A hop: both soles on the floor while standing, clearly above it at the apex."""
    joints = standing_clip(60).astype(np.float64)
    t = np.arange(60) / 30.0
    lift = np.where((t > 0.7) & (t < 1.3), 0.25 * np.sin(np.pi * (t - 0.7) / 0.6), 0.0)
    joints[:, :, 2] += lift[:, None]
    ctx = contexts["unitree_g1"]
    res = retarget_motion(joints.astype(np.float32), 30.0, ctx, cfg)
    soles = _soles(ctx, res.qpos_ik)
    assert np.abs(soles[t < 0.5]).max() < 0.01
    assert soles[np.argmin(np.abs(t - 1.0))].min() > 0.15
    assert res.quality["max_foot_penetration_cm"] <= 1e-6


def test_bad_joints_are_a_bad_clip(contexts, cfg) -> None:
    """NaN joints raise BadClipError before any IK runs."""
    joints = standing_clip()
    joints[5, 3, 0] = np.nan
    with pytest.raises(BadClipError):
        retarget_motion(joints, 20.0, contexts["unitree_g1"], cfg)


def test_skating_of_a_foot_sliding_at_10_cm_s(contexts) -> None:
    """Feet on the floor sliding at a constant 10 cm/s measure 10 cm/s of skating."""
    ctx = contexts["unitree_g1"]
    q = np.repeat(nominal_qpos(ctx.model, ctx.spec)[None], 51, axis=0)
    q[:, 0] = 0.1 * np.arange(51) / 50.0  # root (and feet) slide along x at 0.1 m/s
    feet = foot_track(ctx.model, ctx.spec, q)
    assert foot_skating_cm_s(feet.pos, feet.lowest, 50.0) == pytest.approx(10.0, abs=1e-6)
    assert clip_quality(ctx.model, ctx.spec, q, 50.0)["foot_skating_cm_s"] == pytest.approx(10.0)


def test_penetration_of_a_foot_2_cm_below_the_floor(contexts) -> None:
    """Soles 2 cm below z = 0 measure 2 cm of penetration; soles on the floor measure 0."""
    ctx = contexts["booster_t1"]
    q = np.repeat(nominal_qpos(ctx.model, ctx.spec)[None], 5, axis=0)
    assert max_penetration_cm(foot_track(ctx.model, ctx.spec, q).lowest) == pytest.approx(
        0, abs=1e-9
    )
    q[2, 2] -= 0.02
    assert max_penetration_cm(foot_track(ctx.model, ctx.spec, q).lowest) == pytest.approx(2.0)


def test_limit_count_counts_frames(contexts) -> None:
    """Two frames with a knee past its range count as two frames outside the limits."""
    ctx = contexts["unitree_g1"]
    q = np.repeat(nominal_qpos(ctx.model, ctx.spec)[None], 6, axis=0)
    knee = ctx.model.jnt_qposadr[ctx.model.joint("left_knee_joint").id]
    q[[1, 4], knee] = 3.5
    assert frames_outside_limits(ctx.model, q) == 2


@pytest.mark.parametrize("name", ROBOTS)
def test_features_invert_to_qpos(contexts, cfg, real_clip, name) -> None:
    """features_to_qpos(robot_features(q)) gives q back (same start x, y and heading)."""
    joints, fps = real_clip
    ctx = contexts[name]
    q = retarget_motion(joints, fps, ctx, cfg).qpos_ik
    feats = robot_features(ctx.model, ctx.spec, q, fps)
    w, x, y, z = q[0, 3:7]
    yaw0 = float(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))
    back = features_to_qpos(feats, ctx.spec, fps, start_xy=tuple(q[0, :2]), start_yaw=yaw0)
    np.testing.assert_allclose(back[:, :3], q[:, :3], atol=1e-4)
    dots = np.abs(np.sum(back[:, 3:7] * q[:, 3:7], axis=1))
    assert dots.min() > 1 - 1e-6
    np.testing.assert_allclose(back[:, 7:], q[:, 7:], atol=1e-6)


def test_two_bone_knees_keep_segment_lengths() -> None:
    """Knees are exactly thigh and shin lengths from hip and ankle, bent towards the hint."""
    rng = np.random.default_rng(1)
    hips = rng.normal(size=(20, 2, 3))
    ankles = hips + rng.normal(scale=0.25, size=(20, 2, 3))
    thigh, shin = np.array([0.3, 0.31]), np.array([0.32, 0.3])
    reach = np.linalg.norm(ankles - hips, axis=-1) < (thigh + shin) - 1e-3
    knees = ground.two_bone_knees(hips, ankles, hips + [1.0, 0, 0], thigh, shin)
    np.testing.assert_allclose(
        np.linalg.norm(knees - hips, axis=-1), np.broadcast_to(thigh, (20, 2))
    )
    d_shin = np.linalg.norm(knees - ankles, axis=-1)
    np.testing.assert_allclose(d_shin[reach], np.broadcast_to(shin, (20, 2))[reach], atol=1e-9)


def test_clean_mask_fills_gaps_and_drops_blips() -> None:
    """Short gaps inside a contact are filled and contact blips shorter than the minimum dropped."""
    mask = np.zeros(40, bool)
    mask[5:15] = mask[17:30] = True  # 2-frame gap
    mask[35] = True  # 1-frame blip
    out = ground.clean_mask(mask, fps=20.0, min_duration_s=0.1, max_gap_s=0.1)
    assert ground.runs(out) == [(5, 30)]


def arms_raised_sideways(frames: int = 60, top_deg: float = 125.0) -> np.ndarray:
    """``(frames, 22, 3)`` the standing subject with straight arms (hanging at frame 0) raised
    sideways in the frontal plane to ``top_deg`` and lowered again (cosine profile)."""
    pose = np.array([_STAND[n] for n in JOINT_NAMES], dtype=np.float64)
    out = np.repeat(pose[None], frames, axis=0)
    theta = np.radians(top_deg) * 0.5 * (1.0 - np.cos(np.pi * np.linspace(0.0, 2.0, frames)))
    for side, sign in (("left", 1.0), ("right", -1.0)):
        shoulder = pose[JOINT_INDEX[f"{side}_shoulder"]]
        direction = np.stack([np.zeros(frames), sign * np.sin(theta), -np.cos(theta)], axis=-1)
        out[:, JOINT_INDEX[f"{side}_elbow"]] = shoulder + 0.27 * direction
        out[:, JOINT_INDEX[f"{side}_wrist"]] = shoulder + 0.52 * direction
    return out.astype(np.float32)


def test_straight_arm_raised_sideways_keeps_its_twist(contexts, cfg) -> None:
    """A straight arm's twist (G1 shoulder yaw, wrist roll) moves no key body, so only its own
    posture cost holds it: with the default costs it stays within 0.2 rad while the arm rises
    past the shoulder's gimbal pose (roll 90°); without them the IK swings it over 0.5 rad."""
    ctx = contexts["unitree_g1"]
    model = ctx.model
    twist = [model.jnt_qposadr[model.joint(f"{s}_{j}_joint").id]
             for s in ("left", "right") for j in ("shoulder_yaw", "wrist_roll")]
    roll = model.jnt_qposadr[model.joint("left_shoulder_roll_joint").id]
    held = retarget_motion(arms_raised_sideways(), 20.0, ctx, cfg)
    assert held.qpos_50hz[:, roll].max() > 1.9  # the arm did rise well above the horizontal
    assert np.ptp(held.qpos_50hz[:, twist], axis=0).max() < 0.2
    assert held.quality["key_body_error_mean_cm"] < 0.5
    free = dataclasses.replace(cfg, ik=dataclasses.replace(cfg.ik, joint_posture_costs={}))
    swung = retarget_motion(arms_raised_sideways(), 20.0, ctx, free)
    assert np.ptp(swung.qpos_50hz[:, twist], axis=0).max() > 0.5


def test_posture_costs_per_dof(contexts) -> None:
    """The first matching pattern sets a hinge's cost, others keep posture_cost, the floating
    base none; a pattern matching nothing (another robot's joint) is unused, not an error."""
    model = contexts["unitree_g1"].model
    ik = IKConfig(posture_cost=0.05, joint_posture_costs={
        ".*_shoulder_yaw_joint": 0.5, "left_.*": 0.2, "Left_Elbow_Yaw": 9.0})
    cost = posture_costs(model, ik)
    assert cost.shape == (model.nv,)
    assert np.all(cost[:6] == 0.0)
    dof = {model.joint(j).name: model.jnt_dofadr[j] for j in range(1, model.njnt)}
    assert cost[dof["left_shoulder_yaw_joint"]] == cost[dof["right_shoulder_yaw_joint"]] == 0.5
    assert cost[dof["left_knee_joint"]] == 0.2
    assert cost[dof["right_knee_joint"]] == 0.05
    assert np.count_nonzero(cost == 0.2) == sum(n.startswith("left_") for n in dof) - 1


def test_config_rejects_unknown_keys_and_bad_values() -> None:
    """The params block is validated: a typo or an out-of-range value is a ConfigError."""
    assert from_mapping(RetargetConfig, {"robots": ["unitree_g1"]}).robots == ("unitree_g1",)
    with pytest.raises(ConfigError, match="robotz"):
        from_mapping(RetargetConfig, {"robotz": ["unitree_g1"]})
    with pytest.raises(ConfigError, match="max_iterations"):
        from_mapping(RetargetConfig, {"ik": {"max_iterations": 0}})
    with pytest.raises(ConfigError, match="release_height_m"):
        from_mapping(RetargetConfig, {"stance": {"lock_height_m": 0.05, "release_height_m": 0.04}})
    with pytest.raises(ConfigError, match="bad pattern"):
        from_mapping(RetargetConfig, {"ik": {"joint_posture_costs": {"left_(": 1.0}}})
    with pytest.raises(ConfigError, match="must be >= 0"):
        from_mapping(RetargetConfig, {"ik": {"joint_posture_costs": {".*": -1.0}}})


def test_stage_writes_outputs_and_quarantines_bad_clips(tmp_path, menagerie_root) -> None:
    """The stage writes qpos, features, quality and report per robot; a NaN clip is quarantined."""
    from lla_tasks.io import clip_store
    from lla_tasks.io.atomic import atomic_save_npy
    from lla_tasks.stages import retarget as stage

    ingest = tmp_path / "ingest"
    good, bad = standing_clip(30), standing_clip(30)
    bad[3, 0, 0] = np.nan
    records = []
    for cid, joints in (("good", good), ("bad", bad)):
        atomic_save_npy(clip_store.native_joints_path(ingest, cid), joints)
        records.append(
            clip_store.ClipRecord(
                cid, "bvh", f"/src/{cid}.bvh", 20.0, 30, 30.0, 30, ("stand",), "train", 1.75, "x"
            )
        )
    clip_store.write_clip_table(ingest, records)
    cfg = dataclasses.replace(
        RetargetConfig(),
        robots=("unitree_g1",),
        report_md=str(tmp_path / "reports" / "retarget.md"),
    )
    summary = stage.run(cfg, ingest, tmp_path / "out")
    g1 = summary["unitree_g1"]
    assert (g1["clips"], g1["quarantined"]) == (1, 1)
    rep = stage.finalize  # the report on disk lists the reason and the source path
    import json

    report = json.loads((tmp_path / "out" / "unitree_g1" / "report.json").read_text())
    assert report["quarantine"][0]["clip_id"] == "bad"
    assert report["quarantine"][0]["path"] == "/src/bad.bvh"
    assert np.load(stage.qpos_path(tmp_path / "out", "unitree_g1", "good")).shape[1] == 36
    assert stage.features_path(tmp_path / "out", "unitree_g1", "good").exists()
    assert "unitree_g1" in (tmp_path / "reports" / "retarget.md").read_text()
    assert callable(rep)
