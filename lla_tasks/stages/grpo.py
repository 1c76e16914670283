"""Stage ``grpo``: RL fine-tuning of the SFT language-action model with humanoid feedback.

``run(cfg)``: check every input (fail fast) → load the SFT model → start the physics pool
(``workers`` processes, each with :func:`~lla_tasks.lla.command.make_executor`'s executor)
and the evaluator → ``steps`` GRPO rounds (skipped for ``rl: false``, the "w/o RLFT" row) →
save ``<out_dir>/model/`` (loadable by ``load_lla``) → evaluate on the held-out captions →
write::

    <reports_dir>/<variant>.json         held-out figures (reward, success, components, CIs)
    <reports_dir>/<variant>_steps.csv    reward components + timings per round
    <reports_dir>/<variant>_steps.png    the same, plotted
    <motions_dir>/<robot>/…              held-out motion set (``lla evaluate`` Table 2 rows)

``run_table(cfg)`` (``lla grpo-table``) collects every ``<variant>.json`` present into
``<reports_dir>/table2.md`` and ``table2.json`` (rows not run yet are listed as such).

Why our own loop and not TRL's ``GRPOTrainer``: see ``lla bench grpo`` figures in README.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

from lla_tasks.config import to_mapping
from lla_tasks.errors import LlaError
from lla_tasks.io.atomic import atomic_path, atomic_write_json, atomic_write_text
from lla_tasks.lla.grpo.config import VARIANTS, GrpoConfig

__all__ = ["run", "run_table", "check_inputs", "command_mapping", "write_steps", "table_markdown"]

log = logging.getLogger(__name__)

ROW_NAMES = {"full": "Humanoid-LLA (GRPO, full reward)", "no_cot": "w/o CoT",
             "no_rl": "w/o RLFT (SFT only)", "no_rdist": "w/o r_dist",
             "no_rtrack": "w/o r_track"}
STEP_COLUMNS = ("step", "responses", "well_formed", "r_format", "r_dist_motion", "r_dist_text",
                "r_dist", "r_pos", "r_acc", "r_track", "reward", "reward_std",
                "zero_std_groups", "success", "coverage", "mpjpe_mm", "completion_tokens",
                "motion_steps", "loss", "surrogate", "kl", "clip_fraction", "grad_norm", "lr",
                "generate_s", "physics_s", "reward_s", "train_s", "step_s")


def check_inputs(cfg: GrpoConfig) -> None:
    """Raise :class:`LlaError` naming the first missing input (before anything is built)."""
    need = [(Path(cfg.sft_model_dir) / "lla.json", "lla sft"),
            (Path(cfg.ingest_dir) / "clips.parquet", "lla ingest"),
            (Path(cfg.tokenizer_model_dir) / "config.yaml", "lla tokenizer")]
    if cfg.rewards.dist or (Path(cfg.evaluator_dir) / "evaluator.pt").exists():
        need.append((Path(cfg.evaluator_dir) / "evaluator.pt", "lla evaluator"))
        need.append((Path(cfg.retarget_dir) / cfg.robot / "features", "lla retarget"))
    for path, stage in need:
        if not path.exists():
            raise LlaError(f"{path} not found; run `{stage}` first")


def command_mapping(cfg: GrpoConfig) -> dict:
    """The ``command`` settings the physics workers build their executor from."""
    return {"tokenizer_model_dir": cfg.tokenizer_model_dir, "student_dir": cfg.student_dir,
            "teacher_dir": cfg.teacher_dir, "robot": cfg.robot, "device": "cpu",
            "menagerie_root": cfg.menagerie_root}


def write_steps(history: list[dict], reports: Path, variant: str) -> tuple[Path, Path]:
    """``<variant>_steps.csv`` and ``.png`` (reward components per round)."""
    import csv
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=STEP_COLUMNS, extrasaction="ignore")
    w.writeheader()
    w.writerows(history)
    csv_path, png_path = reports / f"{variant}_steps.csv", reports / f"{variant}_steps.png"
    with atomic_path(csv_path) as tmp:
        tmp.write_text(buf.getvalue())
    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.8))
    steps = [r["step"] for r in history]
    for key in ("reward", "r_format", "r_dist", "r_track"):
        a.plot(steps, [r[key] for r in history], marker=".", label=key)
    a.set(xlabel="GRPO round", ylabel="mean over the round's responses",
          title=f"rewards ({variant})")
    for key in ("kl", "clip_fraction", "zero_std_groups", "success"):
        b.plot(steps, [r.get(key, float("nan")) for r in history], marker=".", label=key)
    b.set(xlabel="GRPO round", title="KL, clipping, flat groups, success")
    for ax in (a, b):
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    with atomic_path(png_path) as tmp:
        fig.savefig(tmp, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return csv_path, png_path


def _save_model(cfg: GrpoConfig, lla: object, steps: int) -> Path:
    import json

    import yaml

    from lla_tasks.lla.train import atomic_dir, save_model_dir

    meta = json.loads((Path(cfg.sft_model_dir) / "lla.json").read_text())
    meta.update(grpo_steps=steps, grpo_variant=cfg.variant, sft_model_dir=cfg.sft_model_dir)
    folder = Path(cfg.out_dir) / "model"
    with atomic_dir(folder) as tmp:
        save_model_dir(tmp, lla.model, lla.tokenizer, lla.cfg, meta)  # type: ignore[attr-defined]
        atomic_write_text(tmp / "grpo_config.yaml", yaml.safe_dump(to_mapping(cfg),
                                                                   sort_keys=False))
    return folder


def run(cfg: GrpoConfig, progress: bool = True) -> dict:
    """Train (unless ``rl`` is off), save, evaluate; returns ``<reports_dir>/<variant>.json``."""
    import torch

    from lla_tasks.evaluate.motion_set import write_motion_set
    from lla_tasks.lla.generate import load_lla
    from lla_tasks.lla.grpo.heldout import evaluate_policy, motion_samples, summarise
    from lla_tasks.lla.grpo.physics import PhysicsPool
    from lla_tasks.lla.grpo.rollout import RewardContext, read_prompts
    from lla_tasks.lla.grpo.train import train_grpo

    t0 = time.perf_counter()
    check_inputs(cfg)
    if cfg.threads:
        torch.set_num_threads(cfg.threads)
    torch.manual_seed(cfg.seed)
    lla = load_lla(cfg.sft_model_dir, cfg.device)
    ev = None
    if (Path(cfg.evaluator_dir) / "evaluator.pt").exists():
        from lla_tasks.evaluate.model import Evaluator

        ev = Evaluator.load(cfg.evaluator_dir, "cpu")
    train_prompts = read_prompts(cfg.ingest_dir, ("train",))
    heldout = read_prompts(cfg.ingest_dir, cfg.eval.splits)
    heldout = heldout[:cfg.eval.max_prompts] if cfg.eval.max_prompts else heldout
    reports = Path(cfg.reports_dir)
    with PhysicsPool(command_mapping(cfg), cfg.robot, cfg.workers) as pool:
        ctx = RewardContext(cfg, pool, ev)
        history, executors, steps = [], set(), 0
        if cfg.rl and cfg.steps:
            res = train_grpo(cfg, lla, train_prompts, ctx, progress)
            history, executors, steps = res.history, res.executors, cfg.steps
            _save_model(cfg, lla, steps)
        train_s = time.perf_counter() - t0
        records = evaluate_policy(lla, heldout, cfg, ctx)
    summary = summarise(records)
    samples = motion_samples(records)
    write_motion_set(cfg.motions_dir, cfg.robot, samples)  # empty table when nothing ran
    report = {"stage": "grpo", "variant": cfg.variant, "row": ROW_NAMES[cfg.variant],
              "rl": cfg.rl, "rewards_on": {k: getattr(cfg.rewards, k)
                                           for k in ("format", "dist", "track")},
              "sft_model_dir": cfg.sft_model_dir, "steps": steps,
              "train_executors": sorted(executors), "heldout": summary,
              "model_dir": str(Path(cfg.out_dir) / "model") if steps else cfg.sft_model_dir,
              "motions_dir": cfg.motions_dir, "evaluator": ev is not None,
              "train_seconds": round(train_s, 1),
              "seconds": round(time.perf_counter() - t0, 1)}
    if history:
        last = history[-max(1, len(history) // 5):]
        report["training"] = {
            "first_round": {k: history[0][k] for k in ("reward", "r_format", "r_dist",
                                                       "r_track", "success")},
            "last_fifth": {k: sum(r[k] for r in last) / len(last)
                           for k in ("reward", "r_format", "r_dist", "r_track", "success",
                                     "kl")},
            "seconds_per_round": sum(r["step_s"] for r in history) / len(history),
            "physics_share": sum(r["physics_s"] for r in history)
            / max(sum(r["step_s"] for r in history), 1e-9)}
        write_steps(history, reports, cfg.variant)
    atomic_write_json(reports / f"{cfg.variant}.json", report)
    return report


def _cell(d: dict, digits: int = 3) -> str:
    return f"{d['mean']:.{digits}f} ± {d['ci95']:.{digits}f}"


def table_markdown(rows: dict[str, dict]) -> str:
    """Table 2 (rewards and physics on the held-out prompts) from the variants' reports."""
    head = ("| Row | steps | reward (full r) ↑ | r_format | r_dist | r_track | Succ. % [95% CI] ↑ "
            "| coverage | MPJPE (mm) ↓ | well-formed |")
    lines = [head, "|" + "---|" * 10]
    for v in ("no_cot", "no_rl", "no_rdist", "no_rtrack", "full"):
        if v not in rows:
            lines.append(f"| {ROW_NAMES[v]} | not run (`lla grpo` variant {v}) |" + " |" * 8)
            continue
        h = rows[v]["heldout"]
        lo, hi = h["success_ci95"]
        lines.append(f"| {ROW_NAMES[v]} | {rows[v]['steps']} | {_cell(h['reward_full'])} | "
                     f"{_cell(h['r_format'])} | {_cell(h['r_dist'])} | {_cell(h['r_track'])} | "
                     f"{100 * h['success_rate']:.1f} [{100 * lo:.1f}, {100 * hi:.1f}] | "
                     f"{_cell(h['coverage'])} | {_cell(h['mpjpe_mm'], 1)} | "
                     f"{100 * h['well_formed_rate']:.1f}% |")
    any_row = next(iter(rows.values()), None)
    note = ""
    if any_row:
        h = any_row["heldout"]
        note = (f"\n\n{h['prompts']} held-out prompts × samples = {h['responses']} responses per "
                f"row, same seeds for every row; executor: {', '.join(h['executors'])}. "
                "Reward = r_format + r_dist + r_track (all terms, whatever the row trained "
                "on); ± = 1.96·σ/√n over responses; success = the rollout did not fall "
                "(Wilson interval).")
    return "## Table 2 — ablations (held-out rewards, GRPO stage)\n\n" + "\n".join(lines) + note


def run_table(cfg: GrpoConfig) -> dict:
    """``lla grpo-table``: Table 2 from every ``<reports_dir>/<variant>.json`` present."""
    import json

    reports = Path(cfg.reports_dir)
    rows = {v: json.loads((reports / f"{v}.json").read_text()) for v in VARIANTS
            if (reports / f"{v}.json").is_file()}
    md = table_markdown(rows)
    atomic_write_text(reports / "table2.md", md + "\n")
    doc = {v: {"steps": r["steps"], **{k: r["heldout"][k] for k in
                                       ("reward_full", "success_rate", "success_ci95",
                                        "r_format", "r_dist", "r_track", "coverage",
                                        "mpjpe_mm", "well_formed_rate")}}
           for v, r in rows.items()}
    atomic_write_json(reports / "table2.json", doc)
    return {"rows": sorted(rows), "table": str(reports / "table2.md")}
