"""Paper-style result tables (markdown): Table 1 (methods) and Table 2 (ablations).

Cells are ``mean ± half-width`` of the 95% interval over the repeats. The best value of each
column among the method rows is bold (the ground-truth row is the reference and is never
bolded; for Diversity, "best" is closest to the ground truth's, the paper's →). Rows whose
motions do not exist yet are listed as "not run (needs …)" with empty cells — never invented.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Literal

from lla_tasks.evaluate.config import GROUND_TRUTH

__all__ = [
    "MetricSpec",
    "GENERATION_METRICS",
    "PHYSICS_METRICS",
    "ABLATION_METRICS",
    "RowResult",
    "format_cell",
    "best_rows",
    "markdown_table",
    "table1",
    "table2",
]


@dataclass(frozen=True)
class MetricSpec:
    """How one column is named, compared and printed."""

    key: str
    """Key in a row's metrics."""
    label: str
    """Column header (with the paper's arrow)."""
    direction: Literal["down", "up", "target"]
    """Lower is better, higher is better, or closest to the ground truth is better."""
    digits: int = 3
    """Decimals printed."""
    scale: float = 1.0
    """Printed value = stored value × scale (100 for success rates in %)."""


GENERATION_METRICS: tuple[MetricSpec, ...] = (
    MetricSpec("fid", "FID↓", "down"),
    MetricSpec("r_top1", "R-Prec. top-1↑", "up"),
    MetricSpec("r_top2", "R-Prec. top-2↑", "up"),
    MetricSpec("r_top3", "R-Prec. top-3↑", "up"),
    MetricSpec("mm_dist", "MM-Dist↓", "down"),
    MetricSpec("diversity", "Div.→", "target"),
)
PHYSICS_METRICS: tuple[MetricSpec, ...] = (
    MetricSpec("success_rate", "Succ. (%)↑", "up", 1, 100.0),
    MetricSpec("mpjpe_mm", "MPJPE (mm)↓", "down", 2),
    MetricSpec("e_vel_mm_per_frame", "E_vel (mm/frame)↓", "down", 2),
    MetricSpec("e_acc_mm_per_frame2", "E_acc (mm/frame²)↓", "down", 2),
)
ABLATION_METRICS: tuple[MetricSpec, ...] = (
    GENERATION_METRICS[0], GENERATION_METRICS[3], GENERATION_METRICS[4], GENERATION_METRICS[5],
    *PHYSICS_METRICS,
)


@dataclass(frozen=True)
class RowResult:
    """One table row: its metrics (mean, 95% half-width), or why it was not run."""

    key: str
    name: str
    status: Literal["ok", "not_run", "failed"]
    detail: str = ""
    """For ``not_run``: what it needs; for ``failed``: the error; for ``ok``: a note."""
    metrics: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    tables: tuple[str, ...] = ("1",)
    partial_needs: str = ""
    """For an ``ok`` row lacking every metric of a table (e.g. physics before the filter
    ran): what those need, shown instead of empty cells."""


def _finite(x: float | None) -> bool:
    return x is not None and math.isfinite(x)


def format_cell(mean: float | None, ci: float | None, spec: MetricSpec) -> str:
    """``"m ± c"`` with the spec's decimals and scale; ``"n/a"`` for a missing value."""
    if not _finite(mean):
        return "n/a"
    m = mean * spec.scale
    if not _finite(ci):
        return f"{m:.{spec.digits}f}"
    return f"{m:.{spec.digits}f} ± {ci * spec.scale:.{spec.digits}f}"


def best_rows(rows: Sequence[RowResult], spec: MetricSpec) -> set[str]:
    """Keys of the method rows (not the ground truth) with the best mean in this column."""
    cands = {r.key: r.metrics[spec.key][0] for r in rows
             if r.status == "ok" and r.key != GROUND_TRUTH and spec.key in r.metrics
             and _finite(r.metrics[spec.key][0])}
    if not cands:
        return set()
    if spec.direction == "target":
        gt = next((r for r in rows if r.key == GROUND_TRUTH and r.status == "ok"), None)
        if gt is None or not _finite(gt.metrics.get(spec.key, (math.nan,))[0]):
            return set()
        score = {k: -abs(v - gt.metrics[spec.key][0]) for k, v in cands.items()}
    else:
        score = {k: (v if spec.direction == "up" else -v) for k, v in cands.items()}
    top = max(score.values())
    return {k for k, v in score.items() if math.isclose(v, top, rel_tol=1e-9, abs_tol=1e-12)}


def markdown_table(rows: Sequence[RowResult], specs: Sequence[MetricSpec]) -> str:
    """A markdown table: one line per row, one column per metric, the best bold."""
    best = {s.key: best_rows(rows, s) for s in specs}
    lines = ["| Method | " + " | ".join(s.label for s in specs) + " |",
             "|---|" + "---|" * len(specs)]
    for r in rows:
        if r.status != "ok":
            what = "not run" if r.status == "not_run" else "failed"
            note = f" — {what} (needs {r.detail})" if r.status == "not_run" else f" — {what}: "
            note += "" if r.status == "not_run" else r.detail
            lines.append(f"| {r.name}{note} | " + " | ".join("—" for _ in specs) + " |")
            continue
        if r.partial_needs and not any(s.key in r.metrics for s in specs):
            lines.append(f"| {r.name} — not run (needs {r.partial_needs}) | "
                         + " | ".join("—" for _ in specs) + " |")
            continue
        cells = []
        for s in specs:
            mean, ci = r.metrics.get(s.key, (math.nan, math.nan))
            cell = format_cell(mean, ci, s)
            cells.append(f"**{cell}**" if r.key in best[s.key] else cell)
        lines.append(f"| {r.name} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def table1(rows: Sequence[RowResult]) -> str:
    """Table 1: text-to-humanoid results, generation metrics then physics-based metrics."""
    mine = [r for r in rows if "1" in r.tables]
    return ("**Table 1a — generation metrics** (evaluator embeddings)\n\n"
            + markdown_table(mine, GENERATION_METRICS)
            + "\n\n**Table 1b — physics-based metrics** (simulated rollouts)\n\n"
            + markdown_table(mine, PHYSICS_METRICS))


def table2(rows: Sequence[RowResult]) -> str:
    """Table 2: ablations (R-Precision at top-3), generation and physics side by side."""
    mine = [r for r in rows if "2" in r.tables]
    gt = [r for r in rows if r.key == GROUND_TRUTH and "2" not in r.tables]
    return markdown_table(gt + mine, ABLATION_METRICS)
