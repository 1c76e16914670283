"""Robots registered by name: what the retargeter, the simulator and the features need to know.

A :class:`RobotSpec` is pure data (no MuJoCo objects): which mujoco_menagerie model to load, how
the SMPL-22 human joints map onto robot bodies (with offsets and IK costs), per-segment scale
multipliers, the nominal pose, feet, key bodies and actuator groups. :func:`load_robot_model`
compiles the model through the ``mujoco-menagerie`` package (offline with ``MENAGERIE_ROOT``)
and checks that every body and joint the spec names exists, raising
:class:`~lla_tasks.errors.MissingAssetError` naming the first missing one.

Frames: the world is Z-up (x forward, y left, z up), metres, radians. Orientation offsets are
unit quaternions ``(w, x, y, z)``; a position offset is expressed in the target frame of its body.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

from lla_tasks.errors import ConfigError, MissingAssetError
from lla_tasks.motion.skeleton import JOINT_NAMES

__all__ = [
    "REQUIRED_HUMAN_JOINTS",
    "SEGMENTS",
    "BodyTarget",
    "ActuatorGroup",
    "RobotSpec",
    "register_robot",
    "robot_names",
    "get_robot",
    "load_robot_model",
    "nominal_qpos",
    "hinge_joint_names",
]

#: Human joints every robot must map (SMPL-22 names); ``spine3`` stands for the torso.
REQUIRED_HUMAN_JOINTS: tuple[str, ...] = (
    "pelvis",
    "spine3",
    "left_hip",
    "right_hip",
    "left_knee",
    "right_knee",
    "left_ankle",
    "right_ankle",
    "left_shoulder",
    "right_shoulder",
    "left_elbow",
    "right_elbow",
    "left_wrist",
    "right_wrist",
)

#: Limb segments with a per-segment scale: name -> (proximal human joint, distal human joint).
SEGMENTS: dict[str, tuple[str, str]] = {
    "left_thigh": ("left_hip", "left_knee"),
    "right_thigh": ("right_hip", "right_knee"),
    "left_shin": ("left_knee", "left_ankle"),
    "right_shin": ("right_knee", "right_ankle"),
    "left_upper_arm": ("left_shoulder", "left_elbow"),
    "right_upper_arm": ("right_shoulder", "right_elbow"),
    "left_forearm": ("left_elbow", "left_wrist"),
    "right_forearm": ("right_elbow", "right_wrist"),
}


@dataclass(frozen=True)
class BodyTarget:
    """One human joint → robot body correspondence and its IK costs.

    A body with both costs 0 is not an IK task; it is still a key body target (measured).
    """

    human_joint: str
    """SMPL-22 joint name (HumanML3D order, see :mod:`lla_tasks.motion.skeleton`)."""
    body: str
    """Robot body name in the MJCF."""
    position_cost: float
    """Frame-task position cost (per metre); 0 leaves the position free."""
    orientation_cost: float
    """Frame-task orientation cost (per radian); 0 leaves the orientation free."""
    position_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Added to the target position, in the target's own frame (metres)."""
    orientation_offset: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    """Right-multiplied onto the target orientation, ``(w, x, y, z)``."""

    def __post_init__(self) -> None:
        if self.human_joint not in JOINT_NAMES:
            raise ConfigError(
                f"BodyTarget.human_joint {self.human_joint!r} is not an SMPL-22 joint"
            )
        if self.position_cost < 0 or self.orientation_cost < 0:
            raise ConfigError(f"BodyTarget {self.body!r}: costs must be >= 0")
        if abs(float(np.linalg.norm(self.orientation_offset)) - 1.0) > 1e-6:
            raise ConfigError(
                f"BodyTarget {self.body!r}: orientation_offset must be a unit quaternion"
            )

    @property
    def is_task(self) -> bool:
        """Whether this correspondence is an IK frame task (some cost is positive)."""
        return self.position_cost > 0 or self.orientation_cost > 0


@dataclass(frozen=True)
class ActuatorGroup:
    """Joints driven by one motor class (PD gains are derived per class by the physics stage)."""

    motor: str
    """Motor class name, e.g. ``"7520-22"``."""
    patterns: tuple[str, ...]
    """Regular expressions, each must ``fullmatch`` at least one hinge joint name."""


@dataclass(frozen=True)
class RobotSpec:
    """Everything the pipeline knows about one robot besides its MJCF.

    Mapping-like fields are tuples of pairs so that the spec stays hashable.
    """

    name: str
    """Registry name (``unitree_g1``, ``booster_t1``)."""
    menagerie_name: str
    """mujoco_menagerie robot name."""
    model_name: str
    """mujoco_menagerie entry point (an MJCF file of that robot)."""
    root_body: str
    """The body carrying the free joint."""
    pelvis_body: str
    """Body the human pelvis frame drives (may differ from the root, e.g. T1's ``Waist``)."""
    torso_body: str
    """Body the human torso frame drives."""
    waist_pivot_joint: str
    """Hinge whose anchor is the pivot between pelvis and torso."""
    joint_names: tuple[str, ...]
    """The actuated (hinge) joints in qpos order; checked against the model at load, so a
    model whose joint order changed fails loudly instead of mapping angles to wrong joints."""
    body_map: tuple[BodyTarget, ...]
    """Correspondences, one per human joint of :data:`REQUIRED_HUMAN_JOINTS` (more allowed)."""
    foot_bodies: tuple[str, str]
    """(left, right) foot bodies: their collision geoms are the soles."""
    key_bodies: tuple[str, ...]
    """Tracked bodies of the quality metric and the features (about 14)."""
    nominal_pose: tuple[tuple[str, float], ...]
    """Hinge joint name -> angle (rad); unnamed hinges are 0."""
    segment_scale: tuple[tuple[str, float], ...] = ()
    """Multipliers on the automatic robot/human length ratio per :data:`SEGMENTS` name."""
    actuator_groups: tuple[ActuatorGroup, ...] = ()
    """Motor classes of the actuated joints."""
    notes: str = field(default="", compare=False)
    """Free text: where the numbers come from."""

    def __post_init__(self) -> None:
        mapped = [b.human_joint for b in self.body_map]
        dup = sorted({j for j in mapped if mapped.count(j) > 1})
        if dup:
            raise ConfigError(f"RobotSpec {self.name!r}: human joints mapped twice: {dup}")
        missing = [j for j in REQUIRED_HUMAN_JOINTS if j not in mapped]
        if missing:
            raise ConfigError(f"RobotSpec {self.name!r}: body_map lacks human joints {missing}")
        unknown = [s for s, _ in self.segment_scale if s not in SEGMENTS]
        if unknown:
            raise ConfigError(
                f"RobotSpec {self.name!r}: unknown segments {unknown}; allowed: {sorted(SEGMENTS)}"
            )
        if any(v <= 0 for _, v in self.segment_scale):
            raise ConfigError(f"RobotSpec {self.name!r}: segment scales must be > 0")
        absent = [b for b in self.foot_bodies if b not in self.key_bodies]
        if absent:
            raise ConfigError(f"RobotSpec {self.name!r}: foot bodies {absent} must be key bodies")
        unmapped = [b for b in self.key_bodies if b not in {t.body for t in self.body_map}]
        if unmapped:
            raise ConfigError(
                f"RobotSpec {self.name!r}: key bodies {unmapped} have no body_map entry"
            )
        feet = (self.target("left_ankle").body, self.target("right_ankle").body)
        if feet != tuple(self.foot_bodies):
            raise ConfigError(
                f"RobotSpec {self.name!r}: foot_bodies {self.foot_bodies} must be "
                f"the ankle targets {feet}"
            )

    def target(self, human_joint: str) -> BodyTarget:
        """The correspondence of one human joint (KeyError naming it when absent)."""
        for b in self.body_map:
            if b.human_joint == human_joint:
                return b
        raise KeyError(f"{self.name}: no body mapped to human joint {human_joint!r}")

    def nominal_pose_dict(self) -> dict[str, float]:
        return dict(self.nominal_pose)

    @property
    def nq(self) -> int:
        """Configuration size: 7 (free root) + one per joint."""
        return 7 + len(self.joint_names)

    def key_body_rows(self) -> list[int]:
        """Index into :attr:`body_map` of each key body, in :attr:`key_bodies` order."""
        bodies = [t.body for t in self.body_map]
        return [bodies.index(b) for b in self.key_bodies]

    def segment_scale_dict(self) -> dict[str, float]:
        """Multiplier per segment (1.0 where the spec does not set one)."""
        out = dict.fromkeys(SEGMENTS, 1.0)
        out.update(self.segment_scale)
        return out

    def named_bodies(self) -> list[str]:
        """Every body name the spec refers to (for validation)."""
        names = [self.root_body, self.pelvis_body, self.torso_body, *self.foot_bodies]
        names += [b.body for b in self.body_map] + list(self.key_bodies)
        return list(dict.fromkeys(names))


_REGISTRY: dict[str, Callable[[], RobotSpec]] = {}


def register_robot(name: str, factory: Callable[[], RobotSpec]) -> None:
    """Register a robot spec factory under ``name`` (a later call replaces it)."""
    _REGISTRY[name] = factory


def robot_names() -> list[str]:
    """Registered robot names, sorted."""
    _ensure_builtin()
    return sorted(_REGISTRY)


def get_robot(name: str) -> RobotSpec:
    """The spec of a registered robot.

    Raises:
        MissingAssetError: no robot of that name is registered (the message lists them).
    """
    _ensure_builtin()
    if name not in _REGISTRY:
        raise MissingAssetError(f"robot {name!r} is not registered; known: {sorted(_REGISTRY)}")
    return _REGISTRY[name]()


def _ensure_builtin() -> None:
    if not _REGISTRY:
        from lla_tasks.robots import booster_t1, unitree_g1

        register_robot("unitree_g1", unitree_g1.spec)
        register_robot("booster_t1", booster_t1.spec)


def _menagerie_spec(spec: RobotSpec, menagerie_root: str | Path | None) -> mujoco.MjSpec:
    import mujoco_menagerie as mm

    try:
        robot = mm.get(spec.menagerie_name)
        cache = mm.Cache(root=menagerie_root) if menagerie_root is not None else None
        return robot.spec(spec.model_name, cache)
    except mm.MenagerieError as exc:
        raise MissingAssetError(
            f"robot model {spec.menagerie_name}/{spec.model_name} for {spec.name!r} is "
            f"unavailable: {exc}"
        ) from exc


def _add_floor(mjspec: mujoco.MjSpec) -> None:
    """Add a z = 0 collision plane named ``floor`` unless the model has a plane already."""
    if any(g.type == mujoco.mjtGeom.mjGEOM_PLANE for g in mjspec.geoms):
        return
    mjspec.worldbody.add_geom(
        name="floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[0.0, 0.0, 0.05],
        contype=1,
        conaffinity=1,
        rgba=[0.8, 0.8, 0.8, 1.0],
    )


def hinge_joint_names(model: mujoco.MjModel) -> list[str]:
    """Names of the hinge and slide joints in qpos order (the actuated coordinates)."""
    free = mujoco.mjtJoint.mjJNT_FREE
    return [model.joint(j).name for j in range(model.njnt) if model.jnt_type[j] != free]


def _validate(model: mujoco.MjModel, spec: RobotSpec) -> None:
    where = f"{spec.menagerie_name}/{spec.model_name}"
    for body in spec.named_bodies():
        if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body) < 0:
            raise MissingAssetError(f"{spec.name}: body {body!r} is not in model {where}")
    joints = hinge_joint_names(model)
    for jname in [*spec.joint_names, *spec.nominal_pose_dict(), spec.waist_pivot_joint]:
        if jname not in joints:
            raise MissingAssetError(f"{spec.name}: joint {jname!r} is not in model {where}")
    if tuple(joints) != tuple(spec.joint_names):
        raise MissingAssetError(
            f"{spec.name}: model {where} joints {joints} differ from the "
            f"spec's joint_names (order matters)"
        )
    root = model.body(spec.root_body)
    if root.jntnum[0] < 1 or model.jnt_type[root.jntadr[0]] != mujoco.mjtJoint.mjJNT_FREE:
        raise MissingAssetError(f"{spec.name}: root body {spec.root_body!r} has no free joint")
    for group in spec.actuator_groups:
        for pat in group.patterns:
            if not any(re.fullmatch(pat, j) for j in joints):
                raise MissingAssetError(
                    f"{spec.name}: actuator group {group.motor!r} pattern {pat!r} matches no joint"
                )


def load_robot_model(
    spec: RobotSpec, add_floor: bool = True, menagerie_root: str | Path | None = None
) -> mujoco.MjModel:
    """Compile the robot's MJCF through mujoco_menagerie and validate the spec against it.

    Args:
        spec: The robot spec.
        add_floor: Add a z = 0 collision plane named ``floor`` (if the model has no plane).
        menagerie_root: Folder laid out like mujoco_menagerie; ``None`` uses the package default
            (``MENAGERIE_ROOT`` if set, else its download cache).

    Returns:
        The compiled model (treat it as read-only; it may be shared).

    Raises:
        MissingAssetError: the model, or a body or joint the spec names, does not exist.
    """
    mjspec = _menagerie_spec(spec, menagerie_root)
    if add_floor:
        _add_floor(mjspec)
    model = mjspec.compile()
    _validate(model, spec)
    return model


def nominal_qpos(model: mujoco.MjModel, spec: RobotSpec) -> np.ndarray:
    """The nominal standing configuration with both soles resting on z = 0.

    The root is at the world origin in x, y with identity orientation; its height is chosen so
    that the lowest point of the foot collision geoms is exactly at z = 0.

    Returns:
        ``(nq,)`` float64 qpos.
    """
    from lla_tasks.robots.geometry import FootGeometry

    qpos = model.qpos0.copy()
    qadr = model.jnt_qposadr[model.body(spec.root_body).jntadr[0]]
    qpos[qadr : qadr + 7] = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)
    for jname, value in spec.nominal_pose:
        qpos[model.jnt_qposadr[model.joint(jname).id]] = value
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    lowest = FootGeometry(model, spec.foot_bodies).lowest_z(data).min()
    qpos[qadr + 2] = -lowest
    return qpos
