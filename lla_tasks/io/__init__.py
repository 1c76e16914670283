"""Readers that adapt mocap sources to the canonical SMPL-22 ``HumanMotion``.

Every reader returns joint positions ``(T, 22, 3)`` float32 in metres in the right-handed Z-up
world frame (x forward, y left, z up) at the source's own frame rate (the ingest stage resamples
to 20 fps), and raises :class:`~lla_tasks.errors.BadClipError` for an unusable input.

- :mod:`lla_tasks.io.bvh`: BVH parser (:func:`~lla_tasks.io.bvh.read_bvh`) and forward kinematics.
- :mod:`lla_tasks.io.bvh_skeletons`: joint-name maps from known BVH skeletons (CMU MotionBuilder,
  CMU 3ds Max, LAFAN1) to SMPL-22.
- :mod:`lla_tasks.io.mocap_bvh`: :func:`~lla_tasks.io.mocap_bvh.load_bvh_motion` (units, axes,
  T-pose frame) and the CMU ``manifest.csv`` reader.
- :mod:`lla_tasks.io.deepmimic`: DeepMimic ``humanoid3d`` motion files.
- :mod:`lla_tasks.io.amass`: AMASS ``.npz`` through an SMPL-H/SMPL-X body model (``smplx``).
- :mod:`lla_tasks.io.humanml3d_texts`: HumanML3D caption files and ``index.csv``.
"""
