#!/usr/bin/env bash
# Acceptance run of the PPO teacher on real clips, on the 2-core CPU machine (<= 45 min):
#   1. ingest the DeepMimic + CMU BVH clips of ../shared/mocap and retarget them to the G1;
#   2. train one teacher on the upper-body clips (DeepMimic punch, dance_b) plus a walking clip
#      (DeepMimic walk) for MINUTES of wall clock (one process, one torch thread);
#   3. evaluate teacher vs open-loop PD replay: 100 randomised episodes (domain randomisation
#      as trained + reset noise) on the upper-body clips, MPJPE threshold 60 mm, and the walking
#      clips (DeepMimic walk, CMU 12_01 walk, CMU 16_27 turn) the same way;
#   4. write OUT/summary.json (curves' start/end, evaluation) and print it.
#
#   scripts/train_teacher_upper_body.sh [OUT]      OUT defaults to /tmp/lla_upper_body
#   MINUTES=38 PY=.venv/bin/python scripts/train_teacher_upper_body.sh
#
# Rerunning resumes training from the newest checkpoint (teacher.resume: true).
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-/tmp/lla_upper_body}
SHARED=${LLA_SHARED_ROOT:-$(cd .. && pwd)/shared}
export MENAGERIE_ROOT=${MENAGERIE_ROOT:-$SHARED/menagerie}
PY=${PY:-.venv/bin/python}
LLA=${LLA:-.venv/bin/lla}
MINUTES=${MINUTES:-38}
mkdir -p "$OUT"

if [ ! -f "$OUT/retarget/unitree_g1/quality.parquet" ]; then
  "$LLA" ingest --set ingest.out_dir="$OUT/ingest" --set ingest.synthetic.enabled=false \
    --set ingest.deepmimic.enabled=true --set "ingest.deepmimic.paths=[$SHARED/mocap/deepmimic]" \
    --set ingest.bvh.enabled=true --set "ingest.bvh.paths=[$SHARED/mocap/cmu_bvh]"
  "$LLA" retarget --set retarget.ingest_dir="$OUT/ingest" --set retarget.out_dir="$OUT/retarget" \
    --set retarget.report_md="$OUT/retarget.md" --set "retarget.robots=[unitree_g1]"
fi

OUT="$OUT" MINUTES="$MINUTES" "$PY" - <<'EOF'
import csv, json, logging, os
from pathlib import Path

import numpy as np

from lla_tasks.config import from_mapping, to_mapping
from lla_tasks.io.atomic import atomic_write_json
from lla_tasks.sim.config import TeacherConfig
from lla_tasks.sim.model import build_sim_model
from lla_tasks.sim.reference import load_reference
from lla_tasks.sim.teacher import load_policy
from lla_tasks.stages import teacher as teacher_stage

logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
out, minutes = Path(os.environ["OUT"]), float(os.environ["MINUTES"])
upper, walking = ["dm_punch", "dm_dance_b"], ["dm_walk", "bvh_12_01", "bvh_16_27"]
cfg = from_mapping(TeacherConfig, {
    "retarget_dir": str(out / "retarget"), "out_dir": str(out / "teacher"),
    "clips": [*upper, "dm_walk"], "num_envs": 64, "num_steps_per_env": 24,
    "iterations": 100000, "max_minutes": minutes, "save_interval": 50, "eval_episodes": 0,
    "warm_start_steps": 50,
    "ppo": {"actor_hidden": [256, 128, 64], "critic_hidden": [256, 128, 64], "init_std": 0.3},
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
summary["curves"] = {key: {"first_10": window(rows[:10], key), "last_10": window(rows[-10:], key)}
                     for key in ("mean_episode_length", "tracking_reward", "mpjpe_mm",
                                 "failure_rate", "mean_episode_return")}
atomic_write_json(out / "summary.json", summary)
brief = {name: {ctrl: summary[name][ctrl]["randomized"] for ctrl in ("teacher", "pd_replay")}
         for name in ("upper_body", "walking")}
print(json.dumps({"curves": summary["curves"], "train": summary["train"], **brief}, indent=1,
                 default=str))
EOF
