"""The ``lla`` command line: help, overrides, clear errors."""

from __future__ import annotations

import json

import pytest

from lla_tasks.cli import build_parser, main

from .conftest import REPO_ROOT


def test_help_lists_every_stage(capsys) -> None:
    """``lla --help`` names each stage subcommand and bench."""
    with pytest.raises(SystemExit):
        build_parser().parse_args(["--help"])
    out = capsys.readouterr().out
    for word in ("ingest", "retarget", "bench"):
        assert word in out


def test_ingest_runs_with_overrides(tmp_path, capsys) -> None:
    """``lla ingest --set`` runs the stage on the overridden params and prints a summary."""
    rc = main(["ingest", "--params", str(REPO_ROOT / "params.yaml"),
               "--set", f"ingest.out_dir={tmp_path / 'out'}",
               "--set", "ingest.synthetic.num_clips=3"])
    assert rc == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["clips"] == 3 and summary["quarantined"] == 0
    assert (tmp_path / "out" / "clips.parquet").exists()


def test_bad_override_is_a_clear_error(capsys) -> None:
    """An unknown key exits 2 with a message naming it, before any work."""
    rc = main(["ingest", "--params", str(REPO_ROOT / "params.yaml"),
               "--set", "ingest.synthetic.num_clip=3"])
    assert rc == 2
    assert "ingest.synthetic.num_clip" in capsys.readouterr().err


def test_missing_source_folder_is_a_clear_error(tmp_path, capsys) -> None:
    """An enabled source whose folder does not exist names the folder."""
    rc = main(["ingest", "--params", str(REPO_ROOT / "params.yaml"),
               "--set", f"ingest.out_dir={tmp_path}", "--set", "ingest.bvh.enabled=true",
               "--set", f"ingest.bvh.paths=[{tmp_path / 'nowhere'}]"])
    assert rc == 2
    assert "nowhere" in capsys.readouterr().err


def test_plot_retarget_writes_png(tmp_path, menagerie_root) -> None:
    """``lla plot-retarget`` retargets one ingested clip and writes a PNG."""
    ing = tmp_path / "ingest"
    assert main(["ingest", "--params", str(REPO_ROOT / "params.yaml"),
                 "--set", f"ingest.out_dir={ing}", "--set", "ingest.synthetic.num_clips=1"]) == 0
    out = tmp_path / "frame.png"
    rc = main(["plot-retarget", "syn_0000", "--params", str(REPO_ROOT / "params.yaml"),
               "--set", f"retarget.ingest_dir={ing}", "--out", str(out), "--frame", "5"])
    assert rc == 0 and out.stat().st_size > 10_000
    assert main(["plot-retarget", "nope", "--params", str(REPO_ROOT / "params.yaml"),
                 "--set", f"retarget.ingest_dir={ing}"]) == 2
