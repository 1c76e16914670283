"""``scripts/gpu_check.py`` in CPU mode: one JSON line with the three trainers' figures."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest
import torch

torch.set_num_threads(1)
SCRIPT = Path(__file__).resolve().parents[1] / "scripts" / "gpu_check.py"


def test_cpu_mode_prints_one_json_line(capsys: pytest.CaptureFixture[str]) -> None:
    """With ``--cpu`` and a tiny budget it says cuda is false and reports positive rates."""
    spec = importlib.util.spec_from_file_location("gpu_check", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    mod.main(["--cpu", "--budget-s", "1"])
    lines = [ln for ln in capsys.readouterr().out.splitlines() if ln.strip()]
    assert len(lines) == 1
    out = json.loads(lines[0])
    assert out["cuda"] is False and "no CUDA" in out["note"]
    assert out["teacher"]["samples_per_s"] > 0
    assert out["tokenizer"]["windows_per_s"] > 0 and out["tokenizer"]["steps"] >= 2
    assert out["sft"]["tokens_per_s"] > 0 and out["sft"]["steps"] >= 2
