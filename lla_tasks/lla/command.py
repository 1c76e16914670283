"""``lla command "<text>"``: generate → parse → execute in MuJoCo → MCAP + mp4 + JSON verdict.

The pipeline (the product, see ARCHITECTURE.md):

1. the language-action model samples ``--samples`` responses (constrained decoding by default);
2. each response is parsed by :func:`~lla_tasks.lla.response.parse_response`; when none is
   well-formed the verdict names what was wrong and the command exits with code 3;
3. each well-formed token sequence is executed by an :class:`Executor`
   (``execute_tokens(tokens, robot, seed) -> ExecutionResult``); the best execution (not
   fallen, then lowest tracking error) is the verdict's; a motion that cannot be executed
   (invalid decoded qpos, IK failure) is recorded, and when none can, the exit code is 4;
4. ``<out_root>/<timestamp>-<slug>/`` gets ``rollout.mcap`` (Foxglove FrameTransforms, via
   :mod:`lla_tasks.sim.mcap_log`), ``rollout.mp4`` (MuJoCo off-screen, :mod:`lla_tasks.render`)
   and ``verdict.json``.

Executors, in order of preference (every output names the one that ran):

- :class:`~lla_tasks.control.student.executor.StudentExecutor` when a student is trained
  (``<student_dir>/<robot>/policy.pt``): the tokens drive the student in MuJoCo with no
  reference at all; the decoded reference is computed afterwards for the reported error only;
- :class:`DecodeExecutor` with a trained teacher (``<teacher_dir>/<robot>/policy.pt``):
  tokens → decoded robot reference → tracked by the teacher in MuJoCo ("decode-then-track");
- :class:`DecodeExecutor` without one: a kinematic replay of the decoded reference
  (``"kinematic (no physics: student/teacher not trained)"``); "fell" is then the kinematic
  test "root below ``fall_height_fraction`` of the standing root height" and the tracking
  error is 0 by construction.

The reference: the tokenizer's robot decoder when ``--robot`` is the robot it was trained
for, else the human decoder followed by the mink retargeter to ``--robot``.
"""

from __future__ import annotations

import argparse
import datetime as dt
import logging
import re
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from lla_tasks.errors import LlaError
from lla_tasks.io.atomic import atomic_write_json
from lla_tasks.lla.config import CommandConfig
from lla_tasks.lla.response import ParsedResponse

__all__ = [
    "EXIT_UNPARSEABLE",
    "EXIT_NOT_EXECUTABLE",
    "KINEMATIC",
    "ExecutionResult",
    "Executor",
    "DecodeExecutor",
    "make_executor",
    "CommandOutcome",
    "run_command",
    "add_command_arguments",
    "main_command",
]

from lla_tasks.lla.command_args import add_command_arguments  # noqa: E402  (re-exported)

log = logging.getLogger(__name__)

EXIT_UNPARSEABLE = 3
"""Exit code of ``lla command`` when no generated response is well-formed."""
EXIT_NOT_EXECUTABLE = 4
"""Exit code when every well-formed response failed to decode/execute (bad motion, IK)."""
KINEMATIC = "kinematic (no physics: student/teacher not trained)"
CONTROL_FPS = 50.0


@dataclass
class ExecutionResult:
    """One token sequence executed on a robot."""

    executor: str
    """Who ran it (student, teacher decode-then-track, or kinematic replay)."""
    robot: str
    qpos: np.ndarray  # (T, nq) executed configurations at 50 Hz
    reference_qpos: np.ndarray  # (T_ref, nq) decoded reference at 50 Hz
    fell: bool
    """The robot fell (a termination fired; kinematic: root-height test)."""
    tracking_error_mm: float
    """Root-relative MPJPE of the tracked bodies against the decoded reference (mm)."""
    duration_s: float
    """Seconds executed (up to the fall)."""
    fps: float = CONTROL_FPS
    record: Any = None
    """``lla_tasks.sim.rollout.EpisodeRecord`` (for the MCAP log)."""
    sim: Any = None
    """``lla_tasks.sim.model.SimModel`` the execution ran on."""
    details: dict = field(default_factory=dict)
    """Executor-specific figures (reference source, limit clamps, termination reason …)."""

    def summary(self) -> dict:
        """JSON-ready figures (no arrays)."""
        return {"executor": self.executor, "robot": self.robot, "fell": self.fell,
                "tracking_error_mm": round(float(self.tracking_error_mm), 3),
                "duration_s": round(float(self.duration_s), 3),
                "reference_duration_s": round(len(self.reference_qpos) / self.fps, 3),
                **self.details}


class Executor(Protocol):
    """Runs motion tokens ``(S, N)`` on a robot."""

    name: str

    def execute_tokens(self, tokens: np.ndarray, robot: str, seed: int) -> ExecutionResult: ...


def _kinematic_record(sim: Any, qpos: np.ndarray) -> Any:
    """An ``EpisodeRecord`` of a kinematic replay (robot = reference, no torques)."""
    from lla_tasks.sim.reference import forward_kinematics
    from lla_tasks.sim.rollout import EpisodeRecord

    pos, quat = forward_kinematics(sim, qpos)  # (T, nbody-1, 3), (T, nbody-1, 4)
    joints = qpos[:, sim.qpos_adr]  # (T, nj)
    nan = np.full_like(joints, np.nan)
    return EpisodeRecord(time=np.arange(len(qpos)) / CONTROL_FPS, body_pos=pos, body_quat=quat,
                         joint_pos=joints, joint_vel=np.gradient(joints, 1 / CONTROL_FPS, axis=0),
                         joint_target=nan, joint_torque=np.zeros_like(joints), ref_qpos=qpos)


def _record_qpos(sim: Any, record: Any) -> np.ndarray:
    """Full qpos ``(S, nq)`` of a simulated record (root pose from the root body)."""
    root = sim.root_body - 1  # record bodies exclude the world body
    qpos = np.tile(sim.nominal_qpos, (len(record.time), 1))
    qpos[:, :3] = record.body_pos[:, root]
    qpos[:, 3:7] = record.body_quat[:, root]
    qpos[:, sim.qpos_adr] = record.joint_pos
    return qpos


class DecodeExecutor:
    """Decode the tokens to a robot reference; track it with the teacher, else replay it.

    Args:
        tokenizer: The motion tokenizer (``lla_tasks.tokenizer.tokens.Tokenizer``).
        cfg: Command settings (teacher folder, fall test, robot models).
    """

    def __init__(self, tokenizer: Any, cfg: CommandConfig) -> None:
        self.tok, self.cfg = tokenizer, cfg
        self._sims: dict[str, Any] = {}

    def teacher_path(self, robot: str) -> Path:
        return Path(self.cfg.teacher_dir) / robot / "policy.pt"

    @property
    def name(self) -> str:
        return "decode"

    def reference(self, tokens: np.ndarray, robot: str) -> tuple[np.ndarray, dict]:
        """Decoded reference qpos ``(T, nq)`` at 50 Hz and how it was made."""
        from lla_tasks.sim.reference import resample_qpos
        from lla_tasks.tokenizer.decode import tokens_to_human_joints, tokens_to_robot

        if robot == self.tok.cfg.robot:
            motion = tokens_to_robot(self.tok, tokens, model=self._sim(robot).model)
            qpos = resample_qpos(motion.qpos, 20.0, CONTROL_FPS)
            return qpos, {"reference": f"robot decoder ({robot})",
                          "joint_limit_clamps": motion.limits.violations}
        from lla_tasks.retarget.config import RetargetConfig
        from lla_tasks.retarget.retarget import retarget_motion
        from lla_tasks.robots.registry import get_robot

        joints = tokens_to_human_joints(self.tok, tokens)  # (4S, 22, 3) at 20 fps
        rcfg = RetargetConfig(menagerie_root=self.cfg.menagerie_root)
        result = retarget_motion(joints, 20.0, get_robot(robot), rcfg)
        return result.qpos_50hz, {"reference": f"human decoder + mink retarget ({robot}; the "
                                  f"tokenizer's robot branch is {self.tok.cfg.robot})"}

    def _sim(self, robot: str, sim_cfg: Any = None) -> Any:
        from lla_tasks.sim.config import SimConfig
        from lla_tasks.sim.model import build_sim_model

        key = robot if sim_cfg is None else f"{robot}:teacher"
        if key not in self._sims:
            self._sims[key] = build_sim_model(sim_cfg or SimConfig(robot=robot))
        return self._sims[key]

    def execute_tokens(self, tokens: np.ndarray, robot: str, seed: int) -> ExecutionResult:
        """Decode, then track with the teacher when one is trained, else replay kinematically."""
        ref_qpos, info = self.reference(np.asarray(tokens, np.int64), robot)
        if self.teacher_path(robot).exists():
            return self._track(ref_qpos, robot, seed, info)
        sim = self._sim(robot)
        root_z = ref_qpos[:, 2]
        fell = bool(root_z.min() < self.cfg.fall_height_fraction * sim.nominal_qpos[2])
        return ExecutionResult(KINEMATIC, robot, ref_qpos, ref_qpos, fell, 0.0,
                               (len(ref_qpos) - 1) / CONTROL_FPS,
                               record=_kinematic_record(sim, ref_qpos), sim=sim,
                               details={**info, "fall_test": "root height < "
                                        f"{self.cfg.fall_height_fraction} x standing"})

    def _track(self, ref_qpos: np.ndarray, robot: str, seed: int, info: dict) -> ExecutionResult:
        from lla_tasks.sim.reference import ReferenceMotion
        from lla_tasks.sim.rollout import PolicyController, rollout_clips
        from lla_tasks.sim.teacher import load_policy

        path = self.teacher_path(robot)
        policy = load_policy(path)
        sim = self._sim(robot, policy.sim_config)
        ref = ReferenceMotion.from_qpos(sim, ref_qpos, CONTROL_FPS, "command")
        res = rollout_clips(sim, policy.sim_config, [ref], PolicyController(policy),
                            threshold_mm=float("inf"), seed=seed, record=["command"])[0]
        return ExecutionResult(f"decode-then-track (teacher {path})", robot,
                               _record_qpos(sim, res.record), ref.qpos, res.reason != "ok",
                               res.mpjpe_mm, res.steps / CONTROL_FPS, record=res.record, sim=sim,
                               details={**info, "termination": res.reason,
                                        "g_mpjpe_mm": round(res.g_mpjpe_mm, 3)})


def make_executor(cfg: CommandConfig, device: str = "cpu") -> Executor:
    """The best available executor: the token-driven student when one is trained under
    ``cfg.student_dir`` (decode-then-track / kinematic replay for robots without one), else
    :class:`DecodeExecutor`."""
    from lla_tasks.control.student.executor import StudentExecutor
    from lla_tasks.tokenizer.tokens import load_tokenizer

    decode = DecodeExecutor(load_tokenizer(cfg.tokenizer_model_dir, device=device), cfg)
    if any(Path(cfg.student_dir).glob("*/policy.pt")):
        return StudentExecutor(cfg.student_dir, reference_fn=decode.reference, fallback=decode)
    return decode


@dataclass
class CommandOutcome:
    """What :func:`run_command` produced."""

    exit_code: int
    """0 = executed; :data:`EXIT_UNPARSEABLE` = no well-formed response;
    :data:`EXIT_NOT_EXECUTABLE` = none could be executed."""
    out_dir: Path
    verdict: dict
    message: str
    """One line for the terminal."""


def _slug(text: str, limit: int = 40) -> str:
    words = re.findall(r"[a-z0-9]+", text.lower())
    return "-".join(words)[:limit].strip("-") or "command"


def output_folder(root: str | Path, text: str) -> Path:
    """A new ``<root>/<YYYYmmdd-HHMMSS>-<slug>/`` (suffixed when it exists)."""
    stamp = dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    base = Path(root) / f"{stamp}-{_slug(text)}"
    out, k = base, 1
    while out.exists():
        k += 1
        out = base.with_name(f"{base.name}-{k}")
    out.mkdir(parents=True)
    return out


def _failure_message(responses: list[ParsedResponse]) -> str:
    """Why no response was usable, naming each distinct problem."""
    if all(r.reason == "empty" for r in responses):
        return "the model generated an empty response"
    reasons = sorted({f"{r.reason} ({r.detail})" for r in responses})
    return (f"none of the {len(responses)} generated responses is well-formed: "
            + "; ".join(reasons))


def _sample_entry(k: int, r: ParsedResponse, ex: ExecutionResult | str | None) -> dict:
    entry = {"sample": k, "parse": {"ok": r.ok, "reason": r.reason, "detail": r.detail},
             "cot": r.cot, "cot_steps": list(r.steps), "num_steps": r.num_steps,
             "tokens_text": r.motion_text.strip(), "raw_text": r.text}
    if isinstance(ex, str):
        entry["execution_error"] = ex
    elif ex is not None:
        entry["execution"] = ex.summary()
    return entry


def _execute_all(executor: Executor, responses: list[ParsedResponse], robot: str, seed: int
                 ) -> dict[int, ExecutionResult | str]:
    """Execute every well-formed response: sample index → result, or the error message of a
    motion that cannot be executed (invalid decoded qpos, IK failure)."""
    from lla_tasks.errors import BadClipError
    from lla_tasks.retarget.ik import IKFailedError

    out: dict[int, ExecutionResult | str] = {}
    for k, r in enumerate(responses):
        if r.ok:
            try:
                out[k] = executor.execute_tokens(r.token_ids, robot, seed + k)
            except (BadClipError, IKFailedError) as exc:
                log.warning("sample %d cannot be executed: %s", k, exc)
                out[k] = f"{type(exc).__name__}: {exc}"
    return out


def write_outputs(out_dir: Path, ex: ExecutionResult, meta: dict, cfg: CommandConfig) -> dict:
    """``rollout.mcap`` and ``rollout.mp4`` of one execution; returns their paths."""
    from lla_tasks.render.scene import render_robot_frames
    from lla_tasks.render.video import write_mp4
    from lla_tasks.sim.mcap_log import write_rollout_mcap

    mcap = write_rollout_mcap(out_dir / "rollout.mcap", ex.sim, ex.record, meta)
    times = np.arange(0.0, max(ex.duration_s, 1.0 / ex.fps) + 1e-9, 1.0 / cfg.video_fps)
    frames = render_robot_frames(ex.robot, ex.qpos, ex.fps, times, cfg.width, cfg.height,
                                 menagerie_root=cfg.menagerie_root)
    mp4 = write_mp4(out_dir / "rollout.mp4", frames, cfg.video_fps)
    return {"mcap": str(mcap), "mp4": str(mp4)}


def run_command(text: str, cfg: CommandConfig, robot: str | None = None,
                samples: int | None = None, seed: int | None = None,
                constrained: bool | None = None, lla: Any = None,
                executor: Executor | None = None) -> CommandOutcome:
    """The whole ``lla command`` pipeline (see the module docstring).

    Args:
        text: The free-form command.
        cfg: The ``command`` block; ``robot``/``samples``/``seed``/``constrained`` override it.
        lla: A loaded :class:`~lla_tasks.lla.generate.LanguageActionModel` (else loaded from
            ``cfg.model_dir``).
        executor: An :class:`Executor` (else :func:`make_executor`).

    Raises:
        LlaError: an empty command, or a missing model/tokenizer.
    """
    from lla_tasks.lla.generate import generate, load_lla

    robot, seed = robot or cfg.robot, cfg.seed if seed is None else seed
    samples = samples or cfg.samples
    constrained = cfg.constrained if constrained is None else constrained
    if not text.strip():
        raise LlaError("the command is empty: say what the robot should do, e.g. "
                       "lla command \"wave with the right hand\"")
    lla = lla or load_lla(cfg.model_dir, cfg.device)
    t0 = time.perf_counter()
    responses = generate(lla, text, samples, seed, constrained)
    gen_s = time.perf_counter() - t0
    out_dir = output_folder(cfg.out_root, text)
    verdict = {"prompt": text, "robot": robot, "seed": seed, "samples": samples,
               "constrained": constrained, "model_dir": str(cfg.model_dir),
               "generation_seconds": round(gen_s, 3)}
    if not any(r.ok for r in responses):
        return _stop(out_dir, verdict, responses, {}, "unparseable", EXIT_UNPARSEABLE,
                     _failure_message(responses))
    runs = _execute_all(executor or make_executor(cfg), responses, robot, seed)
    done = {k: ex for k, ex in runs.items() if isinstance(ex, ExecutionResult)}
    if not done:
        return _stop(out_dir, verdict, responses, runs, "not_executable", EXIT_NOT_EXECUTABLE,
                     "no well-formed response could be executed: "
                     + "; ".join(sorted(set(map(str, runs.values())))))
    k = min(done, key=lambda j: (done[j].fell, done[j].tracking_error_mm))
    best, ex = responses[k], done[k]
    meta = {"clip_id": "command", "text": text, "robot": robot, "controller": ex.executor,
            "success": not ex.fell, "reason": "fell" if ex.fell else "ok",
            "mpjpe_mm": ex.tracking_error_mm, "steps": len(ex.qpos)}
    verdict.update(status="executed", executor=ex.executor, chosen_sample=k, cot=best.cot,
                   cot_steps=list(best.steps), tokens_text=best.motion_text.strip(),
                   num_steps=best.num_steps, parse={"ok": True, "reason": "ok"},
                   **{key: v for key, v in ex.summary().items() if key != "executor"})
    verdict["outputs"] = write_outputs(out_dir, ex, meta, cfg)
    verdict["responses"] = [_sample_entry(j, r, runs.get(j)) for j, r in enumerate(responses)]
    atomic_write_json(out_dir / "verdict.json", verdict)
    state = "FELL" if ex.fell else "stayed up"
    return CommandOutcome(0, out_dir, verdict, f"{ex.executor}: {state}, "
                          f"{ex.duration_s:.1f} s, tracking error {ex.tracking_error_mm:.1f} mm")


def _stop(out_dir: Path, verdict: dict, responses: list[ParsedResponse], runs: dict,
          status: str, code: int, message: str) -> CommandOutcome:
    """Write the verdict of a command that produced no rollout and return its outcome."""
    verdict.update(status=status, message=message, executor=None,
                   responses=[_sample_entry(k, r, runs.get(k)) for k, r in enumerate(responses)])
    atomic_write_json(out_dir / "verdict.json", verdict)
    return CommandOutcome(code, out_dir, verdict, message)


def main_command(args: argparse.Namespace, cfg: CommandConfig) -> int:
    """Run ``lla command`` from parsed arguments; prints the verdict path; returns the exit code.

    Sets ``MUJOCO_GL=egl`` unless set (off-screen rendering; must precede importing mujoco) and
    ``MENAGERIE_ROOT`` from ``cfg.menagerie_root`` when given (the robot registry reads it).
    """
    import os
    import sys

    os.environ.setdefault("MUJOCO_GL", "egl")
    if cfg.menagerie_root:
        os.environ["MENAGERIE_ROOT"] = str(cfg.menagerie_root)
    outcome = run_command(args.text, cfg, args.robot, args.samples, args.seed,
                          False if args.unconstrained else None)
    stream = sys.stdout if outcome.exit_code == 0 else sys.stderr
    prefix = "lla command" if outcome.exit_code == 0 else "lla command: error"
    print(f"{prefix}: {outcome.message}", file=stream)
    print(f"verdict: {outcome.out_dir / 'verdict.json'}", file=stream)
    return outcome.exit_code
