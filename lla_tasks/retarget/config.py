"""The ``retarget:`` block of params.yaml as frozen, validated dataclasses.

Example (every key optional, these are the defaults)::

    retarget:
      ingest_dir: data/ingest
      out_dir: data/retarget
      report_md: reports/retarget.md
      workers: 1
      robots: [unitree_g1, booster_t1]
      output_fps: 50.0
      feature_fps: 20.0
      seed: 0
      menagerie_root: null
      ik: {solver: daqp, damping: 0.001, lm_damping: 0.03, max_iterations: 2,
           first_frame_iterations: 60, tolerance: 0.001, velocity_limit: 9.42477796,
           posture_cost: 0.05, joint_posture_costs: {".*_shoulder_yaw_joint": 0.5,
           ".*_wrist_(roll|pitch|yaw)_joint": 0.5}}
      stance: {height_threshold_m: 0.04, speed_threshold_m_s: 0.4, min_duration_s: 0.06,
               max_gap_s: 0.05, blend_s: 0.08, lock_height_m: 0.03, release_height_m: 0.06,
               swing_clearance_m: 0.06, swing_rise_s: 0.08, clearance_scale: 1.0}

Build it with ``lla_tasks.config.from_mapping(RetargetConfig, params["retarget"])``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

__all__ = ["IKConfig", "StanceConfig", "RetargetConfig"]


@dataclass(frozen=True)
class IKConfig:
    """Per-frame differential IK (mink) settings."""

    solver: str = "daqp"
    """qpsolvers backend; daqp is the fastest on these small dense QPs (GMR uses it too)."""
    damping: float = 1e-3
    """Global Levenberg-Marquardt damping on every DoF (rad⁻² units of the QP)."""
    lm_damping: float = 0.03
    """Per-task error-scaled LM damping (mink ``lm_damping``; GMR uses 1)."""
    max_iterations: int = 2
    """QP solves per frame at most (warm-started from the previous frame)."""
    first_frame_iterations: int = 60
    """QP solves for the first frame, which starts from the nominal pose."""
    tolerance: float = 1e-3
    """Stop iterating a frame when the largest joint step is below this (rad or m)."""
    velocity_limit: float = 3.0 * np.pi
    """Joint speed limit (rad/s) per QP step, as GMR (3π)."""
    posture_cost: float = 0.05
    """Cost of the posture task pulling joints towards the nominal pose (per rad)."""
    joint_posture_costs: dict[str, float] = field(default_factory=lambda: {
        ".*_shoulder_yaw_joint": 0.5, ".*_wrist_(roll|pitch|yaw)_joint": 0.5})
    """Posture costs of single joints, overriding ``posture_cost``: regular expression
    (``re.fullmatch`` on the hinge joint names) -> cost per rad; the first matching pattern
    wins. A DoF that the position targets cannot see needs its own cost: the shoulder yaw of a
    straight arm turns the arm about its own axis, so without one the IK lets it swing at
    ``velocity_limit``, which no controller or tokenizer can follow."""

    def __post_init__(self) -> None:
        if self.damping < 0 or self.lm_damping < 0:
            raise ValueError("ik.damping and ik.lm_damping must be >= 0")
        if self.max_iterations < 1 or self.first_frame_iterations < 1:
            raise ValueError("ik.max_iterations and ik.first_frame_iterations must be >= 1")
        if self.tolerance <= 0:
            raise ValueError("ik.tolerance must be > 0")
        if self.velocity_limit <= 0:
            raise ValueError("ik.velocity_limit must be > 0 (rad/s)")
        if self.posture_cost < 0:
            raise ValueError("ik.posture_cost must be >= 0")
        for pattern, cost in self.joint_posture_costs.items():
            try:
                re.compile(pattern)
            except re.error as exc:
                raise ValueError(f"ik.joint_posture_costs: bad pattern {pattern!r}: {exc}") from exc
            if cost < 0:
                raise ValueError(f"ik.joint_posture_costs[{pattern!r}] must be >= 0")


@dataclass(frozen=True)
class StanceConfig:
    """Stance detection on the human feet and foot locking."""

    height_threshold_m: float = 0.04
    """A foot point is in contact when within this height of its resting height (m)."""
    speed_threshold_m_s: float = 0.4
    """... and its horizontal speed is below this (m/s)."""
    min_duration_s: float = 0.06
    """Shorter contact runs are dropped (s)."""
    max_gap_s: float = 0.05
    """Shorter breaks inside a contact are filled (s)."""
    blend_s: float = 0.08
    """Ramp between free and locked foot targets at the ends of a stance (s)."""
    lock_height_m: float = 0.03
    """Near a stance, a foot whose sole target is lower than this keeps the stance x, y (m):
    feet lift before they move and land before they stop (the skating height of the quality)."""
    release_height_m: float = 0.06
    """... and follows the human x, y fully once higher than this (m)."""
    swing_clearance_m: float = 0.06
    """Least sole height in mid-swing between two stances (m; 0 disables). Shuffling human
    steps that barely leave the floor become clear steps, which a tracking policy needs and
    which keeps swing feet from sliding over the floor."""
    swing_rise_s: float = 0.08
    """Time to reach ``swing_clearance_m`` after lift-off (and before touch-down) (s)."""
    clearance_scale: float = 1.0
    """Robot sole height above the floor = human foot clearance × this. 1 keeps the human's
    absolute clearance (a smaller robot lifts its feet relatively higher, which a tracking
    policy needs more than fidelity to the human's stride shape)."""

    def __post_init__(self) -> None:
        for name in ("height_threshold_m", "speed_threshold_m_s"):
            if getattr(self, name) <= 0:
                raise ValueError(f"stance.{name} must be > 0")
        for name in (
            "min_duration_s",
            "max_gap_s",
            "blend_s",
            "lock_height_m",
            "swing_clearance_m",
            "swing_rise_s",
        ):
            if getattr(self, name) < 0:
                raise ValueError(f"stance.{name} must be >= 0")
        if self.release_height_m <= self.lock_height_m:
            raise ValueError("stance.release_height_m must be > stance.lock_height_m")
        if self.clearance_scale <= 0:
            raise ValueError("stance.clearance_scale must be > 0")


@dataclass(frozen=True)
class RetargetConfig:
    """The ``retarget`` stage: human clips → robot qpos, features and quality."""

    ingest_dir: str = "data/ingest"
    """The ingest stage's output folder (clip table and joints)."""
    out_dir: str = "data/retarget"
    """Output folder; one sub-folder per robot."""
    report_md: str = "reports/retarget.md"
    """Markdown table of the median quality per robot (real and synthetic clips)."""
    workers: int = 1
    """Process-pool size for the per-clip loop (1 = this process)."""
    robots: tuple[str, ...] = ("unitree_g1", "booster_t1")
    """Registered robot names to retarget to."""
    output_fps: float = 50.0
    """Rate of the written qpos (the 50 Hz control rate)."""
    feature_fps: float = 20.0
    """Rate of the canonical robot features (HumanML3D's 20 fps)."""
    seed: int = 0
    """Recorded for provenance; the retargeting itself draws no random numbers."""
    menagerie_root: str | None = None
    """mujoco_menagerie-layout folder; null = the package default (MENAGERIE_ROOT or download)."""
    ik: IKConfig = field(default_factory=IKConfig)
    stance: StanceConfig = field(default_factory=StanceConfig)

    def __post_init__(self) -> None:
        if not self.robots:
            raise ValueError("robots must name at least one robot")
        if len(set(self.robots)) != len(self.robots):
            raise ValueError(f"robots has duplicates: {list(self.robots)}")
        if self.workers < 1:
            raise ValueError("workers must be >= 1")
        if self.output_fps <= 0 or self.feature_fps <= 0:
            raise ValueError("output_fps and feature_fps must be > 0")
