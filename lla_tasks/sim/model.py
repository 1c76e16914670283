"""The simulation model: a registered robot on a floor, with PD position actuators.

``build_sim_model`` loads the robot's MJCF through mujoco_menagerie (as the robot registry
does), adds a textured floor plane and a light, sets the physics options (dt, integrator,
solver iterations), sets each hinge's armature from its motor class and adds one MuJoCo
``position`` actuator per hinge with ``Kp = J ω²``, ``Kd = 2 ζ J ω`` and force range
±effort limit.

Why MuJoCo actuators rather than PD torques computed in Python every substep: one
``mj_step(nstep=decimation)`` call per control step keeps the substep loop in C, and the
implicitfast integrator treats the actuator damping implicitly. Measured on the G1 (2-core
machine, dt 0.005): 27,400 physics steps/s with actuators and ``nstep=4`` against 25,600/s
with Python PD torques through ``qfrc_applied`` (7% slower, explicit damping).

Index conventions: joint arrays ``(nj,)`` follow the model's hinge order (= qpos order after
the free joint); body ids are MuJoCo's (0 is the world).
"""

from __future__ import annotations

import logging
import re
from dataclasses import dataclass

import mujoco
import numpy as np

from lla_tasks.errors import MissingAssetError
from lla_tasks.robots.registry import RobotSpec, get_robot, hinge_joint_names, nominal_qpos
from lla_tasks.sim.config import DEFAULT_MOTOR, MOTOR_CLASSES, MotorClass, SimConfig

__all__ = ["SimModel", "build_sim_model", "motor_classes", "pd_gains"]

log = logging.getLogger(__name__)

_INTEGRATORS = {
    "euler": mujoco.mjtIntegrator.mjINT_EULER,
    "rk4": mujoco.mjtIntegrator.mjINT_RK4,
    "implicit": mujoco.mjtIntegrator.mjINT_IMPLICIT,
    "implicitfast": mujoco.mjtIntegrator.mjINT_IMPLICITFAST,
}


@dataclass(frozen=True, eq=False)
class SimModel:
    """The compiled model and every index the environment needs.

    Joint arrays are ``(nj,)`` in hinge order; ``*_geoms`` masks are ``(ngeom,)`` bool.
    """

    robot: RobotSpec
    """The registry spec."""
    model: mujoco.MjModel
    """Compiled model (floor, actuators, armature); treat as read-only, copy to randomise."""
    decimation: int
    """Physics steps per control step."""
    joint_names: tuple[str, ...]
    """Actuated hinge names, in qpos order."""
    qpos_adr: np.ndarray
    """``(nj,)`` qpos index of each hinge."""
    dof_adr: np.ndarray
    """``(nj,)`` qvel index of each hinge."""
    root_body: int
    """Body id of the free-joint body (the paper's root)."""
    tracked_bodies: np.ndarray
    """``(K,)`` body ids of the tracked bodies: the registry's key bodies, plus the root, the
    anchor and the end effectors when the key bodies lack them."""
    tracked_names: tuple[str, ...]
    """Their names."""
    root_index: int
    """Index of the root body in ``tracked_bodies``."""
    anchor_index: int
    """Index of the anchor body (the torso) in ``tracked_bodies``."""
    end_effector_index: np.ndarray
    """``(E,)`` indices in ``tracked_bodies`` of the bodies whose height error terminates."""
    motor: tuple[str, ...]
    """Motor class name per hinge."""
    kp: np.ndarray
    """``(nj,)`` stiffness (N·m/rad)."""
    kd: np.ndarray
    """``(nj,)`` damping (N·m·s/rad)."""
    armature: np.ndarray
    """``(nj,)`` reflected rotor inertia (kg·m²)."""
    effort_limit: np.ndarray
    """``(nj,)`` torque limit (N·m)."""
    action_scale: np.ndarray
    """``(nj,)`` radians of target per unit action (factor · effort / Kp)."""
    nominal_q: np.ndarray
    """``(nj,)`` nominal joint angles (rad)."""
    nominal_qpos: np.ndarray
    """``(nq,)`` nominal standing qpos (soles on z = 0, root at the origin)."""
    joint_range: np.ndarray
    """``(nj, 2)`` hard joint limits (rad)."""
    floor_geom: int
    """Geom id of the floor plane."""
    foot_geoms: np.ndarray
    """``(ngeom,)`` geoms of the foot bodies and their descendants."""
    contact_ok_geoms: np.ndarray
    """``(ngeom,)`` geoms whose contacts are not penalised (feet, hands) plus the floor."""

    @property
    def num_joints(self) -> int:
        return len(self.joint_names)

    @property
    def control_dt(self) -> float:
        """Control period (s)."""
        return float(self.model.opt.timestep) * self.decimation

    def body_names(self) -> list[str]:
        """Names of bodies 1 … nbody−1 (the world excluded)."""
        return [self.model.body(b).name for b in range(1, self.model.nbody)]


def motor_classes(robot: RobotSpec, joint_names: list[str]) -> list[tuple[str, MotorClass]]:
    """The motor class of each hinge from the robot's actuator groups (first match wins)."""
    out = []
    for j in joint_names:
        found = None
        for group in robot.actuator_groups:
            if any(re.fullmatch(p, j) for p in group.patterns):
                found = group.motor
                break
        if found is None:
            log.warning("%s: joint %s is in no actuator group; using a 5020", robot.name, j)
            out.append(("default", DEFAULT_MOTOR))
        elif found not in MOTOR_CLASSES:
            raise MissingAssetError(f"{robot.name}: motor class {found!r} (joint {j}) is not in "
                                    f"lla_tasks.sim.config.MOTOR_CLASSES")
        else:
            out.append((found, MOTOR_CLASSES[found]))
    return out


def pd_gains(armature: np.ndarray, omega: float, zeta: float) -> tuple[np.ndarray, np.ndarray]:
    """``Kp = J ω²`` and ``Kd = 2 ζ J ω`` for armatures ``J (nj,)`` (kg·m²), ω in rad/s."""
    return armature * omega**2, 2.0 * zeta * armature * omega


def _robot_mjspec(robot: RobotSpec) -> mujoco.MjSpec:
    import mujoco_menagerie as mm

    try:
        return mm.get(robot.menagerie_name).spec(robot.model_name)
    except mm.MenagerieError as exc:
        raise MissingAssetError(f"robot model {robot.menagerie_name}/{robot.model_name} is "
                                f"unavailable: {exc}") from exc


def _add_scene(spec: mujoco.MjSpec) -> None:
    """Checkered floor plane named ``floor`` at z = 0, a directional light, offscreen size."""
    tex = spec.add_texture(name="floor_grid", type=mujoco.mjtTexture.mjTEXTURE_2D,
                           builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, width=256, height=256,
                           rgb1=[0.25, 0.3, 0.35], rgb2=[0.4, 0.45, 0.5])
    mat = spec.add_material(name="floor_mat", texrepeat=[8, 8], reflectance=0.1)
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = tex.name
    planes = [g for g in spec.geoms if g.type == mujoco.mjtGeom.mjGEOM_PLANE]
    if planes:  # the model brings its own ground (T1): use it as the floor
        planes[0].name = "floor"
        planes[0].material = "floor_mat"
    else:
        spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE,
                                size=[0, 0, 0.05], material="floor_mat", contype=1, conaffinity=1)
    spec.worldbody.add_light(name="sun", pos=[0, 0, 4], dir=[0, 0, -1], castshadow=False,
                             type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL)
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 960


def _add_actuators(spec: mujoco.MjSpec, names: list[str], kp: np.ndarray, kd: np.ndarray,
                   armature: np.ndarray, effort: np.ndarray) -> None:
    for a in list(spec.actuators):  # the robot's own motors (T1) are replaced
        spec.delete(a)
    joints = {j.name: j for j in spec.joints}
    for i, name in enumerate(names):
        joints[name].armature = float(armature[i])
        act = spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=float(kp[i]), kv=float(kd[i]))
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = [-float(effort[i]), float(effort[i])]
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE


def _disable_self_collisions(spec: mujoco.MjSpec) -> None:
    """Robot geoms collide with the floor only: robot ``contype 2 / conaffinity 1``, floor
    ``1 / 2`` (MuJoCo pairs two geoms when ``contype_a & conaffinity_b`` or the reverse is
    non-zero). Visual-only geoms (both 0) stay out of collision."""
    for g in spec.geoms:
        if g.name == "floor":
            g.contype, g.conaffinity = 1, 2
        elif g.contype or g.conaffinity:
            g.contype, g.conaffinity = 2, 1


def _geom_mask(model: mujoco.MjModel, bodies: list[int]) -> np.ndarray:
    """Geoms attached to ``bodies`` or any of their descendants."""
    keep = np.zeros(model.nbody, dtype=bool)
    keep[bodies] = True
    for b in range(1, model.nbody):  # parents precede children in MuJoCo's body order
        keep[b] |= keep[model.body_parentid[b]] and model.body_parentid[b] != 0
    return keep[model.geom_bodyid]


def _body_ids(model: mujoco.MjModel, names: tuple[str, ...] | list[str]) -> np.ndarray:
    ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n) for n in names]
    missing = [n for n, i in zip(names, ids, strict=True) if i < 0]
    if missing:
        raise MissingAssetError(f"bodies {missing} are not in the simulation model")
    return np.asarray(ids, dtype=np.int64)


def build_sim_model(cfg: SimConfig) -> SimModel:
    """Compile the robot of ``cfg.robot`` for tracking (see the module docstring).

    Raises:
        MissingAssetError: the robot model or a body the registry names is unavailable.
    """
    robot = get_robot(cfg.robot)
    spec = _robot_mjspec(robot)
    _add_scene(spec)
    spec.option.timestep = cfg.physics_dt
    spec.option.integrator = _INTEGRATORS[cfg.integrator]
    spec.option.iterations = cfg.solver_iterations
    spec.option.ls_iterations = cfg.ls_iterations
    names = hinge_joint_names(spec.compile())
    classes = motor_classes(robot, names)
    armature = np.array([c.armature for _, c in classes])
    effort = np.array([c.effort_limit for _, c in classes])
    kp, kd = pd_gains(armature, cfg.pd.omega, cfg.pd.damping_ratio)
    _add_actuators(spec, names, kp, kd, armature, effort)
    if not cfg.self_collisions:
        _disable_self_collisions(spec)
    model = spec.compile()
    jids = [model.joint(n).id for n in names]
    if model.jnt_type[0] != mujoco.mjtJoint.mjJNT_FREE or model.jnt_bodyid[0] != model.body(
            robot.root_body).id:
        raise MissingAssetError(f"{robot.name}: the first joint must be the root's free joint")
    nominal = nominal_qpos(model, robot)
    qpos_adr = model.jnt_qposadr[jids].astype(np.int64)
    wrists = [robot.target("left_wrist").body, robot.target("right_wrist").body]
    feet = list(robot.foot_bodies)
    floor = model.geom("floor").id
    ok = _geom_mask(model, list(_body_ids(model, feet + wrists)))
    ok[floor] = True
    tracked = list(dict.fromkeys([*robot.key_bodies, robot.root_body, robot.torso_body,
                                  *feet, *wrists]))
    return SimModel(
        robot=robot, model=model, decimation=cfg.decimation, joint_names=tuple(names),
        qpos_adr=qpos_adr,
        dof_adr=model.jnt_dofadr[jids].astype(np.int64),
        root_body=model.body(robot.root_body).id,
        tracked_bodies=_body_ids(model, tracked), tracked_names=tuple(tracked),
        root_index=tracked.index(robot.root_body), anchor_index=tracked.index(robot.torso_body),
        end_effector_index=np.array([tracked.index(b) for b in feet + wrists]),
        motor=tuple(n for n, _ in classes), kp=kp, kd=kd, armature=armature, effort_limit=effort,
        action_scale=cfg.pd.action_scale_factor * effort / kp,
        nominal_q=nominal[qpos_adr].copy(), nominal_qpos=nominal,
        joint_range=model.jnt_range[jids].copy(), floor_geom=floor,
        foot_geoms=_geom_mask(model, list(_body_ids(model, feet))), contact_ok_geoms=ok,
    )
