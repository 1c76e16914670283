"""rsl-rl-lib (5.x) ``VecEnv`` adapter over the tracking environments.

Observations are a ``TensorDict`` with two groups: ``policy`` (the paper's ``s_t ‖ g_t``) and
``critic`` (privileged extras); the runner's ``obs_groups`` maps ``actor → [policy]`` and
``critic → [policy, critic]``. ``step`` returns rsl-rl's tuple ``(obs, rewards (N,),
dones (N,), extras)`` with ``extras["time_outs"]`` (time-outs are bootstrapped by PPO, not
treated as failures) and ``extras["log"]`` (per-term reward means, tracking error, rates).
The last :class:`~lla_tasks.sim.env.StepOutput` stays available as ``last_output`` for the
training loop's bookkeeping (adaptive sampling, curves).
"""

from __future__ import annotations

import numpy as np
import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from lla_tasks.sim.env import StepOutput, TrackingEnv
from lla_tasks.sim.rewards import TERM_NAMES
from lla_tasks.sim.vec_env import SubprocVecEnv

__all__ = ["RslVecEnv", "OBS_GROUPS"]

OBS_GROUPS: dict[str, list[str]] = {"actor": ["policy"], "critic": ["policy", "critic"]}
"""rsl-rl ``obs_groups``: observation sets → groups of the TensorDict."""


class RslVecEnv(VecEnv):
    """Wrap a ``TrackingEnv`` or ``SubprocVecEnv`` for rsl-rl's runners and algorithms.

    Args:
        env: The batched environments (numpy interface).
        device: Torch device of the returned tensors (the policy's device).
        cfg: Stored as ``self.cfg`` (rsl-rl logs it); the resolved simulator config.
    """

    def __init__(self, env: TrackingEnv | SubprocVecEnv, device: str | torch.device = "cpu",
                 cfg: dict | None = None) -> None:
        self.env = env
        self.num_envs = env.num_envs
        self.num_actions = env.num_actions
        self.max_episode_length = env.max_episode_length
        self.device = torch.device(device)
        self.cfg = cfg or {}
        self.episode_length_buf = torch.zeros(self.num_envs, dtype=torch.long, device=self.device)
        self._obs: TensorDict | None = None
        self.last_output: StepOutput | None = None

    def _to_td(self, policy: np.ndarray, critic: np.ndarray) -> TensorDict:
        return TensorDict(
            {"policy": torch.from_numpy(np.ascontiguousarray(policy)).to(self.device),
             "critic": torch.from_numpy(np.ascontiguousarray(critic)).to(self.device)},
            batch_size=[self.num_envs], device=self.device)

    def reset(self) -> TensorDict:
        """Reset every environment; the observations."""
        obs = self.env.reset()
        self._obs = self._to_td(obs["policy"], obs["critic"])
        self.episode_length_buf.zero_()
        return self._obs

    def get_observations(self) -> TensorDict:
        """Current observations (resetting first if the environments were never reset)."""
        if self._obs is None:
            return self.reset()
        return self._obs

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        """Step with ``(N, nj)`` normalised actions; rsl-rl's return tuple."""
        out = self.env.step(actions.detach().to("cpu", torch.float64).numpy())
        self.last_output = out
        self._obs = self._to_td(out.policy, out.critic)
        done = out.terminated | out.truncated
        rewards = torch.from_numpy(out.reward).to(self.device)
        dones = torch.from_numpy(done.astype(np.int64)).to(self.device)
        time_outs = torch.from_numpy(out.truncated.astype(np.int64)).to(self.device)
        self.episode_length_buf += 1
        self.episode_length_buf[dones.bool()] = 0
        log = {f"/reward/{name}": float(out.terms[:, k].mean())
               for k, name in enumerate(TERM_NAMES)}
        log["/tracking/mpjpe_mm"] = float(out.mpjpe.mean() * 1000.0)
        log["/episode/termination_rate"] = float(out.terminated.mean())
        return self._obs, rewards, dones, {"time_outs": time_outs, "log": log}

    def close(self) -> None:
        """Close the underlying environments."""
        self.env.close()
