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
      - data/retarget
      - models/teacher
      - lla_tasks/stages/filter.py
      - lla_tasks/sim
      - lla_tasks/robots
    params:
      - filter
    outs:
      - data/filter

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
