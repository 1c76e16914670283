"""The ``lla`` command line: one subcommand per stage, plus ``bench``.

Every stage subcommand reads its block of params.yaml (``--params``), applies ``--set
key.sub=value`` overrides, validates the block into its frozen config, and calls the stage's
``run``. Examples::

    lla ingest                                   # the embedded synthetic data
    lla ingest --set ingest.bvh.enabled=true --set ingest.bvh.paths=[../shared/mocap/cmu_bvh]
    lla bench ingest                             # JSON figures
    lla --params params-paper.yaml tokenizer     # another parameter file (also after the stage)

Data-parallel training stages (``tokenizer``, ``tokenizer-ablations``, ``sft``) run under
torchrun, one process per GPU (or CPU process, gloo); rank 0 alone writes and prints::

    lla tokenizer --nproc 2                      # re-executes itself under torch.distributed.run
    torchrun --standalone --nproc_per_node=2 -m lla_tasks.cli tokenizer     # the same
"""

from __future__ import annotations

import argparse
import importlib
import json
import logging
import os
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from lla_tasks.config import from_mapping, load_params
from lla_tasks.errors import LlaError

__all__ = ["main", "STAGES"]


def _load(ref: str) -> Any:
    """Import ``"package.module:attr"`` lazily (heavy stacks load only when used)."""
    module, attr = ref.split(":")
    return getattr(importlib.import_module(module), attr)


@dataclass(frozen=True)
class StageEntry:
    """How the CLI runs one stage: its params block, config class and ``run`` (lazy refs)."""

    block: str
    config_ref: str
    run_ref: str
    help: str
    distributed: bool = False
    """Whether the stage trains data-parallel under torchrun (``--nproc``)."""

    def config(self) -> type:
        return _load(self.config_ref)

    def run(self) -> Callable:
        return _load(self.run_ref)


#: Stages in pipeline order (data flows one way, top to bottom).
STAGES: dict[str, StageEntry] = {
    "ingest": StageEntry("ingest", "lla_tasks.stages.ingest:IngestConfig",
                         "lla_tasks.stages.ingest:run",
                         "mocap sources -> SMPL-22 joints + HumanML3D-263 features (20 fps)"),
    "retarget": StageEntry("retarget", "lla_tasks.retarget.config:RetargetConfig",
                           "lla_tasks.stages.retarget:run",
                           "human clips -> robot qpos (50 Hz) + features (20 fps), mink IK"),
    "teacher": StageEntry("teacher", "lla_tasks.sim.config:TeacherConfig",
                          "lla_tasks.stages.teacher:run",
                          "retargeted clips -> PPO tracking teacher (rsl-rl, MuJoCo)"),
    "filter": StageEntry("filter", "lla_tasks.sim.config:FilterConfig",
                         "lla_tasks.stages.filter:run",
                         "teacher rollouts of every clip -> executable subset + retention"),
    "render": StageEntry("render", "lla_tasks.render.config:RenderConfig",
                         "lla_tasks.stages.render:run",
                         "human + retargeted robot -> mp4 + frame grid (MuJoCo, CPU EGL)"),
    "annotate": StageEntry("annotate", "lla_tasks.annotate.config:AnnotateConfig",
                           "lla_tasks.stages.annotate:run",
                           "captions -> atomic/compositional + motion CoT "
                           "(kinematic | transformers | openai)"),
    "tokenizer": StageEntry("tokenizer", "lla_tasks.tokenizer.config:TokenizerConfig",
                            "lla_tasks.stages.tokenizer:run",
                            "human + robot features -> unified motion tokens (dual VQ-VAE)",
                            distributed=True),
    "tokenizer-ablations": StageEntry("tokenizer", "lla_tasks.tokenizer.config:TokenizerConfig",
                                      "lla_tasks.stages.tokenizer:run_ablations",
                                      "tokenizer ablations: one codebook, no cross loss",
                                      distributed=True),
    "student": StageEntry("student", "lla_tasks.control.student.config:StudentConfig",
                          "lla_tasks.stages.student:run",
                          "teacher + tokens -> token-driven CVAE student (DAgger) + comparison"),
    "sft": StageEntry("sft", "lla_tasks.lla.config:SftConfig", "lla_tasks.stages.sft:run",
                      "captions + CoT + human tokens -> SFT language-action model",
                      distributed=True),
    "grpo": StageEntry("grpo", "lla_tasks.lla.grpo.config:GrpoConfig", "lla_tasks.stages.grpo:run",
                       "SFT model -> GRPO with physics feedback (r_format + r_dist + r_track)"),
    "grpo-table": StageEntry("grpo", "lla_tasks.lla.grpo.config:GrpoConfig",
                             "lla_tasks.stages.grpo:run_table",
                             "Table 2 (ablations) from the grpo variants' held-out reports"),
    "evaluator": StageEntry("evaluator", "lla_tasks.evaluate.config:EvaluatorConfig",
                            "lla_tasks.stages.evaluator:run",
                            "train the motion/text evaluator -> models/evaluator"),
    "evaluate": StageEntry("evaluate", "lla_tasks.evaluate.config:EvaluateConfig",
                           "lla_tasks.stages.evaluate:run",
                           "paper metrics + Table 1/2 -> reports/metrics.json, results.md"),
}

#: ``lla bench <name>``: a function taking the parsed arguments and returning a JSON dict.
BENCHES: dict[str, str] = {
    "ingest": "lla_tasks.bench:bench_ingest",
    "retarget": "lla_tasks.bench:bench_retarget",
    "render": "lla_tasks.render.bench:bench_render_cli",
    "tokenizer": "lla_tasks.tokenizer.bench:bench_tokenizer_cli",
    "sim": "lla_tasks.sim.bench:bench_sim_from_args",
    "grpo": "lla_tasks.lla.grpo.bench:bench_grpo_cli",
}


def stage_config(stage: str, params_path: str, overrides: list[str]):
    """The validated config of ``stage`` from params.yaml plus overrides."""
    entry = STAGES[stage]
    params = load_params(params_path, overrides)
    return from_mapping(entry.config(), params.get(entry.block, {}), entry.block)


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--params", default=argparse.SUPPRESS,
                   help="parameter file, e.g. params-paper.yaml (default: params.yaml)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a parameter, e.g. ingest.synthetic.num_clips=8 (repeatable)")
    p.add_argument("-v", "--verbose", action="store_true", help="debug logging")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="lla",
        description="humanoid-lla: free-form language to executable humanoid motion. "
        "Each subcommand runs one pipeline stage from params.yaml.",
    )
    parser.add_argument("--params", default="params.yaml",
                        help="parameter file for every subcommand (default: %(default)s)")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, entry in STAGES.items():
        stage = sub.add_parser(name, help=entry.help, description=entry.help)
        _add_common(stage)
        if entry.distributed:
            stage.add_argument("--nproc", type=int, default=1, metavar="W",
                               help="data-parallel processes: re-run under torchrun with W "
                               "processes (one per GPU; gloo on CPU). Default: %(default)s")
    bench = sub.add_parser("bench", help="benchmark a stage and print JSON figures")
    bench.add_argument("stage", choices=sorted(BENCHES), help="what to benchmark")
    bench.add_argument("--repeats", type=int, default=3, help="repeats (median reported)")
    bench.add_argument("--data", default=None, help="input data path (stage-specific default)")
    bench.add_argument("--robot", default="unitree_g1", help="robot for robot stages")
    _add_common(bench)
    cmd = sub.add_parser("command", help='"<text>" -> CoT + motion tokens -> MuJoCo rollout '
                         "(MCAP + mp4 + verdict.json)")
    _load("lla_tasks.lla.command_args:add_command_arguments")(cmd)
    _add_common(cmd)
    insp = sub.add_parser("inspect", help="summarise an MCAP rollout log (and export an mp4)")
    insp.add_argument("mcap", help="rollout .mcap file")
    insp.add_argument("--mp4", default=None, help="also export the rollout as this mp4")
    insp.add_argument("--json", action="store_true", help="print the summary as JSON")
    insp.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    produce = sub.add_parser("evaluate-produce",
                             help="run one evaluation row's model on the evaluation prompts")
    produce.add_argument("row", help="row key, e.g. lla_sft or decode_track")
    _add_common(produce)
    plot = sub.add_parser("plot-retarget", help="plot one retargeted frame beside the human")
    plot.add_argument("clip", help="clip id in the ingest table, e.g. bvh_131_01")
    plot.add_argument("--robot", default="unitree_g1", help="robot name (default: %(default)s)")
    plot.add_argument("--frame", type=int, default=None, help="input-rate frame (default: middle)")
    plot.add_argument("--out", default=None, help="PNG path (default: reports/retarget_<clip>.png)")
    _add_common(plot)
    return parser


def _run_bench(args: argparse.Namespace) -> dict:
    return _load(BENCHES[args.stage])(args)


def _plot_retarget(args: argparse.Namespace) -> str:
    """Retarget one ingested clip and draw one frame (robot key bodies beside the human)."""
    from pathlib import Path

    from lla_tasks.io import clip_store
    from lla_tasks.retarget.plot import plot_retarget_frame
    from lla_tasks.retarget.retarget import retarget_motion, robot_context
    from lla_tasks.robots.registry import get_robot

    cfg = stage_config("retarget", args.params, args.overrides)
    rec = next((r for r in clip_store.read_clip_table(Path(cfg.ingest_dir))
                if r.clip_id == args.clip), None)
    if rec is None:
        raise LlaError(f"clip {args.clip!r} is not in {cfg.ingest_dir}/clips.parquet")
    joints = clip_store.load_clip_joints(Path(cfg.ingest_dir), rec.clip_id, native=True)
    ctx = robot_context(get_robot(args.robot), cfg.menagerie_root)
    result = retarget_motion(joints, rec.native_fps, ctx, cfg)
    frame = len(joints) // 2 if args.frame is None else args.frame
    out = args.out or f"reports/retarget_{rec.clip_id}_{args.robot}.png"
    return str(plot_retarget_frame(result, ctx, joints, rec.native_fps, frame, out,
                                   title=f"{args.robot} {rec.clip_id} frame {frame}"))


def _torchrun(argv: list[str], nproc: int) -> int:
    """Re-execute ``lla <argv>`` (without ``--nproc``) under ``torch.distributed.run``."""
    rest, skip = [], False
    for a in argv:
        if skip:
            skip = False
        elif a == "--nproc":
            skip = True
        elif not a.startswith("--nproc="):
            rest.append(a)
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone",
           f"--nproc_per_node={nproc}", "-m", "lla_tasks.cli", *rest]
    logging.getLogger(__name__).info("launching %s", " ".join(cmd))
    return subprocess.call(cmd)


def _is_rank_zero() -> bool:
    return os.environ.get("RANK", "0") == "0"


def main(argv: list[str] | None = None) -> int:
    # MuJoCo picks its GL backend at first import; off-screen rendering needs EGL.
    os.environ.setdefault("MUJOCO_GL", "egl")
    argv = sys.argv[1:] if argv is None else list(argv)
    args = build_parser().parse_args(argv)
    level = logging.DEBUG if args.verbose else logging.INFO
    logging.basicConfig(level=level if _is_rank_zero() else max(level, logging.WARNING),
                        format="%(levelname)s %(name)s: %(message)s")  # ranks > 0: warnings
    try:
        if args.command == "bench":
            print(json.dumps(_run_bench(args), indent=2, sort_keys=True))
            return 0
        if args.command == "command":
            params = load_params(args.params, args.overrides)
            cmd_cfg = from_mapping(_load("lla_tasks.lla.config:CommandConfig"),
                                   params.get("command", {}), "command")
            return _load("lla_tasks.lla.command:main_command")(args, cmd_cfg)
        if args.command == "inspect":
            summary = _load("lla_tasks.sim.inspect:summarize_mcap")(args.mcap)
            if args.json:
                print(json.dumps(summary, indent=2, sort_keys=True, default=str))
            else:
                print(_load("lla_tasks.sim.inspect:format_summary")(summary))
            if args.mp4:
                print(_load("lla_tasks.sim.inspect:export_mp4")(args.mcap, args.mp4))
            return 0
        if args.command == "evaluate-produce":
            cfg = stage_config("evaluate", args.params, args.overrides)
            result = _load("lla_tasks.stages.evaluate:produce")(cfg, args.row)
            print(json.dumps(result, indent=2, sort_keys=True, default=str))
            return 0
        if args.command == "plot-retarget":
            print(_plot_retarget(args))
            return 0
        entry = STAGES[args.command]
        world = int(os.environ.get("WORLD_SIZE", "1"))
        if world > 1 and not entry.distributed:
            raise LlaError(f"stage {args.command!r} does not run under torchrun (WORLD_SIZE="
                           f"{world}); data-parallel stages: "
                           f"{sorted(n for n, e in STAGES.items() if e.distributed)}")
        cfg = stage_config(args.command, args.params, args.overrides)  # validate first
        if getattr(args, "nproc", 1) > 1 and world == 1:
            return _torchrun(argv, args.nproc)
        report = entry.run()(cfg)
        if _is_rank_zero():
            summary = {k: v for k, v in report.items() if not isinstance(v, list)}
            print(json.dumps(summary, indent=2, sort_keys=True))
        return 0
    except LlaError as exc:
        print(f"lla {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
