"""Reference-free token execution: the student drives one robot in MuJoCo from tokens only.

There is no reference motion anywhere in this path: no ``ReferenceLibrary``, no tracking
goal, no reference-relative termination. The robot starts at rest in the student's start
pose (``start_qpos`` of ``policy.pt``, :func:`rest_pose` of its training clips' first frames
with ``student.start_pose: rest``; else the nominal standing pose), soles on the floor.
At control step t the student sees s_t, the current token position's codes (and, with
``cvae.lookahead_tokens``, the next positions' codes: :func:`~.policy.token_window`) and the
phase (:func:`~.policy.token_at`); each token position lasts ``steps_per_token`` control steps,
so S tokens run ``S · steps_per_token`` steps (0.2 s each).

Fall detection without a reference: the anchor (torso) below ``fall_height_fraction`` of its
standing height, or tilted more than ``fall_tilt_deg`` from upright (from its projected
gravity), or a non-finite state. The run stops at the first fall.

The physics step is :func:`lla_tasks.sim.env.pd_step`, the one of
:class:`~lla_tasks.sim.env.TrackingEnv` (PD targets ``q_nominal + scale ⊙ a``,
``decimation`` physics steps, then kinematics and body velocities), so a student trained
there meets the same dynamics here (no randomisation).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from lla_tasks.control.student.policy import StudentPolicy, token_at, token_window
from lla_tasks.sim import observations as obs_terms
from lla_tasks.sim.env import pd_step, set_state
from lla_tasks.sim.model import SimModel
from lla_tasks.sim.observations import KinematicState
from lla_tasks.sim.quat import cross, quat_conj, quat_mul, yaw_quat
from lla_tasks.sim.rollout import EpisodeRecord
from lla_tasks.sim.terminations import projected_gravity_z

__all__ = ["TokenRollout", "TokenRuntime", "rest_pose", "root_relative_mpjpe_mm",
           "tracking_errors"]


@dataclass
class TokenRollout:
    """One token sequence executed (S_t states: the initial one plus one per step survived)."""

    qpos: np.ndarray
    """``(S_t, nq)`` executed configurations at the control rate."""
    tracked_pos: np.ndarray
    """``(S_t, K, 3)`` world positions of the tracked bodies (m)."""
    fell: bool
    reason: str
    """``ok``, ``anchor_height``, ``tilt`` or ``unstable``."""
    steps: int
    """Control steps executed (up to the fall)."""
    planned_steps: int
    """``S · steps_per_token``."""
    dt: float
    """Control period (s)."""
    record: EpisodeRecord
    """For :func:`lla_tasks.sim.mcap_log.write_rollout_mcap` (``ref_qpos`` = the executed
    qpos: there is no reference, the ghost is the robot itself)."""

    @property
    def duration_s(self) -> float:
        return self.steps * self.dt


class TokenRuntime:
    """Runs token sequences with a student on ``sim`` (see the module docstring).

    Args:
        sim: The robot model (the student's training sim config, built once).
        policy: The student.
        fall_height_fraction: Fallen below this fraction of the standing anchor height.
        fall_tilt_deg: Fallen beyond this tilt of the anchor from upright (degrees).
    """

    def __init__(self, sim: SimModel, policy: StudentPolicy, fall_height_fraction: float = 0.6,
                 fall_tilt_deg: float = 60.0) -> None:
        if not 0 < fall_height_fraction < 1 or not 0 < fall_tilt_deg < 180:
            raise ValueError("`fall_height_fraction` must be in (0, 1), `fall_tilt_deg` in "
                             "(0, 180)")
        if policy.num_joints != sim.num_joints:
            raise ValueError(f"the student has {policy.num_joints} joints, the robot "
                             f"{sim.num_joints}")
        self.sim, self.policy = sim, policy
        self.fall_height_fraction, self.fall_tilt_deg = fall_height_fraction, fall_tilt_deg
        self.data = mujoco.MjData(sim.model)
        self.min_cos_tilt = float(np.cos(np.deg2rad(fall_tilt_deg)))
        self._reset()
        self.standing_anchor_z = float(self._state().body_pos[0, sim.anchor_index, 2])
        self.fall_z = fall_height_fraction * self.standing_anchor_z

    @property
    def start_qpos(self) -> np.ndarray:
        """``(nq,)`` the pose every run starts in (the policy's, else the nominal one)."""
        start = self.policy.start_qpos
        return self.sim.nominal_qpos if start is None else start

    def _reset(self) -> None:
        """The start pose at rest, lifted out of any floor penetration."""
        set_state(self.sim.model, self.data, self.sim, self.start_qpos,
                  np.zeros(self.sim.model.nv))

    def _state(self) -> KinematicState:
        """Batched (N = 1) robot state of the tracked bodies, as ``TrackingEnv.robot_state``."""
        d, sim = self.data, self.sim
        ids = sim.tracked_bodies
        pos, cvel = d.xpos[ids][None], d.cvel[ids][None]  # (1, K, 3), (1, K, 6)
        com = d.subtree_com[int(sim.model.body_rootid[sim.root_body])]
        ang = cvel[:, :, :3]
        lin = cvel[:, :, 3:] + cross(ang, pos - com)
        return KinematicState(pos, d.xquat[ids][None], lin, ang,
                              d.qpos[sim.qpos_adr][None], d.qvel[sim.dof_adr][None])

    def _fall(self, state: KinematicState) -> str:
        a = self.sim.anchor_index
        if not (np.all(np.isfinite(self.data.qpos)) and np.all(np.isfinite(self.data.qvel))):
            return "unstable"
        if state.body_pos[0, a, 2] < self.fall_z:
            return "anchor_height"
        if -float(projected_gravity_z(state.body_quat[0, a])) < self.min_cos_tilt:
            return "tilt"
        return "ok"

    def run(self, tokens: np.ndarray) -> TokenRollout:
        """Execute ``tokens`` ``(S, N)`` from the standing pose; stop at the first fall."""
        ids_all = np.asarray(tokens, np.int64)
        if ids_all.ndim != 2 or ids_all.shape[1] != self.policy.num_codebooks or not len(ids_all):
            raise ValueError(f"tokens must have shape (S >= 1, {self.policy.num_codebooks}), "
                             f"got {ids_all.shape}")
        sim, m, d, spt = self.sim, self.sim.model, self.data, self.policy.steps_per_token
        self._reset()
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_comVel(m, d)
        planned = len(ids_all) * spt
        last = np.zeros((1, sim.num_joints))
        rec: dict[str, list] = {k: [] for k in ("body_pos", "body_quat", "joint_pos", "joint_vel",
                                                "joint_target", "joint_torque", "qpos",
                                                "tracked")}
        reason, steps = "ok", 0
        self._log(rec)
        for t in range(planned):
            state = self._state()
            prop = obs_terms.proprioception(state, sim.root_index, last)  # (1, 6 + 3 nj)
            pos, phase = token_at(np.array([t]), spt, np.array([len(ids_all)]))
            ids = token_window(ids_all, pos, self.policy.lookahead)  # (1, W·N)
            a = self.policy.act(prop, ids, phase)  # (1, nj)
            target = sim.nominal_q + sim.action_scale * a[0]
            pd_step(m, d, target, sim.decimation)
            last, steps = a, steps + 1
            rec["joint_target"].append(target)
            self._log(rec)
            reason = self._fall(self._state())
            if reason != "ok":
                break
        rec["joint_target"].append(np.full(sim.num_joints, np.nan))
        arr = {k: np.asarray(v) for k, v in rec.items()}
        qpos, tracked = arr.pop("qpos"), arr.pop("tracked")
        record = EpisodeRecord(time=np.arange(len(qpos)) * sim.control_dt, ref_qpos=qpos, **arr)
        return TokenRollout(qpos, tracked, reason != "ok", reason, steps, planned,
                            sim.control_dt, record)

    def _log(self, rec: dict) -> None:
        d, sim = self.data, self.sim
        rec["body_pos"].append(d.xpos[1:].copy())
        rec["body_quat"].append(d.xquat[1:].copy())
        rec["joint_pos"].append(d.qpos[sim.qpos_adr].copy())
        rec["joint_vel"].append(d.qvel[sim.dof_adr].copy())
        rec["joint_torque"].append(d.actuator_force.copy())
        rec["qpos"].append(d.qpos.copy())
        rec["tracked"].append(d.xpos[sim.tracked_bodies].copy())


def rest_pose(first_frames: np.ndarray) -> np.ndarray:
    """The start pose of the run-time path from the first frames ``(C, nq)`` of the training
    clips: at the origin (x = y = 0), heading 0, the mean root height, the mean of the root
    orientations with their heading removed (hemisphere-aligned, renormalised; the clips'
    pitch and roll are a few degrees), the mean joint angles. Every clip's motion begins from
    its own first frame; this is the pose they share, where the nominal (menagerie home) pose
    bends the G1's hips and knees 0.25 rad more than the default data's clips do."""
    q = np.asarray(first_frames, np.float64)
    if q.ndim != 2 or not len(q) or q.shape[1] < 7:
        raise ValueError(f"first frames must be (C >= 1, nq), got {q.shape}")
    tilt = quat_mul(quat_conj(yaw_quat(q[:, 3:7])), q[:, 3:7])  # (C, 4) heading removed
    tilt *= np.where(tilt[:, :1] < 0, -1.0, 1.0)
    out = q.mean(0)
    out[:2] = 0.0
    mean = tilt.mean(0)
    out[3:7] = mean / np.linalg.norm(mean)
    return out


def tracking_errors(sim: SimModel, tracked_pos: np.ndarray, ref_qpos: np.ndarray
                    ) -> tuple[float, float]:
    """Post-hoc errors of an execution against a reference qpos, from one forward-kinematics
    pass over the reference (evaluation only: the execution itself never saw it).

    ``tracked_pos`` ``(S, K, 3)`` from :class:`TokenRollout`; ``ref_qpos`` ``(T, nq)`` at the
    same rate; compared over the first ``min(S, T)`` states.

    Returns:
        Root-relative MPJPE (mm) over the tracked bodies, and the largest end-effector height
        error ``max_t max_e |z_e(t) − ẑ_e(t)|`` (m, world z, ``sim.end_effector_index``:
        ankles and wrists; the quantity of TrackingEnv's end-effector termination). NaN, NaN
        when either input is empty.
    """
    from lla_tasks.sim.reference import forward_kinematics

    n = min(len(tracked_pos), len(ref_qpos))
    if n == 0:
        return float("nan"), float("nan")
    ref, _ = forward_kinematics(sim, ref_qpos[:n], sim.tracked_bodies)  # (n, K, 3)
    own, r, ee = tracked_pos[:n], sim.root_index, sim.end_effector_index
    rel = (own - own[:, r:r + 1]) - (ref - ref[:, r:r + 1])
    mpjpe_mm = float(1000.0 * np.mean(np.linalg.norm(rel, axis=-1)))
    return mpjpe_mm, float(np.max(np.abs(own[:, ee, 2] - ref[:, ee, 2])))


def root_relative_mpjpe_mm(sim: SimModel, tracked_pos: np.ndarray, ref_qpos: np.ndarray
                           ) -> float:
    """The MPJPE (mm) of :func:`tracking_errors`."""
    return tracking_errors(sim, tracked_pos, ref_qpos)[0]
