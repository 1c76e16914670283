"""The random masking function M(g_track) of the student's vocab observation (paper eq. g_vocab).

g_track (see :mod:`lla_tasks.sim.observations`) has four terms::

    joint_pos (nj) | joint_vel (nj) | root_pos (3) | root_rot (6)

A keep mask ``(B, G)`` of 0/1 is drawn per sample (:class:`~.config.MaskConfig`): with
probability ``tokens_only_prob`` everything is masked; otherwise each term is masked with
``term_prob`` and each remaining dimension with ``dim_prob``. So the expected keep rate of a
dimension is ``(1 − p_tokens)(1 − p_term)(1 − p_dim)``. Masked values become 0 (the mean of the
normalised goal); the keep mask itself is part of g_vocab.
"""

from __future__ import annotations

import torch

from lla_tasks.control.student.config import MaskConfig

__all__ = ["goal_terms", "sample_keep_mask", "full_keep", "no_keep"]


def goal_terms(num_joints: int) -> dict[str, slice]:
    """Column slices of the four g_track terms for a robot with ``num_joints`` hinges."""
    nj = num_joints
    return {"joint_pos": slice(0, nj), "joint_vel": slice(nj, 2 * nj),
            "root_pos": slice(2 * nj, 2 * nj + 3), "root_rot": slice(2 * nj + 3, 2 * nj + 9)}


def sample_keep_mask(batch: int, num_joints: int, cfg: MaskConfig,
                     generator: torch.Generator | None = None) -> torch.Tensor:
    """Keep mask ``(batch, 2 nj + 9)`` float32 of 0/1 drawn as in the module docstring."""
    terms = goal_terms(num_joints)
    width = terms["root_rot"].stop
    u_all = torch.rand(batch, 1, generator=generator)
    u_term = torch.rand(batch, len(terms), generator=generator)
    u_dim = torch.rand(batch, width, generator=generator)
    keep = (u_dim >= cfg.dim_prob).float()  # (B, G)
    for k, sl in enumerate(terms.values()):
        keep[:, sl] *= (u_term[:, k:k + 1] >= cfg.term_prob).float()
    return keep * (u_all >= cfg.tokens_only_prob).float()


def full_keep(batch: int, num_joints: int) -> torch.Tensor:
    """Nothing masked (``(batch, G)`` ones): "g_track unmasked"."""
    return torch.ones(batch, 2 * num_joints + 9)


def no_keep(batch: int, num_joints: int) -> torch.Tensor:
    """Everything masked (``(batch, G)`` zeros): tokens only, the run-time condition."""
    return torch.zeros(batch, 2 * num_joints + 9)
