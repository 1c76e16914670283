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

retarget:
  ingest_dir: data/ingest
  out_dir: data/retarget
  report_md: reports/retarget.md
  workers: 1
  robots: [unitree_g1, booster_t1]
  output_fps: 50.0          # control rate of the written qpos
  feature_fps: 20.0         # canonical robot features (HumanML3D's rate)
  seed: 0
  menagerie_root: null      # null = MENAGERIE_ROOT or the mujoco-menagerie download
  ik:                       # mink differential IK, warm-started frame to frame
    solver: daqp
    damping: 0.001
    lm_damping: 0.03        # GMR uses 1; 0.03 halves key-body error on acrobatic clips
    max_iterations: 2       # QP solves per frame
    first_frame_iterations: 60
    tolerance: 0.001
    velocity_limit: 9.42477796   # 3*pi rad/s, as GMR
    posture_cost: 0.05
  stance:                   # stance detection on the human feet + foot locking
    height_threshold_m: 0.04
    speed_threshold_m_s: 0.4
    min_duration_s: 0.06
    max_gap_s: 0.05
    blend_s: 0.08
    lock_height_m: 0.03
    release_height_m: 0.06
    swing_clearance_m: 0.06
    swing_rise_s: 0.08
    clearance_scale: 1.0
