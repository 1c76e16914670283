"""The MuJoCo motion-tracking environment: N robots in one process, vectorised terms.

Each of the N environments is one ``MjData`` (and, with domain randomisation, its own
``MjModel`` copy). A control step sets the PD targets ``q_nominal + scale ⊙ a`` (``a`` the
normalised residual action), runs ``mj_step(nstep=decimation)`` in C, recomputes kinematics
and body velocities, then evaluates observations, rewards and terminations for all N at once
with numpy. ``num_envs = 1`` is the single environment.

Episodes start by reference-state initialisation (RSI) at a frame drawn from ~1 s bins of the
clips (weights settable for adaptive sampling) and end on failure (terminations) or time-out
(last reference frame or the time limit). With ``auto_reset`` a finished environment is reset
within ``step`` and the returned observation is the new episode's first one (rsl-rl's
convention); the step's record (reward, flags, clip, frame) is the finished episode's.

Time indexing: the robot state at control step t is compared with reference frame
``frame_t``; the goal observation looks at ``frame_t + 1``.
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from dataclasses import dataclass, fields

import mujoco
import numpy as np

from lla_tasks.errors import ConfigError
from lla_tasks.sim import observations as obs_terms
from lla_tasks.sim.config import SimConfig
from lla_tasks.sim.model import SimModel
from lla_tasks.sim.observations import KinematicState
from lla_tasks.sim.quat import cross
from lla_tasks.sim.reference import ReferenceMotion
from lla_tasks.sim.rewards import (
    TERM_NAMES,
    action_rate_unit_scale,
    compute_rewards,
    soft_joint_limits,
)
from lla_tasks.sim.terminations import check_terminations

__all__ = ["ReferenceLibrary", "StepOutput", "TrackingEnv", "pd_step", "set_state",
           "root_relative_error", "TERM_NAMES"]


class ReferenceLibrary:
    """Every clip of a run concatenated frame-wise (global frame = start[clip] + frame).

    Sampling bins: each clip's valid start frames ``[0, T−2]`` cut into ``bin_frames``-long
    bins; ``bin_clip``, ``bin_lo``, ``bin_hi`` (exclusive) describe the B bins.
    """

    def __init__(self, refs: Sequence[ReferenceMotion], bin_frames: int) -> None:
        if not refs:
            raise ConfigError("the environment needs at least one reference clip")
        self.clip_ids = [r.clip_id for r in refs]
        self.lengths = np.array([r.num_frames for r in refs], dtype=np.int64)  # (C,)
        self.starts = np.concatenate([[0], np.cumsum(self.lengths)[:-1]]).astype(np.int64)
        self.qpos = np.concatenate([r.qpos for r in refs])  # (F, nq)
        self.qvel = np.concatenate([np.stack([r.qvel(t) for t in range(r.num_frames)])
                                    for r in refs])  # (F, nv)
        self.joint_pos = np.concatenate([r.joint_pos for r in refs])  # (F, nj)
        self.joint_vel = np.concatenate([r.joint_vel for r in refs])
        self.body_pos = np.concatenate([r.body_pos for r in refs])  # (F, K, 3)
        self.body_quat = np.concatenate([r.body_quat for r in refs])
        self.body_lin_vel = np.concatenate([r.body_lin_vel for r in refs])
        self.body_ang_vel = np.concatenate([r.body_ang_vel for r in refs])
        clip, lo, hi, first = [], [], [], []
        for c, n in enumerate(self.lengths):
            first.append(len(clip))
            last = max(int(n) - 1, 1)  # exclusive end of valid start frames
            for b0 in range(0, last, bin_frames):
                clip.append(c)
                lo.append(b0)
                hi.append(min(b0 + bin_frames, last))
        self.bin_clip = np.array(clip, dtype=np.int64)  # (B,)
        self.bin_lo = np.array(lo, dtype=np.int64)
        self.bin_hi = np.array(hi, dtype=np.int64)
        self.first_bin = np.array(first, dtype=np.int64)  # (C,)
        self.bin_frames = bin_frames

    @property
    def num_clips(self) -> int:
        return len(self.clip_ids)

    @property
    def num_bins(self) -> int:
        return len(self.bin_clip)

    def state(self, global_frames: np.ndarray) -> KinematicState:
        """Reference kinematic state at ``(N,)`` global frames."""
        g = global_frames
        return KinematicState(self.body_pos[g], self.body_quat[g], self.body_lin_vel[g],
                              self.body_ang_vel[g], self.joint_pos[g], self.joint_vel[g])

    def bin_of(self, clip: np.ndarray, frame: np.ndarray) -> np.ndarray:
        """Global bin index of clip-local frames (the last bin holds the final frames)."""
        nbins = np.diff(np.append(self.first_bin, self.num_bins))[clip]
        return self.first_bin[clip] + np.minimum(frame // self.bin_frames, nbins - 1)


@dataclass
class StepOutput:
    """What one batched control step returns (arrays with N rows)."""

    policy: np.ndarray
    """``(N, D_policy)`` float32 ``s_t ‖ g_t`` (after auto-reset: of the new episode)."""
    critic: np.ndarray
    """``(N, D_critic)`` float32 privileged terms."""
    reward: np.ndarray
    """``(N,)`` float32 total reward."""
    terminated: np.ndarray
    """``(N,)`` bool, ended by failure."""
    truncated: np.ndarray
    """``(N,)`` bool, ended by time-out (clip end or time limit)."""
    reason: np.ndarray
    """``(N,)`` int32 failure bit flags (``terminations.REASONS``)."""
    terms: np.ndarray
    """``(N, len(TERM_NAMES))`` float32 weighted reward terms."""
    clip: np.ndarray
    """``(N,)`` int32 clip index of the step (of the finished episode if it ended)."""
    frame: np.ndarray
    """``(N,)`` int32 reference frame reached by the step."""
    bin: np.ndarray
    """``(N,)`` int32 global sampling bin of that frame."""
    episode_length: np.ndarray
    """``(N,)`` int32 steps in the episode so far (of the finished episode if it ended)."""
    mpjpe: np.ndarray
    """``(N,)`` float32 root-relative mean tracked-body position error at this step (m)."""

    @classmethod
    def field_names(cls) -> list[str]:
        return [f.name for f in fields(cls)]


class TrackingEnv:
    """N tracking environments stepped in this process (see the module docstring).

    Args:
        sim: The simulation model.
        cfg: Simulator settings (rewards, terminations, reset, randomisation).
        refs: Reference clips (at the control rate).
        num_envs: N.
        seed: Base seed; environment ``env_offset + i`` draws from its own generator, so a
            split of the N environments over processes reproduces the same episodes.
        env_offset: Global index of this batch's first environment.
        auto_reset: Reset finished environments inside ``step``.
        bin_seconds: Sampling bin length (s).
    """

    def __init__(self, sim: SimModel, cfg: SimConfig, refs: Sequence[ReferenceMotion],
                 num_envs: int, seed: int = 0, env_offset: int = 0, auto_reset: bool = True,
                 bin_seconds: float = 1.0) -> None:
        if num_envs < 1:
            raise ConfigError("`num_envs` must be >= 1")
        self.sim, self.cfg, self.num_envs, self.auto_reset = sim, cfg, num_envs, auto_reset
        self.dt = sim.control_dt
        self.lib = ReferenceLibrary(refs, max(1, int(round(bin_seconds / self.dt))))
        self.rngs = [np.random.default_rng(np.random.SeedSequence(seed,
                                                                  spawn_key=(env_offset + i,)))
                     for i in range(num_envs)]
        dr = cfg.randomization.enabled
        # One model for every environment: with randomisation, a private copy whose physical
        # parameters are swapped to environment i's before each of its steps (a copy per
        # environment costs ~66 MB each for the G1: 128 environments would take 8 GB).
        work = copy.deepcopy(sim.model) if dr else sim.model
        self.models = [work] * num_envs
        self.datas = [mujoco.MjData(work) for _ in range(num_envs)]
        base = sim.model
        self.geom_friction = np.tile(base.geom_friction[:, 0], (num_envs, 1))  # (N, ngeom)
        self.body_mass = np.tile(base.body_mass, (num_envs, 1))  # (N, nbody) kg
        self.body_inertia = np.tile(base.body_inertia, (num_envs, 1, 1))  # (N, nbody, 3)
        self.body_ipos = np.tile(base.body_ipos, (num_envs, 1, 1))  # (N, nbody, 3) m
        self.max_episode_length = int(round(cfg.reset.max_episode_seconds / self.dt))
        self.soft_limits = soft_joint_limits(sim.joint_range, cfg.rewards.soft_limit_factor)
        self.action_unit = action_rate_unit_scale(cfg.rewards, cfg.pd)
        self.weights = np.full(self.lib.num_bins, 1.0 / self.lib.num_bins)
        self._alloc()

    # ------------------------------------------------------------------ buffers / state
    def _alloc(self) -> None:
        n, m, nj = self.num_envs, self.sim.model, self.sim.num_joints
        self.qpos = np.zeros((n, m.nq))
        self.qvel = np.zeros((n, m.nv))
        self.xpos_all = np.zeros((n, m.nbody, 3))  # every body, world frame
        self.xquat_all = np.zeros((n, m.nbody, 4))
        self.cvel_all = np.zeros((n, m.nbody, 6))
        self.com = np.zeros((n, 3))
        self.actuator_force = np.zeros((n, nj))
        self.contacts: list[np.ndarray] = [np.zeros((0, 2), dtype=np.int32)] * n
        self.bad_contacts = np.zeros(n, dtype=np.int64)
        self.ground_contact = np.zeros(n, dtype=bool)
        self.clip = np.zeros(n, dtype=np.int64)
        self.frame = np.zeros(n, dtype=np.int64)
        self.episode_length = np.zeros(n, dtype=np.int64)
        self.last_action = np.zeros((n, nj))
        self.next_push = np.full(n, np.iinfo(np.int64).max)
        self._root_body_id = int(self.sim.model.body_rootid[self.sim.root_body])

    @property
    def num_actions(self) -> int:
        return self.sim.num_joints

    @property
    def obs_dims(self) -> dict[str, int]:
        """Width of each observation group."""
        nj, k = self.sim.num_joints, len(self.sim.tracked_bodies)
        return {"policy": obs_terms.proprioception_dim(nj) + obs_terms.goal_dim(nj),
                "critic": obs_terms.privileged_dim(k)}

    def _read(self, i: int) -> None:
        """Copy environment i's MuJoCo state into the batched buffers (plain copies only;
        ``_update_contacts`` and ``robot_state`` do the vectorised work)."""
        d = self.datas[i]
        self.qpos[i] = d.qpos
        self.qvel[i] = d.qvel
        self.xpos_all[i] = d.xpos
        self.xquat_all[i] = d.xquat
        self.cvel_all[i] = d.cvel
        self.com[i] = d.subtree_com[self._root_body_id]
        self.actuator_force[i] = d.actuator_force
        self.contacts[i] = d.contact.geom.copy()  # (ncon, 2) geom ids

    def _update_contacts(self) -> None:
        """Per environment: contacts of non-allowed bodies, and non-foot floor contact."""
        n, sim = self.num_envs, self.sim
        counts = [len(c) for c in self.contacts]
        if not sum(counts):
            self.bad_contacts[:] = 0
            self.ground_contact[:] = False
            return
        g = np.concatenate(self.contacts)  # (M, 2)
        owner = np.repeat(np.arange(n), counts)
        bad = ~sim.contact_ok_geoms[g].all(1)
        ground = (g == sim.floor_geom).any(1) & ~sim.foot_geoms[g].any(1)
        self.bad_contacts[:] = np.bincount(owner[bad], minlength=n)
        self.ground_contact[:] = np.bincount(owner[ground], minlength=n) > 0

    def robot_state(self) -> KinematicState:
        """Batched robot state from the buffers (body velocities from ``cvel``)."""
        ids = self.sim.tracked_bodies
        pos, cvel = self.xpos_all[:, ids], self.cvel_all[:, ids]  # (N, K, 3), (N, K, 6)
        ang = cvel[:, :, :3]
        lin = cvel[:, :, 3:] + cross(ang, pos - self.com[:, None])
        return KinematicState(pos, self.xquat_all[:, ids], lin, ang,
                              self.qpos[:, self.sim.qpos_adr], self.qvel[:, self.sim.dof_adr])

    def observations(self) -> dict[str, np.ndarray]:
        """``policy`` and ``critic`` groups, float32."""
        robot = self.robot_state()
        nxt = np.minimum(self.frame + 1, self.lib.lengths[self.clip] - 1)
        ref_next = self.lib.state(self.lib.starts[self.clip] + nxt)
        r = self.sim.root_index
        policy = np.concatenate([obs_terms.proprioception(robot, r, self.last_action),
                                 obs_terms.tracking_goal(robot, ref_next, r)], axis=1)
        return {"policy": policy.astype(np.float32),
                "critic": obs_terms.privileged(robot, ref_next, r).astype(np.float32)}

    # ------------------------------------------------------------------ resets
    def set_sampling_weights(self, weights: np.ndarray) -> None:
        """Probabilities ``(B,)`` of the sampling bins (normalised here)."""
        w = np.asarray(weights, dtype=np.float64)
        if w.shape != (self.lib.num_bins,) or np.any(w < 0) or w.sum() <= 0:
            raise ValueError(f"sampling weights must be ({self.lib.num_bins},) non-negative")
        self.weights = w / w.sum()

    def _sample_start(self, i: int) -> tuple[int, int]:
        rng = self.rngs[i]
        if not self.cfg.reset.random_start:
            return int(rng.integers(self.lib.num_clips)), 0
        b = int(rng.choice(self.lib.num_bins, p=self.weights))
        return int(self.lib.bin_clip[b]), int(rng.integers(self.lib.bin_lo[b], self.lib.bin_hi[b]))

    def _randomize(self, i: int) -> None:
        """Domain randomisation of environment i's parameters (friction, masses, torso CoM)."""
        r, base, rng = self.cfg.randomization, self.sim.model, self.rngs[i]
        self.geom_friction[i] = rng.uniform(*r.friction_range)
        scale = rng.uniform(*r.mass_scale_range, size=base.nbody - 1)
        self.body_mass[i, 1:] = base.body_mass[1:] * scale
        self.body_inertia[i, 1:] = base.body_inertia[1:] * scale[:, None]
        a = self.sim.tracked_bodies[self.sim.anchor_index]
        self.body_ipos[i] = base.body_ipos
        self.body_ipos[i, a] = base.body_ipos[a] + rng.uniform(-r.com_offset, r.com_offset, 3)
        self.next_push[i] = int(rng.uniform(*r.push_interval_s) / self.dt)

    def _load_params(self, i: int) -> mujoco.MjModel:
        """The shared model with environment i's physical parameters in place."""
        m = self.models[i]
        if self.cfg.randomization.enabled:
            m.geom_friction[:, 0] = self.geom_friction[i]
            m.body_mass[:] = self.body_mass[i]
            m.body_inertia[:] = self.body_inertia[i]
            m.body_ipos[:] = self.body_ipos[i]
        return m

    def reset_envs(self, env_ids: Sequence[int] | np.ndarray, clips: Sequence[int] | None = None,
                   frames: Sequence[int] | None = None, noise: bool = True) -> None:
        """Reference-state initialisation of some environments.

        Args:
            env_ids: Which environments.
            clips, frames: Explicit start (clip index, clip-local frame) per environment;
                ``None`` samples them from the bin weights.
            noise: Add the configured joint / root-position noise.
        """
        lib, sim, rst = self.lib, self.sim, self.cfg.reset
        for n, i in enumerate(np.asarray(env_ids, dtype=np.int64)):
            if clips is None:
                c, f = self._sample_start(int(i))
            else:
                c, f = int(clips[n]), int(frames[n] if frames is not None else 0)
            if self.cfg.randomization.enabled:
                self._randomize(int(i))
            g = lib.starts[c] + f
            qpos, qvel, rng = lib.qpos[g].copy(), lib.qvel[g].copy(), self.rngs[i]
            if noise and rst.joint_noise > 0:
                q = qpos[sim.qpos_adr] + rng.uniform(-rst.joint_noise, rst.joint_noise,
                                                     sim.num_joints)
                qpos[sim.qpos_adr] = np.clip(q, sim.joint_range[:, 0], sim.joint_range[:, 1])
            if noise and rst.root_pos_noise > 0:
                qpos[:2] += rng.uniform(-rst.root_pos_noise, rst.root_pos_noise, 2)
            self._place(int(i), qpos, qvel)
            self.clip[i], self.frame[i], self.episode_length[i] = c, f, 0
            self.last_action[i] = 0.0
        self._update_contacts()

    def _place(self, i: int, qpos: np.ndarray, qvel: np.ndarray) -> None:
        """Set environment i's state, lifting the root out of any floor penetration."""
        set_state(self._load_params(i), self.datas[i], self.sim, qpos, qvel)
        self._read(i)

    def reset(self) -> dict[str, np.ndarray]:
        """Reset every environment (sampled starts); return the observations."""
        self.reset_envs(np.arange(self.num_envs))
        return self.observations()

    # ------------------------------------------------------------------ stepping
    def _apply_pushes(self) -> None:
        r = self.cfg.randomization
        for i in np.flatnonzero(self.episode_length >= self.next_push):
            rng, d = self.rngs[i], self.datas[i]
            d.qvel[0:2] += rng.uniform(-r.push_lin_vel, r.push_lin_vel, 2)
            d.qvel[2] += rng.uniform(-r.push_lin_vel, r.push_lin_vel) / 3.0
            d.qvel[3:6] += rng.uniform(-r.push_ang_vel, r.push_ang_vel, 3)
            wait = int(rng.uniform(*r.push_interval_s) / self.dt)
            self.next_push[i] = self.episode_length[i] + wait

    def physics_step(self, actions: np.ndarray) -> None:
        """PD targets from normalised actions ``(N, nj)``, then ``decimation`` physics steps."""
        targets = self.sim.nominal_q + self.sim.action_scale * actions  # (N, nj) rad
        if self.cfg.randomization.enabled:
            self._apply_pushes()
        nstep = self.sim.decimation
        for i in range(self.num_envs):
            pd_step(self._load_params(i), self.datas[i], targets[i], nstep)
            self._read(i)
        self._update_contacts()

    def step(self, actions: np.ndarray) -> StepOutput:
        """One control step of every environment (see the module docstring)."""
        a = np.array(actions, dtype=np.float64).reshape(self.num_envs, self.num_actions)  # copy
        self.physics_step(a)
        self.frame = np.minimum(self.frame + 1, self.lib.lengths[self.clip] - 1)
        self.episode_length += 1
        robot, lib, sim = self.robot_state(), self.lib, self.sim
        ref = lib.state(lib.starts[self.clip] + self.frame)
        flags = check_terminations(self.cfg.terminations, robot, ref, sim.anchor_index,
                                   sim.end_effector_index, self.ground_contact, self.qpos,
                                   self.qvel)
        failed = flags != 0
        truncated = ~failed & ((self.frame >= lib.lengths[self.clip] - 1)
                               | (self.episode_length >= self.max_episode_length))
        reward, terms = compute_rewards(self.cfg.rewards, robot, ref, sim.anchor_index, a,
                                        self.last_action, self.soft_limits, self.bad_contacts,
                                        failed, self.dt, self.action_unit)
        out = StepOutput(
            policy=np.empty(0), critic=np.empty(0), reward=reward.astype(np.float32),
            terminated=failed, truncated=truncated, reason=flags.astype(np.int32),
            terms=terms.astype(np.float32), clip=self.clip.astype(np.int32),
            frame=self.frame.astype(np.int32),
            bin=lib.bin_of(self.clip, np.minimum(self.frame, lib.lengths[self.clip] - 2)
                           ).astype(np.int32),
            episode_length=self.episode_length.astype(np.int32),
            mpjpe=root_relative_error(robot, ref, sim.root_index).astype(np.float32))
        self.last_action = a
        done = np.flatnonzero(failed | truncated)
        if self.auto_reset and len(done):
            self.reset_envs(done)
        obs = self.observations()
        out.policy, out.critic = obs["policy"], obs["critic"]
        return out

    def close(self) -> None:
        """Nothing to release in process (kept for the vectorised interface)."""


def set_state(model: mujoco.MjModel, data: mujoco.MjData, sim: SimModel, qpos: np.ndarray,
              qvel: np.ndarray) -> None:
    """Reset ``data`` to ``qpos (nq,)`` / ``qvel (nv,)`` with PD targets at the joint positions,
    then lift the root (world z, m) out of any floor penetration deeper than 1 mm."""
    mujoco.mj_resetData(model, data)
    data.qpos[:] = qpos
    data.qvel[:] = qvel
    data.ctrl[:] = qpos[sim.qpos_adr]
    mujoco.mj_forward(model, data)
    on_floor = (data.contact.geom == sim.floor_geom).any(1) if data.ncon else []
    if np.any(on_floor):
        depth = -float(np.min(data.contact.dist[on_floor]))
        if depth > 1e-3:
            data.qpos[2] += depth
            mujoco.mj_forward(model, data)


def pd_step(model: mujoco.MjModel, data: mujoco.MjData, target: np.ndarray,
            decimation: int) -> None:
    """One control step: PD targets ``(nj,)`` (rad) into ``ctrl``, ``decimation`` physics
    steps, then positions, CoM and body velocities (``cvel``) recomputed for the new state."""
    data.ctrl[:] = target
    mujoco.mj_step(model, data, nstep=decimation)
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    mujoco.mj_comVel(model, data)


def root_relative_error(robot: KinematicState, ref: KinematicState, root: int) -> np.ndarray:
    """Mean over tracked bodies of ‖(p − p_root) − (p̂ − p̂_root)‖ (m): ``(N,)``."""
    own = robot.body_pos - robot.body_pos[:, root:root + 1]
    tgt = ref.body_pos - ref.body_pos[:, root:root + 1]
    return np.mean(np.linalg.norm(own - tgt, axis=-1), axis=-1)

