"""The teacher stage end to end on a tiny budget, and the simulator benchmark's figures."""

from __future__ import annotations

import json

import numpy as np
import pytest

from lla_tasks.config import from_mapping, load_params
from lla_tasks.errors import ConfigError
from lla_tasks.sim.bench import bench_sim
from lla_tasks.sim.config import FilterConfig, SimConfig, TeacherConfig
from lla_tasks.sim.model import build_sim_model
from lla_tasks.sim.reference import arm_wave_qpos, standing_qpos
from lla_tasks.stages import filter as filter_stage
from lla_tasks.stages import teacher as teacher_stage


@pytest.fixture(scope="module")
def retarget_dir(tmp_path_factory, menagerie_root):
    root = tmp_path_factory.mktemp("retarget")
    sim = build_sim_model(SimConfig())
    qdir = root / "unitree_g1" / "qpos"
    qdir.mkdir(parents=True)
    np.save(qdir / "stand.npy", standing_qpos(sim, 1.5))
    np.save(qdir / "wave.npy", arm_wave_qpos(sim, 1.5))
    return root


@pytest.mark.slow
def test_teacher_stage_writes_policy_curves_and_report(retarget_dir, tmp_path) -> None:
    """``run`` trains, evaluates teacher vs PD replay and writes policy, curves, config, report;
    the filter stage then rolls the teacher out on every clip."""
    cfg = from_mapping(TeacherConfig, {
        "retarget_dir": str(retarget_dir), "out_dir": str(tmp_path / "models"), "num_envs": 4,
        "num_steps_per_env": 8, "iterations": 2, "save_interval": 1, "eval_episodes": 2,
        "ppo": {"actor_hidden": [32], "critic_hidden": [32]}})
    report = teacher_stage.run(cfg)
    out = tmp_path / "models" / "unitree_g1"
    for name in ("policy.pt", "curves.csv", "config.yaml", "report.json",
                 "checkpoints/model_2.pt"):
        assert (out / name).is_file(), name
    ev = json.loads((out / "report.json").read_text())["evaluation"]
    assert set(ev) >= {"teacher", "pd_replay"}
    assert ev["teacher"]["randomized"]["episodes"] == 2
    assert report["clips"] == 2
    fcfg = from_mapping(FilterConfig, {"retarget_dir": str(retarget_dir),
                                       "teacher_dir": str(tmp_path / "models"),
                                       "out_dir": str(tmp_path / "filter"), "log_rollouts": 1})
    freport = filter_stage.run(fcfg)
    assert freport["clips"] == 2 and freport["rollout_logs"] == ["stand.mcap"]


def test_teacher_stage_fails_fast_without_clips(tmp_path) -> None:
    """No retargeted clips: a ConfigError naming the folder, before any model is built."""
    cfg = from_mapping(TeacherConfig, {"retarget_dir": str(tmp_path)})
    with pytest.raises(ConfigError, match="no retargeted clips"):
        teacher_stage.run(cfg)


def test_bench_reports_physics_share_ratio(menagerie_root) -> None:
    """``bench_sim`` reports env steps/s, raw mj_step/s and their ratio for batch and single."""
    r = bench_sim(repeats=1, num_envs=2, steps=3)
    assert r["env_steps_per_s"] > 0 and r["raw_mj_step_per_s"] > 0
    assert 0 < r["ratio"] <= 1.5 and 0 < r["single"]["ratio"]["median"] <= 1.5


def test_default_configs_validate() -> None:
    """Default configs build, and invalid values name the key and the allowed range."""
    assert TeacherConfig().sim.control_dt == pytest.approx(0.02)
    with pytest.raises(ConfigError, match="uniform_ratio"):
        from_mapping(TeacherConfig, {"sampling": {"uniform_ratio": 2.0}})
    with pytest.raises(ConfigError, match="must equal"):
        from_mapping(TeacherConfig, {"robot": "booster_t1"})


def test_repository_params_blocks_validate() -> None:
    """The teacher and filter blocks of params.yaml (when present) build valid configs."""
    from pathlib import Path

    params = load_params(Path(__file__).resolve().parents[1] / "params.yaml")
    if "teacher" not in params:
        pytest.skip("params.yaml has no teacher block yet")
    from_mapping(TeacherConfig, params["teacher"], "teacher")
    from_mapping(FilterConfig, params.get("filter", {}), "filter")
