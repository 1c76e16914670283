"""PPO teacher through rsl-rl: the VecEnv adapter, checkpoints, resume, sampling, policy export."""

from __future__ import annotations

import csv

import numpy as np
import pytest
import torch

from lla_tasks.config import from_mapping
from lla_tasks.sim.config import SamplingConfig, TeacherConfig
from lla_tasks.sim.env import ReferenceLibrary, TrackingEnv
from lla_tasks.sim.model import build_sim_model
from lla_tasks.sim.reference import ReferenceMotion, arm_wave_qpos, standing_qpos
from lla_tasks.sim.rsl_vecenv import RslVecEnv
from lla_tasks.sim.teacher import AdaptiveSampler, latest_checkpoint, load_policy, train_teacher

TINY = {"num_envs": 4, "num_steps_per_env": 8, "iterations": 4, "save_interval": 2,
        "eval_episodes": 0, "ppo": {"actor_hidden": [32, 32], "critic_hidden": [32, 32],
                                    "num_mini_batches": 2, "num_learning_epochs": 2}}


class KilledError(Exception):
    """Stands in for the process being killed."""


@pytest.fixture(scope="module")
def sim(menagerie_root):
    return build_sim_model(TeacherConfig().sim)


@pytest.fixture(scope="module")
def clips(sim):
    return [("stand", standing_qpos(sim, 2.0)), ("wave", arm_wave_qpos(sim, 2.0))]


def test_vecenv_adapter_speaks_rsl_rl(sim, clips) -> None:
    """The adapter returns TensorDict groups policy/critic, (N,) rewards/dones and time-outs."""
    refs = [ReferenceMotion.from_qpos(sim, q, 50.0, c) for c, q in clips]
    venv = RslVecEnv(TrackingEnv(sim, TeacherConfig().sim, refs, 3, seed=0))
    obs = venv.get_observations()
    assert set(obs.keys()) == {"policy", "critic"} and obs["policy"].shape == (3, 160)
    obs, rew, dones, extras = venv.step(torch.zeros(3, venv.num_actions))
    assert rew.shape == (3,) and dones.shape == (3,) and extras["time_outs"].shape == (3,)
    assert "/reward/body_pos" in extras["log"]


def test_resume_continues_from_last_checkpoint(tmp_path, clips, monkeypatch) -> None:
    """A run killed after iteration 3 (checkpoint at 2) resumes at iteration 2 with the
    checkpoint's exact weights, and the curves hold each iteration once."""
    cfg = from_mapping(TeacherConfig, TINY)

    def kill_at_3(done: int) -> None:
        if done == 3:
            raise KilledError

    with pytest.raises(KilledError):
        train_teacher(cfg, clips, tmp_path, on_iteration=kill_at_3, progress=False)
    ckpt = latest_checkpoint(tmp_path)
    assert ckpt is not None and ckpt.name == "model_2.pt"
    saved = torch.load(ckpt, weights_only=False)

    seen = {}

    def capture(done: int) -> None:
        seen.setdefault("first", done)

    import lla_tasks.sim.teacher as teacher_mod

    original = teacher_mod._load_checkpoint

    def load_and_compare(path, alg, sampler, device):  # the weights right after resuming
        it = original(path, alg, sampler, device)
        seen["weights_equal"] = all(torch.equal(v, saved["actor_state_dict"][k])
                                    for k, v in alg.get_policy().state_dict().items())
        return it

    monkeypatch.setattr(teacher_mod, "_load_checkpoint", load_and_compare)
    result = train_teacher(cfg, clips, tmp_path, on_iteration=capture, progress=False)
    assert result["start_iteration"] == 2 and seen["first"] == 3 and seen["weights_equal"]
    with open(tmp_path / "curves.csv") as fh:
        its = [int(r["iteration"]) for r in csv.DictReader(fh)]
    assert its == [0, 1, 2, 3]
    assert latest_checkpoint(tmp_path).name == "model_4.pt"


def test_exported_policy_matches_training_actor(tmp_path, clips) -> None:
    """policy.pt acts exactly like the final checkpoint's actor (deterministic mean)."""
    cfg = from_mapping(TeacherConfig, {**TINY, "iterations": 2})
    train_teacher(cfg, clips, tmp_path, progress=False)
    a = load_policy(tmp_path / "policy.pt")
    b = load_policy(latest_checkpoint(tmp_path))
    obs = np.random.default_rng(0).normal(size=(5, a.obs_dim))
    np.testing.assert_array_equal(a.act(obs), b.act(obs))
    assert a.sim_config == cfg.sim and a.clip_ids == ["stand", "wave"]


def test_adaptive_sampler_favours_failing_bins(sim, clips) -> None:
    """Failures in one bin raise its probability above uniform, with 10% kept uniform."""
    refs = [ReferenceMotion.from_qpos(sim, q, 50.0, c) for c, q in clips]
    lib = ReferenceLibrary(refs, bin_frames=50)
    sampler = AdaptiveSampler(lib, SamplingConfig(uniform_ratio=0.1, ema_decay=0.5))
    uniform = sampler.weights().copy()
    sampler.record(np.array([1, 1, 1]), np.array([True, True, False]))
    w = sampler.update()
    assert w.sum() == pytest.approx(1.0)
    assert w[1] > w[0] > uniform[0] * 0.1 - 1e-12
    assert w[3] == pytest.approx(0.1 / lib.num_bins)  # an untouched bin of the other clip


def test_reference_skip_actor_starts_at_open_loop_replay(menagerie_root) -> None:
    """A fresh reference-skip actor outputs ≈ (q̂_{t+1} − q_nominal) / scale, the PD-replay
    action computed independently from the environment's reference library."""
    import torch
    from rsl_rl.utils import resolve_class
    from tensordict import TensorDict

    from lla_tasks.config import from_mapping
    from lla_tasks.sim.config import SimConfig, TeacherConfig
    from lla_tasks.sim.env import TrackingEnv
    from lla_tasks.sim.model import build_sim_model
    from lla_tasks.sim.reference import ReferenceMotion, arm_wave_qpos
    from lla_tasks.sim.teacher import actor_class_cfg, actor_skip_kwargs

    sim_cfg = from_mapping(SimConfig, {"randomization": {"enabled": False}})
    sim = build_sim_model(sim_cfg)
    ref = ReferenceMotion.from_qpos(sim, arm_wave_qpos(sim, seconds=2.0), 50.0, "wave")
    env = TrackingEnv(sim, sim_cfg, [ref], 4, seed=0)
    obs = env.reset()
    nxt = np.minimum(env.frame + 1, ref.num_frames - 1)
    replay = (env.lib.joint_pos[nxt] - sim.nominal_q) / sim.action_scale  # (4, nj)
    td = TensorDict({"policy": torch.from_numpy(obs["policy"])}, batch_size=[4])
    cls, kwargs = resolve_class(actor_class_cfg(TeacherConfig().ppo, actor_skip_kwargs(sim)))
    actor = cls(td, {"actor": ["policy"]}, "actor", sim.num_joints, **kwargs)
    with torch.no_grad():
        out = actor(td).numpy()
    scale = np.abs(replay).max()
    assert np.abs(out - replay).max() < 0.05 * scale
    assert np.abs(out).max() > 0.5 * scale  # the replay term dominates, not the MLP
