"""Retargeting human motion (SMPL-22 joint positions) to humanoid robots with mink IK.

- :mod:`~lla_tasks.retarget.config`: :class:`RetargetConfig` (the ``retarget:`` params block).
- :mod:`~lla_tasks.retarget.scaling`: the human rebuilt with the robot's proportions.
- :mod:`~lla_tasks.retarget.ground`: stance detection, foot locking, soles on the floor.
- :mod:`~lla_tasks.retarget.ik`: the per-frame mink IK loop.
- :mod:`~lla_tasks.retarget.quality`: per-clip quality figures (reused by later stages).
- :mod:`~lla_tasks.retarget.features`: canonical robot features and their inverse.
- :mod:`~lla_tasks.retarget.retarget`: :func:`retarget_motion`, the whole per-clip pipeline.
- :mod:`~lla_tasks.retarget.bench`: :func:`bench_retarget` (``lla bench retarget``).
- :mod:`~lla_tasks.retarget.plot`: one-frame robot-beside-human figure.
"""

from lla_tasks.retarget.config import IKConfig, RetargetConfig, StanceConfig
from lla_tasks.retarget.ik import IKFailedError
from lla_tasks.retarget.retarget import (
    RetargetResult,
    RobotContext,
    Targets,
    build_targets,
    retarget_motion,
    robot_context,
)

__all__ = [
    "IKConfig",
    "IKFailedError",
    "RetargetConfig",
    "RetargetResult",
    "RobotContext",
    "StanceConfig",
    "Targets",
    "build_targets",
    "retarget_motion",
    "robot_context",
]
