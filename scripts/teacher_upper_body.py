"""Train the PPO teacher on real upper-body clips and evaluate it against open-loop PD replay
(the issue-4 acceptance run; see scripts/train_teacher_upper_body.sh, which prepares the data).

Environment: OUT (work folder with retarget/), MINUTES (training budget), ENVS, WORKERS.
"""
import csv
import json
import logging
import os
from pathlib import Path

import numpy as np

from lla_tasks.config import from_mapping, to_mapping
from lla_tasks.io.atomic import atomic_write_json
from lla_tasks.sim.config import TeacherConfig
from lla_tasks.sim.model import build_sim_model
from lla_tasks.sim.reference import load_reference
from lla_tasks.sim.teacher import load_policy
from lla_tasks.stages import teacher as teacher_stage


def main() -> None:



    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    out, minutes = Path(os.environ["OUT"]), float(os.environ["MINUTES"])
    upper, walking = ["dm_punch", "dm_dance_b"], ["dm_walk", "bvh_12_01", "bvh_16_27"]
    cfg = from_mapping(TeacherConfig, {
        "retarget_dir": str(out / "retarget"), "out_dir": str(out / "teacher"),
        "clips": upper, "num_envs": int(os.environ.get("ENVS", 128)),
        "workers": int(os.environ.get("WORKERS", 2)), "num_steps_per_env": 24,
        "iterations": 100000, "max_minutes": minutes, "save_interval": 50, "eval_episodes": 0,
        "ppo": {"actor_hidden": [256, 128, 64], "critic_hidden": [256, 128, 64],
                "entropy_coef": float(os.environ.get("ENTROPY", 0.001))},
        # friction, mass and torso-CoM randomisation as BeyondMimic; pushes off on this budget
        "sim": {"randomization": {"enabled": True, "push_lin_vel": 0.0, "push_ang_vel": 0.0}},
    })
    report = teacher_stage.run(cfg)

    policy = load_policy(out / "teacher" / "unitree_g1" / "policy.pt")
    sim = build_sim_model(policy.sim_config)
    qdir = out / "retarget" / "unitree_g1" / "qpos"
    summary = {"config": to_mapping(cfg), "train": {k: report[k] for k in (
        "iterations", "timesteps", "seconds", "warm_start")}}
    for name, clips, episodes in (("upper_body", upper, 100), ("walking", walking, 30)):
        refs = [load_reference(sim, qdir / f"{c}.npy") for c in clips]
        summary[name] = teacher_stage.evaluate(policy, sim, policy.sim_config, refs, 60.0,
                                               episodes, seed=123)

    rows = list(csv.DictReader(open(out / "teacher" / "unitree_g1" / "curves.csv")))
    def window(rs, key):
        vals = [float(r[key]) for r in rs if r[key] not in ("", "nan")]
        return float(np.nanmean(vals)) if vals else None
    summary["curves"] = {key: {"first_10": window(rows[:10], key),
                               "last_10": window(rows[-10:], key)}
                         for key in ("mean_episode_length", "tracking_reward", "mpjpe_mm",
                                     "failure_rate", "mean_episode_return")}
    atomic_write_json(out / "summary.json", summary)
    brief = {name: {ctrl: summary[name][ctrl]["randomized"] for ctrl in ("teacher", "pd_replay")}
             for name in ("upper_body", "walking")}
    print(json.dumps({"curves": summary["curves"], "train": summary["train"], **brief}, indent=1,
                     default=str))


if __name__ == "__main__":
    main()
