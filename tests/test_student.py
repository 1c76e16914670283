"""The token-driven student: CVAE maths, masking, DAgger schedule and resume, the
reference-free run-time path, and its Executor."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest
import torch

from lla_tasks.config import from_mapping
from lla_tasks.control.student.config import CvaeConfig, MaskConfig, StudentConfig
from lla_tasks.control.student.dagger import (
    ClipTokens,
    beta_schedule,
    latest_checkpoint,
    train_student,
)
from lla_tasks.control.student.masking import goal_terms, sample_keep_mask
from lla_tasks.control.student.model import StudentCVAE, gaussian_kl
from lla_tasks.control.student.policy import (
    StudentController,
    load_student,
    steps_per_token,
    token_at,
    token_window,
)
from lla_tasks.sim.config import TeacherConfig

TINY_TEACHER = {"num_envs": 4, "num_steps_per_env": 8, "iterations": 2, "save_interval": 2,
                "eval_episodes": 0, "warm_start_steps": 4, "warm_start_epochs": 2,
                "ppo": {"actor_hidden": [32, 32], "critic_hidden": [32, 32],
                        "num_mini_batches": 2, "num_learning_epochs": 1}}
TINY_STUDENT = {"cvae": {"latent_dim": 4, "prior_hidden": [16], "encoder_hidden": [16],
                         "decoder_hidden": [16]},
                "dagger": {"iterations": 3, "num_envs": 2, "steps_per_iteration": 12,
                           "epochs": 1, "batch_size": 8, "eval_clips": 1}}
N_CB, K, D = 2, 8, 3


class KilledError(Exception):
    """Stands in for the process being killed."""


def _model(cfg: CvaeConfig | None = None, nj: int = 5) -> StudentCVAE:
    torch.manual_seed(0)
    codebooks = torch.randn(N_CB, K, D)
    return StudentCVAE(cfg or CvaeConfig(latent_dim=6, prior_hidden=(16,), encoder_hidden=(16,),
                                         decoder_hidden=(16,)), 6 + 3 * nj, nj, nj, codebooks,
                       N_CB, K)


# ---------------------------------------------------------------------- CVAE maths
def test_kl_matches_the_closed_form_of_two_gaussians() -> None:
    """KL(N(1, 1) ‖ N(0, 2²)) = ln 2 + (1 + 1) / 8 − 1/2, summed over independent dims."""
    expected = math.log(2.0) + 2.0 / 8.0 - 0.5
    mu_q, ls_q = torch.tensor([[1.0, 1.0]]), torch.zeros(1, 2)
    mu_p, ls_p = torch.zeros(1, 2), torch.full((1, 2), math.log(2.0))
    assert gaussian_kl(mu_q, ls_q, mu_p, ls_p).item() == pytest.approx(2 * expected, rel=1e-6)
    assert gaussian_kl(mu_p, ls_p, mu_p, ls_p).item() == pytest.approx(0.0, abs=1e-7)


def test_kl_agrees_with_a_monte_carlo_estimate() -> None:
    """E_q[log q − log p] over 200k samples matches the closed form within 2%."""
    g = torch.Generator().manual_seed(0)
    mu_q, ls_q = torch.tensor([0.3, -1.0]), torch.tensor([-0.5, 0.2])
    mu_p, ls_p = torch.tensor([0.0, 0.5]), torch.tensor([0.1, -0.3])
    x = mu_q + torch.exp(ls_q) * torch.randn(200_000, 2, generator=g)
    q = torch.distributions.Normal(mu_q, torch.exp(ls_q))
    p = torch.distributions.Normal(mu_p, torch.exp(ls_p))
    mc = (q.log_prob(x) - p.log_prob(x)).sum(-1).mean().item()
    assert gaussian_kl(mu_q, ls_q, mu_p, ls_p).item() == pytest.approx(mc, rel=0.02)


def test_cvae_shapes_and_residual_encoder_mean() -> None:
    """Outputs have the documented shapes; E's mean is the prior's plus the residual."""
    m, nj, b = _model(), 5, 7
    prop, goal = torch.randn(b, 6 + 3 * nj), torch.randn(b, 2 * nj + 9)
    ids, phase = torch.randint(0, K, (b, N_CB)), torch.rand(b)
    keep = sample_keep_mask(b, nj, MaskConfig())
    out = m(prop, goal, keep, ids, phase, noise=torch.zeros(b, 6))
    assert out["action"].shape == (b, nj) and out["kl"].shape == (b,)
    s, g = m.normalise(prop, goal)
    mu_r, _ = m.encoder_dist(s, g)
    torch.testing.assert_close(out["mu_enc"], out["mu_prior"] + mu_r)
    assert torch.all(out["kl"] >= 0)
    expected = gaussian_kl(out["mu_enc"], out["log_std_enc"], out["mu_prior"],
                           out["log_std_prior"])
    torch.testing.assert_close(out["kl"], expected)


def test_codebook_embedding_is_the_frozen_code_vectors() -> None:
    """The token embedding of ids (i, j) is codebook_0[i] ‖ codebook_1[j], not trained."""
    m = _model()
    ids = torch.tensor([[3, 5], [0, 7]])
    emb = m.embed_tokens(ids)
    torch.testing.assert_close(emb[0], torch.cat([m.codebooks[0, 3], m.codebooks[1, 5]]))
    assert not any(p is m.codebooks for p in m.parameters())
    with pytest.raises(ValueError, match="token ids"):
        m.embed_tokens(torch.tensor([[K, 0]]))


def test_prior_action_of_the_training_path_is_the_tokens_only_action() -> None:
    """``forward``'s ``action_prior`` with the goal fully masked is exactly what ``act`` does
    with tokens only: λ_P trains the run-time action itself."""
    m, nj, b = _model(), 5, 6
    prop, goal = torch.randn(b, 6 + 3 * nj), torch.randn(b, 2 * nj + 9)
    ids, phase = torch.randint(0, K, (b, N_CB)), torch.rand(b)
    out = m(prop, goal, torch.zeros(b, 2 * nj + 9), ids, phase, noise=torch.zeros(b, 6))
    torch.testing.assert_close(out["action_prior"], m.act(prop, ids, phase))


def _token_task(n: int, nj: int, seed: int):
    """Samples whose teacher action is a fixed function of the token ids alone (per-id
    offsets on the joints), so that only the tokens tell the actions apart."""
    from lla_tasks.control.student.dagger import DaggerData

    rng = np.random.default_rng(seed)
    ids = rng.integers(0, K, (n, N_CB))
    table = rng.normal(0.0, 1.0, (N_CB, K, nj))
    action = table[0, ids[:, 0]] + table[1, ids[:, 1]]
    return DaggerData(prop=rng.normal(0, 1, (n, 6 + 3 * nj)).astype(np.float32),
                      goal=np.concatenate([action, rng.normal(0, 1, (n, nj + 9))], 1
                                          ).astype(np.float32),
                      action=action.astype(np.float32), ids_robot=ids.astype(np.int16),
                      ids_human=ids.astype(np.int16),
                      phase=rng.random(n).astype(np.float32))


def test_prior_imitation_makes_tokens_only_actions_follow_the_tokens() -> None:
    """On a task where the goal gives the action away and the tokens determine it too, the
    encoder path alone leaves the tokens-only action far off; adding λ_P = 1 brings its error
    well below that (same data, seed and steps)."""
    from lla_tasks.control.student.dagger import train_epochs

    nj, data = 5, _token_task(1024, 5, 0)
    errors = {}
    for weight in (0.0, 1.0):
        cfg = from_mapping(StudentConfig, {
            "cvae": {"latent_dim": 8, "prior_hidden": [64], "encoder_hidden": [64],
                     "decoder_hidden": [64], "prior_imitation_weight": weight},
            "dagger": {"epochs": 30, "batch_size": 128, "lr": 3e-3}})
        m = _model(cfg.cvae, nj)
        opt = torch.optim.Adam(m.parameters(), lr=cfg.dagger.lr)
        train_epochs(m, opt, data, cfg, torch.Generator().manual_seed(0))
        a = m.act(torch.from_numpy(data.prop), torch.from_numpy(data.ids_robot.astype(np.int64)),
                  torch.from_numpy(data.phase))
        errors[weight] = float(((a - torch.from_numpy(data.action)) ** 2).sum(-1).mean())
    spread = float((data.action ** 2).sum(-1).mean())  # error of always acting 0
    assert errors[1.0] < 0.4 * spread, errors
    assert errors[1.0] < 0.5 * errors[0.0], errors


def test_lookahead_embedding_is_the_current_then_the_next_position() -> None:
    """With one position of lookahead, ids (a, b | c, d) embed as cb0[a] ‖ cb1[b] ‖ cb0[c] ‖
    cb1[d]; ids of one position only are refused."""
    m = _model(CvaeConfig(latent_dim=6, prior_hidden=(16,), encoder_hidden=(16,),
                          decoder_hidden=(16,), lookahead_tokens=1))
    emb = m.embed_tokens(torch.tensor([[3, 5, 1, 6]]))
    cb = m.codebooks
    torch.testing.assert_close(emb[0], torch.cat([cb[0, 3], cb[1, 5], cb[0, 1], cb[1, 6]]))
    assert m.vocab_dim == _model().vocab_dim + N_CB * D
    with pytest.raises(ValueError, match="2 positions"):
        m.embed_tokens(torch.tensor([[3, 5]]))
    learned = StudentCVAE(CvaeConfig(latent_dim=4, prior_hidden=(8,), encoder_hidden=(8,),
                                     decoder_hidden=(8,), token_embedding="learned",
                                     learned_embedding_dim=5, lookahead_tokens=1),
                          21, 5, 5, None, N_CB, K)
    e = learned.embed_tokens(torch.tensor([[1, 2, 1, 2]]))
    torch.testing.assert_close(e[0, :10], e[0, 10:])  # the same (sub-codebook, id) rows
    with pytest.raises(ValueError, match="lookahead_tokens"):
        CvaeConfig(lookahead_tokens=-1)


def test_learned_embedding_variant_builds() -> None:
    """``token_embedding: learned`` gives a trainable table of N·K rows."""
    cfg = CvaeConfig(latent_dim=4, prior_hidden=(8,), encoder_hidden=(8,), decoder_hidden=(8,),
                     token_embedding="learned", learned_embedding_dim=5)
    m = StudentCVAE(cfg, 21, 5, 5, None, N_CB, K)
    assert m.embedding.weight.shape == (N_CB * K, 5)
    assert m.embed_tokens(torch.tensor([[1, 2]])).shape == (1, N_CB * 5)


def test_tokens_only_action_never_reads_the_goal() -> None:
    """A fully masked goal that is NaN gives the same finite action as no goal at all."""
    m, nj, b = _model(), 5, 4
    prop, ids, phase = torch.randn(b, 6 + 3 * nj), torch.randint(0, K, (b, N_CB)), torch.rand(b)
    s, _ = m.normalise(prop, None)
    nan_goal = torch.full((b, 2 * nj + 9), float("nan"))
    gv = m.g_vocab(nan_goal, torch.zeros(b, 2 * nj + 9), ids, phase)
    mu, _ = m.prior_dist(s, gv)
    a_nan = m.decoder(torch.cat([s, mu], -1))
    a = m.act(prop, ids, phase)
    assert torch.all(torch.isfinite(a))
    torch.testing.assert_close(a_nan, a)


# ---------------------------------------------------------------------- masking
def test_mask_rates_match_the_configured_probabilities() -> None:
    """Keep rate per dim (1−p_tok)(1−p_term)(1−p_dim); whole-goal and whole-term rates."""
    cfg, nj, n = MaskConfig(tokens_only_prob=0.3, term_prob=0.2, dim_prob=0.1), 4, 100_000
    keep = sample_keep_mask(n, nj, cfg, torch.Generator().manual_seed(1)).numpy()
    terms = goal_terms(nj)
    assert keep.shape == (n, 2 * nj + 9) and set(np.unique(keep)) <= {0.0, 1.0}
    p_keep = 0.7 * 0.8 * 0.9
    tol = 5 * math.sqrt(p_keep * (1 - p_keep) / n)
    assert np.abs(keep.mean(0) - p_keep).max() < tol
    w = terms["root_pos"].stop - terms["root_pos"].start  # 3
    p_term_gone = 0.3 + 0.7 * (0.2 + 0.8 * 0.1 ** w)
    gone = (keep[:, terms["root_pos"]] == 0).all(1).mean()
    assert abs(gone - p_term_gone) < 5 * math.sqrt(p_term_gone * (1 - p_term_gone) / n)
    p_all = 0.3 + 0.7 * np.prod([0.2 + 0.8 * 0.1 ** (s.stop - s.start) for s in terms.values()])
    assert abs((keep == 0).all(1).mean() - p_all) < 5 * math.sqrt(p_all * (1 - p_all) / n)


def test_mask_config_checks_its_range() -> None:
    """A probability outside [0, 1] is refused with the allowed range."""
    with pytest.raises(ValueError, match=r"`term_prob` must be in the range \[0, 1\]"):
        MaskConfig(term_prob=1.5)


# ---------------------------------------------------------------------- DAgger schedule, timing
def test_beta_schedule_decays_geometrically_to_its_floor() -> None:
    """β_i = β_0 · decay^i, never below β_min; β_0 = 1 is pure teacher data."""
    cfg = from_mapping(StudentConfig, {"dagger": {"beta_start": 1.0, "beta_decay": 0.5,
                                                  "beta_min": 0.1}}).dagger
    betas = [beta_schedule(cfg, i) for i in range(6)]
    assert betas[:4] == [1.0, 0.5, 0.25, 0.125]
    assert betas[4:] == [0.1, 0.1]
    assert all(a >= b for a, b in zip(betas, betas[1:], strict=False))


def test_token_timing_covers_ten_control_steps_per_token() -> None:
    """0.2 s tokens at 50 Hz: 10 steps each; the last token is held past the end."""
    assert steps_per_token(4 / 20.0, 0.02) == 10
    pos, phase = token_at(np.array([0, 8, 9, 19, 200]), 10, np.array([3, 3, 3, 3, 3]))
    np.testing.assert_array_equal(pos, [0, 0, 1, 2, 2])
    np.testing.assert_allclose(phase, [0.1, 0.9, 0.0, 0.0, 0.1])
    with pytest.raises(ValueError, match="whole number"):
        steps_per_token(0.25, 0.02)


def test_token_window_reads_the_next_positions_and_holds_the_last() -> None:
    """Rows of a (3, 2) sequence: positions (0, 1), (1, 2), (2, 2 held); no lookahead is the
    current row alone."""
    seq = np.array([[10, 11], [20, 21], [30, 31]])
    np.testing.assert_array_equal(token_window(seq, np.array([0, 1, 2]), 1),
                                  [[10, 11, 20, 21], [20, 21, 30, 31], [30, 31, 30, 31]])
    np.testing.assert_array_equal(token_window(seq, np.array([1]), 0), [[20, 21]])
    assert token_window(seq, np.array([0]), 3).shape == (1, 8)


# ---------------------------------------------------------------------- with physics
@pytest.fixture(scope="module")
def sim(menagerie_root):
    from lla_tasks.sim.model import build_sim_model

    return build_sim_model(TeacherConfig().sim)


@pytest.fixture(scope="module")
def clips(sim):
    from lla_tasks.sim.reference import arm_wave_qpos, standing_qpos

    return [("stand", standing_qpos(sim, 1.0)), ("wave", arm_wave_qpos(sim, 1.0))]


@pytest.fixture(scope="module")
def clip_tokens(clips):
    rng = np.random.default_rng(0)
    s = len(clips[0][1]) // 10 + 1
    return ClipTokens(tuple(rng.integers(0, K, (s, N_CB)) for _ in clips),
                      tuple(rng.integers(0, K, (s, N_CB)) for _ in clips))


@pytest.fixture(scope="module")
def robot_tokens_by_clip(clips, clip_tokens):
    """``clip_tokens.robot`` keyed by clip id, as ``StudentController`` takes them."""
    return {c: t for (c, _), t in zip(clips, clip_tokens.robot, strict=True)}


@pytest.fixture(scope="module")
def teacher_path(tmp_path_factory, clips):
    from lla_tasks.sim.teacher import train_teacher

    out = tmp_path_factory.mktemp("teacher")
    train_teacher(from_mapping(TeacherConfig, TINY_TEACHER), clips, out, progress=False)
    return out / "policy.pt"


@pytest.fixture(scope="module")
def codebooks():
    return torch.randn(N_CB, K, D, generator=torch.Generator().manual_seed(0))


@pytest.fixture(scope="module")
def student_dir(tmp_path_factory, teacher_path, clips, clip_tokens, codebooks):
    """A tiny trained student under ``<root>/unitree_g1/``."""
    root = tmp_path_factory.mktemp("student")
    cfg = from_mapping(StudentConfig, {**TINY_STUDENT, "dagger": {**TINY_STUDENT["dagger"],
                                                                 "iterations": 1}})
    train_student(cfg, teacher_path, clips, clip_tokens, codebooks, 0.2, root / "unitree_g1")
    return root


def test_dagger_resume_continues_exactly_where_it_was_killed(tmp_path, teacher_path, clips,
                                                             clip_tokens, codebooks) -> None:
    """Killed after iteration 2 of 3, a rerun resumes at 2 and ends with the same weights as an
    uninterrupted run; the curves hold each iteration once."""
    cfg = from_mapping(StudentConfig, TINY_STUDENT)

    def kill_at_2(done: int) -> None:
        if done == 2:
            raise KilledError

    with pytest.raises(KilledError):
        train_student(cfg, teacher_path, clips, clip_tokens, codebooks, 0.2, tmp_path / "a",
                      on_iteration=kill_at_2)
    assert latest_checkpoint(tmp_path / "a").name == "iter_0001.pt"
    resumed = train_student(cfg, teacher_path, clips, clip_tokens, codebooks, 0.2, tmp_path / "a")
    assert resumed["start_iteration"] == 2 and resumed["iterations"] == 3
    with open(tmp_path / "a" / "curves.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["iteration"]) for r in rows] == [0, 1, 2]
    assert [float(r["beta"]) for r in rows] == [1.0, 0.5, 0.25]
    train_student(cfg, teacher_path, clips, clip_tokens, codebooks, 0.2, tmp_path / "b")
    a = torch.load(tmp_path / "a" / "policy.pt", weights_only=False)["model"]
    b = torch.load(tmp_path / "b" / "policy.pt", weights_only=False)["model"]
    for k in b:
        torch.testing.assert_close(a[k], b[k], rtol=0, atol=0)


def test_controller_tokens_mode_ignores_a_poisoned_reference(sim, student_dir, clips,
                                                              robot_tokens_by_clip) -> None:
    """In TrackingEnv, tokens-only actions are identical when every goal column is NaN."""
    from lla_tasks.sim.env import TrackingEnv
    from lla_tasks.sim.reference import ReferenceMotion

    policy = load_student(student_dir / "unitree_g1" / "policy.pt")
    refs = [ReferenceMotion.from_qpos(sim, q, 50.0, c) for c, q in clips]
    env = TrackingEnv(sim, policy.sim_config, refs, 2, auto_reset=False)
    env.reset_envs([0, 1], clips=[0, 1], frames=[0, 3], noise=False)
    obs = env.observations()
    poisoned = {"policy": obs["policy"].copy()}
    poisoned["policy"][:, policy.prop_dim:] = np.nan
    by_clip = robot_tokens_by_clip
    ctrl = StudentController(policy, by_clip, "tokens")
    a, b = ctrl(obs, env), ctrl(poisoned, env)
    assert np.all(np.isfinite(b))
    np.testing.assert_array_equal(a, b)
    unmasked = StudentController(policy, by_clip, "unmasked")(obs, env)
    assert unmasked.shape == a.shape and not np.array_equal(unmasked, a)


def test_runtime_executes_tokens_without_any_reference(sim, student_dir, monkeypatch) -> None:
    """With every way of building a reference made to fail, the student still executes the
    tokens: S tokens run 10·S steps (or stop at a fall), and the log writes as MCAP."""
    import lla_tasks.sim.env as env_mod
    import lla_tasks.sim.reference as ref_mod
    from lla_tasks.control.student.executor import StudentExecutor
    from lla_tasks.lla.command import ExecutionResult
    from lla_tasks.sim.mcap_log import write_rollout_mcap

    def forbidden(*args, **kwargs):
        raise AssertionError("the run-time path built or read a reference")

    monkeypatch.setattr(env_mod.ReferenceLibrary, "__init__", forbidden)
    monkeypatch.setattr(ref_mod.ReferenceMotion, "from_qpos", forbidden)
    monkeypatch.setattr(ref_mod, "load_reference", forbidden)
    ex = StudentExecutor(student_dir)
    tokens = np.random.default_rng(1).integers(0, K, (4, N_CB))
    res = ex.execute_tokens(tokens, "unitree_g1", seed=3)
    assert isinstance(res, ExecutionResult)
    assert res.executor.startswith("student (tokens only")
    assert res.reference_qpos.shape == (0, sim.model.nq) and math.isnan(res.tracking_error_mm)
    steps = len(res.qpos) - 1
    assert res.qpos.shape[1] == sim.model.nq and 1 <= steps <= 40
    assert steps == 40 or res.fell
    assert res.duration_s == pytest.approx(steps * 0.02)
    assert res.details["steps_per_token"] == 10 and res.details["seed"] == 3
    monkeypatch.undo()
    path = write_rollout_mcap(student_dir / "run.mcap", res.sim, res.record,
                              {"clip_id": "command", "controller": res.executor})
    assert path.stat().st_size > 0


def test_controller_gets_each_clips_own_tokens_in_any_batching(sim, student_dir, clips,
                                                                 robot_tokens_by_clip) -> None:
    """``rollout_clips`` in batches of one clip, two episodes each, reorders environments;
    every step's ids are still the tokens of the clip that environment tracks."""
    from lla_tasks.sim.reference import ReferenceMotion
    from lla_tasks.sim.rollout import rollout_clips

    policy = load_student(student_dir / "unitree_g1" / "policy.pt")
    refs = [ReferenceMotion.from_qpos(sim, q, 50.0, c) for c, q in clips]
    by_clip = robot_tokens_by_clip
    ctrl = StudentController(policy, by_clip, "tokens")
    seen: list[tuple[str, np.ndarray, np.ndarray]] = []
    ids = ctrl.ids

    def spy(clip_ids, frame):
        out = ids(clip_ids, frame)
        seen.extend((c, f, row) for c, f, row in zip(clip_ids, frame, out[0], strict=True))
        return out

    ctrl.ids = spy
    rollout_clips(sim, policy.sim_config, refs, ctrl, 1e9, batch_size=1, episodes=2)
    assert {c for c, _, _ in seen} == {"stand", "wave"}
    for c, f, row in seen:
        p = min((int(f) + 1) // 10, len(by_clip[c]) - 1)
        np.testing.assert_array_equal(row[:N_CB], by_clip[c][p])
    with pytest.raises(KeyError, match="no tokens"):
        StudentController(policy, {}, "tokens").ids(["stand"], np.array([0]))


@pytest.mark.parametrize("lookahead", [0, 1])
def test_runtime_feeds_the_next_token_only_with_lookahead(tmp_path, sim, teacher_path, clips,
                                                          clip_tokens, codebooks, lookahead,
                                                          monkeypatch) -> None:
    """A student trained (DAgger) with ``lookahead_tokens`` L receives, at run-time step t,
    the codes of positions p … p + L with p = (t + 1) // 10, the last one held."""
    from lla_tasks.control.student.policy import StudentPolicy
    from lla_tasks.control.student.runtime import TokenRuntime

    cfg = from_mapping(StudentConfig, {**TINY_STUDENT,
                                       "cvae": {**TINY_STUDENT["cvae"],
                                                "lookahead_tokens": lookahead},
                                       "dagger": {**TINY_STUDENT["dagger"], "iterations": 1}})
    train_student(cfg, teacher_path, clips, clip_tokens, codebooks, 0.2, tmp_path)
    policy = load_student(tmp_path / "policy.pt")
    assert policy.lookahead == lookahead
    seen: list[np.ndarray] = []
    act = StudentPolicy.act

    def spy(self, prop, ids, phase, goal=None):
        seen.append(np.asarray(ids).copy())
        return np.zeros_like(act(self, prop, ids, phase, goal))  # hold the nominal pose

    monkeypatch.setattr(StudentPolicy, "act", spy)
    tokens = np.array([[0, 1], [2, 3], [4, 5]])
    TokenRuntime(sim, policy, 0.6, 60.0).run(tokens)
    assert len(seen) == 30
    for t in (0, 8, 9, 18, 19, 29):
        p = min((t + 1) // 10, 2)
        expected = [tokens[p]] + ([tokens[min(p + 1, 2)]] if lookahead else [])
        np.testing.assert_array_equal(seen[t], np.concatenate(expected)[None], err_msg=f"t={t}")


def test_runtime_fall_detection_without_a_reference(sim, student_dir) -> None:
    """Standing is not a fall; a torso low over the floor or lying on its side is."""
    import mujoco

    from lla_tasks.control.student.runtime import TokenRuntime

    rt = TokenRuntime(sim, load_student(student_dir / "unitree_g1" / "policy.pt"), 0.6, 60.0)
    rt._reset()
    assert rt._fall(rt._state()) == "ok"
    rt.data.qpos[2] = 0.3 * sim.nominal_qpos[2]
    mujoco.mj_kinematics(sim.model, rt.data)
    assert rt._fall(rt._state()) == "anchor_height"
    rt._reset()
    rt.data.qpos[2] += 1.0  # high enough that only the tilt can fire
    rt.data.qpos[3:7] = [math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0]  # 90° roll
    mujoco.mj_kinematics(sim.model, rt.data)
    assert rt._fall(rt._state()) == "tilt"


def test_make_executor_prefers_a_trained_student(tmp_path, student_dir, monkeypatch) -> None:
    """With ``<student_dir>/<robot>/policy.pt`` the command runs the student; without, the
    decode-then-track executor."""
    import lla_tasks.tokenizer.tokens as tok_mod
    from lla_tasks.control.student.executor import StudentExecutor
    from lla_tasks.lla.command import DecodeExecutor, make_executor
    from lla_tasks.lla.config import CommandConfig

    monkeypatch.setattr(tok_mod, "load_tokenizer", lambda *a, **k: object())
    with_student = make_executor(CommandConfig(student_dir=str(student_dir)))
    assert isinstance(with_student, StudentExecutor)
    assert isinstance(with_student.fallback, DecodeExecutor)
    assert isinstance(make_executor(CommandConfig(student_dir=str(tmp_path / "none"))),
                      DecodeExecutor)


def _clip_tables(root):
    """6 retargeted clips with robot tokens: a..d train, e, f test; the filter keeps a, b, e."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    splits = {"a": "train", "b": "train", "c": "train", "d": "train", "e": "test", "f": "test"}
    qdir = root / "retarget" / "unitree_g1" / "qpos"
    qdir.mkdir(parents=True)
    for c in splits:
        np.save(qdir / f"{c}.npy", np.zeros((2, 3)))
    (root / "tokens").mkdir()
    pq.write_table(pa.table({"clip_id": list(splits), "split": list(splits.values()),
                             "embodiment": ["robot"] * len(splits)}),
                   root / "tokens" / "tokens.parquet")
    (root / "filter" / "unitree_g1").mkdir(parents=True)
    pq.write_table(pa.table({"clip_id": list(splits),
                             "executable": [c in "abe" for c in splits]}),
                   root / "filter" / "unitree_g1" / "executable.parquet")


@pytest.mark.parametrize(("train_clips", "want_train"), [("executable", ["a", "b"]),
                                                         ("retargeted", ["a", "b", "c", "d"])])
def test_select_clips_trains_on_the_chosen_set_and_evaluates_executable_heldout(
        tmp_path, train_clips: str, want_train: list[str]) -> None:
    """``train_clips`` picks the training clips; evaluation is the held-out executable clips."""
    from lla_tasks.config import from_mapping
    from lla_tasks.control.student.config import StudentConfig
    from lla_tasks.stages.student import select_clips

    _clip_tables(tmp_path)
    cfg = from_mapping(StudentConfig, {"retarget_dir": str(tmp_path / "retarget"),
                                       "tokens_dir": str(tmp_path / "tokens"),
                                       "filter_dir": str(tmp_path / "filter"),
                                       "train_clips": train_clips})
    sel = select_clips(cfg)
    assert sel["train"] == want_train and sel["eval"] == ["e"] and sel["heldout"]


def _wrist_heights(sim, qpos: np.ndarray) -> np.ndarray:
    """``(T, 2)`` world heights of the two wrist bodies, straight from MuJoCo's kinematics."""
    import mujoco

    m, d = sim.model, mujoco.MjData(sim.model)
    ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n)
           for n in ("left_wrist_yaw_link", "right_wrist_yaw_link")]
    out = []
    for q in qpos:
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        out.append(d.xpos[ids, 2].copy())
    return np.asarray(out)


def test_end_effector_height_error_catches_standing_through_a_wave(sim) -> None:
    from lla_tasks.control.student.runtime import tracking_errors
    from lla_tasks.sim.reference import arm_wave_qpos, forward_kinematics, standing_qpos

    def height_error(tracked, ref_qpos):
        return tracking_errors(sim, tracked, ref_qpos)[1]

    stand, wave = standing_qpos(sim, 2.0), arm_wave_qpos(sim, 2.0, amplitude=1.2)
    stood, _ = forward_kinematics(sim, stand, sim.tracked_bodies)  # (T, K, 3)
    assert height_error(stood, stand) == pytest.approx(0.0, abs=1e-9)
    lifted = stand.copy()
    lifted[:, 2] += 0.07  # the whole robot 7 cm higher: every end effector off by 7 cm
    assert height_error(stood, lifted) == pytest.approx(0.07, abs=1e-9)
    # Standing while the clip waves: the error is the largest wrist height gap.
    expected = np.max(np.abs(_wrist_heights(sim, stand) - _wrist_heights(sim, wave)))
    assert expected > 0.25
    assert height_error(stood, wave) == pytest.approx(expected, abs=1e-9)
    assert math.isnan(height_error(stood[:0], wave))
    # The MPJPE from the same pass is root-relative: a rigid 7 cm lift costs nothing.
    assert tracking_errors(sim, stood, lifted)[0] == pytest.approx(0.0, abs=1e-6)


def test_scored_reason_checks_end_effectors_before_the_mean_error() -> None:
    from lla_tasks.stages.student import _scored_reason

    cfg = StudentConfig(mpjpe_threshold_mm=100.0, end_effector_height_m=0.25)
    assert _scored_reason(46.0, 0.54, cfg) == "end_effector_height"
    assert _scored_reason(120.0, 0.10, cfg) == "mpjpe"
    assert _scored_reason(46.0, 0.10, cfg) == "ok"
    with pytest.raises(ValueError, match="end_effector_height_m"):
        StudentConfig(end_effector_height_m=0.0)


def test_survival_is_the_share_of_the_clip_and_at_most_one() -> None:
    """9 of 10 steps is 0.9; a run-time execution longer than the clip counts as 1, not more."""
    from lla_tasks.sim.rollout import RolloutResult, summarize

    def res(clip: str, steps: int, ok: bool = True) -> RolloutResult:
        return RolloutResult(clip, ok, "ok" if ok else "anchor_height", [], 11, steps, 10.0,
                             float("nan"), "x")

    assert summarize([res("a", 9)])["survival"] == pytest.approx(0.9)
    assert summarize([res("a", 30)])["survival"] == 1.0
    assert summarize([res("a", 30), res("b", 5, False)])["survival"] == pytest.approx(0.75)


def test_per_clip_summary_counts_every_episode_of_a_clip() -> None:
    """Three episodes of one clip (two successes) give 2/3 and their mean MPJPE, not the last
    episode's verdict; clips keep their first-seen order."""
    from lla_tasks.sim.rollout import RolloutResult
    from lla_tasks.stages.student import per_clip_summary

    def res(clip: str, ok: bool, mm: float) -> RolloutResult:
        return RolloutResult(clip, ok, "ok" if ok else "end_effector_height", [], 11, 10, mm,
                             float("nan"), "x")

    out = per_clip_summary([res("b", True, 10.0), res("a", False, 40.0), res("b", True, 20.0),
                            res("b", False, 60.0)])
    assert list(out) == ["b", "a"]
    assert out["b"]["episodes"] == 3 and out["b"]["success_rate"] == pytest.approx(2 / 3)
    assert out["b"]["mpjpe_mm"] == pytest.approx(30.0)
    assert out["b"]["reasons"] == {"end_effector_height": 1, "ok": 2}
    assert out["a"] == {"episodes": 1, "success_rate": 0.0, "mpjpe_mm": 40.0,
                        "reasons": {"end_effector_height": 1}}


def test_imitation_weights_express_the_error_in_radians_or_newton_metres() -> None:
    """radians weighs joint j by scale_j², torque by effort_j², each normalised to mean 1."""
    from lla_tasks.control.student.dagger import imitation_weights

    scale, effort = np.array([0.01, 0.02, 0.04]), np.array([5.0, 25.0, 100.0])
    np.testing.assert_allclose(imitation_weights("action", scale, effort), 1.0)
    w = imitation_weights("radians", scale, effort)
    np.testing.assert_allclose(w, np.array([1.0, 4.0, 16.0]) / 7.0)
    w = imitation_weights("torque", scale, effort)
    np.testing.assert_allclose(w, np.array([1.0, 25.0, 400.0]) / 142.0)
    with pytest.raises(ValueError, match="unknown loss units"):
        imitation_weights("furlongs", scale, effort)


def test_train_epochs_weighs_each_joints_squared_error() -> None:
    """With a learning rate too small to move the weights, the reported imitation loss is the
    weighted squared error of the untrained student: weight nj on one joint gives nj times
    that joint's mean squared error."""
    from lla_tasks.control.student.dagger import train_epochs

    nj, data = 5, _token_task(256, 5, 1)
    cfg = from_mapping(StudentConfig, {
        "cvae": {"latent_dim": 4, "prior_hidden": [8], "encoder_hidden": [8],
                 "decoder_hidden": [8], "prior_imitation_weight": 1.0},
        "mask": {"tokens_only_prob": 1.0},  # the training prior sees what act() sees
        "dagger": {"epochs": 1, "batch_size": 256, "lr": 1e-30}})
    m = _model(cfg.cvae, nj)
    opt = torch.optim.Adam(m.parameters(), lr=cfg.dagger.lr)
    with torch.no_grad():
        m.set_normalizer(torch.from_numpy(data.prop), torch.from_numpy(data.goal))
        a = m.act(torch.from_numpy(data.prop), torch.from_numpy(data.ids_robot.astype(np.int64)),
                  torch.from_numpy(data.phase))
    err = ((a - torch.from_numpy(data.action)) ** 2).mean(0).numpy()  # (nj,) tokens-only path
    w = np.zeros(nj)
    w[3] = nj
    out = train_epochs(m, opt, data, cfg, torch.Generator().manual_seed(0), w)
    assert out["prior_imitation_loss"] == pytest.approx(nj * err[3], rel=1e-4)


def test_rest_pose_is_the_clips_shared_start_at_the_origin_heading_zero() -> None:
    """Two first frames at other places and headings, pitched 0.1 rad forward: the rest pose
    is at x = y = 0 with heading 0, keeps the 0.1 rad pitch, the mean height and the mean
    joint angles."""
    from lla_tasks.control.student.runtime import rest_pose
    from lla_tasks.sim.quat import quat_from_axis_angle, quat_mul, yaw_quat

    z, y = np.array([0.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.0])
    pitch = quat_from_axis_angle(y, 0.1)
    frames = np.zeros((2, 9))
    for i, (xy, heading, height, joints) in enumerate(
            (((3.0, -1.0), 0.7, 0.78, (0.2, -0.4)), ((-2.0, 5.0), -2.5, 0.80, (0.4, 0.0)))):
        frames[i, :2], frames[i, 2], frames[i, 7:] = xy, height, joints
        frames[i, 3:7] = quat_mul(quat_from_axis_angle(z, heading), pitch)
    frames[1, 3:7] *= -1.0  # the other hemisphere: the same rotation
    rest = rest_pose(frames)
    np.testing.assert_allclose(rest[:3], [0.0, 0.0, 0.79])
    np.testing.assert_allclose(yaw_quat(rest[3:7]), [1.0, 0.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(rest[3:7], pitch, atol=1e-12)
    np.testing.assert_allclose(rest[7:], [0.3, -0.2])
    with pytest.raises(ValueError, match="first frames"):
        rest_pose(np.zeros((0, 9)))


def test_runtime_starts_from_the_students_rest_pose(sim, student_dir, clips) -> None:
    """The trained student stores the rest pose of its clips' first frames and every run
    starts there (joint angles exactly, before the first step); without one, the nominal
    pose."""
    from lla_tasks.control.student.runtime import TokenRuntime, rest_pose

    policy = load_student(student_dir / "unitree_g1" / "policy.pt")
    expected = rest_pose(np.stack([q[0] for _, q in clips]))
    np.testing.assert_allclose(policy.start_qpos, expected)
    tokens = np.zeros((2, N_CB), np.int64)
    roll = TokenRuntime(sim, policy, 0.6, 60.0).run(tokens)
    np.testing.assert_allclose(roll.qpos[0, sim.qpos_adr], expected[sim.qpos_adr], atol=1e-12)
    bent = expected.copy()
    bent[sim.qpos_adr[:6]] += 0.05  # any other start: the left leg bent a little more
    policy.start_qpos = bent
    roll = TokenRuntime(sim, policy, 0.6, 60.0).run(tokens)
    np.testing.assert_allclose(roll.qpos[0, sim.qpos_adr], bent[sim.qpos_adr], atol=1e-12)
    policy.start_qpos = None
    roll = TokenRuntime(sim, policy, 0.6, 60.0).run(tokens)
    np.testing.assert_allclose(roll.qpos[0, sim.qpos_adr], sim.nominal_q, atol=1e-12)
