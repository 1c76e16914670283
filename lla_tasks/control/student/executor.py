"""``StudentExecutor``: the :class:`lla_tasks.lla.command.Executor` of the trained student.

``execute_tokens(tokens, robot, seed)`` runs the tokens with :class:`~.runtime.TokenRuntime`
— no reference, no decoding, no retargeting in the loop. Afterwards, for the verdict only,
the tokens may be decoded (``reference_tokenizer``) to report the tracking error against the
decoded motion; the execution never sees it. Without a tokenizer the error is NaN and the
reference is empty.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from lla_tasks.control.student.policy import POLICY_FILE, StudentPolicy, load_student
from lla_tasks.control.student.runtime import TokenRuntime, root_relative_mpjpe_mm
from lla_tasks.errors import LlaError

__all__ = ["StudentExecutor", "student_path"]


def student_path(student_dir: str | Path, robot: str) -> Path:
    """``<student_dir>/<robot>/policy.pt``."""
    return Path(student_dir) / robot / POLICY_FILE


class StudentExecutor:
    """Token execution by the student controller(s) under ``student_dir``.

    Args:
        student_dir: Root holding ``<robot>/policy.pt``.
        fall_height_fraction, fall_tilt_deg: Run-time fall test (see :mod:`~.runtime`).
        reference_tokenizer: A :class:`~lla_tasks.tokenizer.tokens.Tokenizer` to decode the
            tokens after execution for the reported tracking error (optional).
        reference_fn: ``(tokens, robot) -> ((T, nq) qpos at 50 Hz, info)`` used instead of
            decoding with ``reference_tokenizer`` (``DecodeExecutor.reference``).
        fallback: An executor for robots without a student (e.g. ``DecodeExecutor``).

    ``fall_height_fraction`` / ``fall_tilt_deg`` ``None``: the values the student was
    evaluated with (its stage config).
    """

    name = "student"

    def __init__(self, student_dir: str | Path, fall_height_fraction: float | None = None,
                 fall_tilt_deg: float | None = None, reference_tokenizer: Any = None,
                 reference_fn: Any = None, fallback: Any = None) -> None:
        self.student_dir = Path(student_dir)
        self.fall_cfg = (fall_height_fraction, fall_tilt_deg)
        self.tok, self.reference_fn, self.fallback = reference_tokenizer, reference_fn, fallback
        self._runtimes: dict[str, tuple[TokenRuntime, Path]] = {}

    def available(self, robot: str) -> bool:
        return student_path(self.student_dir, robot).is_file()

    def runtime(self, robot: str) -> tuple[TokenRuntime, Path]:
        """The (cached) runtime of ``robot``'s student."""
        if robot not in self._runtimes:
            from lla_tasks.sim.model import build_sim_model

            path = student_path(self.student_dir, robot)
            if not path.is_file():
                raise LlaError(f"no student controller at {path}; run `lla student` first")
            policy: StudentPolicy = load_student(path)
            if policy.sim_config.robot != robot:
                raise LlaError(f"{path} is a {policy.sim_config.robot} student, not {robot}")
            sim = build_sim_model(policy.sim_config)
            stage = policy.meta.get("config", {})
            frac = self.fall_cfg[0] or stage.get("fall_height_fraction", 0.6)
            tilt = self.fall_cfg[1] or stage.get("fall_tilt_deg", 60.0)
            self._runtimes[robot] = (TokenRuntime(sim, policy, frac, tilt), path)
        return self._runtimes[robot]

    def _reference(self, tokens: np.ndarray, robot: str) -> tuple[np.ndarray | None, dict]:
        if self.reference_fn is not None:
            return self.reference_fn(tokens, robot)
        if self.tok is None or robot != self.tok.cfg.robot:
            return None, {"reference": "none (tracking error not measured)"}
        from lla_tasks.sim.reference import resample_qpos
        from lla_tasks.tokenizer.decode import tokens_to_robot

        runtime, _ = self.runtime(robot)
        motion = tokens_to_robot(self.tok, tokens, model=runtime.sim.model)
        return resample_qpos(motion.qpos, 20.0, 1.0 / runtime.sim.control_dt), {
            "reference": f"robot decoder ({robot}), after execution, for the error only"}

    def execute_tokens(self, tokens: np.ndarray, robot: str, seed: int) -> Any:
        """Run ``tokens`` ``(S, N)`` on ``robot``; an ``ExecutionResult``.

        ``seed`` is recorded; the run-time rollout is deterministic (no randomisation).
        """
        from lla_tasks.lla.command import ExecutionResult

        tokens = np.asarray(tokens, np.int64)
        if self.fallback is not None and not self.available(robot):
            return self.fallback.execute_tokens(tokens, robot, seed)
        runtime, path = self.runtime(robot)
        roll = runtime.run(tokens)
        ref_qpos, info = self._reference(tokens, robot)
        err = (root_relative_mpjpe_mm(runtime.sim, roll.tracked_pos, ref_qpos)
               if ref_qpos is not None else float("nan"))
        ref = ref_qpos if ref_qpos is not None else np.zeros((0, roll.qpos.shape[1]))
        return ExecutionResult(
            f"student (tokens only, {path})", robot, roll.qpos, ref, roll.fell, err,
            roll.duration_s, fps=1.0 / roll.dt, record=roll.record, sim=runtime.sim,
            details={**info, "termination": roll.reason, "seed": seed,
                     "planned_duration_s": round(roll.planned_steps * roll.dt, 3),
                     "steps_per_token": runtime.policy.steps_per_token,
                     "fall_test": f"anchor < {runtime.fall_height_fraction} x standing "
                                  f"height or tilt > {runtime.fall_tilt_deg} deg"})
