"""``RenderConfig``: the ``render`` block of params.yaml.

Defaults are sized for the 2-core laptop run: 320×240 pixels, every second 20 fps frame
(videos at 10 fps), no shadows (software GL spends most of its time on the shadow pass).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

__all__ = ["RenderConfig", "SUBJECTS"]

#: What can be rendered: the human capsule skeleton and the retargeted robot.
SUBJECTS: tuple[str, ...] = ("human", "robot")


@dataclass(frozen=True)
class RenderConfig:
    """The ``render`` block of params.yaml."""

    ingest_dir: str = "data/ingest"
    """Ingest output folder (clip table + 20 fps joints)."""
    retarget_dir: str = "data/retarget"
    """Retarget output folder; robot qpos is read from ``<retarget_dir>/<robot>/qpos/``."""
    robot: str = "unitree_g1"
    """Registered robot whose retargeted motion is rendered."""
    out_dir: str = "data/render"
    """Output folder: ``<clip_id>/{human,robot}.mp4``, ``<clip_id>/grid.png``, index, report."""
    subjects: tuple[str, ...] = SUBJECTS
    """Which of ``human`` / ``robot`` to render; a clip without robot qpos gets no robot video."""
    width: int = 320
    """Frame width (pixels)."""
    height: int = 240
    """Frame height (pixels)."""
    frame_stride: int = 2
    """Render every ``frame_stride``-th 20 fps frame (videos run at 20 / stride fps)."""
    grid_rows: int = 2
    """Rows of the frame grid PNG given to the VLM."""
    grid_cols: int = 4
    """Columns of the frame grid (rows × cols frames evenly spaced over the clip)."""
    grid_subject: Literal["human", "robot"] = "human"
    """Which subject's frames make the grid (falls back to human without robot qpos)."""
    max_clips: int = 0
    """Render only the first N clips by id (0 = all)."""
    workers: int = 1
    """Processes for per-clip rendering (1 = in process); each opens its own GL context."""
    shadows: bool = False
    """Shadow pass; off by default because it costs ~3x under Mesa software rendering."""
    camera_distance: float = 3.2
    """Camera distance (m) from the tracked root, for a 1.7 m subject (scaled by height)."""
    camera_azimuth: float = 45.0
    """Camera azimuth (deg) relative to the subject's initial facing (0 = from the front,
    positive = towards the subject's left); fixed for the clip so turns stay visible."""
    camera_elevation: float = -15.0
    """Camera elevation (deg; negative looks down)."""
    camera_smoothing_s: float = 0.5
    """Width (s) of the moving average of the tracked root position."""
    robot_meshes: bool = False
    """Draw the robot's visual geoms (meshes); the default draws its collision geoms (G1:
    capsules), ~8x faster under software GL (4 vs 33 frames/s measured at 320x240)."""
    menagerie_root: str = ""
    """Robot model folder for mujoco_menagerie ("" = ``MENAGERIE_ROOT`` or its cache)."""

    def __post_init__(self) -> None:
        bad = [s for s in self.subjects if s not in SUBJECTS]
        if bad or not self.subjects:
            raise ValueError(f"`subjects` must be a non-empty subset of {list(SUBJECTS)}, "
                             f"got {list(self.subjects)}")
        if not (16 <= self.width <= 4096 and 16 <= self.height <= 4096):
            raise ValueError("`width` and `height` must be in [16, 4096] pixels")
        if self.frame_stride < 1:
            raise ValueError("`frame_stride` must be >= 1")
        if self.grid_rows < 1 or self.grid_cols < 1:
            raise ValueError("`grid_rows` and `grid_cols` must be >= 1")
        if self.max_clips < 0:
            raise ValueError("`max_clips` must be >= 0 (0 = all clips)")
        if self.workers < 1:
            raise ValueError("`workers` must be >= 1")
        if self.camera_distance <= 0:
            raise ValueError("`camera_distance` must be > 0 m")
        if not -90.0 < self.camera_elevation < 90.0:
            raise ValueError("`camera_elevation` must be in (-90, 90) degrees")
        if self.camera_smoothing_s < 0:
            raise ValueError("`camera_smoothing_s` must be >= 0 s")

