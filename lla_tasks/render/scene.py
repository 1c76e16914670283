"""MuJoCo scenes for off-screen rendering: the human capsule skeleton and the robot on a stage.

Both scenes share one *stage* (:func:`add_stage`): a checkered floor at z = 0 (0.5 m squares), a
directional key light and a fill light, the headlight, and an off-screen buffer of the render
size. The world is Z-up (x forward, y left, z up), metres.

- :class:`HumanScene`: one mocap body per SMPL-22 bone (21), each holding a capsule along its
  local z axis, plus a head sphere. Each frame the capsule of bone (parent → child) is centred
  on the midpoint of the two joints and its z axis turned onto the bone direction; capsule
  lengths are the clip's median bone lengths. Colours: left limbs blue, right limbs red, trunk
  and head grey (the VLM prompt tells the model so).
- :class:`RobotScene`: the registered robot's MJCF (through mujoco_menagerie, the same entry
  :func:`lla_tasks.robots.load_robot_model` compiles) on the stage; posed from qpos (free joint
  position + quaternion ``wxyz``, then hinges, in the spec's joint order).
- :class:`OffscreenRenderer`: a tracking free camera (lookat, azimuth, elevation, distance)
  and ``render() -> (H, W, 3) uint8 RGB``.

``MUJOCO_GL`` defaults to ``egl`` (Mesa software rendering works on CPU-only machines); it must
be set before anything imports mujoco, since mujoco picks its GL backend at import.
"""

from __future__ import annotations

import os
import threading

os.environ.setdefault("MUJOCO_GL", "egl")

from dataclasses import dataclass  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from lla_tasks.errors import LlaError, MissingAssetError  # noqa: E402
from lla_tasks.motion import rotations  # noqa: E402
from lla_tasks.motion.skeleton import JOINT_INDEX, JOINT_NAMES, PARENTS  # noqa: E402

__all__ = [
    "RenderError",
    "BONES",
    "CameraPose",
    "add_stage",
    "HumanScene",
    "RobotScene",
    "OffscreenRenderer",
    "gl_backend",
    "smooth_track",
    "human_facing_yaw",
    "tracking_cameras",
    "render_human_frames",
    "render_robot_frames",
    "human_renderer",
    "robot_renderer",
]

#: SMPL-22 bones as (parent joint, child joint) indices, bone k ends at joint k + 1.
BONES: tuple[tuple[int, int], ...] = tuple((PARENTS[j], j) for j in range(1, len(PARENTS)))

_LEFT_RGBA = (0.20, 0.45, 0.90, 1.0)
_RIGHT_RGBA = (0.90, 0.30, 0.25, 1.0)
_CENTRE_RGBA = (0.85, 0.85, 0.80, 1.0)
#: Capsule radius (m, for a 1.7 m subject) by the bone's child joint name without its side.
_RADIUS = {"hip": 0.06, "spine1": 0.09, "knee": 0.065, "spine2": 0.10, "ankle": 0.05,
           "spine3": 0.11, "foot": 0.04, "neck": 0.05, "collar": 0.05, "head": 0.045,
           "shoulder": 0.055, "elbow": 0.045, "wrist": 0.04}
#: Geom groups of a :class:`RobotScene`: visual meshes and collision geoms.
VISUAL_GROUP, COLLISION_GROUP = 2, 3
_HEAD_RADIUS = 0.105  # m, for a 1.7 m subject
_INSTALL_HINT = (
    "MuJoCo off-screen rendering needs an OpenGL backend chosen by MUJOCO_GL before mujoco is "
    "imported: MUJOCO_GL=egl (Debian/Ubuntu: apt-get install libegl1 libgl1 libgles2 "
    "libegl-mesa0 libgl1-mesa-dri) or MUJOCO_GL=osmesa (apt-get install libosmesa6)."
)


class RenderError(LlaError):
    """Off-screen rendering is unavailable (no usable GL backend) or failed."""


def gl_backend() -> str:
    """The GL backend mujoco chose at import (``egl``, ``osmesa``, ``glfw``, …)."""
    from mujoco.rendering.classic import gl_context

    chosen = str(getattr(gl_context, "_MUJOCO_GL", "")).lower()
    return chosen or "glfw"


def add_stage(spec: mujoco.MjSpec, width: int, height: int, floor: bool = True) -> None:
    """Add the render stage to a model spec (in place).

    Args:
        spec: The model spec; its visual settings are changed.
        width: Off-screen buffer width (pixels), at least the render width.
        height: Off-screen buffer height (pixels).
        floor: Add the checkered z = 0 plane (skipped if the model has a plane already).
    """
    spec.visual.global_.offwidth = max(int(width), 16)
    spec.visual.global_.offheight = max(int(height), 16)
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.45, 0.45, 0.45]
    # No skybox (a black background): under software GL it costs ~30% of the frame time.
    spec.visual.quality.numslices = 16  # capsule tessellation; MuJoCo's 28 is not visible at 320 px
    spec.visual.quality.numstacks = 8
    spec.add_texture(name="lla_checker", type=mujoco.mjtTexture.mjTEXTURE_2D,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, rgb1=[0.42, 0.45, 0.48],
                     rgb2=[0.30, 0.32, 0.35], width=256, height=256)
    mat = spec.add_material(name="lla_floor", texrepeat=[1.0, 1.0], texuniform=True,
                            reflectance=0.0)
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "lla_checker"
    has_plane = any(g.type == mujoco.mjtGeom.mjGEOM_PLANE for g in spec.geoms)
    if floor and not has_plane:
        spec.worldbody.add_geom(name="lla_floor", type=mujoco.mjtGeom.mjGEOM_PLANE,
                                size=[0.0, 0.0, 0.05], material="lla_floor",
                                contype=0, conaffinity=0)
    spec.worldbody.add_light(name="lla_key", pos=[2.0, -2.0, 4.0], dir=[-0.4, 0.4, -1.0],
                             type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, castshadow=True,
                             diffuse=[0.55, 0.55, 0.55], ambient=[0.1, 0.1, 0.1])
    spec.worldbody.add_light(name="lla_fill", pos=[-2.0, 2.0, 3.0], dir=[0.5, -0.5, -1.0],
                             type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, castshadow=False,
                             diffuse=[0.25, 0.25, 0.25])


def _bone_style(child: int) -> tuple[float, tuple[float, float, float, float]]:
    """Radius (m, 1.7 m subject) and RGBA of the bone ending at joint ``child``."""
    name = JOINT_NAMES[child]
    side = name.split("_", 1)[0] if name.startswith(("left_", "right_")) else ""
    key = name.split("_", 1)[1] if side else name
    rgba = _LEFT_RGBA if side == "left" else _RIGHT_RGBA if side == "right" else _CENTRE_RGBA
    return _RADIUS[key], rgba


class HumanScene:
    """The capsule skeleton: 21 bone capsules + a head sphere, posed from SMPL-22 joints.

    Args:
        width: Render width (pixels), sizes the off-screen buffer.
        height: Render height (pixels).
    """

    def __init__(self, width: int, height: int) -> None:
        spec = mujoco.MjSpec()
        spec.modelname = "lla_human"
        add_stage(spec, width, height)
        for _, child in BONES:
            radius, rgba = _bone_style(child)
            body = spec.worldbody.add_body(name=f"bone_{JOINT_NAMES[child]}", mocap=True)
            body.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[radius, 0.1, 0.0],
                          rgba=list(rgba), contype=0, conaffinity=0)
        head = spec.worldbody.add_body(name="head_ball", mocap=True)
        head.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[_HEAD_RADIUS, 0.0, 0.0],
                      rgba=list(_CENTRE_RGBA), contype=0, conaffinity=0)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self._capsules = np.array([self.model.body(f"bone_{JOINT_NAMES[c]}").geomadr[0]
                                   for _, c in BONES])  # (21,) geom ids
        self._head_geom = int(self.model.body("head_ball").geomadr[0])
        self._half = np.full(len(BONES), 0.1)  # (21,) capsule half lengths, m
        self._head_offset = 0.08  # m, from the head joint along neck -> head

    def set_body(self, joints: np.ndarray, height_m: float = 1.7) -> None:
        """Size the capsules for one clip: median bone lengths, radii scaled by height.

        Args:
            joints: ``(T, 22, 3)`` joint positions (m).
            height_m: The subject's standing height (m).
        """
        par = np.array([p for p, _ in BONES])
        chi = np.array([c for _, c in BONES])
        lengths = np.median(np.linalg.norm(joints[:, chi] - joints[:, par], axis=-1), axis=0)
        scale = float(np.clip(height_m / 1.7, 0.5, 1.5))
        for k, (_, child) in enumerate(BONES):
            radius = _bone_style(child)[0] * scale
            half = max(0.5 * float(lengths[k]) - 0.5 * radius, 1e-3)
            g = self._capsules[k]
            self.model.geom_size[g] = (radius, half, 0.0)
            self.model.geom_rbound[g] = radius + half
            self._half[k] = half
        self.model.geom_size[self._head_geom] = (_HEAD_RADIUS * scale, 0.0, 0.0)
        self.model.geom_rbound[self._head_geom] = _HEAD_RADIUS * scale
        self._head_offset = 0.08 * scale

    def pose(self, frame: np.ndarray) -> None:
        """Place the capsules on one frame of joints ``(22, 3)`` (m) and update kinematics."""
        quat = np.zeros(4)
        for k, (parent, child) in enumerate(BONES):
            a, b = frame[parent], frame[child]
            d = b - a
            self.data.mocap_pos[k] = 0.5 * (a + b)
            mujoco.mju_quatZ2Vec(quat, d if np.linalg.norm(d) > 1e-9 else np.array([0, 0, 1.0]))
            self.data.mocap_quat[k] = quat
        neck, head = frame[JOINT_INDEX["neck"]], frame[JOINT_INDEX["head"]]
        up = head - neck
        up = up / max(float(np.linalg.norm(up)), 1e-9)
        self.data.mocap_pos[len(BONES)] = head + self._head_offset * up
        self.data.mocap_quat[len(BONES)] = (1.0, 0.0, 0.0, 0.0)
        mujoco.mj_kinematics(self.model, self.data)


def _robot_mjspec(robot: str, menagerie_root: str | None) -> tuple[mujoco.MjSpec, object]:
    """The robot's MJCF spec through mujoco_menagerie, and its :class:`RobotSpec`."""
    import mujoco_menagerie as mm

    from lla_tasks.robots import get_robot

    rspec = get_robot(robot)
    try:
        cache = mm.Cache(root=menagerie_root) if menagerie_root else None
        return mm.get(rspec.menagerie_name).spec(rspec.model_name, cache), rspec
    except mm.MenagerieError as exc:
        raise MissingAssetError(f"robot model {rspec.menagerie_name}/{rspec.model_name} for "
                                f"{robot!r} is unavailable: {exc}") from exc


class RobotScene:
    """A registered robot on the render stage, posed from qpos.

    Args:
        robot: Registered robot name (``unitree_g1``, ``booster_t1``).
        width: Render width (pixels).
        height: Render height (pixels).
        menagerie_root: Robot model folder (``None`` = ``MENAGERIE_ROOT`` or the package cache).

    Raises:
        MissingAssetError: the robot or its model is unavailable, or its joints differ from the
            spec's joint order (qpos would be misread).
    """

    def __init__(self, robot: str, width: int, height: int,
                 menagerie_root: str | None = None) -> None:
        from lla_tasks.robots import hinge_joint_names

        mjspec, rspec = _robot_mjspec(robot, menagerie_root)
        add_stage(mjspec, width, height)
        self.model = mjspec.compile()
        self.data = mujoco.MjData(self.model)
        self.spec = rspec
        if tuple(hinge_joint_names(self.model)) != tuple(rspec.joint_names):  # type: ignore[attr-defined]
            raise MissingAssetError(f"{robot}: model joints differ from the spec's joint_names")
        self._regroup_geoms()

    def _regroup_geoms(self) -> None:
        """Visual geoms (no collisions) to group 2, collision geoms to group 3 (opaque grey).

        Menagerie models disagree on groups (the G1 draws meshes in group 2, the T1 in group 1),
        so the renderer selects by this rule instead. Planes stay in group 0.
        """
        m = self.model
        for g in range(m.ngeom):
            if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE:
                m.geom_group[g] = 0
            elif m.geom_contype[g] == 0 and m.geom_conaffinity[g] == 0:
                m.geom_group[g] = VISUAL_GROUP
            else:
                m.geom_group[g] = COLLISION_GROUP
                if m.geom_rgba[g, 3] < 1.0:
                    m.geom_rgba[g] = (0.72, 0.72, 0.74, 1.0)
        if not np.any(m.geom_group == VISUAL_GROUP):  # collision-only model: draw what it has
            m.geom_group[m.geom_group == COLLISION_GROUP] = VISUAL_GROUP

    @property
    def nq(self) -> int:
        """Configuration size (7 + hinges)."""
        return int(self.model.nq)

    def pose(self, qpos: np.ndarray) -> None:
        """Set one configuration ``(nq,)`` (free joint pos m + quat wxyz, hinges rad)."""
        self.data.qpos[:] = qpos
        mujoco.mj_kinematics(self.model, self.data)

    def standing_height(self) -> float:
        """Vertical extent (m) of the geoms in the current pose (from their bounding boxes)."""
        m, d = self.model, self.data
        top, bottom = [], []
        for g in range(m.ngeom):
            if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE:
                continue
            rot = d.geom_xmat[g].reshape(3, 3)
            centre = d.geom_xpos[g, 2] + rot[2] @ m.geom_aabb[g, :3]
            half = np.abs(rot[2]) @ m.geom_aabb[g, 3:]
            top.append(centre + half)
            bottom.append(centre - half)
        return float(max(top) - min(bottom)) if top else 1.0


@dataclass(frozen=True)
class CameraPose:
    """A free camera: looks at ``lookat`` (m) from ``distance`` (m) along azimuth/elevation.

    MuJoCo's convention: the camera looks along (cos az·cos el, sin az·cos el, sin el), azimuth
    and elevation in degrees, so a negative elevation looks down.
    """

    lookat: tuple[float, float, float]
    azimuth: float
    elevation: float
    distance: float


class OffscreenRenderer:
    """Off-screen RGB rendering of one model with a free camera.

    Args:
        model: The compiled model (its off-screen buffer must be at least width × height).
        width: Image width (pixels).
        height: Image height (pixels).
        shadows: Enable the shadow pass.
        geom_groups: Geom groups to draw (``None`` = MuJoCo's default groups 0–2).

    Raises:
        RenderError: no GL context could be created (the message says what to install).
    """

    def __init__(self, model: mujoco.MjModel, width: int, height: int, shadows: bool = False,
                 geom_groups: tuple[int, ...] | None = None) -> None:
        backend = gl_backend()
        if backend == "glfw" and not os.environ.get("DISPLAY"):
            raise RenderError(f"mujoco was imported with the glfw GL backend and there is no "
                              f"display (MUJOCO_GL={os.environ.get('MUJOCO_GL')!r} was set too "
                              f"late or not at all). {_INSTALL_HINT}")
        try:
            self._renderer = mujoco.Renderer(model, height=height, width=width)
        except Exception as exc:  # noqa: BLE001 - any GL failure means the same to the user
            raise RenderError(f"could not create a GL context with MUJOCO_GL={backend!r}: "
                              f"{type(exc).__name__}: {exc}. {_INSTALL_HINT}") from exc
        self._shadows = shadows
        self._option = mujoco.MjvOption()
        if geom_groups is not None:
            self._option.geomgroup[:] = [int(g in geom_groups) for g in range(6)]
        self._camera = mujoco.MjvCamera()
        self._camera.type = mujoco.mjtCamera.mjCAMERA_FREE

    def render(self, data: mujoco.MjData, camera: CameraPose) -> np.ndarray:
        """Render ``data`` (kinematics already updated) to an ``(H, W, 3)`` uint8 RGB image.

        The first frame after a camera jump (a new clip) differs from a repeat of it in a few
        horizon pixels (measured; MuJoCo places the infinite floor from the previous camera),
        so the frame loops render a throw-away primer frame first: output bytes then do not
        depend on which clip was rendered before.
        """
        cam = self._camera
        cam.lookat[:] = camera.lookat
        cam.azimuth, cam.elevation, cam.distance = camera.azimuth, camera.elevation, camera.distance
        self._renderer.update_scene(data, camera=cam, scene_option=self._option)
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = int(self._shadows)
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
        return self._renderer.render().copy()

    def close(self) -> None:
        """Free the GL context."""
        self._renderer.close()

    def __enter__(self) -> OffscreenRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


_LOCAL = threading.local()


def _cached(key: tuple, factory: object) -> object:
    """A per-thread cache of scenes with their GL contexts (creating one costs ~0.3 s).

    Rendered pixels never depend on it: every clip re-sizes the capsules and poses every body.
    """
    cache = getattr(_LOCAL, "cache", None)
    if cache is None:
        cache = _LOCAL.cache = {}
    if key not in cache:
        cache[key] = factory()  # type: ignore[operator]
    return cache[key]


def human_renderer(width: int, height: int,
                   shadows: bool = False) -> tuple[HumanScene, OffscreenRenderer]:
    """The calling thread's human scene and renderer of this size (built once per thread)."""
    def build() -> tuple[HumanScene, OffscreenRenderer]:
        scene = HumanScene(width, height)
        return scene, OffscreenRenderer(scene.model, width, height, shadows)

    return _cached(("human", width, height, shadows), build)  # type: ignore[return-value]


def robot_renderer(robot: str, width: int, height: int, shadows: bool = False,
                   meshes: bool = True, menagerie_root: str | None = None,
                   ) -> tuple[RobotScene, OffscreenRenderer]:
    """The calling thread's robot scene and renderer (built once per thread and settings).

    ``meshes`` draws the visual geoms (no collisions), else the collision geoms.
    """
    def build() -> tuple[RobotScene, OffscreenRenderer]:
        scene = RobotScene(robot, width, height, menagerie_root)
        groups = (0, VISUAL_GROUP) if meshes else (0, COLLISION_GROUP)
        return scene, OffscreenRenderer(scene.model, width, height, shadows, groups)

    key = ("robot", robot, width, height, shadows, meshes, menagerie_root)
    return _cached(key, build)  # type: ignore[return-value]


def smooth_track(points: np.ndarray, fps: float, window_s: float) -> np.ndarray:
    """Centred moving average of a ``(N, D)`` track over ``window_s`` seconds (edges padded)."""
    n = max(int(round(window_s * fps)), 1)
    if n <= 1 or len(points) < 2:
        return points.astype(np.float64).copy()
    kernel = np.ones(n) / n
    pad = np.pad(points.astype(np.float64), ((n // 2, n - 1 - n // 2), (0, 0)), mode="edge")
    return np.stack([np.convolve(pad[:, d], kernel, mode="valid") for d in range(points.shape[1])],
                    axis=1)


def human_facing_yaw(frame: np.ndarray) -> float:
    """Facing yaw (rad, about +z, 0 = +x) of one ``(22, 3)`` frame from hips and shoulders."""
    i = JOINT_INDEX
    across = (frame[i["left_hip"]] - frame[i["right_hip"]]
              + frame[i["left_shoulder"]] - frame[i["right_shoulder"]])
    forward = np.cross(across, (0.0, 0.0, 1.0))  # left x up = forward
    return float(np.arctan2(forward[1], forward[0]))


def tracking_cameras(root_xy: np.ndarray, yaw0: float, fps: float, subject_height: float,
                     distance: float, azimuth: float, elevation: float,
                     smoothing_s: float) -> list[CameraPose]:
    """One camera per frame following the smoothed root, at a fixed world azimuth.

    Args:
        root_xy: ``(N, 2)`` root positions (m) at ``fps``.
        yaw0: The subject's initial facing (rad); the azimuth is relative to it.
        fps: Frame rate of ``root_xy``.
        subject_height: Standing height (m): the camera aims at half of it and its distance
            scales with it (``distance`` is for a 1.7 m subject).
        distance: Camera distance (m) for a 1.7 m subject.
        azimuth: Degrees from the subject's front, positive towards its left.
        elevation: Degrees (negative looks down).
        smoothing_s: Moving-average window of the root track (s).
    """
    track = smooth_track(root_xy, fps, smoothing_s)  # (N, 2)
    look_dir = np.degrees(yaw0) + azimuth + 180.0  # camera in front of the subject, looking back
    dist = distance * float(np.clip(subject_height / 1.7, 0.5, 1.5))
    z = 0.5 * subject_height
    return [CameraPose((float(x), float(y), z), float(look_dir), elevation, dist)
            for x, y in track]


def render_human_frames(joints: np.ndarray, fps: float, height_m: float, width: int,
                        height: int, stride: int = 1, shadows: bool = False,
                        distance: float = 3.2, azimuth: float = 45.0, elevation: float = -15.0,
                        smoothing_s: float = 0.5) -> list[np.ndarray]:
    """Render every ``stride``-th frame of a clip's capsule skeleton.

    Args:
        joints: ``(T, 22, 3)`` joint positions (m, Z-up) at ``fps``.
        fps: Frame rate of ``joints``.
        height_m: Subject standing height (m).
        width, height: Image size (pixels).
        stride: Frame step.
        shadows, distance, azimuth, elevation, smoothing_s: See :class:`RenderConfig`.

    Returns:
        ``ceil(T / stride)`` images, each ``(height, width, 3)`` uint8 RGB.
    """
    idx = np.arange(0, len(joints), stride)
    cams = tracking_cameras(joints[:, 0, :2], human_facing_yaw(joints[0]), fps, height_m,
                            distance, azimuth, elevation, smoothing_s)
    scene, renderer = human_renderer(width, height, shadows)
    scene.set_body(joints, height_m)
    scene.pose(joints[0])
    renderer.render(scene.data, cams[0])  # primer: see OffscreenRenderer.render
    frames = []
    for t in idx:
        scene.pose(joints[t])
        frames.append(renderer.render(scene.data, cams[t]))
    return frames


def render_robot_frames(robot: str, qpos: np.ndarray, qpos_fps: float, times: np.ndarray,
                        width: int, height: int, shadows: bool = False, meshes: bool = True,
                        distance: float = 3.2, azimuth: float = 45.0, elevation: float = -15.0,
                        smoothing_s: float = 0.5,
                        menagerie_root: str | None = None) -> list[np.ndarray]:
    """Render a robot motion at the given times.

    Args:
        robot: Registered robot name.
        qpos: ``(T_q, nq)`` configurations at ``qpos_fps`` (free joint pos m + quat wxyz first).
        qpos_fps: Rate of ``qpos`` (the retarget stage writes 50 Hz).
        times: ``(N,)`` seconds to render (the nearest configuration is used).
        width, height: Image size (pixels).
        meshes: Draw the visual geoms rather than the collision geoms.
        shadows, distance, azimuth, elevation, smoothing_s: See :class:`RenderConfig`.
        menagerie_root: Robot model folder (``None`` = ``MENAGERIE_ROOT`` or the package cache).

    Returns:
        ``N`` images ``(height, width, 3)`` uint8 RGB.

    Raises:
        ValueError: ``qpos`` is not ``(T, nq)`` for this robot.
    """
    scene, renderer = robot_renderer(robot, width, height, shadows, meshes, menagerie_root)
    if qpos.ndim != 2 or qpos.shape[1] != scene.nq:
        raise ValueError(f"qpos must be (T, {scene.nq}) for {robot}, got {qpos.shape}")
    scene.pose(qpos[0])
    robot_height = float(np.clip(scene.standing_height(), 0.8, 2.2))
    yaw0 = float(rotations.quat_yaw(qpos[0, 3:7]))
    cams = tracking_cameras(qpos[:, :2], yaw0, qpos_fps, robot_height, distance, azimuth,
                            elevation, smoothing_s)
    rows = np.clip(np.round(np.asarray(times) * qpos_fps).astype(int), 0, len(qpos) - 1)
    renderer.render(scene.data, cams[0])  # primer: see OffscreenRenderer.render
    frames = []
    for r in rows:
        scene.pose(qpos[r])
        frames.append(renderer.render(scene.data, cams[r]))
    return frames
