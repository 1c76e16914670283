"""MuJoCo motion tracking: environment, PPO teacher, rollouts, MCAP logs.

Modules (one concern each; importing this package imports none of them, so worker processes
stay free of torch):

- :mod:`~lla_tasks.sim.config`: ``SimConfig``, ``TeacherConfig``, ``FilterConfig`` and the
  motor table (armature, torque limits per motor class).
- :mod:`~lla_tasks.sim.model`: the robot on a floor with PD position actuators
  (``Kp = J ω²``, ``Kd = 2 ζ J ω``).
- :mod:`~lla_tasks.sim.reference`: retargeted qpos → cached body poses and velocities.
- :mod:`~lla_tasks.sim.observations`, :mod:`~lla_tasks.sim.rewards`,
  :mod:`~lla_tasks.sim.terminations`: short named terms over batched numpy arrays.
- :mod:`~lla_tasks.sim.env`: N environments in one process; :mod:`~lla_tasks.sim.vec_env`:
  across worker processes (shared memory); :mod:`~lla_tasks.sim.rsl_vecenv`: rsl-rl adapter.
- :mod:`~lla_tasks.sim.teacher`: PPO training (rsl-rl), checkpoints, resume, curves.
- :mod:`~lla_tasks.sim.rollout`: deterministic rollouts, PD-replay baseline, MPJPE, success.
- :mod:`~lla_tasks.sim.mcap_log`, :mod:`~lla_tasks.sim.inspect`: Foxglove MCAP logs, summary,
  mp4 export.
- :mod:`~lla_tasks.sim.bench`: ``lla bench sim``.

Frames: world Z-up, metres, radians, quaternions ``w, x, y, z``; "local" means the robot's
root (pelvis) frame.
"""

__all__: list[str] = []
