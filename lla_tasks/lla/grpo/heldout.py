"""Held-out evaluation of a policy (GRPO variant or the SFT model) with the training reward.

Every Table 2 row is measured the same way: the captions of the ``eval.splits`` clips, the
same generation seed and sampling settings (the model's stored SFT generation settings:
temperature 0.7, top-p 0.95; grammar constraints per ``eval.constrained``), sample k executed
with seed ``eval.seed + k``. Figures: mean total reward and each component
with a 95% interval (1.96·σ/√n over responses), success rate (rollout did not fall) with a
Wilson 95% interval, well-formed rate, coverage, MPJPE, and the evaluator distances.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from lla_tasks.evaluate.metrics import mean_ci95
from lla_tasks.lla.grpo.config import GrpoConfig
from lla_tasks.lla.grpo.rollout import Prompt, RewardContext

__all__ = ["wilson_interval", "mean_interval", "evaluate_policy", "summarise", "motion_samples"]


def wilson_interval(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval ``(low, high)`` of a binomial proportion (``(nan, nan)`` for n = 0)."""
    if n == 0:
        return float("nan"), float("nan")
    p = successes / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, centre - half), min(1.0, centre + half)


def mean_interval(values: Sequence[float]) -> dict[str, float]:
    """``{"mean", "ci95"}`` with the half-width 1.96·σ/√n (σ with ddof = 1; NaNs ignored)."""
    v = np.asarray(values, np.float64).ravel()
    mean, ci95 = mean_ci95(v, ddof=1)
    return {"mean": mean, "ci95": ci95, "n": int(np.isfinite(v).sum())}


def evaluate_policy(lla: Any, prompts: Sequence[Prompt], cfg: GrpoConfig, ctx: RewardContext,
                    batch_size: int = 24) -> list[dict]:
    """One record per response: prompt, parse result, reward terms, physics outcome."""
    from lla_tasks.lla.generate import generate_batch

    e = cfg.eval
    records: list[dict] = []
    for lo in range(0, len(prompts), batch_size):
        chunk = prompts[lo:lo + batch_size]
        out = generate_batch(lla, [p.caption for p in chunk], e.samples, e.seed + lo,
                             e.constrained)
        flat = [(p, k, r) for p, rs in zip(chunk, out, strict=True) for k, r in enumerate(rs)]
        scored = ctx.score([r for _, _, r in flat], [p for p, _, _ in flat],
                           [e.seed + k for _, k, _ in flat])
        for (p, k, r), t, o in zip(flat, scored.terms, scored.outcomes, strict=True):
            records.append({"clip_id": p.clip_id, "caption": p.caption, "sample": k,
                            "parse": r.reason, "num_steps": r.num_steps, "terms": t,
                            "outcome": o})
    return records


def summarise(records: Sequence[dict]) -> dict:
    """The row of Table 2 (see the module docstring)."""
    outs = [r["outcome"] for r in records if r["outcome"] is not None and r["outcome"].ok]
    ok = sum(not o.fell for o in outs)
    n = len(records)
    terms = [r["terms"] for r in records]
    low, high = wilson_interval(ok, n)
    out = {
        "responses": n, "prompts": len({r["caption"] for r in records}),
        "well_formed_rate": float(np.mean([r["parse"] == "ok" for r in records])) if n else 0.0,
        "executed": len(outs),
        "success_rate": ok / n if n else float("nan"),
        "success_ci95": [low, high],
        "reward": mean_interval([t.total for t in terms]),
        "reward_full": mean_interval([t.format + t.dist + t.track for t in terms]),
        "executors": sorted({o.executor for o in outs}),
    }
    for key in ("format", "dist_motion", "dist_text", "dist", "pos", "acc", "track"):
        out[f"r_{key}"] = mean_interval([t.as_dict()[key] for t in terms])
    out["coverage"] = mean_interval([o.coverage for o in outs])
    out["mpjpe_mm"] = mean_interval([o.mpjpe_mm for o in outs])
    out["e_acc_mm_per_frame2"] = mean_interval([o.e_acc for o in outs])
    return out


def motion_samples(records: Sequence[dict]) -> list[Any]:
    """The executed responses as :class:`lla_tasks.evaluate.motion_set.MotionSample` rows."""
    from lla_tasks.evaluate.motion_set import MotionSample

    out = []
    for r in records:
        o = r["outcome"]
        if o is None or not o.ok:
            continue
        tag = hashlib.sha1(r["caption"].encode()).hexdigest()[:8]  # stable across processes
        out.append(MotionSample(f"{r['clip_id']}_{tag}_s{r['sample']}", r["clip_id"],
                                r["sample"], r["caption"],
                                not o.fell, o.fps, o.executor, o.qpos, o.ref_qpos))
    return out
