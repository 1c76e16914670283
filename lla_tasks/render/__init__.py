"""Off-screen MuJoCo rendering of human clips and retargeted robot motion (CPU, EGL).

- :mod:`lla_tasks.render.config`: :class:`RenderConfig` (the ``render`` params block).
- :mod:`lla_tasks.render.scene`: the stage (floor, lights), :class:`HumanScene` (capsule
  skeleton from SMPL-22 joints), :class:`RobotScene`, the tracking camera and frame loops.
- :mod:`lla_tasks.render.video`: mp4 writing (OpenCV ``mp4v``), the frame grid PNG, reading
  frames back for the VLM.
- :mod:`lla_tasks.render.bench`: rendered frames/s.

Importing :mod:`lla_tasks.render.scene` sets ``MUJOCO_GL=egl`` unless it is already set; it
only takes effect if mujoco has not been imported yet. The stage is
:mod:`lla_tasks.stages.render`.
"""

from lla_tasks.render.config import SUBJECTS, RenderConfig

__all__ = ["RenderConfig", "SUBJECTS"]
