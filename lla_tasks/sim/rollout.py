"""Deterministic rollouts of a controller over whole clips: success, MPJPE, optional logs.

A rollout starts at frame 0 of a clip (reference-state initialisation without noise) and runs
until the clip's last frame or the first failure (terminations). Success = no termination
over the whole clip and root-relative MPJPE under a threshold. Metrics, over the steps
survived and the tracked bodies:

- ``mpjpe_mm``: mean ‖(p_b − p_root) − (p̂_b − p̂_root)‖ (root-relative), millimetres;
- ``g_mpjpe_mm``: mean ‖p_b − p̂_b‖ (world frame), millimetres.

Controllers: :class:`PolicyController` (a trained teacher) and :class:`PDReplay` (open-loop
PD replay, the baseline: PD targets = reference joint angles of the next frame, no policy).
``randomize`` turns on domain randomisation and reset noise (robustness evaluation).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from lla_tasks.sim.config import SimConfig
from lla_tasks.sim.env import TrackingEnv
from lla_tasks.sim.model import SimModel
from lla_tasks.sim.reference import ReferenceMotion
from lla_tasks.sim.terminations import primary_reason, reason_names

__all__ = [
    "Controller",
    "PolicyController",
    "PDReplay",
    "EpisodeRecord",
    "RolloutResult",
    "rollout_config",
    "rollout_clips",
    "summarize",
    "summarize_per_clip",
    "survival",
]


class Controller(Protocol):
    """Maps the environments' observations to normalised actions ``(N, nj)``."""

    name: str

    def __call__(self, obs: dict[str, np.ndarray], env: TrackingEnv) -> np.ndarray: ...


class PolicyController:
    """A trained policy (anything with ``act(policy_obs) -> actions``)."""

    name = "teacher"

    def __init__(self, policy: Any) -> None:
        """``policy``: any object with ``act((N, D) policy obs) -> (N, nj) actions``."""
        self.policy = policy

    def __call__(self, obs: dict[str, np.ndarray], env: TrackingEnv) -> np.ndarray:
        return self.policy.act(obs["policy"])


class PDReplay:
    """Open-loop PD replay: the action that puts the PD target on the next reference angles."""

    name = "pd_replay"

    def __call__(self, obs: dict[str, np.ndarray], env: TrackingEnv) -> np.ndarray:
        lib, sim = env.lib, env.sim
        nxt = np.minimum(env.frame + 1, lib.lengths[env.clip] - 1)
        q_ref = lib.joint_pos[lib.starts[env.clip] + nxt]  # (N, nj) rad
        return (q_ref - sim.nominal_q) / sim.action_scale


@dataclass
class EpisodeRecord:
    """What an MCAP log needs of one rollout, step by step (S steps incl. the initial state)."""

    time: np.ndarray
    """``(S,)`` seconds from the episode start."""
    body_pos: np.ndarray
    """``(S, nbody−1, 3)`` world positions of every robot body (world body excluded)."""
    body_quat: np.ndarray
    """``(S, nbody−1, 4)`` world orientations (wxyz)."""
    joint_pos: np.ndarray
    """``(S, nj)`` joint angles (rad)."""
    joint_vel: np.ndarray
    """``(S, nj)`` joint velocities (rad/s)."""
    joint_target: np.ndarray
    """``(S, nj)`` PD targets applied after this state (rad; NaN at the last state)."""
    joint_torque: np.ndarray
    """``(S, nj)`` actuator torques over the previous control step (N·m)."""
    ref_qpos: np.ndarray
    """``(S, nq)`` reference qpos at each state's frame."""
    qpos: np.ndarray | None = None
    """``(S, nq)`` simulated qpos of each state (root position m, root quaternion wxyz,
    joint angles rad), at the control rate; None in records not built by a rollout."""


@dataclass
class RolloutResult:
    """The outcome of one episode."""

    clip_id: str
    success: bool
    reason: str
    """``ok``, the first failure reason (``anchor_height`` …), or ``mpjpe`` (too inaccurate)."""
    reasons: list[str]
    """Every termination check that fired."""
    frames: int
    """Reference frames of the clip."""
    steps: int
    """Control steps survived."""
    mpjpe_mm: float
    g_mpjpe_mm: float
    controller: str
    episode: int = 0
    record: EpisodeRecord | None = None

    def row(self) -> dict:
        """Table row (without the record)."""
        d = dataclasses.asdict(self)
        d.pop("record")
        d["reasons"] = ",".join(self.reasons)
        return d


def rollout_config(cfg: SimConfig, randomize: bool) -> SimConfig:
    """The simulator config of evaluation rollouts: frame-0 starts, no time limit below the
    clip, randomisation only when asked (as trained)."""
    reset = dataclasses.replace(cfg.reset, random_start=False, max_episode_seconds=1.0e6)
    rand = dataclasses.replace(cfg.randomization, enabled=randomize and cfg.randomization.enabled)
    return dataclasses.replace(cfg, reset=reset, randomization=rand)


def _record_state(env: TrackingEnv, i: int, rec: dict) -> None:
    sim = env.sim
    rec["body_pos"].append(env.xpos_all[i, 1:].copy())
    rec["body_quat"].append(env.xquat_all[i, 1:].copy())
    rec["joint_pos"].append(env.qpos[i, sim.qpos_adr].copy())
    rec["joint_vel"].append(env.qvel[i, sim.dof_adr].copy())
    rec["joint_torque"].append(env.actuator_force[i].copy())
    rec["ref_qpos"].append(env.lib.qpos[env.lib.starts[env.clip[i]] + env.frame[i]].copy())
    rec["qpos"].append(env.qpos[i].copy())


def _finish_record(rec: dict, dt: float, nj: int) -> EpisodeRecord:
    rec["joint_target"].append(np.full(nj, np.nan))
    arrays = {k: np.asarray(v) for k, v in rec.items()}
    return EpisodeRecord(time=np.arange(len(arrays["joint_pos"])) * dt, **arrays)


def _run_batch(sim: SimModel, cfg: SimConfig, refs: Sequence[ReferenceMotion],
               controller: Controller, seed: int, offset: int, randomize: bool,
               record: Sequence[bool], threshold_mm: float, episode: Sequence[int]
               ) -> list[RolloutResult]:
    n = len(refs)
    env = TrackingEnv(sim, cfg, refs, n, seed=seed, env_offset=offset, auto_reset=False)
    env.reset_envs(np.arange(n), clips=np.arange(n), frames=np.zeros(n, int), noise=randomize)
    obs = env.observations()
    alive, flags = np.ones(n, bool), np.zeros(n, np.int32)
    steps, err, gerr = np.zeros(n, int), np.zeros(n), np.zeros(n)
    recs = [{k: [] for k in ("body_pos", "body_quat", "joint_pos", "joint_vel", "joint_target",
                             "joint_torque", "ref_qpos", "qpos")} if r else None for r in record]
    for i, r in enumerate(recs):
        if r is not None:
            _record_state(env, i, r)
    for _ in range(int(env.lib.lengths.max()) - 1):
        actions = controller(obs, env)
        targets = sim.nominal_q + sim.action_scale * actions
        robot_ref = env.lib.state(env.lib.starts[env.clip] + np.minimum(
            env.frame + 1, env.lib.lengths[env.clip] - 1))
        out = env.step(actions)
        obs = {"policy": out.policy, "critic": out.critic}
        gerr_now = np.mean(np.linalg.norm(env.robot_state().body_pos - robot_ref.body_pos, axis=-1),
                           axis=-1)
        for i in np.flatnonzero(alive):
            steps[i] += 1
            err[i] += out.mpjpe[i]
            gerr[i] += gerr_now[i]
            if recs[i] is not None:
                recs[i]["joint_target"].append(targets[i])  # applied from the previous state
                _record_state(env, i, recs[i])
            if out.terminated[i] or out.truncated[i]:
                alive[i] = False
                flags[i] = out.reason[i]
        if not alive.any():
            break
    results = []
    for i, ref in enumerate(refs):
        mpjpe = 1000.0 * err[i] / max(steps[i], 1)
        fell = bool(flags[i])
        reason = primary_reason(flags[i]) if fell else ("mpjpe" if mpjpe > threshold_mm else "ok")
        results.append(RolloutResult(
            clip_id=ref.clip_id, success=reason == "ok", reason=reason,
            reasons=reason_names(flags[i]), frames=ref.num_frames, steps=int(steps[i]),
            mpjpe_mm=float(mpjpe), g_mpjpe_mm=float(1000.0 * gerr[i] / max(steps[i], 1)),
            controller=controller.name, episode=int(episode[i]),
            record=_finish_record(recs[i], env.dt, sim.num_joints) if recs[i] else None))
    return results


def rollout_clips(sim: SimModel, cfg: SimConfig, refs: Sequence[ReferenceMotion],
                  controller: Controller, threshold_mm: float, batch_size: int = 16,
                  episodes: int = 1, randomize: bool = False, seed: int = 0,
                  record: Sequence[str] = (), record_episodes: int = 1) -> list[RolloutResult]:
    """Roll ``controller`` out over every clip (``episodes`` times each), batched in process.

    Args:
        sim, cfg: Simulation model and settings (``rollout_config`` is applied here).
        refs: Clips.
        controller: Who acts.
        threshold_mm: MPJPE success threshold.
        batch_size: Episodes stepped side by side.
        episodes: Episodes per clip (differ only with ``randomize``).
        randomize: Domain randomisation + reset noise (seeded per episode).
        seed: Base seed.
        record: Clip ids whose first ``record_episodes`` episodes keep an
            :class:`EpisodeRecord`.
        record_episodes: How many episodes of each recorded clip keep their record (all of
            them for ``episodes``).

    Returns:
        Results in the order clip-major, episode-minor.
    """
    cfg = rollout_config(cfg, randomize)
    jobs = [(r, e) for r in refs for e in range(episodes)]
    out: list[RolloutResult] = []
    for lo in range(0, len(jobs), batch_size):
        batch = jobs[lo:lo + batch_size]
        out += _run_batch(sim, cfg, [r for r, _ in batch], controller, seed, lo, randomize,
                          [r.clip_id in record and e < record_episodes for r, e in batch],
                          threshold_mm,
                          [e for _, e in batch])
    return out


def survival(result: RolloutResult) -> float:
    """Share of the clip's ``frames − 1`` steps run before the first termination, at most 1
    (a run-time execution of S tokens runs ``10·S`` steps, which can exceed the clip)."""
    span = max(result.frames - 1, 1)
    return min(result.steps, span) / span


def summarize(results: Sequence[RolloutResult]) -> dict:
    """Success rate, mean MPJPE (all episodes and successful ones) and reason counts."""
    n = len(results)
    counts: dict[str, int] = {}
    for r in results:
        counts[r.reason] = counts.get(r.reason, 0) + 1
    ok = [r for r in results if r.success]
    return {
        "episodes": n,
        "success_rate": len(ok) / n if n else 0.0,
        "mpjpe_mm": float(np.mean([r.mpjpe_mm for r in results])) if n else float("nan"),
        "g_mpjpe_mm": float(np.mean([r.g_mpjpe_mm for r in results])) if n else float("nan"),
        "mpjpe_mm_success": float(np.mean([r.mpjpe_mm for r in ok])) if ok else float("nan"),
        "survival": float(np.mean([survival(r) for r in results])) if n else 0.0,
        "reasons": dict(sorted(counts.items())),
    }


def summarize_per_clip(results: Sequence[RolloutResult]) -> dict[str, dict]:
    """:func:`summarize` of every clip's episodes, keyed by clip id in first-seen order."""
    return {c: summarize([r for r in results if r.clip_id == c])
            for c in dict.fromkeys(r.clip_id for r in results)}
