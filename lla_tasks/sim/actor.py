"""The teacher's actor: rsl-rl's MLP plus a fixed reference feed-forward path.

The action stays the paper's normalised joint target around the nominal pose,
``q* = q_nominal + scale ⊙ a``. The actor computes it as::

    a = MLP(normalise(obs)) + (q̂_{t+1} − q_nominal) / scale

where ``q̂_{t+1}`` (rad) is read from the raw policy observation (the first ``nj`` terms of
the tracking goal ``g_t``, see :mod:`lla_tasks.sim.observations`). The second term is the
open-loop PD-replay action, a constant linear map of the observation with no parameters, so
a fresh actor already replays the reference and PPO spends its samples on the corrections
that keep the robot balanced and on time. Nothing about the environment changes: the
student and the filter see the same nominal-relative actions as with a plain MLP. The last
MLP layer starts ×``last_layer_gain`` so the initial policy is the replay.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from rsl_rl.models import MLPModel

__all__ = ["ReferenceSkipMLP"]


class ReferenceSkipMLP(MLPModel):
    """``MLPModel`` whose output adds ``(obs[:, start:start+nj] − offset) / scale``.

    Args:
        obs, obs_groups, obs_set, output_dim, hidden_dims, activation, obs_normalization,
        distribution_cfg: As ``rsl_rl.models.MLPModel``.
        skip_start: Column of ``q̂_{t+1}`` in the concatenated raw observation.
        skip_offset: ``(nj,)`` nominal joint positions (rad).
        skip_scale: ``(nj,)`` action scale (rad per normalised unit).
        last_layer_gain: Factor on the last MLP layer's initial weights and bias.
    """

    def __init__(self, obs, obs_groups, obs_set, output_dim: int,
                 hidden_dims: Sequence[int] = (256, 256, 256), activation: str = "elu",
                 obs_normalization: bool = False, distribution_cfg: dict | None = None,
                 skip_start: int = 0, skip_offset: Sequence[float] = (),
                 skip_scale: Sequence[float] = (), last_layer_gain: float = 0.01) -> None:
        super().__init__(obs, obs_groups, obs_set, output_dim, hidden_dims, activation,
                         obs_normalization, distribution_cfg)
        if len(skip_offset) != output_dim or len(skip_scale) != output_dim:
            raise ValueError("skip_offset and skip_scale need one entry per action")
        self.skip_start = int(skip_start)
        self.register_buffer("skip_offset", torch.tensor(list(skip_offset), dtype=torch.float32))
        self.register_buffer("skip_scale", torch.tensor(list(skip_scale), dtype=torch.float32))
        last = [m for m in self.mlp.modules() if isinstance(m, torch.nn.Linear)][-1]
        with torch.no_grad():
            last.weight.mul_(last_layer_gain)
            last.bias.mul_(last_layer_gain)

    def feed_forward(self, obs) -> torch.Tensor:
        """The replay action ``(q̂_{t+1} − offset) / scale``: ``(B, nj)``."""
        raw = torch.cat([obs[g] for g in self.obs_groups], dim=-1)
        q_next = raw[..., self.skip_start:self.skip_start + self.skip_offset.shape[0]]
        return (q_next - self.skip_offset) / self.skip_scale

    def forward(self, obs, masks=None, hidden_state=None, stochastic_output: bool = False
                ) -> torch.Tensor:
        from rsl_rl.utils import unpad_trajectories

        obs = unpad_trajectories(obs, masks) if masks is not None and not self.is_recurrent \
            else obs
        out = self.mlp(self.get_latent(obs, masks, hidden_state)) + self.feed_forward(obs)
        if self.distribution is not None:
            if stochastic_output:
                self.distribution.update(out)
                return self.distribution.sample()
            return self.distribution.deterministic_output(out)
        return out
