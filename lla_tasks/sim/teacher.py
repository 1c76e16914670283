"""PPO teacher training through rsl-rl-lib: checkpoints, resume, curves, adaptive sampling.

The loop reads top to bottom like rsl-rl's ``OnPolicyRunner.learn`` (which builds the PPO
algorithm, actor and critic here) but owns the bookkeeping rsl-rl leaves to its logger:

1. collect ``num_steps_per_env`` transitions from every environment (``alg.act`` →
   ``env.step`` → ``alg.process_env_step``), recording failures per sampling bin;
2. ``alg.compute_returns`` and ``alg.update`` (rsl-rl's PPO);
3. refresh the adaptive bin weights and send them to the environments;
4. append one row to ``curves.csv`` and TensorBoard (``tb/``), advance the tqdm bar;
5. every ``save_interval`` iterations (and at the end) write ``checkpoints/model_<it>.pt``
   atomically (actor, critic, optimiser, normaliser, sampler state, iteration, config).

Resume: the newest checkpoint sets the iteration counter, weights and optimiser; rows of
``curves.csv`` after it are dropped and TensorBoard purges later events, so a run killed
between checkpoints continues exactly from the last one.

``policy.pt`` (the deliverable) holds the actor weights, the observation layout and the
simulator config; :func:`load_policy` turns it into a numpy-in, numpy-out controller.
"""

from __future__ import annotations

import contextlib
import csv
import io
import logging
import re
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from lla_tasks.config import from_mapping, to_mapping
from lla_tasks.io.atomic import atomic_path, atomic_write_text
from lla_tasks.sim.config import PPOConfig, SamplingConfig, SimConfig, TeacherConfig
from lla_tasks.sim.env import ReferenceLibrary, StepOutput
from lla_tasks.sim.rewards import TERM_NAMES
from lla_tasks.sim.rsl_vecenv import OBS_GROUPS, RslVecEnv
from lla_tasks.sim.terminations import REASONS
from lla_tasks.sim.vec_env import EnvSpec, make_env

if TYPE_CHECKING:
    from rsl_rl.algorithms import PPO
    from tensordict import TensorDict

__all__ = [
    "AdaptiveSampler",
    "TeacherPolicy",
    "resolve_device",
    "rsl_train_cfg",
    "actor_class_cfg",
    "actor_skip_kwargs",
    "latest_checkpoint",
    "load_policy",
    "train_teacher",
    "warm_start_actor",
    "CURVE_FIELDS",
]

log = logging.getLogger(__name__)

TRACKING_TERMS = TERM_NAMES[:7]
"""The exponential tracking terms (the rest are regularisation and penalties)."""

CURVE_FIELDS: tuple[str, ...] = (
    "iteration", "timesteps", "seconds", "fps", "mean_step_reward", "tracking_reward",
    "mean_episode_length", "mean_episode_return", "episodes", "failure_rate", "mpjpe_mm",
    "value_loss", "surrogate_loss", "entropy", "learning_rate", "action_std",
    *(f"term_{n}" for n in TERM_NAMES),
    *(f"fail_{n}" for n in REASONS),
)
"""Columns of ``curves.csv`` (one row per iteration)."""


def resolve_device(name: str) -> str:
    """``cpu`` / ``cuda`` / ``auto`` (cuda when available) → a torch device string."""
    if name == "auto":
        return "cuda" if torch.cuda.is_available() else "cpu"
    if name == "cuda" and not torch.cuda.is_available():
        from lla_tasks.errors import ConfigError

        raise ConfigError("`device: cuda` but torch sees no CUDA device (use cpu or auto)")
    return name


def actor_skip_kwargs(sim: Any) -> dict:
    """``ReferenceSkipMLP`` arguments for a simulation model (``lla_tasks.sim.actor``)."""
    from lla_tasks.sim.observations import proprioception_dim

    return {"skip_start": proprioception_dim(sim.num_joints),
            "skip_offset": [float(x) for x in sim.nominal_q],
            "skip_scale": [float(x) for x in sim.action_scale]}


def actor_class_cfg(ppo: PPOConfig, skip: dict | None) -> dict:
    """The actor's rsl-rl ``class_name`` config: a plain MLP, or the reference-skip MLP when
    ``ppo.reference_skip`` and the skip arguments are given (a policy saved without them is a
    plain MLP)."""
    dist = {"class_name": "GaussianDistribution", "init_std": ppo.init_std,
            "std_type": "scalar"}
    out = {"class_name": "MLPModel", "hidden_dims": list(ppo.actor_hidden),
           "activation": ppo.activation, "obs_normalization": ppo.obs_normalization,
           "distribution_cfg": dist}
    if ppo.reference_skip and skip:
        out.update(class_name="lla_tasks.sim.actor:ReferenceSkipMLP", **skip)
    return out


def rsl_train_cfg(cfg: TeacherConfig, skip: dict | None = None) -> dict:
    """The rsl-rl 5.x train config (``class_name`` entries, ``obs_groups``) of a teacher.

    Args:
        cfg: Teacher config.
        skip: :func:`actor_skip_kwargs` of the environment's model (needed when
            ``cfg.ppo.reference_skip``; without it the actor is a plain MLP).
    """
    p = cfg.ppo
    return {
        "num_steps_per_env": cfg.num_steps_per_env,
        "save_interval": cfg.save_interval,
        "obs_groups": {k: list(v) for k, v in OBS_GROUPS.items()},
        "algorithm": {
            "class_name": "PPO", "learning_rate": p.learning_rate, "schedule": p.schedule,
            "desired_kl": p.desired_kl, "clip_param": p.clip_param, "entropy_coef": p.entropy_coef,
            "value_loss_coef": p.value_loss_coef, "num_learning_epochs": p.num_learning_epochs,
            "num_mini_batches": p.num_mini_batches, "gamma": p.gamma, "lam": p.lam,
            "max_grad_norm": p.max_grad_norm, "use_clipped_value_loss": True,
        },
        "actor": actor_class_cfg(p, skip),
        "critic": {"class_name": "MLPModel", "hidden_dims": list(p.critic_hidden),
                   "activation": p.activation, "obs_normalization": p.obs_normalization},
        "check_for_nan": True,
    }


class AdaptiveSampler:
    """Failure-weighted sampling over the reference library's bins (BeyondMimic-style).

    Each failure at bin k counts 1 for bin k and 0.5 for bin k−1 of the same clip (the cause
    precedes the failure). Counts decay by ``ema_decay`` per iteration; the weights are
    ``(1 − u) · counts / Σ counts + u / B`` (uniform while nothing has failed).
    """

    def __init__(self, lib: ReferenceLibrary, cfg: SamplingConfig) -> None:
        self.cfg = cfg
        self.bin_clip = lib.bin_clip
        self.ema = np.zeros(lib.num_bins)
        self._fresh = np.zeros(lib.num_bins)

    @property
    def num_bins(self) -> int:
        return len(self.ema)

    def record(self, bins: np.ndarray, failed: np.ndarray) -> None:
        """Count the failures ``failed (N,) bool`` at global ``bins (N,)``."""
        b = np.asarray(bins)[np.asarray(failed, dtype=bool)]
        np.add.at(self._fresh, b, 1.0)
        prev = b - 1
        same = (prev >= 0) & (self.bin_clip[np.maximum(prev, 0)] == self.bin_clip[b])
        np.add.at(self._fresh, prev[same], 0.5)

    def update(self) -> np.ndarray:
        """Fold this iteration's failures into the EMA; the new weights ``(B,)``."""
        d = self.cfg.ema_decay
        self.ema = d * self.ema + (1.0 - d) * self._fresh
        self._fresh[:] = 0.0
        return self.weights()

    def weights(self) -> np.ndarray:
        """Sampling probabilities ``(B,)``."""
        uniform = np.full(self.num_bins, 1.0 / self.num_bins)
        total = self.ema.sum()
        if not self.cfg.enabled or total <= 0:
            return uniform
        u = self.cfg.uniform_ratio
        return (1.0 - u) * self.ema / total + u * uniform

    def state_dict(self) -> dict:
        return {"ema": self.ema.copy()}

    def load_state_dict(self, state: dict) -> None:
        ema = np.asarray(state["ema"], dtype=np.float64)
        if ema.shape == self.ema.shape:
            self.ema = ema
        else:
            log.warning("sampler state has %d bins, the clips have %d: starting uniform",
                        ema.size, self.num_bins)


@dataclass
class _IterStats:
    """Accumulators of one rollout."""

    steps: int = 0
    reward: float = 0.0
    terms: np.ndarray = field(default_factory=lambda: np.zeros(len(TERM_NAMES)))
    mpjpe: float = 0.0
    lengths: list[int] = field(default_factory=list)
    returns: list[float] = field(default_factory=list)
    failures: int = 0
    reasons: np.ndarray = field(default_factory=lambda: np.zeros(len(REASONS)))

    def add(self, out: StepOutput, ep_return: np.ndarray) -> None:
        self.steps += 1
        self.reward += float(out.reward.mean())
        self.terms += out.terms.mean(axis=0)
        self.mpjpe += float(out.mpjpe.mean())
        ep_return += out.reward
        done = out.terminated | out.truncated
        self.lengths += out.episode_length[done].tolist()
        self.returns += ep_return[done].tolist()
        ep_return[done] = 0.0
        self.failures += int(out.terminated.sum())
        bits = np.array(list(REASONS.values()))
        self.reasons += ((out.reason[:, None] & bits[None, :]) > 0).sum(axis=0)


def _collect(alg: PPO, venv: RslVecEnv, obs: TensorDict, steps: int, sampler: AdaptiveSampler,
             ep_return: np.ndarray) -> tuple[TensorDict, _IterStats]:
    """One rsl-rl rollout of ``steps`` transitions per environment."""
    stats = _IterStats()
    with torch.inference_mode():
        for _ in range(steps):
            actions = alg.act(obs)
            obs, rewards, dones, extras = venv.step(actions)
            alg.process_env_step(obs, rewards, dones, extras)
            out = venv.last_output
            sampler.record(out.bin, out.terminated)
            stats.add(out, ep_return)
        alg.compute_returns(obs)
    return obs, stats


class _Curves:
    """``curves.csv`` (truncated to rows before ``start`` on resume) and TensorBoard."""

    def __init__(self, out_dir: Path, start: int) -> None:
        from torch.utils.tensorboard import SummaryWriter

        self.path = out_dir / "curves.csv"
        rows = []
        if self.path.exists() and start > 0:
            with open(self.path, newline="") as fh:
                rows = [r for r in csv.DictReader(fh) if int(r["iteration"]) < start]
        buf = io.StringIO()
        w = csv.DictWriter(buf, fieldnames=CURVE_FIELDS)
        w.writeheader()
        w.writerows(rows)
        atomic_write_text(self.path, buf.getvalue())
        self.tb = SummaryWriter(str(out_dir / "tb"), purge_step=start if start > 0 else None)

    def append(self, row: dict) -> None:
        with open(self.path, "a", newline="") as fh:
            csv.DictWriter(fh, fieldnames=CURVE_FIELDS).writerow(row)
        it = int(row["iteration"])
        for k, v in row.items():
            if k != "iteration":
                self.tb.add_scalar(f"teacher/{k}", float(v), it)

    def close(self) -> None:
        self.tb.close()


def _row(it: int, stats: _IterStats, losses: dict, alg: PPO, seconds: float, timesteps: int,
         num_envs: int) -> dict:
    s = max(stats.steps, 1)
    terms = stats.terms / s
    dt_reward = {f"term_{n}": float(terms[k]) for k, n in enumerate(TERM_NAMES)}
    n_ep = len(stats.lengths)
    return {
        "iteration": it, "timesteps": timesteps, "seconds": round(seconds, 3),
        "fps": round(stats.steps * num_envs / max(seconds, 1e-9), 1),
        "mean_step_reward": stats.reward / s,
        "tracking_reward": float(terms[: len(TRACKING_TERMS)].sum()),
        "mean_episode_length": float(np.mean(stats.lengths)) if n_ep else float("nan"),
        "mean_episode_return": float(np.mean(stats.returns)) if n_ep else float("nan"),
        "episodes": n_ep, "failure_rate": stats.failures / max(n_ep, 1),
        "mpjpe_mm": 1000.0 * stats.mpjpe / s,
        "value_loss": float(losses.get("value", np.nan)),
        "surrogate_loss": float(losses.get("surrogate", np.nan)),
        "entropy": float(losses.get("entropy", np.nan)),
        "learning_rate": float(alg.learning_rate),
        "action_std": float(alg.get_policy().output_std.detach().mean()),
        **dt_reward,
        **{f"fail_{n}": float(stats.reasons[k]) / max(n_ep, 1) for k, n in enumerate(REASONS)},
    }


_CKPT = re.compile(r"model_(\d+)\.pt$")


def latest_checkpoint(out_dir: str | Path) -> Path | None:
    """The checkpoint with the highest iteration under ``<out_dir>/checkpoints``."""
    found = [(int(m.group(1)), p) for p in (Path(out_dir) / "checkpoints").glob("model_*.pt")
             if (m := _CKPT.search(p.name))]
    return max(found)[1] if found else None


def _save_checkpoint(path: Path, alg: PPO, sampler: AdaptiveSampler, iteration: int,
                     meta: dict) -> None:
    state = alg.save()
    state.update(iter=iteration, sampler=sampler.state_dict(), meta=meta)
    with atomic_path(path) as tmp:
        torch.save(state, tmp)


def _load_checkpoint(path: Path, alg: PPO, sampler: AdaptiveSampler, device: str) -> int:
    state = torch.load(path, map_location=device, weights_only=False)
    alg.load(state, None, strict=True)
    sampler.load_state_dict(state.get("sampler", {"ema": sampler.ema}))
    return int(state["iter"])


def _meta(cfg: TeacherConfig, venv: RslVecEnv, clip_ids: Sequence[str]) -> dict:
    env = venv.env
    return {"config": to_mapping(cfg), "sim_config": to_mapping(cfg.sim),
            "obs_dims": dict(env.obs_dims), "num_actions": env.num_actions,
            "joint_names": list(env.sim.joint_names), "clip_ids": list(clip_ids),
            "actor_skip": actor_skip_kwargs(env.sim),
            "obs_groups": {k: list(v) for k, v in OBS_GROUPS.items()}}


def warm_start_actor(alg: PPO, spec: EnvSpec, cfg: TeacherConfig, device: str) -> dict:
    """Regress the actor's mean onto open-loop PD-replay actions (see
    ``TeacherConfig.warm_start_steps``); updates the observation normaliser with the same data.

    Returns:
        ``{"samples", "mse_start", "mse_end"}`` (normalised action units²).
    """
    from tensordict import TensorDict

    from lla_tasks.sim.rollout import PDReplay
    from lla_tasks.sim.vec_env import build_env

    env = build_env(spec, min(cfg.num_envs, 64))
    replay, obs = PDReplay(), env.reset()
    xs, ys = [], []
    for _ in range(cfg.warm_start_steps):
        action = replay(obs, env)
        xs.append(obs["policy"])
        ys.append(action.astype(np.float32))
        out = env.step(action)
        obs = {"policy": out.policy, "critic": out.critic}
    x = torch.from_numpy(np.concatenate(xs)).to(device)  # (S, D)
    y = torch.from_numpy(np.concatenate(ys)).to(device)  # (S, nj)
    actor = alg.get_policy()
    actor.train()
    actor.update_normalization(TensorDict({"policy": x}, batch_size=[len(x)]))
    opt = torch.optim.Adam(actor.mlp.parameters(), lr=1e-3)
    gen = torch.Generator().manual_seed(cfg.seed)

    def mse(idx: torch.Tensor) -> torch.Tensor:
        pred = actor(TensorDict({"policy": x[idx]}, batch_size=[len(idx)], device=device))
        return torch.mean((pred - y[idx]) ** 2)

    with torch.no_grad():
        start = float(mse(torch.arange(len(x))))
    for _ in range(cfg.warm_start_epochs):
        for idx in torch.randperm(len(x), generator=gen).split(256):
            opt.zero_grad()
            loss = mse(idx.to(device))
            loss.backward()
            opt.step()
    with torch.no_grad():
        end = float(mse(torch.arange(len(x))))
    log.info("warm start: %d samples, replay-action MSE %.3f -> %.4f", len(x), start, end)
    return {"samples": len(x), "mse_start": start, "mse_end": end}


def _build_runner(venv: RslVecEnv, cfg: TeacherConfig, device: str) -> Any:
    from rsl_rl.runners import OnPolicyRunner

    with contextlib.redirect_stdout(io.StringIO()) as captured:  # rsl-rl prints the models
        runner = OnPolicyRunner(venv, rsl_train_cfg(cfg, actor_skip_kwargs(venv.env.sim)),
                                log_dir=None, device=device)
    log.debug("rsl-rl: %s", captured.getvalue())
    return runner


def _train_loop(cfg: TeacherConfig, alg: PPO, venv: RslVecEnv, sampler: AdaptiveSampler,
                out_dir: Path, meta: dict, start: int,
                on_iteration: Callable[[int], None] | None, progress: bool
                ) -> tuple[int, int, dict]:
    """Iterations ``start …`` (see the module docstring); returns (iterations done at exit,
    timesteps, last curve row)."""
    from tqdm.auto import tqdm

    curves, row = _Curves(out_dir, start), {}
    obs, ep_return = venv.reset(), np.zeros(cfg.num_envs)
    alg.train_mode()
    per_it = cfg.num_steps_per_env * cfg.num_envs
    timesteps, final, t_start = start * per_it, cfg.iterations, time.perf_counter()
    bar = tqdm(range(start, cfg.iterations), desc="teacher", unit="it", disable=not progress,
               initial=start, total=cfg.iterations)
    for it in bar:
        t0 = time.perf_counter()
        obs, stats = _collect(alg, venv, obs, cfg.num_steps_per_env, sampler, ep_return)
        losses = alg.update()
        venv.env.set_sampling_weights(sampler.update())
        timesteps += per_it
        row = _row(it, stats, losses, alg, time.perf_counter() - t0, timesteps, cfg.num_envs)
        curves.append(row)
        bar.set_postfix(len=f"{row['mean_episode_length']:.0f}",
                        track=f"{row['tracking_reward']:.3f}", mpjpe=f"{row['mpjpe_mm']:.0f}")
        if on_iteration is not None:
            on_iteration(it + 1)
        elapsed_min = (time.perf_counter() - t_start) / 60.0
        over_budget = 0 < cfg.max_minutes < elapsed_min
        if (it + 1) % cfg.save_interval == 0 or it + 1 == cfg.iterations or over_budget:
            _save_checkpoint(out_dir / "checkpoints" / f"model_{it + 1}.pt", alg, sampler, it + 1,
                             meta)
        if over_budget:
            final = it + 1
            log.info("time budget of %.1f min reached after iteration %d", cfg.max_minutes, final)
            break
    bar.close()
    curves.close()
    return final, timesteps, row


def train_teacher(cfg: TeacherConfig, clips: Sequence[tuple[str, np.ndarray]], out_dir: str | Path,
                  on_iteration: Callable[[int], None] | None = None, progress: bool = True
                  ) -> dict:
    """Train (or resume) a teacher on ``clips`` and write it under ``out_dir``.

    Args:
        cfg: Teacher config (``cfg.iterations`` is the total, resumed iterations included).
        clips: ``(clip_id, (T, nq) qpos at the control rate)``.
        out_dir: Output folder (checkpoints/, curves.csv, tb/, policy.pt).
        on_iteration: Called with the number of completed iterations after each one (before
            any checkpoint of that iteration); tests use it to simulate a kill.
        progress: Show a tqdm bar.

    Returns:
        Summary: start iteration, iterations done, timesteps, last curve row, checkpoint path,
        warm-start figures.
    """
    out_dir = Path(out_dir)
    (out_dir / "checkpoints").mkdir(parents=True, exist_ok=True)
    device = resolve_device(cfg.device)
    torch.manual_seed(cfg.seed)
    torch.set_num_threads(cfg.torch_threads)
    spec = EnvSpec(cfg.sim, tuple(clips), seed=cfg.seed, bin_seconds=cfg.sampling.bin_seconds)
    env = make_env(spec, cfg.num_envs, cfg.workers)
    venv = RslVecEnv(env, device, cfg=to_mapping(cfg.sim))
    try:
        runner = _build_runner(venv, cfg, device)
        alg, sampler = runner.alg, AdaptiveSampler(env.lib, cfg.sampling)
        ckpt = latest_checkpoint(out_dir) if cfg.resume else None
        start = _load_checkpoint(ckpt, alg, sampler, device) if ckpt else 0
        if ckpt:
            log.info("resuming from %s at iteration %d", ckpt, start)
        warm = (warm_start_actor(alg, spec, cfg, device)
                if cfg.warm_start_steps and not ckpt else None)
        env.set_sampling_weights(sampler.weights())
        meta = _meta(cfg, venv, [c for c, _ in clips])
        final, timesteps, row = _train_loop(cfg, alg, venv, sampler, out_dir, meta, start,
                                            on_iteration, progress)
        _export_policy(out_dir / "policy.pt", alg, meta, final)
    finally:
        venv.close()
    return {"start_iteration": start, "iterations": final, "timesteps": timesteps,
            "last": row, "checkpoint": str(latest_checkpoint(out_dir)), "warm_start": warm}


def _export_policy(path: Path, alg: PPO, meta: dict, iteration: int) -> None:
    state = {"actor_state_dict": alg.get_policy().state_dict(), "iteration": iteration, **meta}
    with atomic_path(path) as tmp:
        torch.save(state, tmp)


class TeacherPolicy:
    """A trained teacher as a deterministic controller: ``act(policy_obs (N, D)) → (N, nj)``.

    Attributes:
        sim_config: The simulator config it was trained with.
        clip_ids: The clips it was trained on.
    """

    def __init__(self, state: dict, device: str = "cpu") -> None:
        from rsl_rl.utils import resolve_class
        from tensordict import TensorDict

        self.device = device
        self.sim_config: SimConfig = from_mapping(SimConfig, state["sim_config"], "sim_config")
        self.clip_ids: list[str] = list(state.get("clip_ids", []))
        self.obs_dim = int(state["obs_dims"]["policy"])
        ppo = from_mapping(PPOConfig, state["config"]["ppo"], "ppo")
        dummy = TensorDict({"policy": torch.zeros(1, self.obs_dim)}, batch_size=[1])
        cls, kwargs = resolve_class(actor_class_cfg(ppo, state.get("actor_skip")))
        self.model = cls(dummy, {"actor": ["policy"]}, "actor", int(state["num_actions"]),
                         **kwargs)
        self.model.load_state_dict(state["actor_state_dict"])
        self.model.to(device).eval()

    @torch.inference_mode()
    def act(self, policy_obs: np.ndarray) -> np.ndarray:
        """Mean action (normalised units) for ``(N, D)`` float observations."""
        from tensordict import TensorDict

        x = torch.as_tensor(np.asarray(policy_obs, dtype=np.float32), device=self.device)
        td = TensorDict({"policy": x}, batch_size=[x.shape[0]], device=self.device)
        return self.model(td).cpu().numpy().astype(np.float64)


def load_policy(path: str | Path, device: str = "cpu") -> TeacherPolicy:
    """Load ``policy.pt`` (or a training checkpoint, which carries the same metadata)."""
    state = torch.load(Path(path), map_location=device, weights_only=False)
    if "meta" in state:  # a checkpoint
        state = {"actor_state_dict": state["actor_state_dict"], **state["meta"]}
    return TeacherPolicy(state, device)
