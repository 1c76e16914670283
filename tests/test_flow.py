"""The Prefect flow runs the same stage functions as DVC and caches per-clip tasks."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from .conftest import REPO_ROOT

sys.path.insert(0, str(REPO_ROOT))


@pytest.fixture(scope="module")
def harness():
    from prefect.testing.utilities import prefect_test_harness

    with prefect_test_harness(server_startup_timeout=120):
        yield


def _folder(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


@pytest.mark.slow
def test_flow_matches_stage_and_second_run_is_cached(harness, tmp_path) -> None:
    """Flow outputs equal ``lla ingest``'s bytes; a second run reuses every cached task."""
    from flows.pipeline import pipeline
    from lla_tasks.config import from_mapping, load_params
    from lla_tasks.stages import ingest

    overrides = (f"ingest.out_dir={tmp_path / 'flow'}", "ingest.synthetic.num_clips=4",
                 "ingest.synthetic.seed=11")
    first = pipeline(str(REPO_ROOT / "params.yaml"), overrides, ("ingest",))
    assert first["ingest"]["clips"] == 4
    second = pipeline(str(REPO_ROOT / "params.yaml"), overrides, ("ingest",))
    assert second["ingest"]["cached_tasks"] == second["ingest"]["tasks"] == 4

    params = load_params(REPO_ROOT / "params.yaml",
                         [*overrides[1:], f"ingest.out_dir={tmp_path / 'cli'}"])
    ingest.run(from_mapping(ingest.IngestConfig, params["ingest"], "ingest"))
    assert _folder(tmp_path / "flow") == _folder(tmp_path / "cli")


def test_retry_condition_is_io_only() -> None:
    """Only OSError failures are retried; a logic error is not."""
    from flows.pipeline import retry_on_io

    class State:
        def __init__(self, exc):
            self.exc = exc

        def result(self):
            raise self.exc

    assert retry_on_io(None, None, State(OSError("disk")))
    assert not retry_on_io(None, None, State(ValueError("bug")))
