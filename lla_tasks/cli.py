"""The ``lla`` command line: one subcommand per stage, plus ``bench``.

Every stage subcommand reads its block of params.yaml (``--params``), applies ``--set
key.sub=value`` overrides, validates the block into its frozen config, and calls the stage's
``run``. Examples::

    lla ingest                                   # the embedded synthetic data
    lla ingest --set ingest.bvh.enabled=true --set ingest.bvh.paths=[../shared/mocap/cmu_bvh]
    lla bench ingest                             # JSON figures
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from collections.abc import Callable
from dataclasses import dataclass

from lla_tasks.config import from_mapping, load_params
from lla_tasks.errors import LlaError

__all__ = ["main", "STAGES"]


@dataclass(frozen=True)
class StageEntry:
    """How the CLI runs one stage: its params block, config class and ``run``."""

    block: str
    config: Callable[[], type]
    run: Callable[[], Callable]
    help: str


def _ingest_cfg() -> type:
    from lla_tasks.stages.ingest import IngestConfig

    return IngestConfig


def _ingest_run() -> Callable:
    from lla_tasks.stages.ingest import run

    return run


def _retarget_cfg() -> type:
    from lla_tasks.retarget.config import RetargetConfig

    return RetargetConfig


def _retarget_run() -> Callable:
    from lla_tasks.stages.retarget import run

    return run


STAGES: dict[str, StageEntry] = {
    "ingest": StageEntry("ingest", _ingest_cfg, _ingest_run,
                         "mocap sources -> SMPL-22 joints + HumanML3D-263 features (20 fps)"),
    "retarget": StageEntry("retarget", _retarget_cfg, _retarget_run,
                           "human clips -> robot qpos (50 Hz) + features (20 fps), with mink IK"),
}


def stage_config(stage: str, params_path: str, overrides: list[str]):
    """The validated config of ``stage`` from params.yaml plus overrides."""
    entry = STAGES[stage]
    params = load_params(params_path, overrides)
    return from_mapping(entry.config(), params.get(entry.block, {}), entry.block)


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--params", default="params.yaml", help="parameter file (default: %(default)s)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a parameter, e.g. ingest.synthetic.num_clips=8 (repeatable)")
    p.add_argument("-v", "--verbose", action="store_true", help="debug logging")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="lla",
        description="humanoid-lla: free-form language to executable humanoid motion. "
        "Each subcommand runs one pipeline stage from params.yaml.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, entry in STAGES.items():
        _add_common(sub.add_parser(name, help=entry.help, description=entry.help))
    bench = sub.add_parser("bench", help="benchmark a stage and print JSON figures")
    bench.add_argument("stage", choices=sorted(_bench_registry()), help="what to benchmark")
    bench.add_argument("--repeats", type=int, default=3, help="repeats (median reported)")
    bench.add_argument("--data", default=None, help="input data path (stage-specific default)")
    bench.add_argument("--robot", default="unitree_g1", help="robot for robot stages")
    _add_common(bench)
    return parser


def _bench_registry() -> dict[str, str]:
    return {"ingest": "lla_tasks.bench:bench_ingest", "retarget": "lla_tasks.bench:bench_retarget"}


def _run_bench(args: argparse.Namespace) -> dict:
    import importlib

    module, fn = _bench_registry()[args.stage].split(":")
    return getattr(importlib.import_module(module), fn)(args)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format="%(levelname)s %(name)s: %(message)s")
    try:
        if args.command == "bench":
            print(json.dumps(_run_bench(args), indent=2, sort_keys=True))
            return 0
        cfg = stage_config(args.command, args.params, args.overrides)
        report = STAGES[args.command].run()(cfg)
        summary = {k: v for k, v in report.items() if not isinstance(v, list)}
        print(json.dumps(summary, indent=2, sort_keys=True))
        return 0
    except LlaError as exc:
        print(f"lla {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
