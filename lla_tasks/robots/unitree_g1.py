"""Unitree G1 (29 DoF), mujoco_menagerie ``unitree_g1`` entry ``g1_mjlab`` (capsule collisions).

Body map: the SMPL hip joint maps to ``*_hip_roll_link`` (where the hip pitch and roll axes
nearly meet), the shoulder to ``*_shoulder_roll_link``, the wrist to ``*_wrist_yaw_link`` and the
ankle to ``*_ankle_roll_link`` (the foot: its seven sole capsules are the collision geoms), the
same 14 tracked bodies as BeyondMimic's G1 tracking task. The torso target drives
``torso_link``, whose origin is the waist roll/pitch pivot. Costs follow GMR's second IK table
(feet and pelvis 100 per metre, limbs 10) with orientation costs only where positions alone
cannot fix a frame (pelvis, torso, feet).

Nominal pose: mjlab's "knees bent" G1 keyframe. Actuator groups: the G1 motor classes used by
BeyondMimic / mjlab (ankles and waist roll/pitch are two 5020 motors in parallel).
"""

from __future__ import annotations

from lla_tasks.robots.registry import ActuatorGroup, BodyTarget, RobotSpec

__all__ = ["JOINT_NAMES", "spec"]

JOINT_NAMES: tuple[str, ...] = (
    "left_hip_pitch_joint",
    "left_hip_roll_joint",
    "left_hip_yaw_joint",
    "left_knee_joint",
    "left_ankle_pitch_joint",
    "left_ankle_roll_joint",
    "right_hip_pitch_joint",
    "right_hip_roll_joint",
    "right_hip_yaw_joint",
    "right_knee_joint",
    "right_ankle_pitch_joint",
    "right_ankle_roll_joint",
    "waist_yaw_joint",
    "waist_roll_joint",
    "waist_pitch_joint",
    "left_shoulder_pitch_joint",
    "left_shoulder_roll_joint",
    "left_shoulder_yaw_joint",
    "left_elbow_joint",
    "left_wrist_roll_joint",
    "left_wrist_pitch_joint",
    "left_wrist_yaw_joint",
    "right_shoulder_pitch_joint",
    "right_shoulder_roll_joint",
    "right_shoulder_yaw_joint",
    "right_elbow_joint",
    "right_wrist_roll_joint",
    "right_wrist_pitch_joint",
    "right_wrist_yaw_joint",
)
"""Actuated joints in qpos order."""


def _sided(human: str, body: str, pos: float, ori: float) -> list[BodyTarget]:
    return [BodyTarget(f"{s}_{human}", body.format(s=s), pos, ori) for s in ("left", "right")]


def spec() -> RobotSpec:
    """The registered ``unitree_g1`` spec."""
    body_map = (
        BodyTarget("pelvis", "pelvis", 100.0, 10.0),
        BodyTarget("spine3", "torso_link", 0.0, 10.0),
        *_sided("hip", "{s}_hip_roll_link", 0.0, 0.0),
        *_sided("knee", "{s}_knee_link", 10.0, 0.0),
        *_sided("ankle", "{s}_ankle_roll_link", 100.0, 30.0),
        *_sided("shoulder", "{s}_shoulder_roll_link", 0.0, 0.0),
        *_sided("elbow", "{s}_elbow_link", 10.0, 0.0),
        *_sided("wrist", "{s}_wrist_yaw_link", 10.0, 0.0),
    )
    key_bodies = tuple(b.body for b in body_map)
    return RobotSpec(
        name="unitree_g1",
        menagerie_name="unitree_g1",
        model_name="g1_mjlab",
        root_body="pelvis",
        pelvis_body="pelvis",
        torso_body="torso_link",
        waist_pivot_joint="waist_pitch_joint",
        joint_names=JOINT_NAMES,
        body_map=body_map,
        foot_bodies=("left_ankle_roll_link", "right_ankle_roll_link"),
        key_bodies=key_bodies,
        nominal_pose=(
            ("left_hip_pitch_joint", -0.312),
            ("right_hip_pitch_joint", -0.312),
            ("left_knee_joint", 0.669),
            ("right_knee_joint", 0.669),
            ("left_ankle_pitch_joint", -0.363),
            ("right_ankle_pitch_joint", -0.363),
            ("left_shoulder_pitch_joint", 0.2),
            ("right_shoulder_pitch_joint", 0.2),
            ("left_shoulder_roll_joint", 0.2),
            ("right_shoulder_roll_joint", -0.2),
            ("left_elbow_joint", 0.6),
            ("right_elbow_joint", 0.6),
        ),
        actuator_groups=(
            ActuatorGroup(
                "7520-14", (r".*_hip_pitch_joint", r".*_hip_yaw_joint", r"waist_yaw_joint")
            ),
            ActuatorGroup("7520-22", (r".*_hip_roll_joint", r".*_knee_joint")),
            ActuatorGroup("2x5020", (r".*_ankle_(pitch|roll)_joint", r"waist_(roll|pitch)_joint")),
            ActuatorGroup(
                "5020",
                (r".*_shoulder_(pitch|roll|yaw)_joint", r".*_elbow_joint", r".*_wrist_roll_joint"),
            ),
            ActuatorGroup("4010", (r".*_wrist_(pitch|yaw)_joint",)),
        ),
        notes="g1_mjlab.xml from mjlab 1.6.0; motor classes from BeyondMimic/mjlab.",
    )
