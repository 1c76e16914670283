#!/usr/bin/env python
"""Acceptance 1 of the evaluator: is it meaningful?

1. R-Precision top-1/2/3 of held-out (val + test) ground-truth motions with their captions,
   against the same with the texts shuffled (should fall to chance k/32 within its interval).
2. FID between two random halves of the ground-truth set (near 0), and as Gaussian noise of
   rising scale (in units of each feature's std) is added to one half's features (monotone).

Each figure: mean ± 1.96·σ/√20 over 20 repeats. By default the script builds its own larger
synthetic set (``--clips 480``: ingest + G1 retarget into ``--work``) so that held-out batches
of 32 exist; ``--clips 0`` uses the pipeline's data (params.yaml ``evaluator.data``). Writes
JSON to ``--out`` and prints a summary; exits 1 when a check fails.

    MENAGERIE_ROOT=../shared/menagerie python scripts/check_evaluator.py
    python scripts/check_evaluator.py --clips 0 --evaluator models/evaluator   # no training
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import sys
import time
from pathlib import Path

import numpy as np

from lla_tasks.config import from_mapping, load_params
from lla_tasks.evaluate import metrics as em
from lla_tasks.evaluate.config import EvaluatorConfig, MotionDataConfig
from lla_tasks.evaluate.data import MotionSet, load_motion_set
from lla_tasks.evaluate.model import Evaluator

NOISE_LADDER = (0.0, 0.25, 0.5, 1.0, 2.0, 4.0)
"""Noise std added to one half, in units of each feature dimension's training std. Within a
repeat every scale multiplies the same standard-normal draw (common random numbers), so the
ladder measures the effect of the scale rather than of fresh noise. (Below ~0.1 std the
encoder absorbs the noise: FID moves by < 1e-3, within round-off of either sign.)"""
log = logging.getLogger("check_evaluator")


def build_synthetic(work: Path, clips: int, robot: str) -> MotionDataConfig:
    """Ingest ``clips`` synthetic clips and retarget them to ``robot`` under ``work``."""
    from lla_tasks.motion.synthetic import SyntheticConfig
    from lla_tasks.retarget.config import RetargetConfig
    from lla_tasks.stages import ingest, retarget

    ing = work / "ingest"
    if not (ing / "clips.parquet").is_file():
        ingest.run(ingest.IngestConfig(out_dir=str(ing), synthetic=SyntheticConfig(
            num_clips=clips)))
    ret = work / "retarget"
    if not (ret / robot / "quality.parquet").is_file():
        retarget.run(RetargetConfig(ingest_dir=str(ing), out_dir=str(ret), robots=(robot,),
                                    report_md=str(work / "retarget.md")))
    return MotionDataConfig(robot=robot, ingest_dir=str(ing), retarget_dir=str(ret),
                            filter_dir=str(work / "filter"))


def train(cfg: EvaluatorConfig) -> Evaluator:
    from lla_tasks.stages import evaluator as stage

    report = stage.run(cfg)
    log.info("trained evaluator: %s", {k: report[k] for k in ("training_set_label", "final",
                                                                "seconds")})
    return Evaluator.load(cfg.out_dir, cfg.device)


def r_precision_check(ev: Evaluator, held: MotionSet, repeats: int, batch: int) -> dict:
    """Top-1/2/3 of matched vs shuffled captions over ``repeats`` (fresh captions, batches)."""
    motion = ev.encode_motions([c.features for c in held.clips])
    real, shuffled = [], []
    for r in range(repeats):
        rng = np.random.default_rng(r)
        text = ev.encode_texts([c.texts[int(rng.integers(len(c.texts)))] for c in held.clips])
        real.append(em.r_precision(motion, text, batch, 3, rng))
        shuffled.append(em.r_precision(motion, text[rng.permutation(len(text))], batch, 3, rng))
    out = {"clips": len(held), "batch": batch, "chance": [k / batch for k in (1, 2, 3)]}
    for name, vals in (("held_out", real), ("shuffled", shuffled)):
        out[name] = [em.mean_ci95([v[k] for v in vals]) for k in range(3)]
    return out


def fid_check(ev: Evaluator, motions: MotionSet, repeats: int) -> dict:
    """FID of two random halves, the second with feature noise of each ladder scale."""
    normed = [ev.normalize(c.features) for c in motions.clips]
    ladder = {s: [] for s in NOISE_LADDER}
    for r in range(repeats):
        rng = np.random.default_rng(100 + r)
        order = rng.permutation(len(normed))
        a, b = order[: len(order) // 2], order[len(order) // 2:]
        emb_a = ev.encode_motions([normed[i] for i in a], normalized=True)
        z = [rng.standard_normal(normed[i].shape).astype(np.float32) for i in b]
        for s in NOISE_LADDER:
            noisy = [normed[i] + s * zi for i, zi in zip(b, z, strict=True)]
            ladder[s].append(em.fid(emb_a, ev.encode_motions(noisy, normalized=True)))
    stats = {f"{s:g}": em.mean_ci95(v) for s, v in ladder.items()}
    means = [stats[f"{s:g}"][0] for s in NOISE_LADDER]
    return {"clips": len(normed), "halves": len(normed) // 2, "noise_std": list(NOISE_LADDER),
            "fid": stats, "monotone": bool(np.all(np.diff(means) > 0)),
            "monotone_share_of_repeats": float(np.mean(
                [np.all(np.diff([ladder[s][r] for s in NOISE_LADDER]) > 0)
                 for r in range(repeats)]))}


def verdict(rp: dict, fd: dict) -> dict[str, bool]:
    """The acceptance checks as booleans."""
    top3, ci3 = rp["held_out"][2]
    sh3, shci = rp["shuffled"][2]
    chance = rp["chance"][2]
    halves = fd["fid"]["0"][0]
    top_noise = fd["fid"][f"{NOISE_LADDER[-1]:g}"][0]
    return {
        "top3_far_above_chance": top3 - ci3 > 3 * chance,
        "shuffled_at_chance": abs(sh3 - chance) <= max(shci, 0.02),
        "fid_halves_near_zero": halves < 0.1 * top_noise,  # vs noise of 4σ
        "fid_monotone_in_noise": fd["monotone"],
    }


def _parse() -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--clips", type=int, default=480,
                   help="synthetic clips to build (0 = the pipeline's data; default %(default)s)")
    p.add_argument("--work", default="data/evaluator_check", help="work folder for --clips")
    p.add_argument("--params", default="params.yaml", help="evaluator block source")
    p.add_argument("--evaluator", default="", help="use this trained evaluator (no training)")
    p.add_argument("--steps", type=int, default=0, help="override evaluator.steps")
    p.add_argument("--repeats", type=int, default=20)
    p.add_argument("--out", default="reports/evaluator_check.json")
    return p.parse_args()


def main() -> int:
    args = _parse()
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    t0 = time.perf_counter()
    params = load_params(args.params) if Path(args.params).is_file() else {}
    cfg = from_mapping(EvaluatorConfig, params.get("evaluator", {}), "evaluator")
    if args.clips:
        work = Path(args.work)
        cfg = dataclasses.replace(cfg, data=build_synthetic(work, args.clips, cfg.data.robot),
                                  out_dir=str(work / "evaluator"))
    if args.steps:
        cfg = dataclasses.replace(cfg, steps=args.steps)
    ev = Evaluator.load(args.evaluator, cfg.device) if args.evaluator else train(cfg)
    motions = load_motion_set(ev.cfg.data)
    held = motions.split(["val", "test"])
    rp = r_precision_check(ev, held, args.repeats, min(32, len(held)))
    fd = fid_check(ev, motions, args.repeats)
    checks = verdict(rp, fd)
    result = {"training_set": motions.label, "text_backbone": ev.backbone.name,
              "r_precision": rp, "fid": fd, "checks": checks,
              "seconds": round(time.perf_counter() - t0, 1)}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n")
    _summary(result)
    return 0 if all(checks.values()) else 1


def _summary(res: dict) -> None:
    rp, fd = res["r_precision"], res["fid"]
    print(f"evaluator trained on: {res['training_set']}; text: {res['text_backbone']}")
    print(f"R-Precision, {rp['clips']} held-out clips, batch {rp['batch']} "
          f"(chance {', '.join(f'{c:.3f}' for c in rp['chance'])}):")
    for name in ("held_out", "shuffled"):
        cells = "  ".join(f"top-{k + 1} {m:.3f} ± {c:.3f}" for k, (m, c) in enumerate(rp[name]))
        print(f"  {name:9s} {cells}")
    print(f"FID of two halves ({fd['halves']} clips each), noise on one half:")
    for s, (m, c) in fd["fid"].items():
        print(f"  noise σ={s:>5s}  FID {m:.4f} ± {c:.4f}")
    print("checks:", json.dumps(res["checks"]), f"({res['seconds']} s)")


if __name__ == "__main__":
    sys.exit(main())
