"""The canonical human motion representation: SMPL-22 joints and HumanML3D-263 features."""
