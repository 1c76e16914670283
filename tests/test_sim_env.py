"""The batched tracking environment: RSI, stepping, terminations, randomisation, workers."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from lla_tasks.sim.config import PDConfig, RandomizationConfig, SimConfig
from lla_tasks.sim.env import TrackingEnv
from lla_tasks.sim.model import build_sim_model
from lla_tasks.sim.reference import ReferenceMotion, arm_wave_qpos, falling_qpos, standing_qpos
from lla_tasks.sim.vec_env import EnvSpec, make_env

NO_DR = SimConfig(randomization=RandomizationConfig(enabled=False))
STIFF = dataclasses.replace(NO_DR, pd=PDConfig(natural_frequency_hz=30.0, damping_ratio=1.0))


@pytest.fixture(scope="module")
def sim(menagerie_root):
    return build_sim_model(NO_DR)


@pytest.fixture(scope="module")
def refs(sim):
    return [ReferenceMotion.from_qpos(sim, standing_qpos(sim, 3.0), 50.0, "stand"),
            ReferenceMotion.from_qpos(sim, arm_wave_qpos(sim, 3.0), 50.0, "wave")]


def test_reset_places_robot_on_reference_frame(sim, refs) -> None:
    """RSI without noise puts qpos and qvel exactly at the chosen reference frame."""
    env = TrackingEnv(sim, NO_DR, refs, 2, seed=0)
    env.reset_envs([0, 1], clips=[1, 1], frames=[0, 40], noise=False)
    np.testing.assert_allclose(env.qpos[1], refs[1].qpos[40], atol=1e-12)
    np.testing.assert_allclose(env.qvel[1], refs[1].qvel(40), atol=1e-12)
    assert env.frame.tolist() == [0, 40]


def test_observation_groups_have_paper_widths(sim, refs) -> None:
    """policy = s_t (6 + 3·29) ‖ g_t (2·29 + 9) = 160 wide; critic adds 1 + 6·14 terms."""
    env = TrackingEnv(sim, NO_DR, refs, 3, seed=0)
    obs = env.reset()
    assert obs["policy"].shape == (3, 160) and obs["critic"].shape == (3, 85)
    assert obs["policy"].dtype == np.float32


def test_step_advances_reference_and_rewards_tracking(sim, refs) -> None:
    """A step moves every environment one reference frame on and pays a positive reward."""
    env = TrackingEnv(sim, NO_DR, refs, 4, seed=1)
    env.reset()
    start = env.frame.copy()
    out = env.step(np.zeros((4, env.num_actions)))
    alive = ~(out.terminated | out.truncated)
    assert np.all(out.frame[alive] == start[alive] + 1)
    assert np.all(out.reward > 0)


def test_falling_reference_terminates_an_upright_robot(menagerie_root) -> None:
    """A stiff-PD robot held upright cannot follow a reference tipping 90°: the episode fails."""
    sim = build_sim_model(STIFF)
    ref = ReferenceMotion.from_qpos(sim, falling_qpos(sim), 50.0, "fall")
    env = TrackingEnv(sim, STIFF, [ref], 1, seed=0, auto_reset=False)
    env.reset_envs([0], clips=[0], frames=[0], noise=False)
    for _ in range(ref.num_frames - 1):
        out = env.step(np.zeros((1, env.num_actions)))
        if out.terminated[0] or out.truncated[0]:
            break
    assert out.terminated[0] and out.reason[0] != 0
    assert out.frame[0] < ref.num_frames - 1


def test_episode_times_out_at_clip_end(menagerie_root) -> None:
    """Standing still with stiff PD reaches the clip's last frame as a time-out, not a failure."""
    sim = build_sim_model(STIFF)
    ref = ReferenceMotion.from_qpos(sim, standing_qpos(sim, 1.0), 50.0, "stand")
    env = TrackingEnv(sim, STIFF, [ref], 1, seed=0, auto_reset=False)
    env.reset_envs([0], clips=[0], frames=[0], noise=False)
    for _ in range(ref.num_frames - 1):
        out = env.step(np.zeros((1, env.num_actions)))
    assert out.truncated[0] and not out.terminated[0]


def test_randomization_resamples_friction_and_mass(sim, refs) -> None:
    """With randomisation on, each environment gets its own friction and body masses."""
    cfg = SimConfig()
    env = TrackingEnv(sim, cfg, refs, 2, seed=0)
    env.reset()
    f = env.geom_friction[:, 0]
    assert f[0] != f[1] and all(0.3 <= x <= 1.6 for x in f)
    assert not np.allclose(env.body_mass[0], sim.model.body_mass)
    assert not np.allclose(env.body_mass[0], env.body_mass[1])
    env.step(np.zeros((2, env.num_actions)))  # the last environment stepped owns the model
    assert env.models[1].geom_friction[0, 0] == pytest.approx(f[1])
    np.testing.assert_allclose(env.models[1].body_mass, env.body_mass[1])
    assert sim.model.geom_friction[0, 0] == pytest.approx(1.0)  # the shared model is untouched


def test_same_seed_same_episodes(sim, refs) -> None:
    """Two environments built with one seed produce identical rewards under the same actions."""
    def run() -> np.ndarray:
        env = TrackingEnv(sim, SimConfig(), refs, 3, seed=7)
        env.reset()
        rng = np.random.default_rng(0)
        return np.stack([env.step(0.3 * rng.normal(size=(3, 29))).reward for _ in range(20)])

    np.testing.assert_array_equal(run(), run())


def test_worker_processes_reproduce_in_process_run(sim) -> None:
    """Two worker processes give bit-identical observations and rewards to one process."""
    clips = (("stand", standing_qpos(sim, 2.0)), ("wave", arm_wave_qpos(sim, 2.0)))
    spec = EnvSpec(SimConfig(), clips, seed=3)
    runs = []
    for workers in (1, 2):
        env = make_env(spec, 4, workers)
        try:
            first = env.reset()["policy"]
            rng = np.random.default_rng(0)
            rewards = [env.step(0.3 * rng.normal(size=(4, 29))).reward for _ in range(15)]
            runs.append((first, np.stack(rewards)))
        finally:
            env.close()
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])


@pytest.mark.parametrize("frequency_hz, stands", [(10.0, False), (20.0, False), (None, True)])
def test_default_pd_stiffness_holds_the_standing_pose_open_loop(menagerie_root, frequency_hz,
                                                                stands) -> None:
    """Open-loop PD replay of a 4 s standing clip: the default natural frequency (40 Hz) keeps
    the G1 up with the pelvis within 5 cm of where it started; BeyondMimic's 10 Hz and the
    former 20 Hz tip it over (ankle servos softer than gravity's m·g·h) within the clip."""
    from lla_tasks.sim.rollout import PDReplay, rollout_clips

    pd = PDConfig() if frequency_hz is None else PDConfig(natural_frequency_hz=frequency_hz)
    cfg = dataclasses.replace(NO_DR, pd=pd)
    model = build_sim_model(cfg)
    ref = ReferenceMotion.from_qpos(model, standing_qpos(model, 4.0), 50.0, "stand")
    res = rollout_clips(model, cfg, [ref], PDReplay(), 100.0, record=["stand"])[0]
    drift = np.linalg.norm(res.record.qpos[-1, :2] - res.record.qpos[0, :2])
    if stands:
        assert res.success and res.steps == ref.num_frames - 1 and drift < 0.05
    else:
        assert not res.success and res.steps < ref.num_frames - 1


def test_rollout_keeps_records_of_the_first_episodes_asked_for(menagerie_root) -> None:
    """``record_episodes`` keeps the records of that many randomised episodes of a recorded
    clip, in episode order, each its own episode (the noise differs), and no more."""
    from lla_tasks.sim.rollout import PDReplay, rollout_clips

    model = build_sim_model(NO_DR)
    ref = ReferenceMotion.from_qpos(model, standing_qpos(model, 0.4), 50.0, "stand")
    res = rollout_clips(model, NO_DR, [ref], PDReplay(), 100.0, episodes=3, randomize=True,
                        record=["stand"], record_episodes=2)
    assert [r.episode for r in res] == [0, 1, 2]
    assert res[0].record is not None and res[1].record is not None and res[2].record is None
    assert not np.array_equal(res[0].record.qpos[0], res[1].record.qpos[0])
    default = rollout_clips(model, NO_DR, [ref], PDReplay(), 100.0, episodes=2, record=["stand"])
    assert default[0].record is not None and default[1].record is None
