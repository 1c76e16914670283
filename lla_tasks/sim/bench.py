"""``lla bench sim``: environment throughput against raw ``mj_step`` on the same model.

Each repeat resets N environments on a standing reference, snapshots every ``MjData``, times
``steps`` control steps of ``TrackingEnv.step`` (zero actions: PD on the nominal pose), then
restores the snapshots and times the bare physics of the same work — ``mj_step(nstep =
decimation)`` on the same N models and data, same targets, no observations, rewards or
resets. Both phases start from identical states in the same process, so their ratio

    ratio = env steps/s × decimation / raw mj_step/s

is the share of the time spent in physics (1.0 = no overhead). Medians over repeats, with
the range; the machine is shared and noisy, so compare ratios rather than absolute rates.
"""

from __future__ import annotations

import statistics
import time
from argparse import Namespace

import mujoco
import numpy as np

from lla_tasks.sim.config import SimConfig
from lla_tasks.sim.env import TrackingEnv
from lla_tasks.sim.model import build_sim_model
from lla_tasks.sim.reference import ReferenceMotion, arm_wave_qpos

__all__ = ["bench_sim", "bench_sim_from_args"]

_STATE = mujoco.mjtState.mjSTATE_INTEGRATION


def _snapshot(env: TrackingEnv) -> list[np.ndarray]:
    out = []
    for m, d in zip(env.models, env.datas, strict=True):
        s = np.empty(mujoco.mj_stateSize(m, _STATE))
        mujoco.mj_getState(m, d, s, _STATE)
        out.append(s)
    return out


def _restore(env: TrackingEnv, states: list[np.ndarray]) -> None:
    for m, d, s in zip(env.models, env.datas, states, strict=True):
        mujoco.mj_setState(m, d, s, _STATE)
        mujoco.mj_forward(m, d)


def _pair(env: TrackingEnv, steps: int) -> tuple[float, float]:
    """(env steps/s, raw mj_step/s) from the same starting states."""
    env.reset()
    states = _snapshot(env)
    actions = np.zeros((env.num_envs, env.num_actions))
    t0 = time.perf_counter()
    for _ in range(steps):
        env.step(actions)
    env_rate = env.num_envs * steps / (time.perf_counter() - t0)
    _restore(env, states)
    nstep, target = env.sim.decimation, env.sim.nominal_q
    t0 = time.perf_counter()
    for _ in range(steps):
        for m, d in zip(env.models, env.datas, strict=True):
            d.ctrl[:] = target
            mujoco.mj_step(m, d, nstep=nstep)
    raw_rate = env.num_envs * steps * nstep / (time.perf_counter() - t0)
    return env_rate, raw_rate


def _stats(values: list[float]) -> dict:
    return {"median": statistics.median(values), "min": min(values), "max": max(values)}


def bench_sim(robot: str = "unitree_g1", repeats: int = 5, num_envs: int = 32,
              steps: int = 25) -> dict:
    """Environment steps/s per process and the physics-share ratio (see the module docstring).

    Args:
        robot: Registered robot name.
        repeats: Paired measurements (median reported).
        num_envs: Environments stepped by the process (also measured with 1).
        steps: Control steps per measurement (0.5 s of motion at 50 Hz: before a PD-only robot
            falls, so both phases see the same contacts).
    """
    cfg = SimConfig(robot=robot)
    sim = build_sim_model(cfg)
    refs = [ReferenceMotion.from_qpos(sim, arm_wave_qpos(sim, 6.0), 1.0 / sim.control_dt, "wave")]
    result: dict = {"robot": robot, "physics_dt": cfg.physics_dt, "decimation": cfg.decimation,
                    "repeats": repeats, "steps_per_measurement": steps}
    for label, n in (("batch", num_envs), ("single", 1)):
        env = TrackingEnv(sim, cfg, refs, n, seed=0)
        pairs = [_pair(env, steps) for _ in range(max(1, repeats))]
        env_rates = [p[0] for p in pairs]
        raw_rates = [p[1] for p in pairs]
        ratios = [e * cfg.decimation / r for e, r in pairs]
        result[label] = {"num_envs": n, "env_steps_per_s": _stats(env_rates),
                         "raw_mj_step_per_s": _stats(raw_rates), "ratio": _stats(ratios)}
    result["env_steps_per_s"] = result["batch"]["env_steps_per_s"]["median"]
    result["raw_mj_step_per_s"] = result["batch"]["raw_mj_step_per_s"]["median"]
    result["ratio"] = result["batch"]["ratio"]["median"]
    result["ratio_ok"] = result["ratio"] >= 0.7
    return result


def bench_sim_from_args(args: Namespace) -> dict:
    """``lla bench sim`` entry (``--robot``, ``--repeats``)."""
    return bench_sim(robot=getattr(args, "robot", "unitree_g1"),
                     repeats=getattr(args, "repeats", 5))
