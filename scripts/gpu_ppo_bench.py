#!/usr/bin/env python
"""PPO samples/s of the teacher on one GPU; prints one JSON line.

Two figures, both with the teacher's real networks and rsl-rl's PPO on ``--device``:

- ``learner_samples_per_s``: rollout (``alg.act`` + storage) and update of
  ``--num-envs × --steps`` transitions per iteration from a synthetic environment that lives
  on the device (random observations of the teacher's widths, no physics) — what the GPU
  itself sustains;
- ``end_to_end_samples_per_s``: ``train_teacher`` with the MuJoCo environments on CPU worker
  processes (``--e2e-envs``, ``--workers``) feeding the GPU learner — what a training run gets.

Usage (on a CUDA machine, from the repository root)::

    MENAGERIE_ROOT=../shared/menagerie python scripts/gpu_ppo_bench.py --device cuda
"""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import os
import tempfile
import time

import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from lla_tasks.config import from_mapping
from lla_tasks.sim.config import TeacherConfig
from lla_tasks.sim.teacher import rsl_train_cfg

POLICY_DIM, CRITIC_DIM, NUM_ACTIONS = 160, 85, 29  # the G1 teacher's observation layout


class SyntheticEnv(VecEnv):
    """Random observations and rewards on the device: isolates the learner's throughput."""

    def __init__(self, num_envs: int, device: str) -> None:
        self.num_envs, self.num_actions, self.device = num_envs, NUM_ACTIONS, torch.device(device)
        self.max_episode_length, self.cfg = 500, {}
        self.episode_length_buf = torch.zeros(num_envs, dtype=torch.long, device=self.device)

    def get_observations(self) -> TensorDict:
        return TensorDict({"policy": torch.randn(self.num_envs, POLICY_DIM, device=self.device),
                           "critic": torch.randn(self.num_envs, CRITIC_DIM, device=self.device)},
                          batch_size=[self.num_envs], device=self.device)

    def step(self, actions: torch.Tensor):
        dones = (torch.rand(self.num_envs, device=self.device) < 0.01).long()
        extras = {"time_outs": torch.zeros_like(dones), "log": {}}
        return self.get_observations(), torch.rand(self.num_envs, device=self.device), dones, extras


def learner_rate(cfg: TeacherConfig, device: str, iterations: int) -> dict:
    """Samples/s of rollout bookkeeping + PPO update on the device (synthetic observations)."""
    from rsl_rl.runners import OnPolicyRunner

    env = SyntheticEnv(cfg.num_envs, device)
    with contextlib.redirect_stdout(io.StringIO()):
        runner = OnPolicyRunner(env, rsl_train_cfg(cfg), log_dir=None, device=device)
    alg, obs = runner.alg, env.get_observations()
    times = []
    for it in range(iterations + 1):  # the first iteration warms up kernels and allocators
        if device.startswith("cuda"):
            torch.cuda.synchronize()
        t0 = time.perf_counter()
        with torch.inference_mode():
            for _ in range(cfg.num_steps_per_env):
                actions = alg.act(obs)
                obs, rew, dones, extras = env.step(actions)
                alg.process_env_step(obs, rew, dones, extras)
            alg.compute_returns(obs)
        alg.update()
        if device.startswith("cuda"):
            torch.cuda.synchronize()
        if it:
            times.append(time.perf_counter() - t0)
    per_it = cfg.num_envs * cfg.num_steps_per_env
    return {"samples_per_iteration": per_it, "seconds_per_iteration": min(times),
            "samples_per_s": per_it / min(times)}


def end_to_end_rate(device: str, num_envs: int, workers: int, iterations: int) -> dict:
    """Samples/s of ``train_teacher`` with MuJoCo on CPU workers and PPO on the device."""
    from lla_tasks.sim.model import build_sim_model
    from lla_tasks.sim.reference import arm_wave_qpos, standing_qpos
    from lla_tasks.sim.teacher import train_teacher

    cfg = from_mapping(TeacherConfig, {"num_envs": num_envs, "workers": workers,
                                       "iterations": iterations, "save_interval": iterations,
                                       "device": device, "eval_episodes": 0, "resume": False})
    sim = build_sim_model(cfg.sim)
    clips = [("stand", standing_qpos(sim, 6.0)), ("wave", arm_wave_qpos(sim, 6.0))]
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        train_teacher(cfg, clips, tmp, progress=False)
        seconds = time.perf_counter() - t0
    samples = num_envs * cfg.num_steps_per_env * iterations
    return {"num_envs": num_envs, "workers": workers, "iterations": iterations,
            "seconds": seconds, "samples_per_s": samples / seconds}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    p.add_argument("--num-envs", type=int, default=4096, help="learner batch (BeyondMimic's)")
    p.add_argument("--steps", type=int, default=24, help="steps per environment per iteration")
    p.add_argument("--iterations", type=int, default=5)
    p.add_argument("--e2e-envs", type=int, default=512)
    p.add_argument("--workers", type=int, default=max(1, (os.cpu_count() or 2) - 1))
    p.add_argument("--e2e-iterations", type=int, default=3, help="0 skips the end-to-end run")
    args = p.parse_args()
    cfg = from_mapping(TeacherConfig, {"num_envs": args.num_envs, "num_steps_per_env": args.steps,
                                       "device": args.device, "workers": 1})
    out = {"device": args.device,
           "device_name": torch.cuda.get_device_name() if args.device.startswith("cuda") else "cpu",
           "torch": torch.__version__, "network": list(cfg.ppo.actor_hidden),
           "learner": learner_rate(cfg, args.device, args.iterations)}
    if args.e2e_iterations:
        out["end_to_end"] = end_to_end_rate(args.device, args.e2e_envs, args.workers,
                                            args.e2e_iterations)
    out["learner_samples_per_s"] = out["learner"]["samples_per_s"]
    out["end_to_end_samples_per_s"] = out.get("end_to_end", {}).get("samples_per_s")
    print(json.dumps(out, sort_keys=True))


if __name__ == "__main__":
    main()
