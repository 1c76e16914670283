# Stages call the same stage functions as flows/pipeline.py; no logic lives here.
# Each stage lists the exact params block it reads and its own modules as deps.
stages:
  ingest:
    cmd: lla ingest
    deps:
      - lla_tasks/stages/ingest.py
      - lla_tasks/stages/runner.py
      - lla_tasks/io/sources.py
      - lla_tasks/io/clip_store.py
      - lla_tasks/io/atomic.py
      - lla_tasks/io/bvh.py
      - lla_tasks/io/bvh_skeletons.py
      - lla_tasks/io/mocap_bvh.py
      - lla_tasks/io/deepmimic.py
      - lla_tasks/io/amass.py
      - lla_tasks/io/humanml3d_texts.py
      - lla_tasks/motion
    params:
      - ingest
    outs:
      - data/ingest

  retarget:
    cmd: lla retarget
    deps:
      - data/ingest
      - lla_tasks/stages/retarget.py
      - lla_tasks/stages/runner.py
      - lla_tasks/retarget
      - lla_tasks/robots
      - lla_tasks/io/clip_store.py
      - lla_tasks/io/atomic.py
    params:
      - retarget
    outs:
      - data/retarget
      - reports/retarget.md:
          cache: false

  teacher:
    cmd: lla teacher
    deps:
      - data/retarget
      - lla_tasks/stages/teacher.py
      - lla_tasks/sim
      - lla_tasks/robots
    params:
      - teacher
    outs:
      - models/teacher

  filter:
    cmd: lla filter
    deps:
      - data/ingest/clips.parquet
      - data/retarget
      - models/teacher
      - lla_tasks/stages/filter.py
      - lla_tasks/sim
      - lla_tasks/robots
      - lla_tasks/io/atomic.py
    params:
      - filter
    outs:
      - data/filter   # executable.parquet, report.json, qpos/<clip>.npy, rollouts/*.mcap

  render:
    cmd: lla render
    deps:
      - data/ingest
      - data/retarget
      - lla_tasks/stages/render.py
      - lla_tasks/stages/runner.py
      - lla_tasks/render
      - lla_tasks/robots
      - lla_tasks/io/clip_store.py
      - lla_tasks/io/atomic.py
    params:
      - render
    outs:
      - data/render

  annotate:
    cmd: lla annotate
    deps:
      - data/ingest
      - data/render
      - lla_tasks/stages/annotate.py
      - lla_tasks/stages/runner.py
      - lla_tasks/annotate
      - lla_tasks/render/video.py
      - lla_tasks/io/clip_store.py
      - lla_tasks/io/atomic.py
    params:
      - annotate
    outs:
      - data/annotate/annotations.parquet
      - data/annotate/report.json
      - data/annotate/cache:
          persist: true
          cache: false

  tokenizer:
    cmd: lla tokenizer
    deps:
      - data/ingest
      - data/retarget
      - data/filter
      - lla_tasks/stages/tokenizer.py
      - lla_tasks/tokenizer
    params:
      - tokenizer
    outs:
      - models/tokenizer
      - data/tokens
      - reports/tokenizer.md:
          cache: false
      - reports/tokenizer_loss.png:
          cache: false
      - reports/tokenizer_usage.png:
          cache: false
    metrics:
      - reports/tokenizer.json:
          cache: false

  student:
    cmd: lla student
    deps:
      - data/retarget
      - data/filter
      - data/tokens
      - models/teacher
      - models/tokenizer
      - lla_tasks/stages/student.py
      - lla_tasks/control
      - lla_tasks/sim
      - lla_tasks/tokenizer/tokens.py
      - lla_tasks/tokenizer/decode.py
    params:
      - student
    outs:
      - models/student
      - reports/student.md:
          cache: false
      - reports/student_curves.csv:
          cache: false
      - reports/student_curves.png:
          cache: false
    metrics:
      - reports/student.json:
          cache: false

  sft:
    cmd: lla sft
    deps:
      - data/ingest/clips.parquet
      - data/tokens
      - data/annotate/annotations.parquet
      - models/tokenizer
      - lla_tasks/stages/sft.py
      - lla_tasks/lla/config.py
      - lla_tasks/lla/vocab.py
      - lla_tasks/lla/base_model.py
      - lla_tasks/lla/data.py
      - lla_tasks/lla/train.py
      - lla_tasks/lla/response.py
      - lla_tasks/lla/constrained.py
      - lla_tasks/lla/generate.py
      - lla_tasks/tokenizer/tokens.py
    params:
      - sft
    outs:
      - models/lla-sft
      - reports/sft_loss.csv:
          cache: false
      - reports/sft_loss.png:
          cache: false
    metrics:
      - reports/sft.json:
          cache: false

  # Evaluator (paper Sec. 4): contrastive motion/text encoders trained on the filter's
  # physically simulated executable set (kinematic fallback below evaluator.data.min_physical_clips)
  evaluator:
    cmd: lla evaluator
    deps:
      - data/ingest/clips.parquet
      - data/retarget
      - data/filter
      - lla_tasks/stages/evaluator.py
      - lla_tasks/evaluate/config.py
      - lla_tasks/evaluate/data.py
      - lla_tasks/evaluate/model.py
      - lla_tasks/evaluate/motion_encoder.py
      - lla_tasks/evaluate/text_encoder.py
      - lla_tasks/evaluate/train.py
      - lla_tasks/retarget/features.py
    params:
      - evaluator
    outs:
      - models/evaluator/evaluator.pt
      - models/evaluator/config.yaml
    metrics:
      - models/evaluator/report.json:
          cache: false
    plots:
      - models/evaluator/history.csv:
          cache: false
          x: step
          y: val_top3

  # "w/o CoT" ablation (Table 2): the same SFT with every think block empty
  sft_nocot:
    cmd: lla sft --set sft.use_cot=false --set sft.out_dir=models/lla-sft-nocot --set sft.reports_dir=reports/sft_nocot
    deps:
      - data/ingest/clips.parquet
      - data/tokens
      - data/annotate/annotations.parquet
      - models/tokenizer
      - lla_tasks/stages/sft.py
      - lla_tasks/lla/config.py
      - lla_tasks/lla/vocab.py
      - lla_tasks/lla/base_model.py
      - lla_tasks/lla/data.py
      - lla_tasks/lla/train.py
      - lla_tasks/lla/response.py
      - lla_tasks/lla/constrained.py
      - lla_tasks/lla/generate.py
    params:
      - sft
    outs:
      - models/lla-sft-nocot
      - reports/sft_nocot:
          cache: false

  # RL fine-tuning with physics feedback (paper 3.3) and its Table 2 ablations: one stage per
  # row, same held-out prompts and seeds; each writes a motion set for `lla evaluate`
  grpo:
    cmd: lla grpo
    deps: &grpo_deps
      - data/ingest/clips.parquet
      - data/retarget
      - models/lla-sft
      - models/evaluator/evaluator.pt
      - models/tokenizer
      - models/teacher
      - models/student
      - lla_tasks/stages/grpo.py
      - lla_tasks/lla/grpo
      - lla_tasks/lla/command.py
      - lla_tasks/lla/generate.py
      - lla_tasks/lla/response.py
      - lla_tasks/control
      - lla_tasks/sim
    params: &grpo_params
      - grpo
    outs:
      - models/lla-grpo
      - data/generated/lla_grpo
      - reports/grpo/full_steps.png:
          cache: false
    metrics:
      - reports/grpo/full.json:
          cache: false
    plots:
      - reports/grpo/full_steps.csv: &grpo_plot
          cache: false
          x: step
          y: reward

  grpo_no_rl:
    cmd: lla grpo --set grpo.variant=no_rl --set grpo.rl=false --set grpo.motions_dir=data/generated/lla_sft_heldout
    deps: *grpo_deps
    params: *grpo_params
    outs:
      - data/generated/lla_sft_heldout
    metrics:
      - reports/grpo/no_rl.json:
          cache: false

  grpo_no_rdist:
    cmd: lla grpo --set grpo.variant=no_rdist --set grpo.rewards.dist=false --set grpo.out_dir=models/lla-grpo-no_rdist --set grpo.motions_dir=data/generated/lla_grpo_no_rdist
    deps: *grpo_deps
    params: *grpo_params
    outs:
      - models/lla-grpo-no_rdist
      - data/generated/lla_grpo_no_rdist
      - reports/grpo/no_rdist_steps.png:
          cache: false
    metrics:
      - reports/grpo/no_rdist.json:
          cache: false
    plots:
      - reports/grpo/no_rdist_steps.csv: *grpo_plot

  grpo_no_rtrack:
    cmd: lla grpo --set grpo.variant=no_rtrack --set grpo.rewards.track=false --set grpo.out_dir=models/lla-grpo-no_rtrack --set grpo.motions_dir=data/generated/lla_grpo_no_rtrack
    deps: *grpo_deps
    params: *grpo_params
    outs:
      - models/lla-grpo-no_rtrack
      - data/generated/lla_grpo_no_rtrack
      - reports/grpo/no_rtrack_steps.png:
          cache: false
    metrics:
      - reports/grpo/no_rtrack.json:
          cache: false
    plots:
      - reports/grpo/no_rtrack_steps.csv: *grpo_plot

  grpo_no_cot:
    cmd: lla grpo --set grpo.variant=no_cot --set grpo.sft_model_dir=models/lla-sft-nocot/model --set grpo.out_dir=models/lla-grpo-no_cot --set grpo.motions_dir=data/generated/lla_grpo_no_cot
    deps:
      - data/ingest/clips.parquet
      - data/retarget
      - models/lla-sft-nocot
      - models/evaluator/evaluator.pt
      - models/tokenizer
      - models/teacher
      - models/student
      - lla_tasks/stages/grpo.py
      - lla_tasks/lla/grpo
      - lla_tasks/lla/command.py
      - lla_tasks/lla/generate.py
      - lla_tasks/lla/response.py
      - lla_tasks/control
      - lla_tasks/sim
    params: *grpo_params
    outs:
      - models/lla-grpo-no_cot
      - data/generated/lla_grpo_no_cot
      - reports/grpo/no_cot_steps.png:
          cache: false
    metrics:
      - reports/grpo/no_cot.json:
          cache: false
    plots:
      - reports/grpo/no_cot_steps.csv: *grpo_plot

  grpo_table:
    cmd: lla grpo-table
    deps:
      - reports/grpo/full.json
      - reports/grpo/no_rl.json
      - reports/grpo/no_rdist.json
      - reports/grpo/no_rtrack.json
      - reports/grpo/no_cot.json
      - lla_tasks/stages/grpo.py
    params:
      - grpo.reports_dir
    outs:
      - reports/grpo/table2.md:
          cache: false
      - reports/grpo/table2.json:
          cache: false

  # Table 1 rows: run a method on the evaluation prompts, store what it executed
  produce_decode_track:
    cmd: lla evaluate-produce decode_track
    deps: &produce_deps
      - data/ingest/clips.parquet
      - models/evaluator/config.yaml
      - models/lla-sft
      - models/tokenizer
      - models/teacher
      - lla_tasks/stages/evaluate.py
      - lla_tasks/evaluate/config.py
      - lla_tasks/evaluate/produce.py
      - lla_tasks/evaluate/motion_set.py
      - lla_tasks/lla
      - lla_tasks/tokenizer
      - lla_tasks/retarget
      - lla_tasks/sim
    params: &produce_params
      - evaluate.splits
      - evaluate.produce
    outs:
      - data/generated/decode_track

  produce_lla_sft:
    cmd: lla evaluate-produce lla_sft
    deps: *produce_deps
    params: *produce_params
    outs:
      - data/generated/lla_sft

  evaluate:
    cmd: lla evaluate
    deps:
      - data/ingest/clips.parquet
      - data/retarget
      - data/filter
      - models/evaluator/evaluator.pt
      - models/evaluator/config.yaml
      - models/evaluator/history.csv
      - data/generated/decode_track
      - data/generated/lla_sft
      - data/generated/lla_grpo
      - data/generated/lla_grpo_no_cot
      - data/generated/lla_grpo_no_rdist
      - data/generated/lla_grpo_no_rtrack
      - lla_tasks/stages/evaluate.py
      - lla_tasks/evaluate
    params:
      - evaluate
    outs:
      - reports/evaluation.json:
          cache: false
      - reports/results.md:
          cache: false
      - reports/rollouts
      - reports/plots/generation.csv:
          cache: false
    metrics:
      - reports/metrics.json:
          cache: false
    plots:
      - reports/plots/r_precision.csv:
          cache: false
          x: k
          y: value
      - reports/plots/physics.csv:
          cache: false
          template: bar_horizontal
          x: mpjpe_mm
          y: row
      - reports/plots/r_precision_fid.png:
          cache: false
      - reports/plots/evaluator_training.png:
          cache: false
