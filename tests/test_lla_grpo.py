"""GRPO (paper section 3.3): advantages, clipped ratio, KL, reward terms, config, table."""

from __future__ import annotations

import copy
import math
import os

import numpy as np
import pytest
import torch

os.environ.setdefault("HF_HUB_OFFLINE", "1")
torch.set_num_threads(1)

from lla_tasks.config import from_mapping  # noqa: E402
from lla_tasks.errors import ConfigError  # noqa: E402
from lla_tasks.lla.grpo import rewards as rw  # noqa: E402
from lla_tasks.lla.grpo.config import GrpoConfig, RewardConfig  # noqa: E402
from lla_tasks.lla.grpo.heldout import mean_interval, wilson_interval  # noqa: E402
from lla_tasks.lla.grpo.loss import (  # noqa: E402
    clipped_surrogate,
    group_advantages,
    grpo_loss,
    kl_k3,
    token_logprobs,
    zero_std_share,
)
from lla_tasks.lla.grpo.rollout import Prompt, RewardContext  # noqa: E402
from lla_tasks.lla.grpo.train import round_prompts  # noqa: E402
from lla_tasks.lla.response import parse_response  # noqa: E402

N, K = 2, 8
GOOD = "<think>1. wave</think><motion><cb0_1><cb1_2><cb0_3><cb1_4></motion>"


def test_group_advantage_hand_case() -> None:
    """Rewards (1, 2, 3) → (−1, 0, 1) (mean 2, ddof-1 std 1); a flat group gets 0."""
    adv = group_advantages(torch.tensor([1.0, 2.0, 3.0, 5.0, 5.0, 5.0]), 3)
    expected = torch.tensor([-1.0, 0.0, 1.0, 0.0, 0.0, 0.0]) / torch.tensor(
        [1 + 1e-4] * 3 + [1.0] * 3)
    torch.testing.assert_close(adv, expected)
    assert zero_std_share(torch.tensor([1.0, 2.0, 3.0, 5.0, 5.0, 5.0]), 3) == 0.5


def test_group_advantage_rejects_ragged_groups() -> None:
    """A reward count that is not a multiple of K is an error."""
    with pytest.raises(ValueError, match="rewards must be"):
        group_advantages(torch.zeros(5), 3)


def test_clipped_ratio_hand_cases() -> None:
    """ε = 0.2: ratio 1.5, A = +1 → −1.2 (clipped); A = −1 → +1.5 (unclipped); ratio 0.5,
    A = +1 → −0.5 (unclipped); A = −1 → +0.8 (clipped)."""
    logp = torch.log(torch.tensor([[1.5], [1.5], [0.5], [0.5]]))
    loss, clipped = clipped_surrogate(logp, torch.zeros(4, 1), torch.tensor([1.0, -1, 1, -1]), 0.2)
    torch.testing.assert_close(loss, torch.tensor([[-1.2], [1.5], [-0.5], [0.8]]))
    assert clipped.squeeze(1).tolist() == [True, False, False, True]


def test_kl_k3_hand_value_and_nonnegative() -> None:
    """k3 with ref − logp = log 2 is 2 − log 2 − 1; it is ≥ 0 and 0 only at equality."""
    assert float(kl_k3(torch.tensor(0.0), torch.tensor(math.log(2.0)))) == pytest.approx(
        1 - math.log(2.0))
    d = torch.linspace(-5, 5, 101)
    assert (kl_k3(torch.zeros(101), d) >= 0).all()
    assert float(kl_k3(torch.tensor(-3.0), torch.tensor(-3.0))) == 0.0


def _tiny_model() -> torch.nn.Module:
    from transformers import Qwen3Config, Qwen3ForCausalLM

    torch.manual_seed(0)
    cfg = Qwen3Config(vocab_size=40, hidden_size=16, num_hidden_layers=1, num_attention_heads=2,
                      num_key_value_heads=1, intermediate_size=32, head_dim=8,
                      max_position_embeddings=32)
    return Qwen3ForCausalLM(cfg).eval()


def test_kl_term_zero_when_policy_is_reference() -> None:
    """A policy identical to its reference has KL exactly 0 and ratio 1, so the loss is the
    token-weighted mean of −A."""
    model = _tiny_model()
    ref = copy.deepcopy(model)
    ids = torch.randint(0, 40, (2, 7))
    attn = torch.ones_like(ids)
    mask = torch.tensor([[0, 0, 1, 1, 1, 1], [0, 0, 0, 1, 1, 0]])
    logp = token_logprobs(model, ids, attn)
    out = grpo_loss(logp, logp.detach(), token_logprobs(ref, ids, attn).detach(),
                    torch.tensor([1.0, -2.0]), mask, 0.2, 0.04)
    assert out.kl == 0.0 and out.clip_fraction == 0.0
    assert float(out.loss.detach()) == pytest.approx((4 * -1.0 + 2 * 2.0) / 6)


def test_token_logprobs_match_softmax_of_logits() -> None:
    """Position t's log-probability is log softmax(logits_t / T)[token_{t+1}]."""
    model = _tiny_model()
    ids = torch.randint(0, 40, (1, 5))
    lp = token_logprobs(model, ids, torch.ones_like(ids), temperature=0.5)
    logits = model(input_ids=ids).logits[0, :-1] / 0.5
    want = torch.log_softmax(logits, -1)[torch.arange(4), ids[0, 1:]]
    torch.testing.assert_close(lp[0], want)


def test_format_term_malformed_is_zero_and_good_is_one() -> None:
    """Missing think, wrong codebook order and trailing text score 0; a good response 1."""
    assert rw.format_term(parse_response(GOOD, N, K)) == 1.0
    for bad in ("<motion><cb0_1><cb1_2></motion>",
                "<think></think><motion><cb1_1><cb0_2></motion>",
                GOOD + " extra"):
        assert rw.format_term(parse_response(bad, N, K)) == 0.0


def test_dist_terms_identical_embeddings_and_known_distance() -> None:
    """Equal embeddings give 1 + 1; distances 1 and 2 with λ = 1 give e^−1 and e^−2."""
    e = np.array([1.0, 0.0])
    assert rw.dist_terms(e, e, e, 2.0, 2.0) == (1.0, 1.0)
    m, t = rw.dist_terms(e, np.array([0.0, 0.0]), np.array([-1.0, 0.0]), 1.0, 1.0)
    assert m == pytest.approx(math.exp(-1)) and t == pytest.approx(math.exp(-2))


def test_track_terms_scale_with_coverage_and_errors() -> None:
    """Perfect tracking of the whole reference = (1, 1); half coverage halves both; MPJPE σ
    gives e^−1; a too-short rollout (NaN errors) scores 0."""
    assert rw.track_terms(0.0, 0.0, 1.0, 100.0, 2.0) == (1.0, 1.0)
    assert rw.track_terms(0.0, 0.0, 0.5, 100.0, 2.0) == (0.5, 0.5)
    pos, acc = rw.track_terms(100.0, 2.0, 1.0, 100.0, 2.0)
    assert pos == pytest.approx(math.exp(-1)) and acc == pytest.approx(math.exp(-1))
    assert rw.track_terms(float("nan"), 1.0, 1.0, 100.0, 2.0) == (0.0, 0.0)


def test_score_respects_ablation_switches() -> None:
    """Switched-off terms are kept in the record but not in the total."""
    full = rw.score(1.0, (0.2, 0.3), (0.4, 0.5), RewardConfig())
    assert full.total == pytest.approx(2.4) and full.dist == pytest.approx(0.5)
    no_dist = rw.score(1.0, (0.2, 0.3), (0.4, 0.5), RewardConfig(dist=False))
    assert no_dist.total == pytest.approx(1.9) and no_dist.dist_motion == 0.2
    no_track = rw.score(1.0, (0.2, 0.3), (0.4, 0.5), RewardConfig(track=False))
    assert no_track.total == pytest.approx(1.5)


def test_reward_context_format_only_scores_malformed_zero() -> None:
    """Without physics (format-only reward) a malformed response totals 0, a good one 1."""
    cfg = GrpoConfig(rewards=RewardConfig(dist=False, track=False))
    ctx = RewardContext(cfg, None)
    parsed = [parse_response(t, N, K) for t in (GOOD, "<think>unclosed")]
    out = ctx.score(parsed, [Prompt("c", "wave")] * 2, [0, 1])
    assert [t.total for t in out.terms] == [1.0, 0.0] and out.outcomes == [None, None]


def test_reward_context_refuses_physics_terms_without_pool() -> None:
    """r_track on but no physics pool: refused when the context is built."""
    with pytest.raises(ValueError, match="physics"):
        RewardContext(GrpoConfig(rewards=RewardConfig(dist=False)), None)


def test_config_validation_messages() -> None:
    """K < 2, all terms off and an unknown variant are rejected with the key named."""
    with pytest.raises(ConfigError, match="num_generations"):
        from_mapping(GrpoConfig, {"num_generations": 1})
    with pytest.raises(ConfigError, match="at least one"):
        from_mapping(GrpoConfig, {"rewards": {"format": False, "dist": False, "track": False}})
    with pytest.raises(ConfigError, match="variant"):
        from_mapping(GrpoConfig, {"variant": "no_such_row"})


def test_params_yaml_grpo_block_is_valid() -> None:
    """The repository's params.yaml grpo block builds a GrpoConfig."""
    from lla_tasks.config import load_params
    from tests.conftest import REPO_ROOT

    cfg = from_mapping(GrpoConfig, load_params(REPO_ROOT / "params.yaml")["grpo"], "grpo")
    assert cfg.num_generations >= 2 and cfg.beta > 0


def test_round_prompts_cover_each_prompt_once_per_epoch() -> None:
    """Rounds walk a seeded permutation: one epoch visits every prompt exactly once."""
    prompts = [Prompt(f"c{i}", f"t{i}") for i in range(6)]
    seen = [p for s in range(3) for p in round_prompts(prompts, s, 2, seed=0)]
    assert sorted(p.clip_id for p in seen) == sorted(p.clip_id for p in prompts)
    assert round_prompts(prompts, 1, 2, 0) == round_prompts(prompts, 1, 2, 0)


def test_wilson_interval_hand_case() -> None:
    """5/10 → (0.2366, 0.7634); 0/20 has a lower bound of 0 and an upper bound > 0."""
    lo, hi = wilson_interval(5, 10)
    assert lo == pytest.approx(0.2366, abs=1e-4) and hi == pytest.approx(0.7634, abs=1e-4)
    lo, hi = wilson_interval(0, 20)
    assert lo == 0.0 and 0.1 < hi < 0.2


def test_mean_interval_hand_case() -> None:
    """(1, 2, 3): mean 2, half-width 1.96·1/√3; NaN ignored."""
    d = mean_interval([1.0, 2.0, 3.0, float("nan")])
    assert d["mean"] == 2.0 and d["ci95"] == pytest.approx(1.96 / math.sqrt(3)) and d["n"] == 3


def test_warmup_lr_is_linear_then_constant() -> None:
    """With 4 warm-up steps the rate is lr/4, lr/2, 3lr/4, lr, lr, …; 0 means constant."""
    from lla_tasks.lla.grpo.train import warmup_lr

    cfg = GrpoConfig(lr=1e-4, warmup_steps=4)
    assert [warmup_lr(cfg, s) for s in range(6)] == pytest.approx(
        [2.5e-5, 5e-5, 7.5e-5, 1e-4, 1e-4, 1e-4])
    assert warmup_lr(GrpoConfig(lr=1e-4, warmup_steps=0), 0) == 1e-4


def test_table_lists_missing_rows_as_not_run() -> None:
    """Table 2 shows a variant without a report as "not run", never with invented numbers."""
    from lla_tasks.stages.grpo import table_markdown

    cell = {"mean": 1.0, "ci95": 0.1, "n": 4}
    heldout = {"reward_full": cell, "r_format": cell, "r_dist": cell, "r_track": cell,
               "coverage": cell, "mpjpe_mm": cell, "success_rate": 0.25,
               "success_ci95": [0.05, 0.7], "well_formed_rate": 1.0, "prompts": 4,
               "responses": 4, "executors": ["kinematic"]}
    md = table_markdown({"full": {"steps": 3, "heldout": heldout}})
    assert "w/o r_dist | not run" in md and "| 25.0 [5.0, 70.0] |" in md
