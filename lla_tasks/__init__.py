"""humanoid-lla: free-form language to executable whole-body humanoid motion.

Subpackages, one concern each (data flows one way, top to bottom):

- ``motion``: the canonical human representation (SMPL-22 joints, HumanML3D-263 features)
  and the procedural synthetic motion source.
- ``io``: readers of mocap formats (BVH, DeepMimic, AMASS, HumanML3D texts), tables and
  atomic writes.
- ``robots`` / ``retarget``: robot registry and IK retargeting.
- ``stages``: one thin entry per pipeline stage (``lla <stage>``).
"""

__version__ = "0.1.0"
