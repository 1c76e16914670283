"""Tokenizer metrics: reconstruction, cross-reconstruction, token agreement, codebook usage.

Definitions (all on 20 fps frames of whole clips, encoded and decoded without cropping):

- Human MPJPE (mm): mean Euclidean distance over frames × 22 joints between
  ``features_to_joints`` (HumanML3D's ``recover_from_ric``) of the decoded and of the original
  features, each frame aligned by its pelvis first: MoMask's reconstruction protocol
  (``calculate_mpjpe``), so the integrated heading counts but the root path does not.
  ``human_global_mpjpe_mm`` keeps the root path integrated from the decoded velocities too
  (drift over the clip included).
- Robot key-body MPJPE (mm): the ``key_body_pos`` block of the robot features, i.e. the key
  bodies relative to the root in the heading frame (x, y horizontal offsets from the root, z
  absolute height), compared as ``(T, K, 3)`` points; no integration involved.
- Robot joint RMSE (rad): over frames × joints of the ``joint_pos`` block.
- Cross errors: the same measures for robot motion decoded from the *human* tokens of the
  clip and human motion decoded from the *robot* tokens; ratio = cross / self.
- Token agreement: per sub-codebook, share of latent steps where the human and the robot
  encodings of one clip pick the same code.
- Usage: share of the K codes of each sub-codebook used at least once; perplexity =
  exp(entropy of the code histogram) (K when all codes are used equally).

Aggregates are frame-weighted means over clips (equal weight per frame).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from lla_tasks.motion.humanml3d import features_to_joints
from lla_tasks.tokenizer.data import ClipData
from lla_tasks.tokenizer.tokens import Tokenizer

__all__ = [
    "human_mpjpe_mm",
    "key_body_mpjpe_mm",
    "joint_rmse_rad",
    "codebook_stats",
    "token_agreement",
    "ClipMetrics",
    "clip_metrics",
    "aggregate",
]


def human_mpjpe_mm(pred: np.ndarray, target: np.ndarray) -> tuple[float, float]:
    """(pelvis-aligned, global) MPJPE in mm of HumanML3D features ``(T, 263)`` vs ``(T, 263)``."""
    jp, jt = features_to_joints(pred), features_to_joints(target)  # (T, 22, 3) m
    glob = np.linalg.norm(jp - jt, axis=-1).mean()
    loc = np.linalg.norm((jp - jp[:, :1]) - (jt - jt[:, :1]), axis=-1).mean()
    return float(loc * 1000.0), float(glob * 1000.0)


def key_body_mpjpe_mm(pred: np.ndarray, target: np.ndarray, block: slice) -> float:
    """MPJPE (mm) of the key-body block ``(T, 3K)`` (heading frame, m) of robot features."""
    p = pred[:, block].reshape(len(pred), -1, 3)
    t = target[:, block].reshape(len(target), -1, 3)
    return float(np.linalg.norm(p - t, axis=-1).mean() * 1000.0)


def joint_rmse_rad(pred: np.ndarray, target: np.ndarray, block: slice) -> float:
    """RMSE (rad) of the joint-angle block of robot features ``(T, D_r)``."""
    return float(np.sqrt(np.mean((pred[:, block] - target[:, block]) ** 2)))


def token_agreement(ids_a: np.ndarray, ids_b: np.ndarray) -> np.ndarray:
    """Per sub-codebook share ``(N,)`` of steps where ``(S, N)`` ids agree."""
    n = min(len(ids_a), len(ids_b))
    return (ids_a[:n] == ids_b[:n]).mean(axis=0)


def codebook_stats(ids: Iterable[np.ndarray], num_codebooks: int, codebook_size: int) -> dict:
    """Usage share and perplexity of every sub-codebook over token sequences ``(S, N)``."""
    counts = np.zeros((num_codebooks, codebook_size), np.int64)
    for a in ids:
        for i in range(num_codebooks):
            counts[i] += np.bincount(a[:, i], minlength=codebook_size)
    usage, ppl = [], []
    for c in counts:
        p = c / max(c.sum(), 1)
        nz = p[p > 0]
        usage.append(float((c > 0).mean()))
        ppl.append(float(np.exp(-(nz * np.log(nz)).sum())) if len(nz) else 0.0)
    return {"usage": usage, "perplexity": ppl, "min_usage": min(usage),
            "steps": int(counts[0].sum())}


@dataclass
class ClipMetrics:
    """Per-clip measures (None where the clip has no robot pair)."""

    clip_id: str
    source: str
    split: str
    frames: int
    human_ids: np.ndarray  # (S, N)
    robot_ids: np.ndarray | None  # (S, N)
    values: dict[str, float] = field(default_factory=dict)
    agreement: np.ndarray | None = None  # (N,)


def clip_metrics(tok: Tokenizer, clip: ClipData, slices: dict[str, slice]) -> ClipMetrics:
    """Encode one clip with both encoders, decode with both decoders, measure everything.

    Args:
        tok: The trained tokenizer.
        clip: Raw features of the clip (robot may be None).
        slices: The robot feature blocks (``key_body_pos``, ``joint_pos``).
    """
    t = len(clip.human)
    ids_h = tok.encode(clip.human, "human")
    out = ClipMetrics(clip.clip_id, clip.source, clip.split, t, ids_h, None)
    mp, glob = human_mpjpe_mm(tok.decode(ids_h, "human", t), clip.human)
    out.values.update(human_mpjpe_mm=mp, human_global_mpjpe_mm=glob)
    if clip.robot is None:
        return out
    ids_r = tok.encode(clip.robot, "robot")
    out.robot_ids, out.agreement = ids_r, token_agreement(ids_h, ids_r)
    kb, jp = slices["key_body_pos"], slices["joint_pos"]
    r_self, r_cross = tok.decode(ids_r, "robot", t), tok.decode(ids_h, "robot", t)
    mp_cross, glob_cross = human_mpjpe_mm(tok.decode(ids_r, "human", t), clip.human)
    out.values.update(
        robot_key_body_mpjpe_mm=key_body_mpjpe_mm(r_self, clip.robot, kb),
        robot_joint_rmse_rad=joint_rmse_rad(r_self, clip.robot, jp),
        cross_robot_key_body_mpjpe_mm=key_body_mpjpe_mm(r_cross, clip.robot, kb),
        cross_robot_joint_rmse_rad=joint_rmse_rad(r_cross, clip.robot, jp),
        cross_human_mpjpe_mm=mp_cross, cross_human_global_mpjpe_mm=glob_cross,
        paired_human_mpjpe_mm=mp, paired_human_global_mpjpe_mm=glob,
    )
    return out


def aggregate(rows: list[ClipMetrics], num_codebooks: int) -> dict:
    """Frame-weighted means of every measure, cross/self ratios and per-codebook agreement."""
    out: dict = {"clips": len(rows), "paired_clips": sum(r.robot_ids is not None for r in rows),
                 "frames": int(sum(r.frames for r in rows))}
    keys = sorted({k for r in rows for k in r.values})
    for k in keys:
        have = [r for r in rows if k in r.values]
        w = np.array([r.frames for r in have], np.float64)
        vals = np.array([r.values[k] for r in have])
        if k.endswith("rmse_rad"):  # RMSE: weight the squared errors, then take the root
            out[k] = float(np.sqrt((w * vals**2).sum() / w.sum()))
        else:
            out[k] = float((w * vals).sum() / w.sum())
    pairs = (("cross_robot_key_body_mpjpe_mm", "robot_key_body_mpjpe_mm"),
             ("cross_human_mpjpe_mm", "paired_human_mpjpe_mm"),
             ("cross_human_global_mpjpe_mm", "paired_human_global_mpjpe_mm"),
             ("cross_robot_joint_rmse_rad", "robot_joint_rmse_rad"))
    for cross, own in pairs:
        if cross in out and out[own] > 0:
            out[cross.replace("cross_", "cross_ratio_")] = out[cross] / out[own]
    agree = [(r.agreement, r.frames) for r in rows if r.agreement is not None]
    if agree:
        w = np.array([f for _, f in agree], np.float64)
        a = np.stack([x for x, _ in agree])  # (clips, N)
        out["token_agreement"] = ((a * w[:, None]).sum(0) / w.sum()).tolist()
        out["token_agreement_mean"] = float(np.mean(out["token_agreement"]))
    return out
