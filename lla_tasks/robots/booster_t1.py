"""Booster T1 (21 actuated hinges, fixed head), mujoco_menagerie ``booster_t1`` entry ``t1``.

The model's visual meshes do not collide (contype 0); its collision geometry is primitives, and
each foot's sole is one box on ``*_foot_link``. The free joint is on ``Trunk`` (the torso); the
human pelvis drives ``Waist``, joined to the trunk by a single yaw hinge (the pivot). Body map as
in GMR's T1 config: hip → ``Hip_Roll_*``, knee → ``Shank_*``, shoulder → ``A*2`` (where the shoulder
pitch and roll axes meet), elbow → ``A*4`` (the elbow hinge ``*_Elbow_Yaw``), wrist →
``*_hand_link``.

Nominal pose: arms hanging at the sides (shoulder roll ±1.3 rad, from the horizontal zero
pose), elbows slightly bent, knees slightly bent. Actuator groups by effort limit of the
model's motors (N·m), the T1 motor classes not being public in this repository.
"""

from __future__ import annotations

from lla_tasks.robots.registry import ActuatorGroup, BodyTarget, RobotSpec

__all__ = ["JOINT_NAMES", "spec"]

JOINT_NAMES: tuple[str, ...] = (
    "Left_Shoulder_Pitch",
    "Left_Shoulder_Roll",
    "Left_Elbow_Pitch",
    "Left_Elbow_Yaw",
    "Right_Shoulder_Pitch",
    "Right_Shoulder_Roll",
    "Right_Elbow_Pitch",
    "Right_Elbow_Yaw",
    "Waist",
    "Left_Hip_Pitch",
    "Left_Hip_Roll",
    "Left_Hip_Yaw",
    "Left_Knee_Pitch",
    "Left_Ankle_Pitch",
    "Left_Ankle_Roll",
    "Right_Hip_Pitch",
    "Right_Hip_Roll",
    "Right_Hip_Yaw",
    "Right_Knee_Pitch",
    "Right_Ankle_Pitch",
    "Right_Ankle_Roll",
)
"""Actuated joints in qpos order."""


def _sided(human: str, left: str, right: str, pos: float, ori: float) -> list[BodyTarget]:
    return [
        BodyTarget(f"left_{human}", left, pos, ori),
        BodyTarget(f"right_{human}", right, pos, ori),
    ]


def spec() -> RobotSpec:
    """The registered ``booster_t1`` spec."""
    body_map = (
        BodyTarget("pelvis", "Waist", 100.0, 10.0),
        BodyTarget("spine3", "Trunk", 0.0, 10.0),
        *_sided("hip", "Hip_Roll_Left", "Hip_Roll_Right", 0.0, 0.0),
        *_sided("knee", "Shank_Left", "Shank_Right", 10.0, 0.0),
        *_sided("ankle", "left_foot_link", "right_foot_link", 100.0, 30.0),
        *_sided("shoulder", "AL2", "AR2", 0.0, 0.0),
        *_sided("elbow", "AL4", "AR4", 10.0, 0.0),
        *_sided("wrist", "left_hand_link", "right_hand_link", 10.0, 0.0),
    )
    return RobotSpec(
        name="booster_t1",
        menagerie_name="booster_t1",
        model_name="t1",
        root_body="Trunk",
        pelvis_body="Waist",
        torso_body="Trunk",
        waist_pivot_joint="Waist",
        joint_names=JOINT_NAMES,
        body_map=body_map,
        foot_bodies=("left_foot_link", "right_foot_link"),
        key_bodies=tuple(b.body for b in body_map),
        nominal_pose=(
            ("Left_Shoulder_Roll", -1.3),
            ("Right_Shoulder_Roll", 1.3),
            ("Left_Elbow_Yaw", -0.4),
            ("Right_Elbow_Yaw", 0.4),
            ("Left_Hip_Pitch", -0.2),
            ("Right_Hip_Pitch", -0.2),
            ("Left_Knee_Pitch", 0.4),
            ("Right_Knee_Pitch", 0.4),
            ("Left_Ankle_Pitch", -0.2),
            ("Right_Ankle_Pitch", -0.2),
        ),
        actuator_groups=(
            ActuatorGroup("knee_65Nm", (r".*_Knee_Pitch",)),
            ActuatorGroup("hip_45Nm", (r".*_Hip_(Pitch|Roll)",)),
            ActuatorGroup("hip_waist_30Nm", (r".*_Hip_Yaw", r"Waist")),
            ActuatorGroup("ankle_pitch_24Nm", (r".*_Ankle_Pitch",)),
            ActuatorGroup("ankle_roll_15Nm", (r".*_Ankle_Roll",)),
            ActuatorGroup("arm_18Nm", (r".*_Shoulder_(Pitch|Roll)", r".*_Elbow_(Pitch|Yaw)")),
        ),
        notes="t1.xml from GMR assets/booster_t1/t1_mocap.xml; effort limits from its actuators.",
    )
