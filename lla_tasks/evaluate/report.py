"""Outputs of the evaluate stage: metrics.json document, results.md, plots, MCAP logs.

``metrics_document`` gathers everything: ``evaluator`` (training set, backbone), ``protocol``
(splits, clips, repeats, R-Precision pool used), ``sanity`` (shuffled-text R-Precision vs
chance), ``rows.<key>`` (name, status, detail and ``<metric>: {mean, ci95}``) and
``rollout_logs``. :func:`split_numeric` cuts it into the numbers (reports/metrics.json, the dvc
metrics file, so ``dvc metrics show`` / ``dvc exp show`` list figures only) and the rest
(reports/evaluation.json: provenance and row status). Non-finite numbers become null.
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from lla_tasks.evaluate.tables import (
    GENERATION_METRICS,
    PHYSICS_METRICS,
    RowResult,
    table1,
    table2,
)
from lla_tasks.io.atomic import atomic_path, atomic_write_text

if TYPE_CHECKING:
    from lla_tasks.stages.evaluate import EvalContext

__all__ = ["metrics_document", "split_numeric", "results_markdown", "write_plots",
           "mcap_from_qpos"]

METRIC_KEYS = tuple(s.key for s in GENERATION_METRICS + PHYSICS_METRICS)


def _num(x: Any) -> Any:
    if isinstance(x, float | np.floating):
        return float(x) if math.isfinite(x) else None
    return x


def metrics_document(ctx: EvalContext, rows: Sequence[RowResult], sanity: dict,
                     mcaps: dict[str, list[str]]) -> dict:
    """The metrics.json content (see the module docstring)."""
    cfg, ev = ctx.cfg, ctx.ev
    doc_rows = {}
    for r in rows:
        entry: dict[str, Any] = {"name": r.name, "status": r.status, "detail": r.detail}
        for k in METRIC_KEYS:
            if k in r.metrics:
                mean, ci = r.metrics[k]
                entry[k] = {"mean": _num(mean), "ci95": _num(ci)}
        doc_rows[r.key] = entry
    return {
        "evaluator": {
            "dir": cfg.evaluator_dir, "robot": ev.cfg.data.robot,
            "training_set": ev.meta.get("training_set"),
            "training_set_label": ev.meta.get("training_set_label"),
            "training_set_kind": ev.meta.get("training_set_kind"),
            "training_set_reason": ev.meta.get("training_set_reason"),
            "text_backbone": ev.backbone.name, "embed_dim": ev.cfg.embed_dim,
            "motion_encoder": ev.cfg.motion.kind, "loss": ev.cfg.loss,
        },
        "protocol": {
            "splits": list(cfg.splits), "eval_clips": len(ctx.gt), "reference_set": ctx.gt.label,
            "reference_set_kind": ctx.gt.kind,
            "repeats": cfg.repeats, "r_precision_batch": cfg.r_precision_batch,
            "r_precision_pool_used": ctx.pool, "top_k": cfg.top_k,
            "diversity_pairs": cfg.diversity_pairs, "unit_length": cfg.unit_length,
            "seed": cfg.seed,
        },
        "sanity": {k: _num(v) for k, v in sanity.items()},
        "rows": doc_rows,
        "rollout_logs": mcaps,
    }


def _is_number(x: Any) -> bool:
    return x is None or (isinstance(x, int | float | np.number) and not isinstance(x, bool))


def split_numeric(doc: Any) -> tuple[Any, Any]:
    """``(numbers, rest)``: the same nesting, numeric (or null) leaves in the first, every other
    leaf (strings, booleans, lists) in the second; empty branches are dropped."""
    if not isinstance(doc, dict):
        return (doc, None) if _is_number(doc) else (None, doc)
    nums, rest = {}, {}
    for k, v in doc.items():
        n, r = split_numeric(v)
        if isinstance(v, dict):
            if n:
                nums[k] = n
            if r:
                rest[k] = r
        elif _is_number(v):
            nums[k] = n
        else:
            rest[k] = r
    return nums, rest


def results_markdown(doc: dict, rows: Sequence[RowResult]) -> str:
    """results.md: provenance, Table 1, Table 2 and the evaluator sanity line."""
    ev, pr, sa = doc["evaluator"], doc["protocol"], doc["sanity"]
    k = pr["top_k"] if pr["top_k"] <= pr["r_precision_pool_used"] else pr["r_precision_pool_used"]
    pool_note = ("" if pr["r_precision_pool_used"] == pr["r_precision_batch"] else
                 f" (only {pr['eval_clips']} evaluation clips: pool {pr['r_precision_pool_used']}"
                 f" instead of {pr['r_precision_batch']})")
    notes = [f"- {r.name}: {r.detail}" for r in rows if r.status == "ok" and r.detail]
    shuffled = sa.get(f"shuffled_text_r_top{k}")
    lines = [
        "# Results — text to humanoid motion", "",
        f"Robot **{ev['robot']}**. Evaluator (φm {ev['motion_encoder']}, φt = "
        f"{ev['text_backbone']} + trained projection, {ev['loss']} loss, {ev['embed_dim']}-d "
        f"unit embeddings) trained on **{ev['training_set_label']}** — "
        f"**{ev.get('training_set_kind') or 'unknown'}** set"
        f"{_reason(ev.get('training_set_reason'))}.", "",
        f"Prompts: captions of the {pr['eval_clips']} clips of splits {', '.join(pr['splits'])};"
        f" FID against {pr['reference_set']} of those clips. Mean ± 95% interval over "
        f"{pr['repeats']} repeats; R-Precision pool {pr['r_precision_pool_used']}{pool_note}, "
        f"Diversity over {pr['diversity_pairs']} pairs.", "",
        "## Table 1 — text-to-humanoid results", "", table1(rows), "",
        "## Table 2 — ablations", "", table2(rows), "",
        "## Notes", "", *notes,
        f"- Evaluator sanity: ground-truth R-Precision top-{k} with shuffled texts "
        f"{_fmt(shuffled)} ± {_fmt(sa.get(f'shuffled_text_r_top{k}_ci95'))} vs chance "
        f"{_fmt(sa.get(f'chance_r_top{k}'))}.", "",
    ]
    return "\n".join(lines)


def _reason(reason: str | None) -> str:
    return f" ({reason})" if reason else ""


def _fmt(x: float | None) -> str:
    return "n/a" if x is None else f"{x:.3f}"


def _csv(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    for r in rows:
        w.writerow(["" if v is None else (f"{v:.6g}" if isinstance(v, float) else v) for v in r])
    return buf.getvalue()


def write_plots(rows: Sequence[RowResult], pool: int, top_k: int, folder: Path,
                history_csv: Path | None = None) -> list[Path]:
    """generation.csv, physics.csv, r_precision.csv and r_precision.png, fid.png (and
    evaluator_training.png from the evaluator's history.csv when given)."""
    folder.mkdir(parents=True, exist_ok=True)
    ok = [r for r in rows if r.status == "ok"]
    out = []
    for name, specs in (("generation", GENERATION_METRICS), ("physics", PHYSICS_METRICS)):
        header = ["row"] + [x for s in specs for x in (s.key, f"{s.key}_ci95")]
        body = [[r.key] + [_num(v) for s in specs for v in r.metrics.get(s.key, (None, None))]
                for r in ok]
        atomic_write_text(folder / f"{name}.csv", _csv(header, body))
        out.append(folder / f"{name}.csv")
    k = min(top_k, pool)
    rp = [[r.key, i, _num(r.metrics[f"r_top{i}"][0]), _num(r.metrics[f"r_top{i}"][1])]
          for r in ok for i in range(1, k + 1) if f"r_top{i}" in r.metrics]
    rp += [["chance", i, i / pool, 0.0] for i in range(1, k + 1)]
    atomic_write_text(folder / "r_precision.csv", _csv(["row", "k", "value", "ci95"], rp))
    out.append(folder / "r_precision.csv")
    out += _figures(ok, pool, k, folder, history_csv)
    return out


def _figures(ok: Sequence[RowResult], pool: int, k: int, folder: Path,
             history_csv: Path | None) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    width = 0.8 / max(len(ok), 1)
    for j, r in enumerate(ok):
        vals = [r.metrics.get(f"r_top{i}", (np.nan, np.nan)) for i in range(1, k + 1)]
        axes[0].bar(np.arange(1, k + 1) + (j - (len(ok) - 1) / 2) * width, [v[0] for v in vals],
                    width, yerr=[v[1] for v in vals], label=r.key, capsize=3)
    axes[0].plot(np.arange(1, k + 1), np.arange(1, k + 1) / pool, "k--", label="chance")
    axes[0].set(xlabel="k", ylabel="R-Precision top-k", xticks=range(1, k + 1), ylim=(0, 1))
    axes[0].legend(fontsize=7)
    fids = [r.metrics.get("fid", (np.nan, np.nan)) for r in ok]
    axes[1].bar([r.key for r in ok], [f[0] for f in fids], yerr=[f[1] for f in fids], capsize=3)
    axes[1].set(ylabel="FID (embedding units²)")
    axes[1].tick_params(axis="x", labelrotation=20, labelsize=7)
    fig.tight_layout()
    paths.append(_save(fig, folder / "r_precision_fid.png"))
    if history_csv is not None and history_csv.is_file():
        paths.append(_history_figure(history_csv, folder / "evaluator_training.png"))
    plt.close("all")
    return paths


def _history_figure(history_csv: Path, path: Path) -> Path:
    import matplotlib.pyplot as plt

    rows = list(csv.DictReader(history_csv.open()))
    step = [int(r["step"]) for r in rows]
    fig, ax = plt.subplots(1, 2, figsize=(9, 3.2))
    for key in ("train_loss", "val_loss"):
        ax[0].plot(step, [float(r[key]) if r.get(key) else np.nan for r in rows], label=key)
    for key in ("val_top1", "val_top2", "val_top3"):
        ax[1].plot(step, [float(r[key]) if r.get(key) else np.nan for r in rows], label=key)
    ax[0].set(xlabel="step", ylabel="contrastive loss")
    ax[1].set(xlabel="step", ylabel="validation R-Precision", ylim=(0, 1))
    for a in ax:
        a.legend(fontsize=7)
    fig.tight_layout()
    return _save(fig, path)


def _save(fig: Any, path: Path) -> Path:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    return path


def mcap_from_qpos(path: Path, robot: str, qpos: np.ndarray, ref_qpos: np.ndarray | None,
                   fps: float, meta: dict) -> Path:
    """An MCAP rollout log of a stored trajectory (bodies by forward kinematics; no torques).

    Args:
        path: Output ``.mcap``.
        robot: Robot name.
        qpos: ``(S, nq)`` simulated qpos at ``fps``.
        ref_qpos: ``(S', nq)`` tracked reference (the ghost), or None to show ``qpos`` twice.
        fps: Frame rate (Hz).
        meta: Episode metadata (clip_id, text, success, …).
    """
    from lla_tasks.sim.config import SimConfig
    from lla_tasks.sim.mcap_log import write_rollout_mcap
    from lla_tasks.sim.model import build_sim_model
    from lla_tasks.sim.reference import forward_kinematics
    from lla_tasks.sim.rollout import EpisodeRecord

    sim = build_sim_model(SimConfig(robot=robot))
    ref = qpos if ref_qpos is None else ref_qpos
    n = min(len(qpos), len(ref))
    q = np.asarray(qpos[:n], np.float64)
    pos, quat = forward_kinematics(sim, q)  # (n, nbody-1, 3), (n, nbody-1, 4)
    joints = q[:, sim.qpos_adr]  # (n, nj) rad
    vel = np.gradient(joints, 1.0 / fps, axis=0) if n > 1 else np.zeros_like(joints)
    rec = EpisodeRecord(time=np.arange(n) / fps, body_pos=pos, body_quat=quat, joint_pos=joints,
                        joint_vel=vel, joint_target=np.full_like(joints, np.nan),
                        joint_torque=np.zeros_like(joints), ref_qpos=np.asarray(ref[:n]))
    write_rollout_mcap(path, sim, rec, {"robot": robot, **meta})
    return path
