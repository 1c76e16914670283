"""Seconds per GRPO round: TRL's ``GRPOTrainer`` vs our loop (``lla_tasks.lla.grpo.train``).

Same SFT model, same training captions, K = 8 completions × 2 prompts per round, 2 optimiser
steps per round (μ), β = 0.04, ε = 0.2, temperature 1, up to 448 new tokens, one torch thread,
and the format reward only (no physics: the rollouts cost the same whichever trainer calls
them, so they are left out of both). Prints JSON.

    python scripts/grpo_trl_compare.py --model models/lla-sft/model --rounds 4
"""

from __future__ import annotations

import argparse
import json
import time


def ours(model_dir: str, ingest: str, rounds: int) -> float:
    from lla_tasks.lla.generate import load_lla
    from lla_tasks.lla.grpo.config import GrpoConfig, RewardConfig
    from lla_tasks.lla.grpo.rollout import RewardContext, read_prompts
    from lla_tasks.lla.grpo.train import train_grpo

    cfg = GrpoConfig(sft_model_dir=model_dir, steps=rounds + 1, workers=0,
                     rewards=RewardConfig(format=True, dist=False, track=False))
    lla = load_lla(model_dir, "cpu")
    res = train_grpo(cfg, lla, read_prompts(ingest, ("train",)), RewardContext(cfg, None),
                     progress=False)
    rows = res.history[1:]  # the first round warms up
    return sum(r["step_s"] for r in rows) / len(rows)


def trl(model_dir: str, ingest: str, rounds: int) -> float:
    from datasets import Dataset
    from transformers import TrainerCallback
    from trl import GRPOConfig, GRPOTrainer

    from lla_tasks.lla.data import prompt_text
    from lla_tasks.lla.generate import load_lla
    from lla_tasks.lla.grpo.rollout import read_prompts
    from lla_tasks.lla.response import parse_response

    lla = load_lla(model_dir, "cpu")
    n, k = lla.vocab.num_codebooks, lla.vocab.codebook_size
    prompts = [prompt_text(lla.tokenizer, p.caption, lla.cfg.prompt_template, lla.cfg.chat_template)
               for p in read_prompts(ingest, ("train",))]

    def r_format(completions: list[str], **kwargs: object) -> list[float]:
        return [float(parse_response(c, n, k).ok) for c in completions]

    args = GRPOConfig(
        output_dir="/tmp/grpo_trl_compare", use_cpu=True, bf16=False,
        per_device_train_batch_size=16, num_generations=8, num_iterations=2,
        gradient_accumulation_steps=1, beta=0.04, epsilon=0.2, temperature=1.0, top_p=1.0,
        max_completion_length=448, learning_rate=2e-4, max_steps=2 * (rounds + 1),
        logging_steps=1, save_strategy="no", report_to=[], seed=0,
        gradient_checkpointing=False)  # TRL enables it by default; pointless at 0.4 M
    stamps: list[float] = []

    class Clock(TrainerCallback):
        def on_step_end(self, *a: object, **kw: object) -> None:
            stamps.append(time.perf_counter())

    trainer = GRPOTrainer(model=lla.model, reward_funcs=[r_format], args=args,
                          train_dataset=Dataset.from_dict({"prompt": prompts}),
                          processing_class=lla.tokenizer, callbacks=[Clock()])
    trainer.train()
    per_round = [stamps[i + 2] - stamps[i] for i in range(1, len(stamps) - 2, 2)]
    return sum(per_round) / len(per_round)


def main() -> None:
    import torch

    p = argparse.ArgumentParser()
    p.add_argument("--model", default="models/lla-sft/model")
    p.add_argument("--ingest", default="data/ingest")
    p.add_argument("--rounds", type=int, default=4)
    a = p.parse_args()
    torch.set_num_threads(1)
    before = ours(a.model, a.ingest, a.rounds)  # ours, TRL, ours: the machine is shared,
    t_trl = trl(a.model, a.ingest, a.rounds)    # so average ours around TRL's run
    t_ours = 0.5 * (before + ours(a.model, a.ingest, a.rounds))
    print(json.dumps({"rounds": a.rounds, "completions_per_round": 16,
                      "ours_s_per_round": round(t_ours, 3), "ours_first_run": round(before, 3),
                      "trl_s_per_round": round(t_trl, 3),
                      "trl_over_ours": round(t_trl / t_ours, 2),
                      "trl_version": __import__("trl").__version__}, indent=2))


if __name__ == "__main__":
    main()
