# humanoid-lla parameters: one block per stage. Defaults = the small embedded run
# (synthetic data, 2-core laptop, minutes). Override with `lla <stage> --set key=value` or
# `dvc exp run -S key=value`. Every seed lives here.

ingest:
  out_dir: data/ingest
  fps: 20.0                # HumanML3D's canonical rate
  feet_threshold: 0.002    # HumanML3D foot-contact threshold (squared displacement per frame, m^2)
  min_frames: 10
  height_range: [1.2, 2.3] # plausible standing height (m); outside = wrong units or broken clip
  split_seed: 0
  val_fraction: 0.1
  test_fraction: 0.1
  workers: 1
  floor:                   # mocap clips: shift so stance feet rest on z = 0
    enabled: true
    toe_height: 0.03       # SMPL toe joint above the sole in stance (m)
    stance_speed: 0.3      # m/s
  synthetic:               # the embedded procedural source (default data)
    enabled: true
    num_clips: 96
    seed: 0
    fps: 20.0
    min_seconds: 2.0
    max_seconds: 6.0
    composition_fraction: 0.3
    subject_height_range: [1.55, 1.9]
  bvh:                     # real BVH (CMU / LAFAN1): enable + set paths, e.g. ../shared/mocap/cmu_bvh
    enabled: false
    paths: [../shared/mocap/cmu_bvh]
  deepmimic:               # DeepMimic humanoid3d clips
    enabled: false
    paths: [../shared/mocap/deepmimic]
    character: ""
  amass:                   # AMASS npz through smplx, HumanML3D texts (see README)
    enabled: false
    root: ""
    body_model_dir: ""
    model_type: smplh
    humanml3d_root: ""
    max_clips: 0
