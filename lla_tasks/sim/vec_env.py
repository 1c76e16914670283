"""N tracking environments across worker processes, with the in-process env's interface.

``make_env(spec, num_envs, workers)`` returns a :class:`~lla_tasks.sim.env.TrackingEnv`
when ``workers == 1`` and a :class:`SubprocVecEnv` otherwise. The subprocess version splits
the N environments into contiguous slices, one per worker; each worker runs a
``TrackingEnv`` for its slice (with ``env_offset`` = the slice start, so every environment
keeps its own random stream and a run is identical whatever the number of workers). Actions
and every :class:`~lla_tasks.sim.env.StepOutput` field travel through shared memory; pipes
carry only the commands (``step``, ``reset``, ``weights``, ``close``).

Workers start with the ``spawn`` method (no inherited torch or OpenMP state) and import only
numpy and MuJoCo.
"""

from __future__ import annotations

import multiprocessing as mp
from dataclasses import dataclass
from multiprocessing.connection import Connection
from multiprocessing.shared_memory import SharedMemory
from typing import Any

import numpy as np

from lla_tasks.sim.config import SimConfig
from lla_tasks.sim.env import StepOutput, TrackingEnv
from lla_tasks.sim.rewards import TERM_NAMES

__all__ = ["EnvSpec", "SubprocVecEnv", "make_env", "build_env"]


@dataclass(frozen=True)
class EnvSpec:
    """Everything needed to build the environments in any process (picklable)."""

    sim: SimConfig
    """Simulator settings."""
    clips: tuple[tuple[str, np.ndarray], ...]
    """``(clip_id, (T, nq) qpos at the control rate)`` per clip."""
    seed: int = 0
    """Base seed (per-environment streams)."""
    bin_seconds: float = 1.0
    """Sampling bin length (s)."""
    auto_reset: bool = True
    """Reset finished environments inside ``step``."""


def build_env(spec: EnvSpec, num_envs: int, env_offset: int = 0) -> TrackingEnv:
    """An in-process ``TrackingEnv`` for environments ``env_offset … env_offset + num_envs − 1``."""
    from lla_tasks.sim.model import build_sim_model
    from lla_tasks.sim.reference import ReferenceMotion

    sim = build_sim_model(spec.sim)
    fps = 1.0 / sim.control_dt
    refs = [ReferenceMotion.from_qpos(sim, q, fps, cid) for cid, q in spec.clips]
    return TrackingEnv(sim, spec.sim, refs, num_envs, spec.seed, env_offset, spec.auto_reset,
                       spec.bin_seconds)


def make_env(spec: EnvSpec, num_envs: int, workers: int = 1) -> TrackingEnv | SubprocVecEnv:
    """In-process env for one worker, else a subprocess vectorised env."""
    if workers <= 1:
        return build_env(spec, num_envs)
    return SubprocVecEnv(spec, num_envs, workers)


def _layout(num_envs: int, num_actions: int, dims: dict[str, int]) -> dict[str, tuple]:
    """Shape and dtype of every shared buffer."""
    n = num_envs
    return {
        "actions": ((n, num_actions), np.float64),
        "policy": ((n, dims["policy"]), np.float32),
        "critic": ((n, dims["critic"]), np.float32),
        "reward": ((n,), np.float32),
        "terminated": ((n,), np.bool_),
        "truncated": ((n,), np.bool_),
        "reason": ((n,), np.int32),
        "terms": ((n, len(TERM_NAMES)), np.float32),
        "clip": ((n,), np.int32),
        "frame": ((n,), np.int32),
        "bin": ((n,), np.int32),
        "episode_length": ((n,), np.int32),
        "mpjpe": ((n,), np.float32),
    }


def _attach(names: dict[str, str], layout: dict[str, tuple]
            ) -> tuple[list[SharedMemory], dict[str, np.ndarray]]:
    shms, arrays = [], {}
    for key, (shape, dtype) in layout.items():
        shm = SharedMemory(name=names[key])
        shms.append(shm)
        arrays[key] = np.ndarray(shape, dtype=dtype, buffer=shm.buf)
    return shms, arrays


def _worker(conn: Connection, spec: EnvSpec, lo: int, hi: int, names: dict[str, str],
            layout: dict[str, tuple]) -> None:
    """Worker loop: own the environments ``lo … hi − 1`` and serve commands."""
    env = build_env(spec, hi - lo, env_offset=lo)
    shms, arr = _attach(names, layout)
    try:
        while True:
            cmd, payload = conn.recv()
            if cmd == "step":
                out = env.step(arr["actions"][lo:hi])
                for key in StepOutput.field_names():
                    arr[key][lo:hi] = getattr(out, key)
            elif cmd == "reset":
                obs = env.reset()
                arr["policy"][lo:hi] = obs["policy"]
                arr["critic"][lo:hi] = obs["critic"]
            elif cmd == "weights":
                env.set_sampling_weights(payload)
            elif cmd == "close":
                break
            conn.send(True)
    finally:
        del arr
        for shm in shms:
            shm.close()
        conn.close()


class SubprocVecEnv:
    """``TrackingEnv``'s stepping interface over worker processes (see the module docstring).

    Metadata (dimensions, reference library, time limit) comes from a one-environment probe
    built in this process.
    """

    def __init__(self, spec: EnvSpec, num_envs: int, workers: int) -> None:
        probe = build_env(spec, 1)
        self.num_envs, self.num_actions = num_envs, probe.num_actions
        self.obs_dims, self.lib, self.sim = probe.obs_dims, probe.lib, probe.sim
        self.max_episode_length, self.dt = probe.max_episode_length, probe.dt
        layout = _layout(num_envs, self.num_actions, self.obs_dims)
        self._shms: list[SharedMemory] = []
        self._arr: dict[str, np.ndarray] = {}
        for key, (shape, dtype) in layout.items():
            nbytes = max(1, int(np.prod(shape)) * np.dtype(dtype).itemsize)
            shm = SharedMemory(create=True, size=nbytes)
            self._shms.append(shm)
            self._arr[key] = np.ndarray(shape, dtype=dtype, buffer=shm.buf)
        names = {k: s.name for k, s in zip(layout, self._shms, strict=True)}
        bounds = np.linspace(0, num_envs, workers + 1).astype(int)
        ctx = mp.get_context("spawn")
        self._conns: list[Connection] = []
        self._procs: list[Any] = []
        for w in range(workers):
            parent, child = ctx.Pipe()
            p = ctx.Process(target=_worker, daemon=True,
                            args=(child, spec, int(bounds[w]), int(bounds[w + 1]), names, layout))
            p.start()
            child.close()
            self._conns.append(parent)
            self._procs.append(p)
        self._closed = False

    def _broadcast(self, cmd: str, payload: Any = None) -> None:
        for c in self._conns:
            c.send((cmd, payload))
        for c in self._conns:
            c.recv()

    def reset(self) -> dict[str, np.ndarray]:
        """Reset every environment; observations (copies)."""
        self._broadcast("reset")
        return {"policy": self._arr["policy"].copy(), "critic": self._arr["critic"].copy()}

    def step(self, actions: np.ndarray) -> StepOutput:
        """One control step of every environment (the outputs are copies)."""
        self._arr["actions"][:] = np.asarray(actions, dtype=np.float64).reshape(
            self.num_envs, self.num_actions)
        self._broadcast("step")
        return StepOutput(**{k: self._arr[k].copy() for k in StepOutput.field_names()})

    def set_sampling_weights(self, weights: np.ndarray) -> None:
        """Send the bin probabilities to every worker."""
        self._broadcast("weights", np.asarray(weights, dtype=np.float64))

    def close(self) -> None:
        """Stop the workers and free the shared memory."""
        if self._closed:
            return
        self._closed = True
        for c in self._conns:
            try:
                c.send(("close", None))
            except (BrokenPipeError, OSError):
                pass
        for p in self._procs:
            p.join(timeout=10)
            if p.is_alive():
                p.terminate()
        self._arr.clear()
        for shm in self._shms:
            shm.close()
            shm.unlink()

    def __del__(self) -> None:
        try:
            self.close()
        except Exception:  # noqa: BLE001 - best effort at interpreter exit
            pass
