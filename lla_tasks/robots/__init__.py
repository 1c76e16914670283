"""Robots registered by name (``unitree_g1``, ``booster_t1``), their models and sole geometry.

- :mod:`lla_tasks.robots.registry`: :class:`RobotSpec`, :func:`get_robot`,
  :func:`load_robot_model` (through mujoco_menagerie, validated), :func:`nominal_qpos`.
- :mod:`lla_tasks.robots.geometry`: the lowest point of each foot from its collision geoms.
"""

from lla_tasks.robots.geometry import FootGeometry, body_poses
from lla_tasks.robots.registry import (
    REQUIRED_HUMAN_JOINTS,
    SEGMENTS,
    ActuatorGroup,
    BodyTarget,
    RobotSpec,
    get_robot,
    hinge_joint_names,
    load_robot_model,
    nominal_qpos,
    register_robot,
    robot_names,
)

__all__ = [
    "REQUIRED_HUMAN_JOINTS",
    "SEGMENTS",
    "ActuatorGroup",
    "BodyTarget",
    "RobotSpec",
    "FootGeometry",
    "body_poses",
    "get_robot",
    "hinge_joint_names",
    "load_robot_model",
    "nominal_qpos",
    "register_robot",
    "robot_names",
]
