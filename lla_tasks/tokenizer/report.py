"""Tokenizer reports: ``reports/tokenizer.json`` (dvc metrics), ``tokenizer.md`` with plots, and
the ablation table ``tokenizer_ablations.{json,md}``.

Acceptance thresholds (issue 5): human MPJPE and robot key-body MPJPE ≤ 50 mm on held-out
real clips; cross-reconstruction ≤ 1.5 × self-reconstruction; every sub-codebook uses ≥ 60% of
its codes on the training set.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from lla_tasks.config import to_mapping
from lla_tasks.io.atomic import atomic_path, atomic_write_json, atomic_write_text, json_safe
from lla_tasks.tokenizer.config import TokenizerConfig

__all__ = ["write_json", "build_report", "acceptance", "write_stage_report",
           "write_ablation_report", "plot_losses", "plot_usage", "MPJPE_MAX_MM",
           "CROSS_RATIO_MAX", "USAGE_MIN"]

MPJPE_MAX_MM = 50.0
CROSS_RATIO_MAX = 1.5
USAGE_MIN = 0.6


def write_json(path: Path, obj: Any) -> None:
    """Atomic, key-sorted JSON (NaN/inf become null)."""
    atomic_write_json(path, json_safe(obj))



def _check(value: float | None, limit: float, below: bool) -> dict:
    ok = value is not None and (value <= limit if below else value >= limit)
    return {"value": value, "limit": limit, "pass": bool(ok)}


def acceptance(metrics: dict) -> dict:
    """Pass/fail of the acceptance figures (on held-out real clips when there are any)."""
    group = "heldout_real" if "heldout_real" in metrics else "heldout"
    m = metrics.get(group, {})
    usage = metrics["codebooks_train"]["all"]["min_usage"]
    return {
        "group": group,
        "human_mpjpe_mm": _check(m.get("human_mpjpe_mm"), MPJPE_MAX_MM, below=True),
        "robot_key_body_mpjpe_mm": _check(m.get("robot_key_body_mpjpe_mm"), MPJPE_MAX_MM, True),
        "cross_ratio_robot_from_human": _check(
            m.get("cross_ratio_robot_key_body_mpjpe_mm"), CROSS_RATIO_MAX, True),
        "cross_ratio_human_from_robot": _check(
            m.get("cross_ratio_human_mpjpe_mm"), CROSS_RATIO_MAX, True),
        "min_codebook_usage_train": _check(usage, USAGE_MIN, below=False),
    }


def build_report(cfg: TokenizerConfig, data: dict, training: dict, metrics: dict,
                 tokens: dict, seconds: float) -> dict:
    """The stage report (everything but the loss history)."""
    return {
        "stage": "tokenizer",
        "quantizer": {"codebooks": cfg.quantizer_layout()[0],
                      "codebook_size": cfg.quantizer_layout()[1],
                      "code_dim": cfg.quantizer_layout()[2], "bits_per_step": cfg.bits_per_step,
                      "downsample": cfg.downsample},
        "data": data,
        "training": {k: v for k, v in training.items() if k != "history"},
        "metrics": metrics,
        "acceptance": acceptance(metrics),
        "tokens": tokens,
        "seconds": round(seconds, 1),
    }


def plot_losses(path: Path, history: list[dict]) -> None:
    """Loss terms against steps (log scale) as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    steps = [h["step"] for h in history]
    for key in ("loss", "intra_human", "intra_robot", "cross_robot_from_human",
                "cross_human_from_robot", "commit"):
        vals = [h[key] for h in history]
        if any(v > 0 for v in vals):
            ax.plot(steps, vals, label=key)
    ax.set_yscale("log")
    ax.set_xlabel("step")
    ax.set_ylabel("loss (normalised features)")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=100)
    plt.close(fig)


def plot_usage(path: Path, stats: dict, codebook_size: int) -> None:
    """Per-sub-codebook usage share and normalised perplexity (training set) as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(stats["usage"])
    fig, ax = plt.subplots(figsize=(max(4, 1.2 * n + 2), 3.5))
    xs = range(n)
    ax.bar([x - 0.2 for x in xs], stats["usage"], 0.4, label="codes used")
    ax.bar([x + 0.2 for x in xs], [p / codebook_size for p in stats["perplexity"]], 0.4,
           label="perplexity / K")
    ax.axhline(USAGE_MIN, color="k", ls="--", lw=1, label=f"{USAGE_MIN:.0%} target")
    ax.set_xticks(list(xs), [f"cb{i}" for i in xs])
    ax.set_ylim(0, 1.05)
    ax.legend(fontsize=8)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=100)
    plt.close(fig)


def _fmt(v: Any, digits: int = 1) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return str(v)


def _metrics_table(metrics: dict) -> list[str]:
    keys = [("human_mpjpe_mm", "human MPJPE (mm, pelvis-aligned, MoMask protocol)", 1),
            ("human_global_mpjpe_mm", "human MPJPE (mm, global, root path integrated)", 1),
            ("robot_key_body_mpjpe_mm", "robot key-body MPJPE (mm)", 1),
            ("robot_joint_rmse_rad", "robot joint RMSE (rad)", 3),
            ("cross_robot_key_body_mpjpe_mm", "robot from human tokens: key-body MPJPE (mm)", 1),
            ("cross_robot_joint_rmse_rad", "robot from human tokens: joint RMSE (rad)", 3),
            ("cross_human_mpjpe_mm", "human from robot tokens: MPJPE (mm, pelvis-aligned)", 1),
            ("cross_ratio_robot_key_body_mpjpe_mm", "cross / self, robot", 2),
            ("cross_ratio_human_mpjpe_mm", "cross / self, human (paired clips)", 2),
            ("token_agreement_mean", "token agreement (mean over codebooks)", 3)]
    groups = [g for g in ("heldout_real", "heldout_synthetic", "heldout", "train") if g in metrics]
    lines = ["| measure | " + " | ".join(groups) + " |", "|---" * (len(groups) + 1) + "|"]
    lines.append("| clips (paired) | " + " | ".join(
        f"{metrics[g]['clips']} ({metrics[g]['paired_clips']})" for g in groups) + " |")
    for key, label, d in keys:
        lines.append(f"| {label} | " + " | ".join(_fmt(metrics[g].get(key), d)
                                                  for g in groups) + " |")
    return lines


def _stage_markdown(report: dict) -> str:
    m, acc, q = report["metrics"], report["acceptance"], report["quantizer"]
    cb = m["codebooks_train"]["all"]
    lines = ["# Tokenizer", "",
             f"Dual-branch VQ-VAE, {q['codebooks']} sub-codebook(s) × {q['codebook_size']} "
             f"codes × {q['code_dim']} dims ({q['bits_per_step']:.0f} bits per 0.2 s step), "
             f"trained {report['training']['steps']} steps in {report['training']['seconds']} s "
             f"({report['training']['windows_per_s']:.0f} windows/s).",
             f"Data: {report['data']['clips']} clips ({report['data']['by_source']}), "
             f"{report['data']['paired']} paired ({report['data']['pairing']}); "
             f"robot mirroring {report['data']['robot_mirror']}.", "",
             "## Reconstruction", "", *_metrics_table(m), "",
             f"Token agreement per sub-codebook ({acc['group']}): "
             f"{[round(a, 3) for a in m.get(acc['group'], {}).get('token_agreement', [])]}", "",
             "## Codebooks (training set, both embodiments)", "",
             f"Usage per sub-codebook: {[round(u, 3) for u in cb['usage']]}; perplexity: "
             f"{[round(p, 1) for p in cb['perplexity']]}.", "",
             "![usage](tokenizer_usage.png)", "", "![loss](tokenizer_loss.png)", ""]
    lim = m.get("joint_limits", {})
    if "error" not in lim and lim:
        lines += ["## Joint limits of decoded robot motions (clamped at decode)", "",
                  "| tokens | clips | frames | violations | frames with one | max excess (rad) |",
                  "|---|---|---|---|---|---|"]
        for name, v in lim.items():
            lines.append(f"| {name} | {v['clips']} | {v['frames']} | {v['violations']} | "
                         f"{v['frames_with_violation']} ({v['frame_share']:.1%}) | "
                         f"{v['max_excess_rad']:.3f} |")
        lines.append("")
    lines += ["## Acceptance", "", "| check | value | limit | pass |", "|---|---|---|---|"]
    for k, v in acc.items():
        if isinstance(v, dict):
            lines.append(f"| {k} | {_fmt(v['value'], 3)} | {v['limit']} | "
                         f"{'yes' if v['pass'] else 'no'} |")
    return "\n".join(lines) + "\n"


def write_stage_report(reports_dir: Path, report: dict, history: list[dict],
                       metrics: dict) -> None:
    """``tokenizer.json``, ``tokenizer.md``, ``tokenizer_loss.png``, ``tokenizer_usage.png``."""
    reports_dir.mkdir(parents=True, exist_ok=True)
    write_json(reports_dir / "tokenizer.json", report)
    if history:
        plot_losses(reports_dir / "tokenizer_loss.png", history)
    plot_usage(reports_dir / "tokenizer_usage.png", metrics["codebooks_train"]["all"],
               report["quantizer"]["codebook_size"])
    atomic_write_text(reports_dir / "tokenizer.md", _stage_markdown(report))


#: Ablation table rows: (metric path, label, lower is better, digits); ``G`` = the clip group.
ABLATION_ROWS: tuple[tuple[str, str, bool, int], ...] = (
    ("G.human_mpjpe_mm", "human MPJPE (mm)", True, 1),
    ("G.human_global_mpjpe_mm", "human MPJPE global (mm)", True, 1),
    ("G.robot_key_body_mpjpe_mm", "robot key-body MPJPE (mm)", True, 1),
    ("G.robot_joint_rmse_rad", "robot joint RMSE (rad)", True, 3),
    ("G.cross_robot_key_body_mpjpe_mm", "robot from human tokens (mm)", True, 1),
    ("G.cross_human_mpjpe_mm", "human from robot tokens (mm)", True, 1),
    ("G.cross_ratio_robot_key_body_mpjpe_mm", "cross/self robot", True, 3),
    ("G.cross_ratio_human_mpjpe_mm", "cross/self human", True, 3),
    ("G.token_agreement_mean", "token agreement", False, 3),
)
#: Rows that do not depend on the held-out group.
ABLATION_GLOBAL_ROWS: tuple[tuple[str, str, bool, int], ...] = (
    ("codebooks_train.all.min_usage", "min codebook usage (train)", False, 3),
    ("joint_limits.human_tokens.frame_share",
     "decoded robot frames outside a joint limit (all clips, human tokens)", True, 4),
)


def _get(metrics: dict, path: str, group: str) -> float | None:
    node: Any = metrics
    for part in path.replace("G.", group + ".").split("."):
        if not isinstance(node, dict) or part not in node:
            return None
        node = node[part]
    return node if isinstance(node, (int, float)) else None


def _winner(values: dict[str, float], lower: bool, tie: float = 0.01) -> str | None:
    """The best variant, or ``tie`` when the runner-up is within ``tie`` (relative)."""
    if not values:
        return None
    ranked = sorted(values, key=values.get, reverse=not lower)
    best = values[ranked[0]]
    if len(ranked) > 1 and abs(values[ranked[1]] - best) <= tie * max(abs(best), 1e-12):
        return "tie"
    return ranked[0]


def _ablation_table(results: dict, groups: list[str]) -> list[dict]:
    names = sorted(results)
    rows = [(g, *r) for g in groups for r in ABLATION_ROWS]
    rows += [("train", *r) for r in ABLATION_GLOBAL_ROWS]
    table = []
    for group, path, label, lower, digits in rows:
        vals = {n: _get(results[n]["metrics"], path, group) for n in names}
        table.append({"group": group, "metric": label, "lower_is_better": lower,
                      "digits": digits, "values": vals,
                      "winner": _winner({n: v for n, v in vals.items() if v is not None},
                                        lower)})
    return table


def write_ablation_report(reports_dir: Path, cfg: TokenizerConfig, results: dict) -> dict:
    """The ablation table: every variant's figures and which variant wins each row.

    Rows are given for the held-out real clips (when every variant has them) and for all
    held-out clips, plus training-set codebook usage and decoded joint-limit violations.
    """
    groups = [g for g in ("heldout_real", "heldout")
              if all(g in r["metrics"] for r in results.values())]
    table = _ablation_table(results, groups)
    report = {"groups": groups, "budget": {"steps": cfg.steps, "batch_size": cfg.batch_size,
                                           "seed": cfg.seed},
              "config": to_mapping(cfg), "variants": results, "table": table,
              "winners": {f"{r['group']}: {r['metric']}": r["winner"] for r in table}}
    reports_dir.mkdir(parents=True, exist_ok=True)
    write_json(reports_dir / "tokenizer_ablations.json", report)
    order = ("partitioned_cross", "single_codebook", "no_cross_loss")
    names = sorted(results, key=lambda n: order.index(n) if n in order else len(order))
    head = [f"{n} ({results[n]['config']['bits_per_step']:.0f} bits)" for n in names]
    clips = {g: results[names[0]]["metrics"][g]["clips"] for g in groups}
    lines = ["# Tokenizer ablations", "",
             f"Same data, {cfg.steps} steps × {cfg.batch_size} windows, seed {cfg.seed} for "
             f"every variant; clip groups {clips}. ↓ lower is better, ↑ higher; `tie` = "
             "runner-up within 1%.", "",
             "| clips | metric | " + " | ".join(head) + " | winner |",
             "|---" * (len(names) + 3) + "|"]
    for row in table:
        cells = [_fmt(row["values"][n], row["digits"]) for n in names]
        arrow = "↓" if row["lower_is_better"] else "↑"
        lines.append(f"| {row['group']} | {row['metric']} {arrow} | " + " | ".join(cells)
                     + f" | {row['winner']} |")
    atomic_write_text(reports_dir / "tokenizer_ablations.md", "\n".join(lines) + "\n")
    return report
