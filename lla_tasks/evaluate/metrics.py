"""The paper's metrics as pure numpy functions (HumanML3D protocol + physics-based tracking).

Generation side (on evaluator embeddings, ``(N, E)`` float arrays, one row per motion or text):

* :func:`fid` / :func:`frechet_distance` — Fréchet distance between two embedding sets
  (Heusel et al.; T2M-GPT ``calculate_frechet_distance``).
* :func:`r_precision` — for every motion, its matching text and ``batch − 1`` others form a
  pool; top-k = share of motions whose text is among the k nearest by Euclidean distance
  (Guo et al. 2022; batches of 32).
* :func:`mm_dist` — mean Euclidean distance of matching motion/text pairs.
* :func:`diversity` — mean distance of ``pairs`` random motion pairs (300 in the protocol).

Physics side (on body positions ``(T, K, 3)`` in metres, simulated vs reference):

* :func:`mpjpe_mm` (mm), :func:`e_vel_mm_per_frame` (mm/frame), :func:`e_acc_mm_per_frame2`
  (mm/frame²) as in PHC / OmniH2O, and :func:`success_rate`.

Repeats: :func:`mean_ci95` gives mean ± 1.96·σ/√n (σ the population std, as T2M-GPT).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy import linalg

__all__ = [
    "activation_statistics",
    "frechet_distance",
    "fid",
    "euclidean_distance_matrix",
    "r_precision",
    "mm_dist",
    "pair_distances",
    "diversity",
    "root_relative",
    "mpjpe_mm",
    "e_vel_mm_per_frame",
    "e_acc_mm_per_frame2",
    "success_rate",
    "mean_ci95",
]


def _as_2d(x: np.ndarray, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim != 2:
        raise ValueError(f"`{name}` must be (N, E), got shape {a.shape}")
    return a


def activation_statistics(emb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean ``(E,)`` and covariance ``(E, E)`` (ddof 1, as ``np.cov``) of embeddings ``(N, E)``."""
    a = _as_2d(emb, "emb")
    if len(a) < 2:
        raise ValueError("need at least 2 embeddings for a covariance")
    return a.mean(axis=0), np.atleast_2d(np.cov(a, rowvar=False))


def frechet_distance(
    mu1: np.ndarray, sigma1: np.ndarray, mu2: np.ndarray, sigma2: np.ndarray, eps: float = 1e-6
) -> float:
    """Fréchet distance of two Gaussians: ``‖μ1 − μ2‖² + Tr(Σ1 + Σ2 − 2 (Σ1 Σ2)^½)``.

    Args:
        mu1, mu2: Means ``(E,)``.
        sigma1, sigma2: Covariances ``(E, E)``.
        eps: Diagonal offset added to both covariances when the product's square root is not
            finite (near-singular covariances), as in the reference implementation.

    Returns:
        The distance (≥ 0 up to round-off), in squared embedding units.
    """
    mu1, mu2 = np.atleast_1d(np.asarray(mu1, float)), np.atleast_1d(np.asarray(mu2, float))
    s1, s2 = np.atleast_2d(np.asarray(sigma1, float)), np.atleast_2d(np.asarray(sigma2, float))
    if mu1.shape != mu2.shape or s1.shape != s2.shape or s1.shape != (len(mu1), len(mu1)):
        raise ValueError(f"shape mismatch: mu {mu1.shape} {mu2.shape}, sigma {s1.shape} {s2.shape}")
    diff = mu1 - mu2
    covmean = linalg.sqrtm(s1 @ s2)
    if not np.isfinite(covmean).all():
        offset = np.eye(len(mu1)) * eps
        covmean = linalg.sqrtm((s1 + offset) @ (s2 + offset))
    covmean = np.real(covmean)  # imaginary round-off of a near-singular product
    return float(diff @ diff + np.trace(s1) + np.trace(s2) - 2.0 * np.trace(covmean))


def fid(a: np.ndarray, b: np.ndarray) -> float:
    """Fréchet Inception-style distance between embedding sets ``a (N, E)`` and ``b (M, E)``."""
    mu1, s1 = activation_statistics(a)
    mu2, s2 = activation_statistics(b)
    return frechet_distance(mu1, s1, mu2, s2)


def euclidean_distance_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pairwise Euclidean distances ``(N, M)`` between rows of ``a (N, E)`` and ``b (M, E)``."""
    a, b = _as_2d(a, "a"), _as_2d(b, "b")
    d2 = (a * a).sum(1)[:, None] - 2.0 * a @ b.T + (b * b).sum(1)[None, :]
    return np.sqrt(np.maximum(d2, 0.0))


def r_precision(
    motion_emb: np.ndarray,
    text_emb: np.ndarray,
    batch: int = 32,
    top_k: int = 3,
    rng: np.random.Generator | None = None,
) -> np.ndarray:
    """R-Precision top-1 … top-k of matching motion/text embeddings.

    Rows are shuffled (``rng``; no shuffle when ``None``) and cut into ``N // batch`` batches of
    ``batch`` (the remainder is dropped, as the protocol's ``drop_last`` loader). In each batch,
    motion ``i`` ranks the batch's texts by Euclidean distance; it scores at k when its own text
    ``i`` is among the k nearest (ties broken by position, stably).

    Args:
        motion_emb: ``(N, E)`` motion embeddings.
        text_emb: ``(N, E)`` text embeddings, row ``i`` describing motion ``i``.
        batch: Pool size (1 matching + ``batch − 1`` mismatched texts); 32 in the protocol.
        top_k: Largest k reported.
        rng: Shuffles the rows before batching.

    Returns:
        ``(top_k,)`` shares in [0, 1]: entry ``k − 1`` is top-k accuracy (non-decreasing).
        Chance level is ``k / batch``.
    """
    m, t = _as_2d(motion_emb, "motion_emb"), _as_2d(text_emb, "text_emb")
    if m.shape != t.shape:
        raise ValueError(f"motion {m.shape} and text {t.shape} embeddings must match")
    if not 1 <= top_k <= batch:
        raise ValueError(f"`top_k` must be in [1, batch={batch}], got {top_k}")
    if len(m) < batch:
        raise ValueError(f"R-Precision needs at least batch={batch} pairs, got {len(m)}")
    order = rng.permutation(len(m)) if rng is not None else np.arange(len(m))
    hits = np.zeros(top_k)
    n_batches = len(m) // batch
    for b in range(n_batches):
        idx = order[b * batch:(b + 1) * batch]
        dist = euclidean_distance_matrix(m[idx], t[idx])  # (batch, batch)
        ranks = np.argsort(dist, axis=1, kind="stable")[:, :top_k]  # (batch, top_k)
        found = ranks == np.arange(batch)[:, None]
        hits += np.cumsum(found, axis=1).astype(bool).sum(axis=0)
    return hits / (n_batches * batch)


def mm_dist(motion_emb: np.ndarray, text_emb: np.ndarray) -> float:
    """Multimodal distance: mean ``‖m_i − t_i‖`` over matching pairs ``(N, E)``."""
    m, t = _as_2d(motion_emb, "motion_emb"), _as_2d(text_emb, "text_emb")
    if m.shape != t.shape:
        raise ValueError(f"motion {m.shape} and text {t.shape} embeddings must match")
    return float(np.linalg.norm(m - t, axis=1).mean())


def pair_distances(emb: np.ndarray, first: np.ndarray, second: np.ndarray) -> float:
    """Mean ``‖emb[first[k]] − emb[second[k]]‖`` over index pairs ``(P,)``."""
    a = _as_2d(emb, "emb")
    return float(np.linalg.norm(a[np.asarray(first)] - a[np.asarray(second)], axis=1).mean())


def diversity(emb: np.ndarray, pairs: int = 300, rng: np.random.Generator | None = None) -> float:
    """Diversity: mean distance of ``pairs`` random pairs of embeddings ``(N, E)``.

    As the protocol (T2M-GPT ``calculate_diversity``): two independent index draws of size
    ``pairs`` without replacement (with replacement when ``N < pairs``, so small sets still get
    ``pairs`` pairs); a pair may repeat an index (distance 0), as in the reference code.
    """
    a = _as_2d(emb, "emb")
    if pairs < 1 or len(a) < 2:
        raise ValueError(f"need pairs >= 1 and N >= 2, got pairs={pairs}, N={len(a)}")
    rng = rng if rng is not None else np.random.default_rng(0)
    replace = len(a) < pairs
    first = rng.choice(len(a), pairs, replace=replace)
    second = rng.choice(len(a), pairs, replace=replace)
    return pair_distances(a, first, second)


def _check_positions(pred: np.ndarray, ref: np.ndarray, min_frames: int) -> tuple[np.ndarray, ...]:
    p, r = np.asarray(pred, dtype=np.float64), np.asarray(ref, dtype=np.float64)
    if p.shape != r.shape or p.ndim != 3 or p.shape[-1] != 3:
        raise ValueError(f"pred {p.shape} and ref {r.shape} must both be (T, K, 3)")
    if len(p) < min_frames:
        raise ValueError(f"need at least {min_frames} frames, got {len(p)}")
    return p, r


def root_relative(pos: np.ndarray, root: np.ndarray) -> np.ndarray:
    """Body positions ``(T, K, 3)`` minus the root position ``(T, 3)`` of each frame."""
    return np.asarray(pos, float) - np.asarray(root, float)[:, None, :]


def mpjpe_mm(pred: np.ndarray, ref: np.ndarray) -> float:
    """Mean per-joint position error (mm) of body positions ``(T, K, 3)`` in metres.

    Pass root-relative positions (:func:`root_relative`) for the local MPJPE of the paper.
    """
    p, r = _check_positions(pred, ref, 1)
    return float(np.linalg.norm(p - r, axis=-1).mean() * 1000.0)


def e_vel_mm_per_frame(pred: np.ndarray, ref: np.ndarray) -> float:
    """Velocity error (mm/frame): mean ``‖Δp_t − Δr_t‖`` of first differences, ``(T, K, 3)`` m."""
    p, r = _check_positions(pred, ref, 2)
    return float(np.linalg.norm(np.diff(p, axis=0) - np.diff(r, axis=0), axis=-1).mean() * 1e3)


def e_acc_mm_per_frame2(pred: np.ndarray, ref: np.ndarray) -> float:
    """Acceleration error (mm/frame²): mean norm of the difference of second differences
    ``p[t+1] − 2 p[t] + p[t−1]`` of positions ``(T, K, 3)`` in metres."""
    p, r = _check_positions(pred, ref, 3)
    acc = np.diff(p, n=2, axis=0) - np.diff(r, n=2, axis=0)
    return float(np.linalg.norm(acc, axis=-1).mean() * 1000.0)


def success_rate(success: Sequence[bool] | np.ndarray) -> float:
    """Share of successful rollouts in [0, 1] (NaN for none)."""
    s = np.asarray(success, dtype=bool)
    return float(s.mean()) if s.size else float("nan")


def mean_ci95(values: Sequence[float] | np.ndarray, ddof: int = 0) -> tuple[float, float]:
    """Mean and 95% half-interval ``1.96 · σ / √n`` of repeated measurements.

    Args:
        values: The measurements.
        ddof: Of σ: 0 for repeats of one measurement (T2M-GPT), 1 for a sample of responses.

    Returns:
        ``(mean, half_width)``; NaN values are ignored, ``(nan, nan)`` when none remain; the
        half-width is 0 when no more than ``ddof`` values remain.
    """
    v = np.asarray(values, dtype=np.float64).ravel()
    v = v[np.isfinite(v)]
    if v.size == 0:
        return float("nan"), float("nan")
    sd = float(v.std(ddof=ddof)) if v.size > ddof else 0.0
    return float(v.mean()), float(1.96 * sd / np.sqrt(v.size))
