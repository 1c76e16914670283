"""Training, resume, determinism, export and decode of the tokenizer on a tiny dataset.

The dataset: a few embedded synthetic clips ingested for real; robot features are a fixed
random map of the human features laid out like the G1's 110-d canonical vector (the real
retargeter is not needed to test the tokenizer), and one clip is left human-only.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import torch

from lla_tasks.config import from_mapping
from lla_tasks.io.clip_store import load_clip_features, read_clip_table
from lla_tasks.tokenizer.config import TokenizerConfig

torch.set_num_threads(1)

ROBOT_DIM = 110  # unitree_g1: 1 + 3 + 1 + 3 + 29 + 29 + 3·14 + 2
TINY = {"num_codebooks": 2, "codebook_size": 8, "code_dim": 4, "width": 16, "depth": 1,
        "window": 16, "batch_size": 8, "steps": 30, "lr": 3e-3, "warmup_steps": 0,
        "log_every": 5, "ckpt_every": 10, "device": "cpu", "kmeans_iters": 2}


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny ingest + retarget layout: 6 synthetic clips, 5 with robot features."""
    from lla_tasks.stages.ingest import IngestConfig, run

    root = tmp_path_factory.mktemp("tok")
    run(from_mapping(IngestConfig, {
        "out_dir": str(root / "ingest"), "val_fraction": 0.2, "test_fraction": 0.2,
        "synthetic": {"num_clips": 6, "min_seconds": 2.0, "max_seconds": 3.0}}))
    rng = np.random.default_rng(0)
    proj = rng.normal(size=(263, ROBOT_DIM)).astype(np.float32) / np.sqrt(263)
    out = root / "retarget" / "unitree_g1" / "features"
    out.mkdir(parents=True)
    records = read_clip_table(root / "ingest")
    for rec in records[:-1]:
        f = load_clip_features(root / "ingest", rec.clip_id)
        robot = np.tanh(np.concatenate([f, f[-1:]]) @ proj)  # one frame longer, like T20
        np.save(out / f"{rec.clip_id}.npy", robot.astype(np.float32))
    return root


def tiny_cfg(root: Path, name: str, **over: object) -> TokenizerConfig:
    return from_mapping(TokenizerConfig, {
        **TINY, "ingest_dir": str(root / "ingest"), "retarget_dir": str(root / "retarget"),
        "filter_dir": str(root / "filter"), "model_dir": str(root / name / "model"),
        "tokens_dir": str(root / name / "tokens"), "reports_dir": str(root / name / "reports"),
        **over})


def _fit(cfg: TokenizerConfig):
    from lla_tasks.stages.tokenizer import fit, prepare

    return fit(cfg, prepare(cfg), Path(cfg.model_dir), progress=False)


def _fixed_batch(cfg: TokenizerConfig) -> tuple[dict, object]:
    from lla_tasks.stages.tokenizer import prepare
    from lla_tasks.tokenizer.data import WindowSampler
    from lla_tasks.tokenizer.train import _to_tensors

    prep = prepare(cfg)
    sampler = WindowSampler(prep.train_clips, cfg.window, prep.norms["human"],
                            prep.norms["robot"], prep.human_mirror, None, 0.0)
    batch = _to_tensors(sampler.sample(32, np.random.default_rng(123)), torch.device("cpu"))
    return batch, prep


def test_loss_decreases(dataset: Path) -> None:
    """On a fixed batch, the loss after 80 steps is well below the untrained model's."""
    from lla_tasks.tokenizer.model import DualVQVAE
    from lla_tasks.tokenizer.train import compute_losses

    cfg = tiny_cfg(dataset, "loss", mirror_prob=0.0, steps=80, log_every=10)
    batch, prep = _fixed_batch(cfg)
    torch.manual_seed(cfg.seed)
    fresh = DualVQVAE(cfg, 263, ROBOT_DIM).eval()
    tok, training = _fit(cfg)
    with torch.no_grad():
        before = compute_losses(fresh, batch, cfg, prep.slices)["loss"]
        after = compute_losses(tok.model.eval(), batch, cfg, prep.slices)["loss"]
    assert float(after) < 0.7 * float(before)
    assert len(training["history"]) == 8
    assert (Path(cfg.model_dir) / "loss.csv").read_text().startswith("step,")


def test_same_seed_same_token_bytes(dataset: Path) -> None:
    """Two trainings with one seed give byte-identical tokens; another seed does not."""
    from lla_tasks.stages.tokenizer import prepare

    cfg = tiny_cfg(dataset, "det_a", steps=12)
    clips = prepare(cfg).data.clips
    tok_a, _ = _fit(cfg)
    tok_b, _ = _fit(dataclasses.replace(cfg, model_dir=str(dataset / "det_b" / "model")))
    tok_c, _ = _fit(dataclasses.replace(cfg, seed=1, model_dir=str(dataset / "det_c" / "model")))
    a = [tok_a.encode(c.human, "human").tobytes() for c in clips]
    b = [tok_b.encode(c.human, "human").tobytes() for c in clips]
    c = [tok_c.encode(c.human, "human").tobytes() for c in clips]
    assert a == b and a != c


def test_resume_continues_exactly(dataset: Path) -> None:
    """Training 10 steps then resuming to 20 gives the weights of 20 uninterrupted steps."""
    straight = tiny_cfg(dataset, "straight", steps=20)
    tok_s, _ = _fit(straight)
    split = tiny_cfg(dataset, "split", steps=10)
    _fit(split)
    tok_r, training = _fit(dataclasses.replace(split, steps=20))
    assert training["steps"] == 20
    for k, v in tok_s.model.state_dict().items():
        assert torch.equal(v, tok_r.model.state_dict()[k]), k


def test_cross_branch_decodes_robot_from_human_tokens(dataset: Path) -> None:
    """Human tokens of a paired clip decode to robot features of the clip's length."""
    from lla_tasks.stages.tokenizer import prepare

    cfg = tiny_cfg(dataset, "cross")
    tok, _ = _fit(cfg)
    clip = next(c for c in prepare(cfg).data.clips if c.paired)
    ids = tok.encode(clip.human, "human")
    robot = tok.decode(ids, "robot", len(clip.robot))
    assert robot.shape == clip.robot.shape and np.isfinite(robot).all()
    assert ids.shape == (-(-len(clip.human) // 4), 2)


def test_cross_loss_switch(dataset: Path) -> None:
    """With ``cross_loss`` off the cross terms are zero; on, they are trained."""
    from lla_tasks.tokenizer.model import DualVQVAE
    from lla_tasks.tokenizer.train import compute_losses

    cfg = tiny_cfg(dataset, "switch")
    batch, prep = _fixed_batch(cfg)
    model = DualVQVAE(cfg, 263, ROBOT_DIM)
    with torch.no_grad():
        on = compute_losses(model, batch, cfg, prep.slices)
        off = compute_losses(model, batch, dataclasses.replace(cfg, cross_loss=False),
                             prep.slices)
    assert float(on["cross_robot_from_human"]) > 0 and float(on["cross_human_from_robot"]) > 0
    assert float(off["cross_robot_from_human"]) == 0 == float(off["cross_human_from_robot"])
    assert float(on["loss"]) > float(off["loss"])


def test_executable_filter_limits_pairs(dataset: Path, tmp_path: Path) -> None:
    """With the filter's table present only its successful clips count as paired."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from lla_tasks.tokenizer.data import load_data

    cfg = tiny_cfg(dataset, "filter", filter_dir=str(tmp_path))
    ids = [r.clip_id for r in read_clip_table(dataset / "ingest")]
    (tmp_path / "unitree_g1").mkdir()
    pq.write_table(pa.table({"clip_id": ids, "executable": [i == 0 for i in range(len(ids))]}),
                   tmp_path / "unitree_g1" / "executable.parquet")
    data = load_data(cfg)
    assert data.pairing == "filter" and [c.clip_id for c in data.clips if c.paired] == ids[:1]


def test_stage_writes_model_tokens_and_reports(dataset: Path) -> None:
    """``run`` writes the model, every clip's tokens (both embodiments) and the reports."""
    import pyarrow.parquet as pq

    from lla_tasks.stages.tokenizer import run
    from lla_tasks.tokenizer.tokens import text_to_ids

    cfg = tiny_cfg(dataset, "stage", steps=10)
    report = run(cfg, progress=False)
    model_dir, tokens_dir = Path(cfg.model_dir), Path(cfg.tokens_dir)
    for f in ("model.pt", "config.yaml", "norm_stats.npz", "loss.csv"):
        assert (model_dir / f).exists(), f
    table = pq.read_table(tokens_dir / "tokens.parquet").to_pylist()
    clips = read_clip_table(dataset / "ingest")
    assert sum(r["embodiment"] == "human" for r in table) == len(clips)
    assert sum(r["embodiment"] == "robot" for r in table) == len(clips) - 1
    for row in table:
        ids = np.load(tokens_dir / row["path"])
        np.testing.assert_array_equal(text_to_ids(row["text"], 2), ids)
    reports = Path(cfg.reports_dir)
    for f in ("tokenizer.json", "tokenizer.md", "tokenizer_loss.png", "tokenizer_usage.png"):
        assert (reports / f).exists(), f
    assert report["metrics"]["train"]["clips"] > 0
    assert len(report["metrics"]["codebooks_train"]["all"]["usage"]) == 2


def test_decode_human_joints_shape(dataset: Path) -> None:
    """Tokens decode to (4·S, 22, 3) joint positions, or a requested frame count."""
    from lla_tasks.tokenizer.decode import tokens_to_human_joints

    tok, _ = _fit(tiny_cfg(dataset, "decode", steps=5))
    ids = np.zeros((5, 2), np.int64)
    assert tokens_to_human_joints(tok, ids).shape == (20, 22, 3)
    assert tokens_to_human_joints(tok, ids, frames=18).shape == (18, 22, 3)


def test_clamp_joint_limits_counts_and_clamps(menagerie_root: Path) -> None:
    """Angles beyond the G1's ranges are clamped into them and counted per joint."""
    from lla_tasks.robots import get_robot, load_robot_model, nominal_qpos
    from lla_tasks.tokenizer.decode import clamp_joint_limits

    spec = get_robot("unitree_g1")
    try:
        model = load_robot_model(spec)
    except Exception as exc:  # noqa: BLE001 - no offline model: nothing to test against
        pytest.skip(f"robot model unavailable: {exc}")
    qpos = np.tile(nominal_qpos(model, spec), (4, 1))
    knee = model.jnt_qposadr[model.joint("left_knee_joint").id]
    lo, hi = model.joint("left_knee_joint").range
    qpos[1, knee], qpos[2, knee] = hi + 0.5, lo - 0.25
    clamped, rep = clamp_joint_limits(qpos, model)
    assert rep.violations == 2 and rep.frames_with_violation == 2
    assert rep.per_joint == {"left_knee_joint": 2}
    assert rep.max_excess_rad == pytest.approx(0.5)
    assert clamped[1, knee] == pytest.approx(hi) and clamped[2, knee] == pytest.approx(lo)
    np.testing.assert_array_equal(clamped[[0, 3]], qpos[[0, 3]])


def test_decode_robot_qpos_is_within_limits(dataset: Path, menagerie_root: Path) -> None:
    """tokens → robot features → qpos integrates the root and respects every joint range."""
    from lla_tasks.tokenizer.decode import tokens_to_robot

    tok, _ = _fit(tiny_cfg(dataset, "decode_robot", steps=5))
    try:
        motion = tokens_to_robot(tok, np.ones((6, 2), np.int64))
    except Exception as exc:  # noqa: BLE001
        pytest.skip(f"robot model unavailable: {exc}")
    from lla_tasks.robots import get_robot, load_robot_model

    model = load_robot_model(get_robot("unitree_g1"))
    assert motion.qpos.shape == (24, model.nq) and motion.features.shape == (24, ROBOT_DIM)
    lo, hi = model.jnt_range[1:, 0], model.jnt_range[1:, 1]
    joints = motion.qpos[:, 7:]
    assert (joints >= lo - 1e-9).all() and (joints <= hi + 1e-9).all()


def test_ablations_compare_variants_with_one_budget(dataset: Path) -> None:
    """The ablation table has the three variants, equal bits, and a winner per metric."""
    from lla_tasks.stages.tokenizer import run_ablations

    cfg = tiny_cfg(dataset, "ablate", steps=6)
    report = run_ablations(cfg, progress=False)
    variants = report["variants"]
    assert set(variants) == {"partitioned_cross", "single_codebook", "no_cross_loss"}
    assert variants["single_codebook"]["config"]["quantizer"] == [1, 64, 8]
    bits = {v["config"]["bits_per_step"] for v in variants.values()}
    assert bits == {6.0}
    assert all(v["training"]["steps"] == 6 for v in variants.values())
    assert all(row["winner"] in {*variants, "tie"} for row in report["table"])
    assert (Path(cfg.reports_dir) / "tokenizer_ablations.md").read_text().count("|") > 20


def test_filtered_out_clips_still_get_robot_tokens_unpaired(dataset: Path, tmp_path: Path
                                                            ) -> None:
    """Clips the filter rejected train only the human branch, but their retargeted robot
    features are still encoded: a robot row with ``paired: false`` whose ids are the robot
    encoder's tokens of those features; a clip without robot features has no robot row."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from lla_tasks.stages.tokenizer import run
    from lla_tasks.tokenizer.tokens import load_tokenizer

    records = read_clip_table(dataset / "ingest")
    ids = [r.clip_id for r in records]
    (tmp_path / "unitree_g1").mkdir()
    train = [r.clip_id for r in records[:-1] if r.split == "train"]
    rejected = set(train[1:2] + [r.clip_id for r in records[:-1] if r.split != "train"])
    assert rejected and train[:1]  # the fixture has clips to reject and a paired train clip
    pq.write_table(pa.table({"clip_id": ids, "executable": [c not in rejected for c in ids]}),
                   tmp_path / "unitree_g1" / "executable.parquet")
    cfg = tiny_cfg(dataset, "unpaired", steps=5, filter_dir=str(tmp_path))
    run(cfg, progress=False)
    robot = {r["clip_id"]: r for r in pq.read_table(Path(cfg.tokens_dir) / "tokens.parquet")
             .to_pylist() if r["embodiment"] == "robot"}
    assert set(robot) == set(ids[:-1])  # the last clip has no robot features
    assert {c for c, r in robot.items() if not r["paired"]} == rejected
    tok = load_tokenizer(cfg.model_dir)
    clip = sorted(rejected)[0]
    features = np.load(dataset / "retarget" / "unitree_g1" / "features" / f"{clip}.npy")
    np.testing.assert_array_equal(np.load(Path(cfg.tokens_dir) / robot[clip]["path"]),
                                  tok.encode(features, "robot"))
