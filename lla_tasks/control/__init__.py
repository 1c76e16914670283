"""Low-level controllers that execute motion tokens in physics.

- :mod:`~lla_tasks.control.student`: the vocabulary-directed student (paper §3.2): a CVAE
  policy distilled from the tracking teacher with DAgger, driven by motion tokens only at
  run time.
"""

__all__: list[str] = []
