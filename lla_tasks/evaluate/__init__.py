"""Evaluation: the humanoid motion–text evaluator and the paper's metrics (section 4).

- :mod:`~lla_tasks.evaluate.config` — ``EvaluatorConfig`` (params block ``evaluator``) and
  ``EvaluateConfig`` (block ``evaluate``).
- :mod:`~lla_tasks.evaluate.data` — the physical humanoid motion set (teacher rollouts, else
  the kinematic retarget, always named).
- :mod:`~lla_tasks.evaluate.motion_encoder`, :mod:`~lla_tasks.evaluate.text_encoder` — φm
  (conv + BiGRU over robot features) and φt (frozen all-MiniLM-L6-v2 + projection).
- :mod:`~lla_tasks.evaluate.train`, :mod:`~lla_tasks.evaluate.model` — contrastive training
  and the :class:`Evaluator` used by the evaluate stage and GRPO's ``r_dist``.
- :mod:`~lla_tasks.evaluate.metrics` — FID, R-Precision, MM-Dist, Diversity, MPJPE, E_vel,
  E_acc, success rate, 95% intervals (pure numpy).
- :mod:`~lla_tasks.evaluate.motion_set` — the motion-set contract every method row writes.
- :mod:`~lla_tasks.evaluate.tables`, :mod:`~lla_tasks.evaluate.report` — Table 1 / Table 2
  markdown and the stage's reports.

Stages: :mod:`lla_tasks.stages.evaluator` (``lla evaluator``) and
:mod:`lla_tasks.stages.evaluate` (``lla evaluate``).
"""

from __future__ import annotations

from lla_tasks.evaluate.config import EvaluateConfig, EvaluatorConfig
from lla_tasks.evaluate.metrics import (
    diversity,
    e_acc_mm_per_frame2,
    e_vel_mm_per_frame,
    fid,
    frechet_distance,
    mean_ci95,
    mm_dist,
    mpjpe_mm,
    r_precision,
    success_rate,
)

__all__ = [
    "EvaluateConfig",
    "EvaluatorConfig",
    "Evaluator",
    "diversity",
    "e_acc_mm_per_frame2",
    "e_vel_mm_per_frame",
    "fid",
    "frechet_distance",
    "mean_ci95",
    "mm_dist",
    "mpjpe_mm",
    "r_precision",
    "success_rate",
]


def __getattr__(name: str) -> type:  # torch is imported only when the evaluator itself is needed
    if name == "Evaluator":
        from lla_tasks.evaluate.model import Evaluator

        return Evaluator
    raise AttributeError(name)
