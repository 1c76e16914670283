"""Every metric of lla_tasks.evaluate.metrics against a hand-computed case."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lla_tasks.evaluate import metrics as em


def test_fid_of_identical_gaussians_is_zero() -> None:
    """The Fréchet distance of a Gaussian to itself is 0 (stats and samples)."""
    rng = np.random.default_rng(0)
    a = rng.standard_normal((200, 5)) @ rng.standard_normal((5, 5))
    mu, sigma = em.activation_statistics(a)
    assert em.frechet_distance(mu, sigma, mu, sigma) == pytest.approx(0.0, abs=1e-8)
    assert em.fid(a, a) == pytest.approx(0.0, abs=1e-8)


@pytest.mark.parametrize(("m1", "v1", "m2", "v2"), [(0.0, 1.0, 3.0, 4.0), (1.5, 0.25, -0.5, 9.0)])
def test_fid_of_1d_gaussians_matches_closed_form(m1: float, v1: float, m2: float,
                                                 v2: float) -> None:
    """1-D: FID = (m1 − m2)² + (√v1 − √v2)²."""
    want = (m1 - m2) ** 2 + (math.sqrt(v1) - math.sqrt(v2)) ** 2
    got = em.frechet_distance(np.array([m1]), np.array([[v1]]), np.array([m2]), np.array([[v2]]))
    assert got == pytest.approx(want, abs=1e-10)


def test_fid_of_diagonal_gaussians_sums_per_dimension() -> None:
    """Independent dimensions: FID is the sum of the 1-D closed forms."""
    mu1, mu2 = np.array([0.0, 1.0]), np.array([2.0, 1.0])
    s1, s2 = np.diag([1.0, 4.0]), np.diag([9.0, 1.0])
    want = 4.0 + (1 - 3) ** 2 + (2 - 1) ** 2
    assert em.frechet_distance(mu1, s1, mu2, s2) == pytest.approx(want, abs=1e-10)


def test_fid_of_samples_approaches_closed_form() -> None:
    """Large samples of N(0, 1) and N(3, 2²) give FID ≈ 9 + 1 = 10."""
    rng = np.random.default_rng(1)
    a = rng.normal(0.0, 1.0, (200_000, 1))
    b = rng.normal(3.0, 2.0, (200_000, 1))
    assert em.fid(a, b) == pytest.approx(10.0, rel=0.01)


def test_r_precision_perfect_embedding_is_one() -> None:
    """Texts equal to their motions (one-hot): top-1/2/3 = 1."""
    m = np.eye(64)
    assert np.allclose(em.r_precision(m, m.copy(), 32, 3, np.random.default_rng(0)), 1.0)


def test_r_precision_adversarial_embedding_is_zero() -> None:
    """Each motion's own text is its farthest (t_i = −m_i): top-1/2/3 = 0."""
    m = np.eye(64)
    assert np.allclose(em.r_precision(m, -m, 32, 3, np.random.default_rng(0)), 0.0)


def test_r_precision_hand_case_second_nearest() -> None:
    """Pool of 2 in 1-D: swapped texts are second nearest → top-1 = 0, top-2 = 1."""
    m = np.array([[0.0], [1.0]])
    assert np.allclose(em.r_precision(m, np.array([[0.2], [0.9]]), 2, 2), [1.0, 1.0])
    assert np.allclose(em.r_precision(m, np.array([[0.9], [0.2]]), 2, 2), [0.0, 1.0])


def test_r_precision_drops_the_incomplete_batch_and_checks_sizes() -> None:
    """70 pairs at batch 32 use 64; fewer pairs than the batch is an error."""
    m = np.eye(70)
    assert np.allclose(em.r_precision(m, m, 32, 1), 1.0)
    with pytest.raises(ValueError, match="at least batch"):
        em.r_precision(np.eye(10), np.eye(10), 32, 3)


def test_r_precision_of_random_texts_is_chance() -> None:
    """Unrelated embeddings: top-3 ≈ 3/32."""
    rng = np.random.default_rng(2)
    m, t = rng.standard_normal((32 * 300, 8)), rng.standard_normal((32 * 300, 8))
    top = em.r_precision(m, t, 32, 3, rng)
    assert top[2] == pytest.approx(3 / 32, abs=0.01)


def test_mm_dist_hand_case() -> None:
    """Pairs at distance 5 and 0 → MM-Dist 2.5."""
    m = np.array([[0.0, 0.0], [1.0, 1.0]])
    t = np.array([[3.0, 4.0], [1.0, 1.0]])
    assert em.mm_dist(m, t) == pytest.approx(2.5)


def test_pair_distances_on_a_grid() -> None:
    """3×3 unit grid, pairs (corner, opposite corner), (corner, neighbour), (centre, itself)."""
    grid = np.array([[x, y] for x in range(3) for y in range(3)], dtype=float)
    got = em.pair_distances(grid, np.array([0, 0, 4]), np.array([8, 1, 4]))
    assert got == pytest.approx((2 * math.sqrt(2) + 1 + 0) / 3)


def test_diversity_of_identical_points_is_zero_and_of_a_line_is_its_expectation() -> None:
    """Identical points → 0; grid 0…n−1 on a line → E|i − j| = (n² − 1) / (3n) statistically."""
    assert em.diversity(np.ones((400, 3)), 300, np.random.default_rng(0)) == 0.0
    n = 1000
    line = np.arange(n, dtype=float)[:, None]
    vals = [em.diversity(line, 300, np.random.default_rng(s)) for s in range(40)]
    assert np.mean(vals) == pytest.approx((n * n - 1) / (3 * n), rel=0.03)


def test_diversity_of_a_small_set_draws_with_replacement() -> None:
    """Two points at distance 2: every pair is 0 or 2, mean ≈ 1."""
    pts = np.array([[0.0], [2.0]])
    assert em.diversity(pts, 20_000, np.random.default_rng(0)) == pytest.approx(1.0, abs=0.03)


def _trajectory(t: int = 10, k: int = 4) -> np.ndarray:
    rng = np.random.default_rng(3)
    return rng.standard_normal((t, k, 3))


def test_mpjpe_of_a_constant_offset() -> None:
    """An offset of (3, 4, 0) mm everywhere: MPJPE 5 mm, no velocity or acceleration error."""
    ref = _trajectory()
    pred = ref + np.array([0.003, 0.004, 0.0])
    assert em.mpjpe_mm(pred, ref) == pytest.approx(5.0)
    assert em.e_vel_mm_per_frame(pred, ref) == pytest.approx(0.0, abs=1e-9)
    assert em.e_acc_mm_per_frame2(pred, ref) == pytest.approx(0.0, abs=1e-9)


def test_errors_of_a_linear_drift() -> None:
    """Drift of 1 mm/frame: E_vel 1, E_acc 0, MPJPE = mean of t mm = (T − 1)/2."""
    ref = _trajectory(t=11)
    t = np.arange(11)[:, None, None]
    pred = ref + t * np.array([0.001, 0.0, 0.0])
    assert em.e_vel_mm_per_frame(pred, ref) == pytest.approx(1.0)
    assert em.e_acc_mm_per_frame2(pred, ref) == pytest.approx(0.0, abs=1e-9)
    assert em.mpjpe_mm(pred, ref) == pytest.approx(5.0)


def test_errors_of_a_constant_acceleration() -> None:
    """Offset a·t²/2 with a = 2 mm/frame²: E_acc 2, E_vel = mean 2(t + ½) = T − 1 mm/frame."""
    ref = _trajectory(t=9)
    t = np.arange(9)[:, None, None]
    pred = ref + 0.5 * t**2 * np.array([0.0, 0.0, 0.002])
    assert em.e_acc_mm_per_frame2(pred, ref) == pytest.approx(2.0)
    assert em.e_vel_mm_per_frame(pred, ref) == pytest.approx(8.0)


def test_root_relative_mpjpe_ignores_a_shared_root_offset() -> None:
    """Body and root moved together by 1 m: root-relative MPJPE 0."""
    ref = _trajectory()
    root = ref[:, 0]
    shift = np.array([1.0, 0.0, 0.0])
    got = em.mpjpe_mm(em.root_relative(ref + shift, root + shift), em.root_relative(ref, root))
    assert got == pytest.approx(0.0, abs=1e-9)


def test_position_metrics_reject_bad_shapes() -> None:
    """Mismatched or non-(T, K, 3) inputs raise."""
    with pytest.raises(ValueError):
        em.mpjpe_mm(np.zeros((5, 2, 3)), np.zeros((5, 3, 3)))
    with pytest.raises(ValueError):
        em.e_acc_mm_per_frame2(np.zeros((2, 1, 3)), np.zeros((2, 1, 3)))


def test_success_rate_hand_case() -> None:
    """3 of 4 → 0.75; none → NaN."""
    assert em.success_rate([True, False, True, True]) == 0.75
    assert math.isnan(em.success_rate([]))


def test_mean_ci95_of_a_known_sample() -> None:
    """[1, 2, 3, 4]: mean 2.5, σ = √1.25 (ddof 0), half-width 1.96·σ/2."""
    mean, ci = em.mean_ci95([1.0, 2.0, 3.0, 4.0])
    assert mean == pytest.approx(2.5)
    assert ci == pytest.approx(1.96 * math.sqrt(1.25) / 2)
    assert em.mean_ci95([7.0] * 20) == (7.0, 0.0)
    assert all(math.isnan(x) for x in em.mean_ci95([float("nan")]))


def test_fid_of_rotated_gaussians_matches_closed_form() -> None:
    """Σ1 = R diag(1, 4) Rᵀ, Σ2 = R diag(9, 1) Rᵀ (commuting, not diagonal), means 3 apart:
    FID = 9 + (1 − 3)² + (2 − 1)² = 14, the rotation does not change it."""
    c, s = math.cos(0.7), math.sin(0.7)
    rot = np.array([[c, -s], [s, c]])
    s1, s2 = rot @ np.diag([1.0, 4.0]) @ rot.T, rot @ np.diag([9.0, 1.0]) @ rot.T
    got = em.frechet_distance(np.zeros(2), s1, np.array([3.0, 0.0]), s2)
    assert got == pytest.approx(14.0, abs=1e-9)


def test_fid_of_a_shifted_sample_is_the_squared_shift() -> None:
    """Same sample moved by (1, 2, 2): FID = ‖shift‖² = 9 (covariances identical)."""
    a = np.random.default_rng(4).standard_normal((50, 3))
    assert em.fid(a, a + np.array([1.0, 2.0, 2.0])) == pytest.approx(9.0, abs=1e-8)


def test_r_precision_hand_case_half_right() -> None:
    """Pool of 4 on a line: motions 0, 1 find their text first; motions 2, 3 have their texts
    swapped (each other's text is nearest, own second) → top-1 0.5, top-2 1, top-3 1."""
    m = np.array([[0.0], [10.0], [20.0], [30.0]])
    t = np.array([[0.0], [10.0], [26.0], [24.0]])
    assert np.allclose(em.r_precision(m, t, 4, 3), [0.5, 1.0, 1.0])


def test_r_precision_chance_with_a_shuffled_pairing() -> None:
    """Perfect embeddings with texts permuted: only the fixed points of the permutation hit at
    top-1 (here 8 of 32 left in place → 0.25)."""
    m = np.eye(32)
    perm = np.r_[np.arange(8), np.roll(np.arange(8, 32), 1)]
    assert em.r_precision(m, m[perm], 32, 1)[0] == pytest.approx(8 / 32)


def test_diversity_equals_the_mean_distance_of_its_drawn_pairs() -> None:
    """Diversity draws two index sets from the generator, without replacement when N ≥ pairs;
    the mean of those pairs' distances is the value."""
    emb = np.random.default_rng(5).standard_normal((400, 4))
    rng = np.random.default_rng(9)
    first, second = rng.choice(400, 300, replace=False), rng.choice(400, 300, replace=False)
    want = np.mean([np.linalg.norm(emb[i] - emb[j]) for i, j in zip(first, second, strict=True)])
    assert em.diversity(emb, 300, np.random.default_rng(9)) == pytest.approx(want)


def test_mm_dist_is_euclidean_per_pair() -> None:
    """3-D pairs at distances 3 (1, 2, 2 apart), 0 and 6 → 3."""
    m = np.zeros((3, 3))
    t = np.array([[1.0, 2.0, 2.0], [0.0, 0.0, 0.0], [0.0, 6.0, 0.0]])
    assert em.mm_dist(m, t) == pytest.approx(3.0)


def test_errors_of_a_single_jump() -> None:
    """One body jumps by 3 mm at frame 2 and stays: MPJPE = 3·(T−2)/(T·K) mm; E_vel counts
    one 3 mm step over (T−1)·K; E_acc sees +3 then −3 over (T−2)·K."""
    t, k = 6, 2
    ref = np.zeros((t, k, 3))
    pred = ref.copy()
    pred[2:, 0, 0] = 0.003
    assert em.mpjpe_mm(pred, ref) == pytest.approx(3.0 * (t - 2) / (t * k))
    assert em.e_vel_mm_per_frame(pred, ref) == pytest.approx(3.0 / ((t - 1) * k))
    assert em.e_acc_mm_per_frame2(pred, ref) == pytest.approx(6.0 / ((t - 2) * k))


def test_mean_ci95_ignores_nan_repeats() -> None:
    """[1, NaN, 3]: the NaN repeat is dropped → mean 2, σ = 1, half-width 1.96/√2."""
    mean, ci = em.mean_ci95([1.0, float("nan"), 3.0])
    assert mean == pytest.approx(2.0) and ci == pytest.approx(1.96 / math.sqrt(2))
