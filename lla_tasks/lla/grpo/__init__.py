"""GRPO fine-tuning with humanoid physical feedback (paper section 3.3, Table 2 ablations).

- :mod:`~lla_tasks.lla.grpo.config`: :class:`GrpoConfig` (params block ``grpo``).
- :mod:`~lla_tasks.lla.grpo.loss`: group-normalised advantages, clipped surrogate, k3 KL.
- :mod:`~lla_tasks.lla.grpo.rewards`: r_format, r_dist, r_track as named terms.
- :mod:`~lla_tasks.lla.grpo.physics`: rollouts in a process pool via ``make_executor``.
- :mod:`~lla_tasks.lla.grpo.rollout`: sampling K completions per prompt, scoring them.
- :mod:`~lla_tasks.lla.grpo.train`: the loop.
- :mod:`~lla_tasks.lla.grpo.heldout`: held-out evaluation (reward, success with intervals).
- :mod:`~lla_tasks.lla.grpo.bench`: ``lla bench grpo``.

Stage: :mod:`lla_tasks.stages.grpo` (``lla grpo``, ``lla grpo-table``).
"""

from lla_tasks.lla.grpo.config import VARIANTS, GrpoConfig, GrpoEvalConfig, RewardConfig

__all__ = ["GrpoConfig", "GrpoEvalConfig", "RewardConfig", "VARIANTS"]
