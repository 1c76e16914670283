"""Producers of motion sets: run a method on the evaluation prompts, store what it executed.

A producer needs a text → motion-token generator (the SFT or GRPO language-action model,
:func:`lla_tasks.lla.generate.generate_batch`) and an executor of tokens
(:class:`lla_tasks.lla.command.Executor`: ``execute_tokens(tokens, robot, seed)`` → executed
qpos, decoded reference qpos, fell). :func:`produce_motion_set` writes the result in the
:mod:`~lla_tasks.evaluate.motion_set` layout plus ``generation.json`` (well-formed share,
executor names), so the evaluate stage scores it like any other row.

Executors per row kind (``RowConfig.producer``):

``decode_track``
    :class:`HumanDecodeExecutor` — the baseline of Table 1 (the analogue of the paper's
    MDM+Retarget / OmniH2O rows): tokens → *human* decoder → mink retarget → teacher tracking
    (kinematic replay, named as such, while no teacher is trained).
``lla``
    :func:`lla_tasks.lla.command.make_executor` — the token-driven student once it exists,
    else the same decode-then-track; the executor's name is stored per sample.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from lla_tasks.evaluate.motion_set import MotionSample, motion_set_dir, write_motion_set
from lla_tasks.io import clip_store
from lla_tasks.io.atomic import atomic_write_json

__all__ = ["GenerateFn", "evaluation_prompts", "produce_motion_set", "human_decode_executor"]

log = logging.getLogger(__name__)

GenerateFn = Callable[[Sequence[str], int, int], list[list[Any]]]
"""``(prompts, samples, seed)`` → per prompt ``samples`` parsed responses, each with ``ok``,
``reason`` and ``token_ids`` ``(S, N)`` (:class:`lla_tasks.lla.response.ParsedResponse`)."""


def evaluation_prompts(ingest_dir: str | Path, splits: Sequence[str]) -> list[tuple[str, str]]:
    """``(clip_id, first caption)`` of every clip of ``splits``, sorted by clip id."""
    records = clip_store.read_clip_table(Path(ingest_dir))
    return sorted((r.clip_id, r.texts[0]) for r in records if r.split in splits)


def produce_motion_set(generate: GenerateFn, executor: Any, prompts: Sequence[tuple[str, str]],
                       robot: str, out_root: str | Path, samples: int = 1, seed: int = 0,
                       ) -> dict:
    """Generate ``samples`` responses per prompt, execute the well-formed ones, write the set.

    Args:
        generate: The text → tokens generator.
        executor: Has ``execute_tokens(tokens (S, N), robot, seed)`` returning an object with
            ``executor`` (name), ``qpos`` / ``reference_qpos`` ``(T, nq)``, ``fell``, ``fps``.
        prompts: ``(clip_id, text)`` pairs (:func:`evaluation_prompts`).
        robot: Robot name.
        out_root: Motion-set root (``<out_root>/<robot>/…``).
        samples: Responses per prompt (repeat r of the evaluation uses sample r mod samples).
        seed: Seed of generation; sample k executes with ``seed + k``.

    Returns:
        The summary written to ``<out_root>/<robot>/generation.json``.
    """
    responses = generate([t for _, t in prompts], samples, seed)
    out: list[MotionSample] = []
    reasons: dict[str, int] = {}
    for (clip_id, text), resp in zip(prompts, responses, strict=True):
        for k, r in enumerate(resp):
            if not r.ok:
                reasons[r.reason] = reasons.get(r.reason, 0) + 1
                continue
            ex = executor.execute_tokens(np.asarray(r.token_ids, np.int64), robot, seed + k)
            out.append(MotionSample(f"{clip_id}_s{k}", clip_id, k, text, not ex.fell,
                                    float(ex.fps), ex.executor, np.asarray(ex.qpos),
                                    np.asarray(ex.reference_qpos)))
    if not out:
        raise ValueError(f"no well-formed response to execute ({reasons})")
    write_motion_set(out_root, robot, out)
    summary = {
        "prompts": len(prompts), "samples_per_prompt": samples,
        "responses": len(prompts) * samples, "executed": len(out),
        "well_formed_rate": len(out) / (len(prompts) * samples),
        "malformed_reasons": dict(sorted(reasons.items())),
        "executors": sorted({s.controller for s in out}), "seed": seed,
    }
    atomic_write_json(motion_set_dir(out_root, robot) / "generation.json", summary)
    return summary


def human_decode_executor(tokenizer: Any, cfg: Any) -> Any:
    """The decode-then-track baseline: a :class:`lla_tasks.lla.command.DecodeExecutor` whose
    reference always comes from the *human* decoder + mink retargeting (never the tokenizer's
    robot branch), then teacher tracking (kinematic replay while no teacher is trained)."""
    from lla_tasks.lla.command import CONTROL_FPS, DecodeExecutor

    class HumanDecodeExecutor(DecodeExecutor):
        @property
        def name(self) -> str:
            return "decode-then-track (human decoder + retarget)"

        def reference(self, tokens: np.ndarray, robot: str) -> tuple[np.ndarray, dict]:
            from lla_tasks.retarget.config import RetargetConfig
            from lla_tasks.retarget.retarget import retarget_motion
            from lla_tasks.robots.registry import get_robot
            from lla_tasks.tokenizer.decode import tokens_to_human_joints

            joints = tokens_to_human_joints(self.tok, tokens)  # (4S, 22, 3) m at 20 fps
            rcfg = RetargetConfig(menagerie_root=self.cfg.menagerie_root,
                                  output_fps=CONTROL_FPS)
            result = retarget_motion(joints, 20.0, get_robot(robot), rcfg)
            return result.qpos_50hz, {"reference": f"human decoder + mink retarget ({robot})"}

    return HumanDecodeExecutor(tokenizer, cfg)
