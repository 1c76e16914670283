"""The per-frame mink IK loop (the hot path of the retarget stage).

Everything is built once per clip and robot (:class:`ClipIK`): one ``mink.FrameTask`` per
body-map entry with a positive cost, a ``PostureTask`` towards the nominal pose (cost per DoF:
:func:`posture_costs`), a
``ConfigurationLimit`` (joint ranges, never exceeded: each step is bounded by the distance to
the limit) and a ``VelocityLimit`` (``velocity_limit`` rad/s per step of ``1 / fps`` s). Per frame
only the task targets are rewritten in place, and each frame starts from the previous frame's
solution (warm start), so one or two QP solves per frame suffice at mocap rates; a frame stops
iterating once its largest joint step is below ``tolerance``. The first frame starts from the
nominal pose turned to the human's heading and iterates longer without the velocity limit.

Targets are world-frame (Z-up, metres) positions and unit quaternions ``(w, x, y, z)``.
"""

from __future__ import annotations

import logging
import re
from collections.abc import Sequence

import mink
import mujoco
import numpy as np

from lla_tasks.errors import LlaError
from lla_tasks.retarget.config import IKConfig
from lla_tasks.robots.registry import BodyTarget, hinge_joint_names

__all__ = ["IKFailedError", "ClipIK", "posture_costs"]

log = logging.getLogger(__name__)


class IKFailedError(LlaError):
    """The QP of some frame had no solution (or produced non-finite values)."""

    def __init__(self, frame: int, detail: str) -> None:
        self.frame = frame
        self.detail = detail
        super().__init__(f"IK failed at frame {frame}: {detail}")


def posture_costs(model: mujoco.MjModel, cfg: IKConfig) -> np.ndarray:
    """``(nv,)`` posture-task cost per DoF: ``cfg.posture_cost`` on every hinge, or the cost of
    the first ``cfg.joint_posture_costs`` pattern its joint name fully matches; 0 on the
    floating base (mink's posture task ignores it anyway). One config serves every robot, so a
    pattern that matches none of this model's joints is simply unused.
    """
    cost = np.zeros(model.nv)
    for name in hinge_joint_names(model):
        dof = model.jnt_dofadr[model.joint(name).id]
        cost[dof] = next((value for pattern, value in cfg.joint_posture_costs.items()
                          if re.fullmatch(pattern, name)), cfg.posture_cost)
    return cost


class ClipIK:
    """mink tasks and limits for one robot, reused across the frames of a clip.

    Args:
        model: Compiled robot model.
        body_map: The spec's correspondences; those with a positive cost become frame tasks.
        nominal: ``(nq,)`` nominal configuration (posture target).
        cfg: IK settings.
        fps: Frame rate of the targets (sets the velocity-limit step ``1 / fps``).
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        body_map: Sequence[BodyTarget],
        nominal: np.ndarray,
        cfg: IKConfig,
        fps: float,
    ) -> None:
        self.model, self.cfg, self.dt = model, cfg, 1.0 / fps
        self.configuration = mink.Configuration(model, q=nominal)
        self.task_rows = np.array([i for i, b in enumerate(body_map) if b.is_task])
        self.frame_tasks = [
            mink.FrameTask(
                body_map[i].body,
                "body",
                position_cost=body_map[i].position_cost,
                orientation_cost=body_map[i].orientation_cost,
                lm_damping=cfg.lm_damping,
            )
            for i in self.task_rows
        ]
        for task in self.frame_tasks:
            task.set_target(mink.SE3.identity())
        # The tasks' own target arrays, overwritten in place every frame.
        self._targets = [task.transform_target_to_world.wxyz_xyz for task in self.frame_tasks]
        tasks: list[mink.Task] = list(self.frame_tasks)
        posture_cost = posture_costs(model, cfg)
        if posture_cost.any():
            posture = mink.PostureTask(model, cost=posture_cost)
            posture.set_target(nominal)
            tasks.append(posture)
        self.tasks = tasks
        joint_limit = mink.ConfigurationLimit(model)
        speed = {name: cfg.velocity_limit for name in hinge_joint_names(model)}
        self.limits_first: list[mink.Limit] = [joint_limit]
        self.limits: list[mink.Limit] = [joint_limit, mink.VelocityLimit(model, speed)]

    def _step(self, limits: list[mink.Limit], frame: int) -> float:
        """One QP solve and integration; returns the largest |Δq| of the step."""
        conf, dt = self.configuration, self.dt
        try:
            vel = mink.solve_ik(
                conf, self.tasks, dt, self.cfg.solver, self.cfg.damping, limits=limits
            )
        except mink.NoSolutionFound as exc:
            raise IKFailedError(frame, str(exc)) from exc
        conf.integrate_inplace(vel, dt)
        return float(np.abs(vel).max()) * dt

    def solve(
        self, pos: np.ndarray, quat: np.ndarray, q_init: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Track per-frame targets.

        Args:
            pos: ``(T, B, 3)`` target positions of all ``B`` body-map entries (world, m).
            quat: ``(T, B, 4)`` target orientations ``(w, x, y, z)`` (world).
            q_init: ``(nq,)`` configuration the first frame starts from.

        Returns:
            ``qpos (T, nq)`` float64 and ``iterations (T,)`` int (QP solves per frame).

        Raises:
            IKFailedError: a QP had no solution or the result is not finite.
        """
        rows = self.task_rows
        wxyz_xyz = np.concatenate([quat[:, rows], pos[:, rows]], axis=-1)  # (T, n_tasks, 7)
        n = len(pos)
        out = np.empty((n, self.model.nq))
        iters = np.zeros(n, dtype=np.int32)
        self.configuration.update(q_init)
        tol, max_it = self.cfg.tolerance, self.cfg.max_iterations
        targets = self._targets
        for t in range(n):
            frame = wxyz_xyz[t]
            for i, arr in enumerate(targets):
                arr[:] = frame[i]
            limits, budget = (
                (self.limits_first, self.cfg.first_frame_iterations)
                if t == 0
                else (self.limits, max_it)
            )
            done = 0
            while done < budget:
                done += 1
                if self._step(limits, t) < tol:
                    break
            iters[t] = done
            out[t] = self.configuration.data.qpos
        if not np.isfinite(out).all():
            raise IKFailedError(int(np.argmax(~np.isfinite(out).all(axis=1))), "non-finite qpos")
        return out, iters
