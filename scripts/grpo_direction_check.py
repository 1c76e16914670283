"""Does the GRPO update push the policy where the reward points? A check on real prompts.

Reward = number of motion steps (a stand-in that needs no physics); the same prompts every
round; K = 8, the `grpo` defaults (lr 1e-4, 4 warm-up steps, μ = 2, β = 0.04, ε = 0.2).
The mean length must rise. Use held-out captions: the default SFT model has memorised the
training captions (train loss 0.007), so its K samples of one are nearly identical and give
GRPO no variance to learn from. Measured (val captions 0–1, 15 rounds): 22.3 → 30.5 steps.

    python scripts/grpo_direction_check.py --model models/lla-sft/model --rounds 15
"""

from __future__ import annotations

import argparse
import copy
import json


def main() -> None:
    import numpy as np
    import torch

    from lla_tasks.lla.generate import load_lla
    from lla_tasks.lla.grpo.config import GrpoConfig
    from lla_tasks.lla.grpo.loss import group_advantages
    from lla_tasks.lla.grpo.rollout import read_prompts, sample_group
    from lla_tasks.lla.grpo.train import policy_update

    p = argparse.ArgumentParser()
    p.add_argument("--model", default="models/lla-sft/model")
    p.add_argument("--ingest", default="data/ingest")
    p.add_argument("--split", default="val")
    p.add_argument("--rounds", type=int, default=15)
    a = p.parse_args()
    torch.set_num_threads(1)
    lla, cfg = load_lla(a.model), GrpoConfig()
    prompts = read_prompts(a.ingest, (a.split,))[:2]
    ref = copy.deepcopy(lla.model).eval().requires_grad_(False)
    opt = torch.optim.AdamW(lla.model.parameters(), lr=cfg.lr, betas=(0.9, 0.99))
    rows = []
    for step in range(a.rounds):
        g = sample_group(lla, prompts, cfg.num_generations, 100 + step, cfg.temperature,
                         cfg.max_new_tokens)
        r = torch.tensor([float(x.num_steps) for x in g.parsed])
        st = policy_update(lla.model, ref, opt, g, group_advantages(r, cfg.num_generations),
                           cfg, step * cfg.num_iterations)
        rows.append({"round": step + 1, "mean_steps": float(r.mean()),
                     "well_formed": float(np.mean([x.ok for x in g.parsed])), "kl": st["kl"]})
    print(json.dumps({"first": rows[0], "last": rows[-1], "rounds": rows}, indent=1))


if __name__ == "__main__":
    main()
