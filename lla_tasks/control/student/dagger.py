"""DAgger distillation of the tracking teacher into the token-driven CVAE student.

One iteration i (Ross et al. 2011, with the teacher as the expert):

1. β_i = max(β_min, β_start · decay^i);
2. roll the mixture out in :class:`~lla_tasks.sim.env.TrackingEnv` (the teacher's simulator
   config: domain randomisation, random start frames): per environment and step the
   teacher acts with probability β_i, else the student acts **tokens only** (its run-time
   condition, z = μ_ρ); every visited state is labelled with the teacher's action;
3. aggregate the new samples with all earlier ones (capped at ``max_samples``, oldest out);
4. refit the input statistics and train ``epochs`` passes of
   ``‖a_T − D(s, z)‖² + λ_KL·KL(E ‖ ρ) [+ λ_P·‖a_T − D(s, μ_ρ)‖²]`` with masks M drawn per
   sample;
5. roll the student out tokens-only on ``eval_clips`` training clips (success, MPJPE);
6. checkpoint: ``checkpoints/data_<i>.npz`` (this iteration's samples) then
   ``checkpoints/iter_<i>.pt`` (weights, optimiser, curves so far).

Why not rsl-rl's ``Distillation``: it trains on the current rollout only (no aggregated
dataset), lets the student act at every step (no β mixing), and its loss is a plain
behaviour loss on an ``MLPModel`` — the CVAE's KL term, masks and token inputs do not fit it.

Every random draw of iteration i comes from generators seeded by ``(seed, i)``, so a run
resumed from checkpoint i continues exactly as the uninterrupted run would have.
"""

from __future__ import annotations

import csv
import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np
import torch

from lla_tasks.config import to_mapping
from lla_tasks.control.student.config import DaggerConfig, StudentConfig
from lla_tasks.control.student.masking import sample_keep_mask
from lla_tasks.control.student.model import StudentCVAE
from lla_tasks.control.student.policy import (
    POLICY_FILE,
    StudentController,
    StudentPolicy,
    save_policy,
    steps_per_token,
    window_ids,
)
from lla_tasks.control.student.runtime import rest_pose
from lla_tasks.io.atomic import atomic_path

__all__ = ["beta_schedule", "ClipTokens", "DaggerData", "collect", "imitation_weights",
           "train_epochs", "train_student", "latest_checkpoint", "CURVE_COLUMNS"]

log = logging.getLogger(__name__)

CURVE_COLUMNS = ("iteration", "beta", "teacher_share", "samples", "dataset", "imitation_loss",
                 "prior_imitation_loss", "kl", "rollout_episodes", "rollout_fall_rate",
                 "eval_success", "eval_mpjpe_mm", "eval_survival", "seconds")


def beta_schedule(cfg: DaggerConfig, iteration: int) -> float:
    """Teacher-mixing probability of DAgger iteration ``iteration`` (0-based)."""
    return max(cfg.beta_min, cfg.beta_start * cfg.beta_decay ** iteration)


@dataclass(frozen=True)
class ClipTokens:
    """Token ids of the training clips, in the environment's clip order."""

    robot: tuple[np.ndarray, ...]
    """``(S_c, N)`` robot-side ids per clip (the robot encoder of the clip's features)."""
    human: tuple[np.ndarray, ...]
    """``(S_c, N)`` human-side ids per clip (same motion, human encoder)."""

    def lookup(self, clip: np.ndarray, frame: np.ndarray, spt: int, lookahead: int = 0
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Robot ids, human ids ``(B, (1 + lookahead)·N)`` (:func:`~.policy.window_ids`)
        and phase ``(B,)`` at environment (clip, frame)."""
        robot, phase = window_ids([self.robot[c] for c in clip], frame, spt, lookahead)
        human, _ = window_ids([self.human[c] for c in clip], frame, spt, lookahead)
        return robot, human, phase


@dataclass
class DaggerData:
    """Aggregated samples (M rows): student inputs and the teacher's label."""

    prop: np.ndarray  # (M, 6 + 3 nj) float32 s_t
    goal: np.ndarray  # (M, 2 nj + 9) float32 g_track
    action: np.ndarray  # (M, nj) float32 teacher action (normalised units)
    ids_robot: np.ndarray  # (M, W·N) int16, W = 1 + lookahead token positions
    ids_human: np.ndarray  # (M, W·N) int16
    phase: np.ndarray  # (M,) float32

    def __len__(self) -> int:
        return len(self.prop)

    @classmethod
    def concat(cls, parts: Sequence[DaggerData], cap: int = 0) -> DaggerData:
        """Rows of ``parts`` in order; the newest ``cap`` rows when ``cap`` > 0."""
        arrays = {f.name: np.concatenate([getattr(p, f.name) for p in parts])
                  for f in fields(cls)}
        if cap and len(arrays["prop"]) > cap:
            arrays = {k: v[-cap:] for k, v in arrays.items()}
        return cls(**arrays)

    def save(self, path: Path) -> None:
        with atomic_path(path) as tmp, open(tmp, "wb") as fh:
            np.savez(fh, **{f.name: getattr(self, f.name) for f in fields(self)})

    @classmethod
    def load(cls, path: Path) -> DaggerData:
        with np.load(path) as z:
            return cls(**{f.name: z[f.name] for f in fields(cls)})


def collect(env, teacher, model: StudentCVAE, tokens: ClipTokens, beta: float, steps: int,
            spt: int, rng: np.random.Generator) -> tuple[DaggerData, dict]:
    """One DAgger rollout of ``steps`` control steps in every environment of ``env``.

    Returns the teacher-labelled samples and rollout figures (episodes ended, falls, the
    share of steps the teacher acted).
    """
    obs = env.reset()["policy"]
    p = model.prop_mean.shape[0]
    rows: dict[str, list] = {f.name: [] for f in fields(DaggerData)}
    ended = falls = teacher_steps = 0
    for _ in range(steps):
        a_t = teacher.act(obs)  # (N, nj)
        ids_r, ids_h, phase = tokens.lookup(env.clip, env.frame, spt, model.window - 1)
        a_s = model.act(torch.as_tensor(obs[:, :p]), torch.as_tensor(ids_r.astype(np.int64)),
                        torch.as_tensor(phase, dtype=torch.float32)).numpy()
        use_teacher = rng.random(len(obs)) < beta
        teacher_steps += int(use_teacher.sum())
        for k, v in (("prop", obs[:, :p]), ("goal", obs[:, p:]), ("action", a_t),
                     ("ids_robot", ids_r), ("ids_human", ids_h), ("phase", phase)):
            rows[k].append(np.asarray(v))
        out = env.step(np.where(use_teacher[:, None], a_t, a_s))
        ended += int((out.terminated | out.truncated).sum())
        falls += int(out.terminated.sum())
        obs = out.policy
    dt = {"prop": np.float32, "goal": np.float32, "action": np.float32, "ids_robot": np.int16,
          "ids_human": np.int16, "phase": np.float32}
    data = DaggerData(**{k: np.concatenate(v).astype(dt[k]) for k, v in rows.items()})
    return data, {"rollout_episodes": ended, "rollout_fall_rate": falls / max(ended, 1),
                  "teacher_share": teacher_steps / max(steps * len(obs), 1)}


def imitation_weights(units: str, action_scale: np.ndarray, effort_limit: np.ndarray
                      ) -> np.ndarray:
    """Per-joint weights ``(nj,)`` of the squared action error for ``DaggerConfig.loss_units``:
    1 (``action``), ``scale²`` (``radians``) or ``effort²`` (``torque``), divided by their
    mean."""
    if units == "action":
        return np.ones(len(action_scale))
    if units == "radians":
        w = np.asarray(action_scale, np.float64) ** 2
    elif units == "torque":
        w = np.asarray(effort_limit, np.float64) ** 2
    else:
        raise ValueError(f"unknown loss units {units!r}")
    return w / w.mean()


def train_epochs(model: StudentCVAE, opt: torch.optim.Optimizer, data: DaggerData,
                 cfg: StudentConfig, generator: torch.Generator,
                 joint_weights: np.ndarray | None = None) -> dict:
    """Refit the normaliser, then ``cfg.dagger.epochs`` passes over ``data``; mean losses
    (``imitation_loss`` of the encoder path, ``prior_imitation_loss`` of the acting path
    D(s, μ_ρ), logged whether or not λ_P trains it, and ``kl``). ``joint_weights`` ``(nj,)``
    weigh each joint's squared error (:func:`imitation_weights`; ``None``: 1)."""
    d = cfg.dagger
    w = (torch.ones(model.num_joints) if joint_weights is None
         else torch.as_tensor(joint_weights, dtype=torch.float32))
    prop, goal = torch.from_numpy(data.prop), torch.from_numpy(data.goal)
    act, phase = torch.from_numpy(data.action), torch.from_numpy(data.phase)
    ids_r = torch.from_numpy(data.ids_robot.astype(np.int64))
    ids_h = torch.from_numpy(data.ids_human.astype(np.int64))
    model.set_normalizer(prop, goal)
    model.train()
    sums, n = np.zeros(3), 0
    for _ in range(d.epochs):
        order = torch.randperm(len(data), generator=generator)
        for lo in range(0, len(data), d.batch_size):
            b = order[lo:lo + d.batch_size]
            keep = sample_keep_mask(len(b), model.num_joints, cfg.mask, generator)
            human = torch.rand(len(b), 1, generator=generator) < d.human_token_prob
            ids = torch.where(human, ids_h[b], ids_r[b])
            noise = torch.randn(len(b), model.cfg.latent_dim, generator=generator)
            out = model(prop[b], goal[b], keep, ids, phase[b], noise)
            imitation = (w * (out["action"] - act[b]) ** 2).sum(-1).mean()
            kl = out["kl"].mean()
            prior_imitation = (w * (out["action_prior"] - act[b]) ** 2).sum(-1).mean()
            loss = imitation + model.cfg.kl_weight * kl
            if model.cfg.prior_imitation_weight > 0:
                loss = loss + model.cfg.prior_imitation_weight * prior_imitation
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), d.max_grad_norm)
            opt.step()
            sums += [imitation.item(), kl.item(), prior_imitation.item()]
            n += 1
    model.eval()
    return {"imitation_loss": float(sums[0] / n), "kl": float(sums[1] / n),
            "prior_imitation_loss": float(sums[2] / n)}


def latest_checkpoint(out_dir: str | Path) -> Path | None:
    """Newest ``checkpoints/iter_<i>.pt`` (highest i), or ``None``."""
    found = sorted((Path(out_dir) / "checkpoints").glob("iter_*.pt"),
                   key=lambda p: int(p.stem.split("_")[1]))
    return found[-1] if found else None


def _policy_state(model: StudentCVAE, meta: dict) -> dict:
    return {"model": {k: v.clone() for k, v in model.state_dict().items()},
            "cvae": to_mapping(model.cfg), **meta}


def _write_curves(path: Path, rows: list[dict]) -> None:
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=CURVE_COLUMNS)
        w.writeheader()
        w.writerows(rows)


def _evaluate(policy_state: dict, sim, sim_cfg, refs, tokens: ClipTokens, cfg: StudentConfig
              ) -> dict:
    """Tokens-only success, MPJPE and survival (share of the clip before a termination) on
    the first ``eval_clips`` training clips."""
    from lla_tasks.sim.rollout import rollout_clips, summarize

    k = min(cfg.dagger.eval_clips, len(refs))
    if not k:
        return {"eval_success": float("nan"), "eval_mpjpe_mm": float("nan"),
                "eval_survival": float("nan")}
    by_clip = {r.clip_id: t for r, t in zip(refs[:k], tokens.robot[:k], strict=True)}
    ctrl = StudentController(StudentPolicy(policy_state), by_clip, "tokens")
    s = summarize(rollout_clips(sim, sim_cfg, refs[:k], ctrl, cfg.mpjpe_threshold_mm,
                                batch_size=k, seed=cfg.seed))
    return {"eval_success": float(s["success_rate"]), "eval_mpjpe_mm": float(s["mpjpe_mm"]),
            "eval_survival": float(s["survival"])}


def train_student(cfg: StudentConfig, teacher_path: str | Path,
                  clips: Sequence[tuple[str, np.ndarray]], tokens: ClipTokens,
                  codebooks: torch.Tensor, token_seconds: float, out_dir: str | Path,
                  on_iteration: Callable[[int], None] | None = None, extra_meta: dict | None = None
                  ) -> dict:
    """Run (or resume) DAgger and write ``<out_dir>/{policy.pt, curves.csv, checkpoints/}``.

    Args:
        cfg: Student config (``cfg.dagger.iterations`` is the total, resumed ones included).
        teacher_path: The teacher's ``policy.pt`` (its sim config is the student's).
        clips: ``(clip_id, (T, nq) qpos at 50 Hz)`` training clips.
        tokens: Their token ids, in the same order.
        codebooks: ``(N, K, d)`` frozen tokenizer code vectors.
        token_seconds: Duration of one token position (s).
        out_dir: Output folder.
        on_iteration: Called with the number of completed iterations after each one's
            checkpoint; tests raise from it to simulate a kill.
        extra_meta: Stored in ``policy.pt`` (tokenizer path, clip ids …).

    Returns:
        Summary: start iteration, iterations, dataset size, last curve row, checkpoint.
    """
    from lla_tasks.sim.env import TrackingEnv
    from lla_tasks.sim.model import build_sim_model
    from lla_tasks.sim.observations import proprioception_dim
    from lla_tasks.sim.reference import ReferenceMotion
    from lla_tasks.sim.teacher import load_policy

    out_dir = Path(out_dir)
    ckpt_dir = out_dir / "checkpoints"
    ckpt_dir.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(cfg.torch_threads)
    teacher = load_policy(teacher_path)
    sim_cfg = teacher.sim_config
    sim = build_sim_model(sim_cfg)
    spt = steps_per_token(token_seconds, sim.control_dt)
    refs = [ReferenceMotion.from_qpos(sim, q, 1.0 / sim.control_dt, c) for c, q in clips]
    nj = sim.num_joints
    weights = imitation_weights(cfg.dagger.loss_units, sim.action_scale, sim.effort_limit)
    torch.manual_seed(cfg.seed)
    model = StudentCVAE(cfg.cvae, proprioception_dim(nj), nj, nj, codebooks,
                        int(codebooks.shape[0]), int(codebooks.shape[1]))
    opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=cfg.dagger.lr)
    meta = {"prop_dim": proprioception_dim(nj), "num_joints": nj, "num_actions": nj,
            "num_codebooks": int(codebooks.shape[0]), "codebook_size": int(codebooks.shape[1]),
            "steps_per_token": spt, "token_seconds": token_seconds, "robot": cfg.robot,
            "sim_config": to_mapping(sim_cfg), "teacher": str(teacher_path),
            "clip_ids": [c for c, _ in clips], "config": to_mapping(cfg),
            "start_qpos": (rest_pose(np.stack([q[0] for _, q in clips])).tolist()
                           if cfg.start_pose == "rest" else None), **(extra_meta or {})}
    start, rows = 0, []
    ckpt = latest_checkpoint(out_dir) if cfg.resume else None
    if ckpt is not None:
        state = torch.load(ckpt, map_location="cpu", weights_only=False)
        model.load_state_dict(state["policy"]["model"])
        opt.load_state_dict(state["optimizer"])
        start, rows = int(state["iteration"]), list(state["rows"])
        log.info("resuming DAgger from %s at iteration %d", ckpt, start)
    parts = [DaggerData.load(ckpt_dir / f"data_{i:04d}.npz") for i in range(start)]
    for it in range(start, cfg.dagger.iterations):
        t0 = time.perf_counter()
        rng = np.random.default_rng([cfg.seed, it])
        gen = torch.Generator().manual_seed(cfg.seed * 100003 + it)
        beta = beta_schedule(cfg.dagger, it)
        env = TrackingEnv(sim, sim_cfg, refs, cfg.dagger.num_envs, seed=cfg.seed * 1000 + it)
        new, stats = collect(env, teacher, model, tokens, beta, cfg.dagger.steps_per_iteration,
                             spt, rng)
        new.save(ckpt_dir / f"data_{it:04d}.npz")
        parts.append(new)
        data = DaggerData.concat(parts, cfg.dagger.max_samples)
        losses = train_epochs(model, opt, data, cfg, gen, weights)
        state = _policy_state(model, {**meta, "iteration": it + 1})
        ev = _evaluate(state, sim, sim_cfg, refs, tokens, cfg)
        rows.append({"iteration": it, "beta": beta, "samples": len(new), "dataset": len(data),
                     **stats, **losses, **ev, "seconds": round(time.perf_counter() - t0, 2)})
        with atomic_path(ckpt_dir / f"iter_{it:04d}.pt") as tmp:
            torch.save({"iteration": it + 1, "policy": state, "optimizer": opt.state_dict(),
                        "rows": rows}, tmp)
        _write_curves(out_dir / "curves.csv", rows)
        log.info("DAgger %d: beta %.3f, dataset %d, imitation %.4f, kl %.3f, eval success %s",
                 it, beta, len(data), losses["imitation_loss"], losses["kl"], ev["eval_success"])
        if on_iteration is not None:
            on_iteration(it + 1)
    final = cfg.dagger.iterations
    save_policy(out_dir / POLICY_FILE, model, {**meta, "iteration": final})
    total = sum(len(p) for p in parts)
    cap = cfg.dagger.max_samples
    return {"start_iteration": start, "iterations": final,
            "dataset": min(total, cap) if cap else total,
            "last": rows[-1] if rows else None, "checkpoint": str(latest_checkpoint(out_dir))}
