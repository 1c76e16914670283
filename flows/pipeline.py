"""The humanoid-lla pipeline as a Prefect 3 flow: the same stage functions as ``dvc repro``.

Per-clip work is a task map; each per-clip task is cached on its inputs and source
(``INPUTS + TASK_SOURCE``, results persisted), so a second run reuses every clip it has
already computed. Retries apply to I/O only (``OSError``); a bad clip is quarantined, never
retried. Usage::

    python flows/pipeline.py                      # every stage, local thread runner
    python flows/pipeline.py --stages ingest --set ingest.synthetic.num_clips=8
    python flows/pipeline.py --runner process     # per-clip tasks in worker processes

With no ``PREFECT_API_URL`` set, Prefect starts a temporary local server for the run; start
``prefect server start`` and set ``PREFECT_API_URL=http://127.0.0.1:4200/api`` to watch runs
in the dashboard.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path
from typing import Any

# Project-local Prefect home (database + persisted task results) and no telemetry: the
# machine may be offline, and a shared ~/.prefect database gets locked by parallel runs.
os.environ.setdefault("PREFECT_HOME", str(Path(__file__).resolve().parents[1] / ".prefect"))
os.environ.setdefault("PREFECT_SERVER_ANALYTICS_ENABLED", "false")
# MuJoCo picks its GL backend at first import; off-screen rendering needs EGL (software Mesa).
os.environ.setdefault("MUJOCO_GL", "egl")

from prefect import flow, task, unmapped  # noqa: E402
from prefect.cache_policies import INPUTS, TASK_SOURCE  # noqa: E402

if __package__ in (None, ""):  # `python flows/pipeline.py` from the repository root
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from lla_tasks.annotate.config import AnnotateConfig  # noqa: E402
from lla_tasks.config import from_mapping, load_params  # noqa: E402
from lla_tasks.errors import BadClipError  # noqa: E402
from lla_tasks.io import clip_store  # noqa: E402
from lla_tasks.io.atomic import remove_stale_temporaries  # noqa: E402
from lla_tasks.io.sources import SourceItem  # noqa: E402
from lla_tasks.render.config import RenderConfig  # noqa: E402
from lla_tasks.retarget.config import RetargetConfig  # noqa: E402
from lla_tasks.stages import ingest as ingest_stage  # noqa: E402
from lla_tasks.stages import retarget as retarget_stage  # noqa: E402
from lla_tasks.stages.runner import ClipOutcome, quarantine_row  # noqa: E402

RUNNERS = ("local", "process", "dask", "ray")
ALL_STAGES = ("ingest", "retarget", "teacher", "filter", "render", "annotate", "tokenizer",
              "student", "sft")
#: Training stages: one task each calling the stage's ``run`` (config block, run reference).
TRAINING_STAGES = {
    "teacher": ("lla_tasks.sim.config:TeacherConfig", "lla_tasks.stages.teacher:run"),
    "tokenizer": ("lla_tasks.tokenizer.config:TokenizerConfig", "lla_tasks.stages.tokenizer:run"),
    "student": ("lla_tasks.control.student.config:StudentConfig", "lla_tasks.stages.student:run"),
    "sft": ("lla_tasks.lla.config:SftConfig", "lla_tasks.stages.sft:run"),
}


def retry_on_io(task_: Any, task_run: Any, state: Any) -> bool:
    """Retry condition: only I/O errors (``OSError``) are worth another try."""
    try:
        state.result()
    except OSError:
        return True
    except Exception:  # noqa: BLE001
        return False
    return False


def _guarded(fn: Any, clip_id: str, path: str) -> Any:
    """Run ``fn()``; a bad clip becomes its quarantine row, OSError propagates (retried)."""
    try:
        return fn()
    except BadClipError as exc:
        return quarantine_row(clip_id, exc.path, exc.reason, exc.detail or str(exc))
    except OSError:
        raise
    except Exception as exc:  # noqa: BLE001 - one clip never kills the stage
        return quarantine_row(clip_id, path, "unexpected_error", f"{type(exc).__name__}: {exc}")


@task(cache_policy=INPUTS + TASK_SOURCE, persist_result=True, retries=2,
      retry_delay_seconds=1, retry_condition_fn=retry_on_io, task_run_name="ingest-{item.clip_id}")
def ingest_clip(item: SourceItem, cfg: ingest_stage.IngestConfig) -> Any:
    """Load + featurise one clip (cached); a bad clip returns its quarantine row."""
    return _guarded(lambda: ingest_stage.process_item(item, cfg), item.clip_id, item.path)


@task(retries=2, retry_delay_seconds=1, retry_condition_fn=retry_on_io)
def write_clip(clip: Any, out_dir: str) -> dict:
    """Write one clip's arrays atomically (never cached: files must exist after every run)."""
    if isinstance(clip, dict):  # quarantined
        return clip
    return ingest_stage.write_clip(clip, Path(out_dir))


def ingest_flow(cfg: ingest_stage.IngestConfig) -> dict:
    """Stage ``ingest`` as a task map over the discovered clips (inside the pipeline flow)."""
    t0 = time.perf_counter()
    out_dir = Path(cfg.out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(out_dir)
    (out_dir / "clips.parquet").unlink(missing_ok=True)
    items = ingest_stage.discover(cfg)
    computed = ingest_clip.map(items, unmapped(cfg))
    written = write_clip.map(computed, unmapped(str(out_dir)))
    rows, bad = _collect(list(written), [(it.clip_id, it.path) for it in items])
    outcome = ClipOutcome(rows, bad)
    report = ingest_stage.finalize(cfg, outcome, out_dir, time.perf_counter() - t0)
    report["cached_tasks"] = sum(f.state.name == "Cached" for f in computed)
    report["tasks"] = len(computed)
    return report


@task(cache_policy=INPUTS + TASK_SOURCE, persist_result=True, retries=2,
      retry_delay_seconds=1, retry_condition_fn=retry_on_io,
      task_run_name="retarget-{robot}-{rec.clip_id}")
def retarget_clip(rec: clip_store.ClipRecord, cfg: RetargetConfig, robot: str) -> Any:
    """Retarget one clip onto one robot (cached on the record, incl. its content hash)."""
    return _guarded(lambda: retarget_stage.compute_record(rec, cfg, robot, cfg.ingest_dir),
                    rec.clip_id, rec.path)


@task(retries=2, retry_delay_seconds=1, retry_condition_fn=retry_on_io)
def write_retargeted(clip: Any, out_dir: str) -> dict:
    """Write one retargeted clip's arrays atomically (never cached)."""
    if isinstance(clip, dict):
        return clip
    return retarget_stage.write_retargeted(clip, out_dir)


def _collect(futures: list, labels: list[tuple[str, str]]) -> tuple[list[dict], list[dict]]:
    """Rows and quarantine rows of a task map, in order; failed tasks become ``io_error``."""
    rows: list[dict] = []
    bad: list[dict] = []
    for (clip_id, path), fut in zip(labels, futures, strict=True):
        fut.wait()
        row = (fut.result() if fut.state.is_completed()
               else quarantine_row(clip_id, path, "io_error", str(fut.state.message)))
        (bad if row.get("quarantined") else rows).append(row)
    return rows, bad


def retarget_flow(cfg: RetargetConfig) -> dict:
    """Stage ``retarget`` as one task map per robot (inside the pipeline flow)."""
    records = clip_store.read_clip_table(Path(cfg.ingest_dir))
    labels = [(r.clip_id, r.path) for r in records]
    summary: dict = {"stage": "retarget", "robots": list(cfg.robots), "clips": len(records)}
    cached = tasks = 0
    for robot in cfg.robots:
        folder = Path(cfg.out_dir) / robot
        folder.mkdir(parents=True, exist_ok=True)
        remove_stale_temporaries(folder)
        (folder / "quality.parquet").unlink(missing_ok=True)
        computed = retarget_clip.map(records, unmapped(cfg), unmapped(robot))
        written = write_retargeted.map(computed, unmapped(cfg.out_dir))
        rows, bad = _collect(list(written), labels)
        report = retarget_stage.finalize(cfg, robot, rows + bad, cfg.out_dir)
        summary[robot] = {k: v for k, v in report.items() if k != "quarantine"}
        cached += sum(f.state.name == "Cached" for f in computed)
        tasks += len(computed)
    summary["cached_tasks"], summary["tasks"] = cached, tasks
    return summary


@task(retries=2, retry_delay_seconds=1, retry_condition_fn=retry_on_io,
      task_run_name="render-{rec.clip_id}")
def render_clip(rec: clip_store.ClipRecord, cfg: RenderConfig) -> dict:
    """Render one clip's videos and frame grid.

    Not result-cached: its products are files (mp4, PNG) that must exist after every run;
    ``dvc repro`` is what skips an unchanged render stage.
    """
    from lla_tasks.stages import render as render_stage

    return _guarded(lambda: render_stage.render_clip(cfg, rec.clip_id), rec.clip_id, rec.path)


def render_flow(cfg: RenderConfig) -> dict:
    """Stage ``render`` as a task map over the clip table (inside the pipeline flow)."""
    from lla_tasks.stages import render as render_stage

    t0 = time.perf_counter()
    out_dir = Path(cfg.out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    remove_stale_temporaries(out_dir)
    (out_dir / render_stage.INDEX_NAME).unlink(missing_ok=True)
    records = render_stage.discover(cfg)
    futures = render_clip.map(records, unmapped(cfg))
    rows, bad = _collect(list(futures), [(r.clip_id, r.path) for r in records])
    return render_stage.finalize(cfg, ClipOutcome(rows, bad), time.perf_counter() - t0)


@task(retries=2, retry_delay_seconds=1, retry_condition_fn=retry_on_io,
      task_run_name="filter-{item.clip_ids[0]}")
def filter_task(item: Any, cfg: Any) -> list[dict]:
    """Teacher rollouts of one batch of clips (rows of the executable table). Not result-cached:
    it writes the simulated qpos and MCAP logs, which must exist after every run."""
    from lla_tasks.stages import filter as filter_stage

    return filter_stage.filter_batch(item, cfg)


def filter_flow(cfg: Any) -> dict:
    """Stage ``filter`` as a task map over the clip batches (inside the pipeline flow)."""
    from lla_tasks.stages import filter as filter_stage

    t0 = time.perf_counter()
    items, out_dir = filter_stage.prepare(cfg)
    batches = [f.result() for f in filter_task.map(items, unmapped(cfg))]
    return filter_stage.finish(cfg, batches, out_dir, time.perf_counter() - t0)


@task(retries=2, retry_delay_seconds=1, retry_condition_fn=retry_on_io)
def annotate_task(cfg: AnnotateConfig) -> dict:
    """Stage ``annotate`` as one task: the backend (a VLM) stays loaded in one process, and
    its content-hash cache makes a rerun call no backend."""
    from lla_tasks.stages import annotate as annotate_stage

    return annotate_stage.run(cfg)


@task(retries=1, retry_delay_seconds=5, retry_condition_fn=retry_on_io,
      task_run_name="train-{stage}")
def training_task(stage: str, block: dict) -> dict:
    """A training stage as one task (its own checkpoints make a retry resume, not restart)."""
    import importlib

    def load(ref: str) -> Any:
        module, attr = ref.split(":")
        return getattr(importlib.import_module(module), attr)

    config_ref, run_ref = TRAINING_STAGES[stage]
    report = load(run_ref)(from_mapping(load(config_ref), block, stage))
    return {k: v for k, v in report.items() if not isinstance(v, (list, dict))}


@flow(name="humanoid-lla")
def pipeline(params_path: str = "params.yaml", overrides: tuple[str, ...] = (),
             stages: tuple[str, ...] = ALL_STAGES) -> dict:
    """Run the selected stages in pipeline order; returns each stage's report summary."""
    params = load_params(params_path, overrides)
    reports: dict[str, dict] = {}
    if "ingest" in stages:
        cfg = from_mapping(ingest_stage.IngestConfig, params.get("ingest", {}), "ingest")
        reports["ingest"] = ingest_flow(cfg)
    if "retarget" in stages:
        rcfg = from_mapping(RetargetConfig, params.get("retarget", {}), "retarget")
        reports["retarget"] = retarget_flow(rcfg)
    if "teacher" in stages:
        reports["teacher"] = training_task("teacher", params.get("teacher", {}))
    if "filter" in stages:
        from lla_tasks.sim.config import FilterConfig

        reports["filter"] = filter_flow(
            from_mapping(FilterConfig, params.get("filter", {}), "filter"))
    if "render" in stages:
        reports["render"] = render_flow(
            from_mapping(RenderConfig, params.get("render", {}), "render"))
    if "annotate" in stages:
        reports["annotate"] = annotate_task(
            from_mapping(AnnotateConfig, params.get("annotate", {}), "annotate"))
    for stage in ("tokenizer", "student", "sft"):
        if stage in stages:
            reports[stage] = training_task(stage, params.get(stage, {}))
    return {k: {kk: vv for kk, vv in v.items() if not isinstance(vv, list)}
            for k, v in reports.items()}


def task_runner(name: str, workers: int, address: str | None = None) -> Any:
    """The Prefect task runner for ``--runner``.

    ``local`` runs tasks in threads of this process, ``process`` in worker processes; ``dask``
    starts a local Dask cluster of ``workers`` single-threaded processes (or connects to
    ``address``); ``ray`` starts a local Ray runtime with ``workers`` CPUs (or joins the
    cluster at ``address``, e.g. ``ray://head:10001``).
    """
    from prefect.task_runners import ProcessPoolTaskRunner, ThreadPoolTaskRunner

    if name == "local":
        return ThreadPoolTaskRunner(max_workers=workers)
    if name == "process":
        return ProcessPoolTaskRunner(max_workers=workers)
    if name == "dask":
        from prefect_dask import DaskTaskRunner

        if address:
            return DaskTaskRunner(address=address)
        return DaskTaskRunner(cluster_kwargs={"n_workers": workers, "threads_per_worker": 1,
                                              "processes": True, "dashboard_address": None})
    if name == "ray":
        from prefect_ray import RayTaskRunner

        if address:
            return RayTaskRunner(address=address)
        return RayTaskRunner(init_kwargs={"num_cpus": workers, "include_dashboard": False,
                                          "log_to_driver": False})
    raise SystemExit(f"--runner {name!r}: choose one of {RUNNERS}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--params", default="params.yaml", help="parameter file")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="override a parameter (repeatable)")
    ap.add_argument("--stages", nargs="+", default=list(ALL_STAGES), choices=ALL_STAGES,
                    help="stages to run, in pipeline order")
    ap.add_argument("--runner", default="local", choices=RUNNERS, help="Prefect task runner")
    ap.add_argument("--workers", type=int, default=2, help="task-runner workers")
    ap.add_argument("--address", default=None,
                    help="existing Dask scheduler or Ray cluster address (dask/ray runners)")
    args = ap.parse_args(argv)
    runner = task_runner(args.runner, args.workers, args.address)
    flow_ = pipeline.with_options(task_runner=runner)
    import json

    result = flow_(args.params, tuple(args.overrides), tuple(args.stages))
    print(json.dumps(result, indent=2, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
