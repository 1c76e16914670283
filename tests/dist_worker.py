"""One rank of the data-parallel test (``tests/test_distributed.py``), run under torchrun.

``python -m torch.distributed.run --standalone --nproc_per_node=2 tests/dist_worker.py
--params P --grad-params G --out OUT`` runs, on every rank:

1. ``lla tokenizer --params P`` and ``lla sft --params P`` through the real CLI, with
   ``os.replace`` (the last step of every atomic write) recording its destination in
   ``OUT/writes_rank<r>.txt`` and each trainer's final weights saved to
   ``OUT/<stage>_weights_rank<r>.pt``;
2. one gradient of each trainer on the first global batch (configs from G, a fresh model),
   averaged over ranks by the library, saved by rank 0 to ``OUT/<stage>_grad.pt``.

Not collected by pytest (no ``test_`` prefix).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import torch

torch.set_num_threads(1)
os.environ.setdefault("HF_HUB_OFFLINE", "1")
RANK = int(os.environ["RANK"])


def _record_writes(out: Path) -> None:
    log = out / f"writes_rank{RANK}.txt"
    log.write_text("")
    real = os.replace

    def replace(src: object, dst: object, *a: object, **kw: object) -> None:
        with open(log, "a") as fh:
            fh.write(f"{os.fspath(dst)}\n")
        real(src, dst, *a, **kw)  # type: ignore[arg-type]

    os.replace = replace  # type: ignore[assignment]


def _dump_weights(out: Path) -> None:
    import lla_tasks.lla.train as sft_train
    import lla_tasks.stages.tokenizer as tok_stage

    real_tok, real_sft = tok_stage.train, sft_train.train_sft

    def tok(*a: object, **kw: object):
        state = real_tok(*a, **kw)
        torch.save(state.model.state_dict(), out / f"tokenizer_weights_rank{RANK}.pt")
        return state

    def sft(*a: object, **kw: object):
        result = real_sft(*a, **kw)
        torch.save(result.model.state_dict(), out / f"sft_weights_rank{RANK}.pt")
        return result

    tok_stage.train, sft_train.train_sft = tok, sft


def tokenizer_gradient(params: str, dist: object) -> dict:
    """Gradient of the first global batch from a fresh model (library code path)."""
    import numpy as np

    from lla_tasks.cli import stage_config
    from lla_tasks.stages.tokenizer import prepare
    from lla_tasks.tokenizer.data import WindowSampler
    from lla_tasks.tokenizer.model import DualVQVAE
    from lla_tasks.tokenizer.train import TrainState, backward_step

    cfg = stage_config("tokenizer", params, [])
    prep = prepare(cfg)
    sampler = WindowSampler(prep.train_clips, cfg.window, prep.norms["human"],
                            prep.norms["robot"], prep.human_mirror, prep.robot_mirror,
                            cfg.mirror_prob, cfg.source_balance)
    torch.manual_seed(cfg.seed)
    model = DualVQVAE(cfg, 263, prep.data.robot_dim, sync_codebook=dist.distributed).train()
    state = TrainState(model, torch.optim.AdamW(model.parameters()),
                       np.random.default_rng(cfg.seed))
    terms, batch = backward_step(state, sampler, cfg, prep.slices, dist)
    return {"grads": {n: p.grad.clone() for n, p in model.named_parameters()
                      if p.grad is not None},
            "loss": dist.mean_floats({"loss": float(terms["loss"])})["loss"],
            "shard_paired": int(batch["paired"].sum()), "shard_frames": float(batch["mask"].sum())}


def sft_gradient(params: str, dist: object) -> dict:
    """Gradient of the first global batch from a fresh base model (library code path)."""
    from sft_batch import first_sft_batch  # tests/ is this script's folder

    from lla_tasks.cli import stage_config
    from lla_tasks.distributed import wrap_ddp
    from lla_tasks.lla.train import backward_step

    cfg = stage_config("sft", params, [])
    model, grammar, batch = first_sft_batch(cfg)
    net = wrap_ddp(model, dist)
    assert cfg.grammar_loss_weight > 0  # the gradient compared includes the grammar loss
    loss = backward_step(net, batch, dist, grammar, cfg.grammar_loss_weight)
    return {"grads": {n: p.grad.clone() for n, p in model.named_parameters()
                      if p.grad is not None},
            "loss": dist.mean_floats({"loss": loss})["loss"]}


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--params", required=True)
    p.add_argument("--grad-params", required=True)
    p.add_argument("--out", required=True)
    args = p.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    _record_writes(out)
    _dump_weights(out)
    from lla_tasks import distributed
    from lla_tasks.cli import main as cli

    for stage in ("tokenizer", "sft"):
        if cli([stage, "--params", args.params]) != 0:
            return 1
    with distributed.session("cpu") as dist:
        for stage, fn in (("tokenizer", tokenizer_gradient), ("sft", sft_gradient)):
            result = fn(args.grad_params, dist)
            if dist.is_main:
                torch.save(result, out / f"{stage}_grad.pt")
    return 0


if __name__ == "__main__":
    sys.exit(main())
