"""The annotate stage: kinds, CoT per compositional caption, cache (no backend call on rerun)."""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # the render fixture needs it before mujoco loads

from pathlib import Path  # noqa: E402

import pyarrow.parquet as pq  # noqa: E402
import pytest  # noqa: E402

from lla_tasks.annotate.config import AnnotateConfig  # noqa: E402
from lla_tasks.config import from_mapping  # noqa: E402
from lla_tasks.stages.annotate import ANNOTATION_SCHEMA, run  # noqa: E402
from tests.test_annotate_backends import _Server, build_tiny_vlm  # noqa: E402


@pytest.fixture(scope="module")
def tiny_data(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """Six synthetic clips (half compositions), ingested and rendered at a tiny size."""
    from lla_tasks.motion.synthetic import SyntheticConfig
    from lla_tasks.render.config import RenderConfig
    from lla_tasks.render.scene import gl_backend
    from lla_tasks.stages import ingest, render

    if gl_backend() not in ("egl", "osmesa") and not os.environ.get("DISPLAY"):
        pytest.skip("mujoco was imported before MUJOCO_GL=egl was set (set it in conftest)")
    root = tmp_path_factory.mktemp("ann")
    ingest.run(ingest.IngestConfig(out_dir=str(root / "ingest"), synthetic=SyntheticConfig(
        num_clips=6, composition_fraction=0.5, max_seconds=3.0)))
    render.run(RenderConfig(ingest_dir=str(root / "ingest"), out_dir=str(root / "render"),
                            subjects=("human",), width=80, height=60, frame_stride=6))
    return root / "ingest", root / "render"


def _cfg(tiny_data: tuple[Path, Path], out: Path, **extra: object) -> AnnotateConfig:
    return from_mapping(AnnotateConfig, {"ingest_dir": str(tiny_data[0]),
                                         "render_dir": str(tiny_data[1]), "out_dir": str(out),
                                         **extra}, "annotate")


def test_kinematic_run_then_rerun_makes_no_call(tiny_data: tuple[Path, Path],
                                                tmp_path: Path) -> None:
    """Atomic captions pass through; compositional ones get a CoT; a rerun is all cache."""
    cfg = _cfg(tiny_data, tmp_path)
    first = run(cfg)
    assert first["compositional"] > 0 and first["atomic"] > 0
    assert first["backend_calls"] == first["compositional"] and first["cached"] == 0
    table = pq.read_table(tmp_path / "annotations.parquet")
    assert table.column_names == [n for n, _ in ANNOTATION_SCHEMA]
    for row in table.to_pylist():
        if row["kind"] == "atomic":
            assert row["backend"] == "passthrough" and row["cot"] == "" and row["steps"] == []
        else:
            assert row["backend"] == "kinematic" and row["valid"] and row["steps"]
            assert row["cot"].startswith("1. ")
    second = run(cfg)
    assert second["backend_calls"] == 0 and second["cached"] == second["compositional"]
    again = pq.read_table(tmp_path / "annotations.parquet").to_pylist()
    assert [r["cot"] for r in again] == [r["cot"] for r in table.to_pylist()]


@pytest.mark.parametrize("visual", ["grid", "frames"])
def test_openai_stage_against_local_server(tiny_data: tuple[Path, Path], tmp_path: Path,
                                           visual: str) -> None:
    """The openai backend posts each compositional caption once; the rerun posts nothing."""
    with _Server() as server:
        cfg = _cfg(tiny_data, tmp_path, backend="openai", visual=visual, num_frames=3,
                   openai={"base_url": server.url, "model": "tiny-vl", "retries": 0})
        report = run(cfg)
        sent = len(server.requests)
        assert report["backend_calls"] == sent == report["compositional"] > 0
        images = [p for p in server.requests[0]["body"]["messages"][1]["content"]
                  if p["type"] == "image_url"]
        assert len(images) == (1 if visual == "grid" else 3)
        rows = [r for r in pq.read_table(tmp_path / "annotations.parquet").to_pylist()
                if r["kind"] == "compositional"]
        assert all(r["backend"] == "openai" and r["valid"] and len(r["steps"]) == 2 for r in rows)
        assert run(cfg)["backend_calls"] == 0 and len(server.requests) == sent


def test_transformers_stage_with_tiny_vlm(tiny_data: tuple[Path, Path], tmp_path: Path) -> None:
    """The transformers backend runs in the stage; unparseable answers are flagged, not fatal."""
    ckpt = build_tiny_vlm(tmp_path / "vlm")
    cfg = _cfg(tiny_data, tmp_path / "out", backend="transformers", max_clips=3,
               transformers={"checkpoint_dir": str(ckpt), "max_new_tokens": 8})
    report = run(cfg)
    assert report["quarantined"] == 0 and report["backend"] == "transformers"
    rows = [r for r in pq.read_table(tmp_path / "out" / "annotations.parquet").to_pylist()
            if r["kind"] == "compositional"]
    assert all(r["backend"] == "transformers" and (r["valid"] or r["problem"]) for r in rows)
    assert report["cot_valid"] + report["cot_invalid"] == report["compositional"]
    assert run(cfg)["backend_calls"] == 0


def test_missing_render_is_quarantined(tiny_data: tuple[Path, Path], tmp_path: Path) -> None:
    """An image backend without renders quarantines the clips that need images."""
    cfg = _cfg((tiny_data[0], tmp_path / "no_render"), tmp_path, backend="openai",
               openai={"base_url": "http://127.0.0.1:9/v1", "retries": 0})
    report = run(cfg)
    assert report["quarantined"] > 0 and set(report["quarantine_reasons"]) == {"missing_render"}
    assert report["backend_calls"] == 0


def test_config_fails_fast() -> None:
    """A transformers backend without a checkpoint, or an unknown prompt field, is rejected."""
    from lla_tasks.errors import ConfigError

    with pytest.raises(ConfigError):
        from_mapping(AnnotateConfig, {"backend": "transformers"}, "annotate")
    with pytest.raises(ConfigError):
        from_mapping(AnnotateConfig, {"prompts": {"user": "{caption} {colour}"}}, "annotate")
