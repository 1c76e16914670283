"""``lla bench grpo``: throughput of real GRPO rounds (sampling + physics + update) as JSON.

Runs ``--repeats`` rounds (after one warm-up round that starts the physics workers and fills
caches) with the ``grpo`` block's settings on its SFT model, without saving anything, and
reports prompts/s, responses/s, physics rollouts/s (executed rollouts per second of the
round's physics phase, all workers together) and the share of round time spent in physics.
"""

from __future__ import annotations

import statistics
from argparse import Namespace
from dataclasses import replace

__all__ = ["bench_grpo", "bench_grpo_cli"]


def bench_grpo(cfg: object, rounds: int = 3) -> dict:
    """Figures of ``rounds`` timed GRPO rounds (see the module docstring)."""
    import torch

    from lla_tasks.lla.generate import load_lla
    from lla_tasks.lla.grpo.physics import PhysicsPool
    from lla_tasks.lla.grpo.rollout import RewardContext, read_prompts
    from lla_tasks.lla.grpo.train import train_grpo
    from lla_tasks.stages.grpo import check_inputs, command_mapping

    cfg = replace(cfg, steps=rounds + 1)  # type: ignore[type-var]
    check_inputs(cfg)
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    lla = load_lla(cfg.sft_model_dir, cfg.device)
    ev = None
    if cfg.rewards.dist:
        from lla_tasks.evaluate.model import Evaluator

        ev = Evaluator.load(cfg.evaluator_dir, "cpu")
    with PhysicsPool(command_mapping(cfg), cfg.robot, cfg.workers) as pool:
        res = train_grpo(cfg, lla, read_prompts(cfg.ingest_dir, ("train",)),
                         RewardContext(cfg, pool, ev), progress=False)
    rows = res.history[1:]
    step = sum(r["step_s"] for r in rows)
    physics = sum(r["physics_s"] for r in rows)
    rollouts = sum(r["responses"] * r["well_formed"] for r in rows)
    return {
        "rounds": len(rows), "prompts_per_round": cfg.prompts_per_step,
        "responses_per_round": cfg.prompts_per_step * cfg.num_generations,
        "workers": cfg.workers, "executors": sorted(res.executors),
        "prompts_per_s": len(rows) * cfg.prompts_per_step / step,
        "responses_per_s": sum(r["responses"] for r in rows) / step,
        "physics_rollouts_per_s": rollouts / max(physics, 1e-9),
        "physics_share": physics / step,
        "seconds_per_round": {"median": statistics.median(r["step_s"] for r in rows),
                              "min": min(r["step_s"] for r in rows),
                              "max": max(r["step_s"] for r in rows)},
        "share": {k: sum(r[f"{k}_s"] for r in rows) / step
                  for k in ("generate", "physics", "reward", "train")},
    }


def bench_grpo_cli(args: Namespace) -> dict:
    """``lla bench grpo [--repeats R] [--set grpo.key=value]``."""
    from lla_tasks.cli import stage_config

    return bench_grpo(stage_config("grpo", args.params, args.overrides), max(1, args.repeats))
