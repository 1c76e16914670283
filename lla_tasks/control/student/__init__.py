"""The vocabulary-directed student controller (paper §3.2, "Vocabulary-directed Student").

Modules (one concern each; importing this package imports none of them):

- :mod:`~lla_tasks.control.student.config`: ``StudentConfig`` (the ``student`` params block).
- :mod:`~lla_tasks.control.student.masking`: the random masking function M(g_track).
- :mod:`~lla_tasks.control.student.model`: the CVAE (prior ρ, residual encoder E, decoder D),
  the Gaussian KL, the observation normaliser.
- :mod:`~lla_tasks.control.student.policy`: a trained student as a controller
  (``StudentPolicy``, ``StudentController`` for ``rollout_clips``), token timing.
- :mod:`~lla_tasks.control.student.dagger`: DAgger distillation from the teacher (β mixing,
  aggregation, checkpoints every iteration, resume, curves).
- :mod:`~lla_tasks.control.student.runtime`: reference-free token execution in MuJoCo
  (``TokenRuntime``), fall detection without a reference.
- :mod:`~lla_tasks.control.student.executor`: ``StudentExecutor`` for ``lla command``.

Frames and units as in :mod:`lla_tasks.sim`: world Z-up, metres, radians, wxyz quaternions;
actions are the teacher's normalised residual joint targets.
"""

__all__: list[str] = []
