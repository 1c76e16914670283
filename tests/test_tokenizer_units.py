"""Unit tests of the tokenizer: config validation, model shapes, token text, mirroring, sampling."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lla_tasks.config import from_mapping
from lla_tasks.errors import ConfigError, LlaError
from lla_tasks.motion.humanml3d import features_to_joints, joints_to_features
from lla_tasks.motion.skeleton import MIRROR_INDEX
from lla_tasks.tokenizer.config import TokenizerConfig
from lla_tasks.tokenizer.data import ClipData, Normalizer, WindowSampler, human_mirror
from lla_tasks.tokenizer.model import DualVQVAE
from lla_tasks.tokenizer.tokens import ids_to_text, is_cyclic, text_to_ids, token_vocabulary

torch.set_num_threads(1)

TINY = {"num_codebooks": 3, "codebook_size": 8, "code_dim": 4, "width": 16, "depth": 1,
        "window": 16, "batch_size": 4, "kmeans_init": False}


def tiny_cfg(**over: object) -> TokenizerConfig:
    return from_mapping(TokenizerConfig, {**TINY, **over})


def walking_joints(frames: int = 40, seed: int = 0) -> np.ndarray:
    """An asymmetric, turning, stepping SMPL-22 motion ``(T, 22, 3)`` (Z-up, metres)."""
    from lla_tasks.motion.synthetic import SyntheticConfig, generate_clip, synthetic_specs

    spec = synthetic_specs(SyntheticConfig(num_clips=4, seed=seed))[1]
    joints = generate_clip(spec, fps=20.0).joints
    return np.asarray(joints[:frames], np.float64)


# --- config --------------------------------------------------------------------------------


def test_config_rejects_bad_alpha() -> None:
    """A non-positive commitment weight fails with a message naming the key."""
    with pytest.raises(ConfigError, match="`alpha` must be > 0"):
        tiny_cfg(alpha=0.0)


def test_config_rejects_window_not_multiple_of_downsample() -> None:
    """The window must hold whole latent steps."""
    with pytest.raises(ConfigError, match="`window` must be a multiple of `downsample`"):
        tiny_cfg(window=18)


def test_config_single_codebook_equal_bits() -> None:
    """The single-codebook ablation has K^N codes and the same bits per step."""
    cfg = tiny_cfg(partitioned=False)
    assert cfg.quantizer_layout() == (1, 8**3, 12)
    assert cfg.bits_per_step == pytest.approx(tiny_cfg().bits_per_step)


def test_config_single_codebook_too_large_needs_explicit_size() -> None:
    """K^N beyond the cap must be set explicitly."""
    with pytest.raises(ConfigError, match="single_codebook_size"):
        tiny_cfg(partitioned=False, codebook_size=512, num_codebooks=4)


# --- model ---------------------------------------------------------------------------------


def test_model_shapes_and_padding() -> None:
    """Encode ×4 downsamples (padding odd lengths), decode upsamples back."""
    cfg = tiny_cfg()
    model = DualVQVAE(cfg, 263, 80)
    z = model.encode(torch.randn(2, 30, 263), "human")
    assert z.shape == (2, 8, cfg.latent_dim)  # ceil(30 / 4)
    assert model.decode(z, "robot").shape == (2, 32, 80)


def test_quantizer_uses_n_codebooks() -> None:
    """The latent is split into N sub-blocks, each with its own K-code codebook."""
    cfg = tiny_cfg()
    model = DualVQVAE(cfg, 263, 80)
    q = model.quantizer
    assert len(q.codebooks) == 3
    assert all(vq.codebook.shape == (8, 4) for vq in q.codebooks)
    assert q.codebooks[0].codebook.data_ptr() != q.codebooks[1].codebook.data_ptr()
    ids = model.tokenize(torch.randn(2, 16, 263), "human")
    assert ids.shape == (2, 4, 3) and int(ids.min()) >= 0 and int(ids.max()) < 8


def test_lookup_matches_quantized_output() -> None:
    """Looking up the ids gives back the quantised latent (eval mode)."""
    model = DualVQVAE(tiny_cfg(), 263, 80).eval()
    with torch.no_grad():
        out = model.quantizer(model.encode(torch.randn(2, 16, 80), "robot"))
        assert torch.allclose(model.quantizer.lookup(out.indices), out.quantized, atol=1e-6)


def test_lookup_rejects_out_of_range_ids() -> None:
    """Ids outside [0, K) are an error, not a silent wrap."""
    model = DualVQVAE(tiny_cfg(), 263, 80)
    with pytest.raises(ValueError, match=r"\[0, 8\)"):
        model.quantizer.lookup(torch.full((1, 2, 3), 8))


# --- token text ----------------------------------------------------------------------------


def test_text_form_is_cyclic() -> None:
    """Two steps of three codebooks read cb0, cb1, cb2, cb0, cb1, cb2."""
    ids = np.array([[5, 0, 7], [1, 2, 3]])
    assert ids_to_text(ids) == "<cb0_5><cb1_0><cb2_7><cb0_1><cb1_2><cb2_3>"


def test_text_round_trip_random_ids() -> None:
    """ids → text → ids is the identity for random sequences."""
    rng = np.random.default_rng(0)
    for n, k in ((1, 5), (2, 512), (4, 64)):
        ids = rng.integers(0, k, size=(int(rng.integers(1, 30)), n))
        text = ids_to_text(ids)
        assert is_cyclic(text, n)
        np.testing.assert_array_equal(text_to_ids(text, n, k), ids)


def test_text_parse_allows_whitespace() -> None:
    """Whitespace between tokens is ignored."""
    np.testing.assert_array_equal(text_to_ids(" <cb0_1> <cb1_2>\n", 2), [[1, 2]])


def test_text_parse_rejects_wrong_order_and_junk() -> None:
    """Out-of-order sub-codebooks, other words and partial cycles are rejected."""
    with pytest.raises(ValueError, match="cyclic"):
        text_to_ids("<cb1_0><cb0_0>", 2)
    with pytest.raises(ValueError, match="unexpected"):
        text_to_ids("<cb0_0> walk <cb1_0>", 2)
    with pytest.raises(ValueError, match="whole number"):
        text_to_ids("<cb0_0><cb1_0><cb0_1>", 2)
    with pytest.raises(ValueError, match="outside"):
        text_to_ids("<cb0_9><cb1_0>", 2, codebook_size=8)
    assert not is_cyclic("<cb0_0><cb2_0>", 3)
    assert is_cyclic("<cb0_0><cb1_0><cb2_0><cb0_4>", 3)


def test_vocabulary_lists_every_token_once() -> None:
    """N·K distinct tokens."""
    vocab = token_vocabulary(3, 8)
    assert len(vocab) == len(set(vocab)) == 24 and vocab[8] == "<cb1_0>"


# --- mirroring -----------------------------------------------------------------------------


def _mirror_joints(joints: np.ndarray) -> np.ndarray:
    out = joints[..., list(MIRROR_INDEX), :].copy()
    out[..., 1] *= -1.0  # Z-up: y is lateral
    return out


def test_human_mirror_twice_is_identity() -> None:
    """Mirroring the 263-d vector twice gives it back exactly."""
    m = human_mirror()
    assert m.is_involution()
    x = np.random.default_rng(0).normal(size=(5, 263)).astype(np.float32)
    np.testing.assert_array_equal(m.apply(m.apply(x)), x)


def test_mirrored_features_decode_to_mirrored_joints() -> None:
    """features_to_joints(mirror(f)) equals the joints with left/right swapped and y negated."""
    features = joints_to_features(walking_joints())
    mirrored = features_to_joints(human_mirror().apply(features))
    expected = _mirror_joints(features_to_joints(features))
    np.testing.assert_allclose(mirrored, expected, atol=1e-5)


def test_mirror_matches_features_of_mirrored_motion() -> None:
    """mirror(features(j)) equals features(mirrored j), every block (rot6d, contacts too)."""
    joints = walking_joints()
    np.testing.assert_allclose(human_mirror().apply(joints_to_features(joints)),
                               joints_to_features(_mirror_joints(joints)), atol=1e-4)


# --- normalisation and windows -------------------------------------------------------------


def test_normalizer_round_trip_and_floor() -> None:
    """denormalize(normalize(x)) = x; constant columns get the std floor."""
    x = np.random.default_rng(1).normal(size=(50, 6)).astype(np.float32)
    x[:, 2] = 3.0
    norm = Normalizer.fit([x[:20], x[20:]], std_floor=1e-3)
    assert norm.std[2] == pytest.approx(1e-3)
    np.testing.assert_allclose(norm.denormalize(norm.normalize(x)), x, atol=1e-5)


def _clips() -> list[ClipData]:
    rng = np.random.default_rng(2)
    long = ClipData("a", "synthetic", "train", rng.normal(size=(40, 263)).astype(np.float32),
                    rng.normal(size=(40, 7)).astype(np.float32))
    short = ClipData("b", "bvh", "train", rng.normal(size=(9, 263)).astype(np.float32), None)
    return [long, short]


def test_window_sampler_pads_short_clips_and_marks_pairs() -> None:
    """Short clips are masked after their last frame; only paired windows carry robot data."""
    clips = _clips()
    norm_h = Normalizer.fit([c.human for c in clips], 1e-3)
    norm_r = Normalizer.fit([clips[0].robot], 1e-3)
    sampler = WindowSampler(clips, 16, norm_h, norm_r, human_mirror(), None, 0.0)
    batch = sampler.sample(64, np.random.default_rng(0))
    assert batch.human.shape == (64, 16, 263) and batch.robot.shape == (64, 16, 7)
    lengths = batch.mask.sum(1)
    assert set(np.unique(lengths)) == {9.0, 16.0}
    np.testing.assert_array_equal(batch.paired, lengths == 16.0)


def test_paired_share_sets_the_paired_clips_probability_mass() -> None:
    """With ``paired_share`` p the paired clips hold mass p (ratios within each group kept);
    0 leaves the source-balanced probabilities; a sampled batch shows the share."""
    from lla_tasks.tokenizer.data import clip_probabilities

    rng = np.random.default_rng(3)
    mk = lambda i, src, t, paired: ClipData(  # noqa: E731
        f"c{i}", src, "train", rng.normal(size=(t, 263)).astype(np.float32),
        rng.normal(size=(t, 7)).astype(np.float32) if paired else None)
    clips = [mk(0, "synthetic", 40, True), mk(1, "synthetic", 20, True),
             mk(2, "synthetic", 60, False), mk(3, "bvh", 30, False)]
    base = clip_probabilities(clips, 0.5)
    np.testing.assert_allclose(clip_probabilities(clips, 0.5, 0.0), base)
    # source_balance 0: every frame alike -> paired clips hold 60 of 150 frames
    np.testing.assert_allclose(clip_probabilities(clips, 0.0), [40 / 150, 20 / 150, 60 / 150,
                                                                30 / 150])
    prob = clip_probabilities(clips, 0.0, 0.8)
    np.testing.assert_allclose(prob, [0.8 * 2 / 3, 0.8 / 3, 0.2 * 2 / 3, 0.2 / 3])
    norm_h = Normalizer.fit([c.human for c in clips], 1e-3)
    norm_r = Normalizer.fit([c.robot for c in clips if c.paired], 1e-3)
    sampler = WindowSampler(clips, 16, norm_h, norm_r, human_mirror(), None, 0.0, 0.0, 0.8)
    share = float(sampler.sample(4000, np.random.default_rng(0)).paired.mean())
    assert abs(share - 0.8) < 0.02
    only_paired = clips[:2]  # nothing to rebalance against
    np.testing.assert_allclose(clip_probabilities(only_paired, 0.0, 0.8), [2 / 3, 1 / 3])


def test_window_sampler_mirroring_without_robot_mirror_drops_pair() -> None:
    """A mirrored paired window without a robot mirror only trains the human branch."""
    clips = _clips()[:1]
    norm_h = Normalizer.fit([clips[0].human], 1e-3)
    norm_r = Normalizer.fit([clips[0].robot], 1e-3)
    sampler = WindowSampler(clips, 16, norm_h, norm_r, human_mirror(), None, 1.0)
    assert not sampler.sample(8, np.random.default_rng(0)).paired.any()


def test_window_sampler_is_deterministic() -> None:
    """The same generator seed gives the same batch."""
    clips = _clips()
    norm_h = Normalizer.fit([c.human for c in clips], 1e-3)
    norm_r = Normalizer.fit([clips[0].robot], 1e-3)
    sampler = WindowSampler(clips, 16, norm_h, norm_r, human_mirror(), None, 0.5)
    a = sampler.sample(8, np.random.default_rng(3))
    b = sampler.sample(8, np.random.default_rng(3))
    np.testing.assert_array_equal(a.human, b.human)


def test_window_sampler_needs_clips() -> None:
    """An empty training set is a clear error."""
    norm = Normalizer(np.zeros(263, np.float32), np.ones(263, np.float32))
    with pytest.raises(LlaError, match="no training clips"):
        WindowSampler([], 16, norm, norm, human_mirror(), None, 0.0)


def test_bench_reports_rates() -> None:
    """The benchmark returns positive training and encoding rates."""
    from lla_tasks.tokenizer.bench import bench_tokenizer

    out = bench_tokenizer(tiny_cfg(), repeats=1, train_steps=2, clips=2, clip_frames=20)
    assert out["train"]["windows_per_s"] > 0 and out["encode"]["clips_per_s"] > 0


def test_robot_mirror_matches_features_of_mirrored_qpos(menagerie_root: object) -> None:
    """mirror(features(qpos)) equals features(mirrored qpos) for the G1 (every block)."""
    from lla_tasks.retarget.features import feature_slices, robot_features
    from lla_tasks.robots import get_robot, load_robot_model, nominal_qpos
    from lla_tasks.tokenizer.data import joint_mirror, robot_mirror

    spec = get_robot("unitree_g1")
    try:
        model = load_robot_model(spec)
    except LlaError as exc:
        pytest.skip(f"robot model unavailable: {exc}")
    rng = np.random.default_rng(0)
    t = np.linspace(0.0, 1.0, 12)[:, None]
    qpos = np.tile(nominal_qpos(model, spec), (12, 1))
    qpos[:, 0], qpos[:, 1] = 0.8 * t[:, 0], 0.2 * t[:, 0] ** 2
    yaw = 0.6 * t[:, 0]
    qpos[:, 3:7] = np.stack([np.cos(yaw / 2), 0 * yaw, 0 * yaw, np.sin(yaw / 2)], axis=1)
    lo, hi = model.jnt_range[1:, 0], model.jnt_range[1:, 1]
    qpos[:, 7:] = lo + (hi - lo) * (0.35 + 0.3 * rng.random(lo.shape) * np.sin(3 * t))
    partner, signs = joint_mirror("unitree_g1")
    mirrored = qpos.copy()
    mirrored[:, 1] *= -1.0
    mirrored[:, 3:7] *= np.array([1.0, -1.0, 1.0, -1.0])  # M R M, M = diag(1, -1, 1)
    mirrored[:, 7:] = qpos[:, 7:][:, partner] * signs
    mirror = robot_mirror("unitree_g1", feature_slices(spec), tuple(spec.key_bodies))
    assert mirror.is_involution()
    np.testing.assert_allclose(mirror.apply(robot_features(model, spec, qpos, 20.0)),
                               robot_features(model, spec, mirrored, 20.0), atol=2e-4)
