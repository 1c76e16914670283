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


def _overrides(root: Path) -> tuple[str, ...]:
    return (f"ingest.out_dir={root / 'ingest'}", "ingest.synthetic.num_clips=3",
            "ingest.synthetic.seed=11", f"retarget.ingest_dir={root / 'ingest'}",
            f"retarget.out_dir={root / 'retarget'}", f"retarget.report_md={root / 'rt.md'}",
            "retarget.robots=[unitree_g1]")


@pytest.mark.slow
def test_flow_matches_stages_and_second_run_is_cached(harness, tmp_path, menagerie_root) -> None:
    """Flow outputs equal the stage functions' bytes; a second run reuses every cached task."""
    from flows.pipeline import pipeline
    from lla_tasks.config import from_mapping, load_params
    from lla_tasks.retarget.config import RetargetConfig
    from lla_tasks.stages import ingest, retarget

    params_file = str(REPO_ROOT / "params.yaml")
    first = pipeline(params_file, _overrides(tmp_path / "flow"), ("ingest", "retarget"))
    assert first["ingest"]["clips"] == 3 and first["retarget"]["tasks"] == 3
    second = pipeline(params_file, _overrides(tmp_path / "flow"), ("ingest", "retarget"))
    assert second["ingest"]["cached_tasks"] == second["ingest"]["tasks"] == 3
    assert second["retarget"]["cached_tasks"] == second["retarget"]["tasks"] == 3

    params = load_params(REPO_ROOT / "params.yaml", list(_overrides(tmp_path / "cli")))
    ingest.run(from_mapping(ingest.IngestConfig, params["ingest"], "ingest"))
    retarget.run(from_mapping(RetargetConfig, params["retarget"], "retarget"))
    for sub in ("ingest", "retarget"):
        assert _folder(tmp_path / "flow" / sub) == _folder(tmp_path / "cli" / sub), sub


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


@pytest.mark.slow
@pytest.mark.parametrize("runner", ["dask", "ray"])
def test_cluster_runner_matches_local(harness, tmp_path, menagerie_root, runner) -> None:
    """A local 2-worker Dask/Ray cluster writes byte-identical outputs to the local runner."""
    pytest.importorskip(f"prefect_{runner}")
    from flows.pipeline import pipeline, task_runner

    params_file = str(REPO_ROOT / "params.yaml")
    stages = ("ingest", "retarget")
    local = pipeline.with_options(task_runner=task_runner("local", 2))
    local(params_file, _overrides(tmp_path / "local") + ("ingest.synthetic.seed=5",), stages)
    cluster = pipeline.with_options(task_runner=task_runner(runner, 2))
    cluster(params_file, _overrides(tmp_path / runner) + ("ingest.synthetic.seed=5",), stages)
    for sub in stages:
        assert _folder(tmp_path / runner / sub) == _folder(tmp_path / "local" / sub), sub


@pytest.mark.slow
def test_flow_filter_matches_stage(harness, tmp_path, menagerie_root) -> None:
    """The filter as a Prefect task map writes the same table and simulated qpos bytes as
    ``lla filter`` (open-loop PD-replay controller, so no teacher needs training here)."""
    from flows.pipeline import pipeline
    from lla_tasks.config import from_mapping, load_params
    from lla_tasks.retarget.config import RetargetConfig
    from lla_tasks.sim.config import FilterConfig
    from lla_tasks.stages import filter as filter_stage
    from lla_tasks.stages import ingest, retarget

    data = tmp_path / "data"
    params = load_params(REPO_ROOT / "params.yaml", list(_overrides(data)))
    ingest.run(from_mapping(ingest.IngestConfig, params["ingest"], "ingest"))
    retarget.run(from_mapping(RetargetConfig, params["retarget"], "retarget"))

    def overrides(out: Path) -> tuple[str, ...]:
        return (f"filter.retarget_dir={data / 'retarget'}", f"filter.ingest_dir={data / 'ingest'}",
                f"filter.out_dir={out}", "filter.controller=pd_replay", "filter.log_rollouts=0",
                "filter.batch_size=2")

    report = pipeline(str(REPO_ROOT / "params.yaml"), overrides(tmp_path / "flow"), ("filter",))
    assert report["filter"]["clips"] == 3
    cli = load_params(REPO_ROOT / "params.yaml", list(overrides(tmp_path / "cli")))
    filter_stage.run(from_mapping(FilterConfig, cli["filter"], "filter"))
    flow_files, cli_files = _folder(tmp_path / "flow"), _folder(tmp_path / "cli")
    assert any(k.endswith(".npy") for k in cli_files)
    assert flow_files == cli_files
