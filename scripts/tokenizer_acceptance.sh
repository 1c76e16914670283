#!/usr/bin/env bash
# Acceptance run of the motion tokenizer on real clips (2-core CPU machine, ~30 min):
#   1. ingest the embedded synthetic set + the CMU BVH + DeepMimic clips of ../shared/mocap
#      (split by clip with ingest.split_seed) and retarget them to the G1;
#   2. train the dual-branch VQ-VAE with the acceptance settings below (every retargeted clip
#      counts as paired: no filter run);
#   3. print the acceptance table of OUT/reports/tokenizer.md (held-out real clips).
#
#   scripts/tokenizer_acceptance.sh [OUT]        OUT defaults to /tmp/lla_tokenizer
#   CODEBOOKS=4 CODES=256 WIDTH=128 STEPS=2500 scripts/tokenizer_acceptance.sh
#
# Rerunning resumes training from the checkpoint (tokenizer.resume: true).
set -euo pipefail
cd "$(dirname "$0")/.."
OUT=${1:-/tmp/lla_tokenizer}
SHARED=${LLA_SHARED_ROOT:-$(cd .. && pwd)/shared}
export MENAGERIE_ROOT=${MENAGERIE_ROOT:-$SHARED/menagerie}
LLA=${LLA:-.venv/bin/lla}
CODEBOOKS=${CODEBOOKS:-2}
CODES=${CODES:-128}
WIDTH=${WIDTH:-128}
STEPS=${STEPS:-2500}
mkdir -p "$OUT"

if [ ! -f "$OUT/retarget/unitree_g1/quality.parquet" ]; then
  "$LLA" ingest --set ingest.out_dir="$OUT/ingest" \
    --set ingest.deepmimic.enabled=true --set "ingest.deepmimic.paths=[$SHARED/mocap/deepmimic]" \
    --set ingest.bvh.enabled=true --set "ingest.bvh.paths=[$SHARED/mocap/cmu_bvh]"
  "$LLA" retarget --set retarget.ingest_dir="$OUT/ingest" --set retarget.out_dir="$OUT/retarget" \
    --set retarget.report_md="$OUT/retarget.md" --set "retarget.robots=[unitree_g1]"
fi

"$LLA" tokenizer --set tokenizer.ingest_dir="$OUT/ingest" \
  --set tokenizer.retarget_dir="$OUT/retarget" --set tokenizer.filter_dir="$OUT/no_filter" \
  --set tokenizer.model_dir="$OUT/model" --set tokenizer.tokens_dir="$OUT/tokens" \
  --set tokenizer.reports_dir="$OUT/reports" --set tokenizer.num_codebooks="$CODEBOOKS" \
  --set tokenizer.codebook_size="$CODES" --set tokenizer.width="$WIDTH" \
  --set tokenizer.steps="$STEPS" --set tokenizer.ckpt_every=500
sed -n '/^## Reconstruction/,/^## Codebooks/p;/^## Acceptance/,$p' "$OUT/reports/tokenizer.md"
