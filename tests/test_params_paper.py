"""``params-paper.yaml``: the paper-scale parameter file loads into every stage config and
differs from the laptop default exactly where the paper scale should."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from lla_tasks.cli import STAGES, stage_config
from lla_tasks.config import from_mapping, load_params

REPO = Path(__file__).resolve().parents[1]
PAPER, SMALL = REPO / "params-paper.yaml", REPO / "params.yaml"


def _keys(d: dict, prefix: str = "") -> set[str]:
    out = set()
    for k, v in d.items():
        out |= _keys(v, f"{prefix}{k}.") if isinstance(v, dict) else {f"{prefix}{k}"}
    return out


@pytest.mark.parametrize("stage", sorted(STAGES))
def test_every_stage_config_loads(stage: str) -> None:
    """Each stage's block of params-paper.yaml validates into its frozen config."""
    assert stage_config(stage, str(PAPER), []) is not None


def test_command_config_loads() -> None:
    """The ``command`` block (the product command) validates too."""
    from lla_tasks.lla.config import CommandConfig

    cfg = from_mapping(CommandConfig, load_params(PAPER)["command"], "command")
    assert cfg.device == "cuda"


def test_same_keys_as_the_default() -> None:
    """Every key of params.yaml is in params-paper.yaml and vice versa (one schema)."""
    paper, small = yaml.safe_load(PAPER.read_text()), yaml.safe_load(SMALL.read_text())
    assert _keys(paper) == _keys(small)


def test_paper_scale_values() -> None:
    """AMASS/HumanML3D data, paper-size tokenizer and LM, 4096 CUDA envs: not the defaults."""
    tok, small_tok = (stage_config("tokenizer", str(p), []) for p in (PAPER, SMALL))
    assert (tok.num_codebooks, tok.codebook_size, tok.width) == (4, 512, 512)
    assert tok.bits_per_step > small_tok.bits_per_step and tok.steps > 100 * small_tok.steps
    assert tok.device == "cuda"
    ingest = stage_config("ingest", str(PAPER), [])
    assert ingest.amass.enabled and ingest.amass.humanml3d_root and not ingest.synthetic.enabled
    sft = stage_config("sft", str(PAPER), [])
    assert "Qwen2.5" in sft.base_model and sft.device == "cuda"
    assert stage_config("sft", str(SMALL), []).base_model == ""
    teacher = stage_config("teacher", str(PAPER), [])
    assert (teacher.num_envs, teacher.device) == (4096, "cuda")


def test_cli_accepts_params_before_or_after_the_stage(tmp_path: Path) -> None:
    """``lla --params F stage`` and ``lla stage --params F`` read the same file."""
    from lla_tasks.cli import build_parser

    for argv in (["--params", str(PAPER), "tokenizer"], ["tokenizer", "--params", str(PAPER)]):
        assert build_parser().parse_args(argv).params == str(PAPER)
    assert build_parser().parse_args(["tokenizer"]).params == "params.yaml"
