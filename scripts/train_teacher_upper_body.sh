#!/usr/bin/env bash
# Acceptance run of the PPO teacher on real clips, on the 2-core CPU machine (<= 45 min):
#   1. ingest the DeepMimic + CMU BVH clips of ../shared/mocap and retarget them to the G1;
#   2. train one teacher on the upper-body clips (DeepMimic punch, dance_b)
#      for MINUTES of wall clock (WORKERS simulator processes, default 2,
#      ENVS environments in all, default 128; PPO on one torch thread);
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

OUT="$OUT" MINUTES="$MINUTES" "$PY" scripts/teacher_upper_body.py
