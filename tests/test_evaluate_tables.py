"""Result tables and the evaluate/evaluator configs."""

from __future__ import annotations

import math

import pytest

from lla_tasks.config import from_mapping
from lla_tasks.errors import ConfigError
from lla_tasks.evaluate.config import GROUND_TRUTH, EvaluateConfig, EvaluatorConfig
from lla_tasks.evaluate.tables import (
    GENERATION_METRICS,
    RowResult,
    best_rows,
    format_cell,
    markdown_table,
    table1,
    table2,
)

FID, DIV = GENERATION_METRICS[0], GENERATION_METRICS[5]


def _rows() -> list[RowResult]:
    gt = RowResult(GROUND_TRUTH, "GT", "ok", metrics={"fid": (0.0, 0.0), "diversity": (9.5, 0.1)},
                   partial_needs="lla filter")
    a = RowResult("a", "A", "ok", metrics={"fid": (2.0, 0.1), "diversity": (9.0, 0.1),
                                           "success_rate": (0.5, 0.0)}, tables=("1", "2"))
    b = RowResult("b", "B", "ok", metrics={"fid": (1.0, 0.2), "diversity": (7.0, 0.1),
                                           "success_rate": (0.9, 0.0)})
    c = RowResult("c", "C", "not_run", "lla grpo", tables=("1", "2"))
    return [gt, a, b, c]


def test_format_cell_prints_mean_and_interval() -> None:
    """Mean ± half-width with the spec's decimals; missing values are n/a."""
    assert format_cell(1.23456, 0.01, FID) == "1.235 ± 0.010"
    assert format_cell(math.nan, 0.1, FID) == "n/a"


def test_best_is_lowest_fid_and_diversity_closest_to_ground_truth() -> None:
    """FID↓ picks the lowest method; Div.→ the one nearest the ground truth; GT never wins."""
    rows = _rows()
    assert best_rows(rows, FID) == {"b"}
    assert best_rows(rows, DIV) == {"a"}


def test_markdown_table_bolds_best_and_lists_missing_rows() -> None:
    """The best cell is bold; a missing row says what it needs; no numbers are invented."""
    text = markdown_table(_rows(), (FID, DIV))
    assert "| B | **1.000 ± 0.200** |" in text
    assert "C — not run (needs lla grpo) | — | — |" in text
    assert text.count("**") == 4


def test_table1_and_table2_select_their_rows() -> None:
    """Table 1 has every "1" row; Table 2 the ablation rows plus the ground truth reference."""
    t1, t2 = table1(_rows()), table2(_rows())
    assert "| B |" in t1 and "| A |" in t1
    assert "GT — not run (needs lla filter)" in t1  # its physics half
    assert "| B |" not in t2 and "| A |" in t2 and "| GT |" in t2


def test_evaluator_config_defaults_and_validation() -> None:
    """Defaults build; unknown keys and bad values fail naming the key."""
    cfg = from_mapping(EvaluatorConfig, {"steps": 10, "motion": {"kind": "conv"}})
    assert cfg.steps == 10 and cfg.motion.kind == "conv" and cfg.data.robot == "unitree_g1"
    with pytest.raises(ConfigError, match="unknown key"):
        from_mapping(EvaluatorConfig, {"stepz": 1})
    with pytest.raises(ConfigError, match="temperature"):
        from_mapping(EvaluatorConfig, {"temperature": 0.0})
    with pytest.raises(ConfigError, match="model"):
        from_mapping(EvaluatorConfig, {"text": {"model": "bert"}})


def test_evaluate_config_rows_from_yaml_mapping() -> None:
    """Rows parse from a list of mappings; duplicates and empty dirs are rejected."""
    rows = [{"key": GROUND_TRUTH, "name": "GT"},
            {"key": "x", "name": "X", "motions_dir": "data/x", "tables": ["1", "2"]}]
    cfg = from_mapping(EvaluateConfig, {"rows": rows, "splits": ["test"]})
    assert cfg.rows[1].tables == ("1", "2") and cfg.splits == ("test",)
    with pytest.raises(ConfigError, match="unique"):
        from_mapping(EvaluateConfig, {"rows": rows + rows[1:]})
    with pytest.raises(ConfigError, match="motions_dir"):
        from_mapping(EvaluateConfig, {"rows": [{"key": "y", "name": "Y"}]})
    with pytest.raises(ConfigError, match="top_k"):
        from_mapping(EvaluateConfig, {"top_k": 40})
