"""AMASS reader (through smplx) on a tiny fake SMPL-H model, and HumanML3D text/index parsing.

The real SMPL-H model and AMASS data are licence-restricted and not here, so the tests write
files in the exact formats: a ``SMPLH_MALE.npz`` with every key smplx's ``SMPLH`` class loads
(v_template, shapedirs, posedirs, J_regressor, weights, kintree_table, f, hands_components*,
hands_mean*) but only 40 vertices, and AMASS ``*_poses.npz`` clips (poses (F, 156), trans,
betas (16), gender, mocap_framerate).
"""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import pytest
import torch

from lla_tasks.errors import BadClipError, MissingAssetError
from lla_tasks.io.amass import find_body_model, load_amass_motion
from lla_tasks.io.humanml3d_texts import read_humanml3d_index, read_humanml3d_texts
from lla_tasks.motion.skeleton import PARENTS

N_VERTS, N_JOINTS, N_BETAS = 40, 52, 16
# SMPL-H: the 22 SMPL body joints, then 15 left-hand joints off joint 20, 15 right off joint 21.
HAND = [0, 1, 2, 0, 4, 5, 0, 7, 8, 0, 10, 11, 0, 13, 14]
SMPLH_PARENTS = list(PARENTS) + [20 if h == 0 else 21 + h for h in HAND]
SMPLH_PARENTS += [21 if h == 0 else 36 + h for h in HAND]


def fake_smplh(seed: int = 0) -> dict[str, np.ndarray]:
    """Arrays of a tiny SMPL-H model in the layout of the official ``SMPLH_*.npz``."""
    rng = np.random.default_rng(seed)
    jreg = np.zeros((N_JOINTS, N_VERTS))
    for j in range(N_JOINTS):  # each joint = mean of 3 vertices
        jreg[j, rng.choice(N_VERTS, 3, replace=False)] = 1.0 / 3.0
    weights = rng.random((N_VERTS, N_JOINTS))
    kintree = np.array([SMPLH_PARENTS, list(range(N_JOINTS))], dtype=np.int64)
    kintree[0, 0] = 4294967295  # as in the official files
    return {
        "v_template": rng.normal(size=(N_VERTS, 3)) * 0.4 + [0.0, 0.9, 0.0],
        "shapedirs": rng.normal(size=(N_VERTS, 3, N_BETAS)) * 0.01,
        "posedirs": rng.normal(size=(N_VERTS, 3, (N_JOINTS - 1) * 9)) * 0.001,
        "J_regressor": jreg,
        "weights": weights / weights.sum(axis=1, keepdims=True),
        "kintree_table": kintree,
        "f": rng.integers(0, N_VERTS, size=(30, 3)).astype(np.int64),
        "hands_componentsl": np.eye(45),
        "hands_componentsr": np.eye(45),
        "hands_meanl": np.zeros(45),
        "hands_meanr": np.zeros(45),
    }


@pytest.fixture()
def model_dir(tmp_path: Path) -> Path:
    """A body-model folder in smplx's layout: ``<dir>/smplh/SMPLH_MALE.npz``."""
    (tmp_path / "models" / "smplh").mkdir(parents=True)
    np.savez(tmp_path / "models" / "smplh" / "SMPLH_MALE.npz", **fake_smplh())
    return tmp_path / "models"


def amass_clip(path: Path, poses: np.ndarray, trans: np.ndarray, **extra: object) -> Path:
    """Write an AMASS SMPL-H clip (``*_poses.npz``)."""
    arrays = {
        "poses": poses,
        "trans": trans,
        "betas": np.zeros(N_BETAS),
        "gender": np.array("male"),
        "mocap_framerate": np.array(120.0),
    }
    arrays.update(extra)
    np.savez(path, **{k: v for k, v in arrays.items() if v is not None})
    return path


def random_clip(tmp_path: Path, n: int = 5, seed: int = 1, **extra: object) -> Path:
    rng = np.random.default_rng(seed)
    poses = rng.normal(size=(n, 156)) * 0.4
    trans = rng.normal(size=(n, 3))
    return amass_clip(tmp_path / "clip_poses.npz", poses, trans, **extra)


# ----------------------------------------------------------------------------- AMASS


def test_zero_pose_joints_are_regressed_rest_joints_plus_trans(tmp_path, model_dir) -> None:
    """Zero pose and betas: joints = J_regressor @ v_template + trans, SMPL joints 0..21."""
    trans = np.array([[0.0, 0.0, 0.0], [1.0, -2.0, 0.5], [0.1, 0.2, 0.3]])
    path = amass_clip(tmp_path / "z_poses.npz", np.zeros((3, 156)), trans)
    m = load_amass_motion(path, model_dir)
    model = fake_smplh()
    rest = model["J_regressor"][:22] @ model["v_template"]  # (22, 3)
    assert m.joints.shape == (3, 22, 3) and m.joints.dtype == np.float32
    np.testing.assert_allclose(m.joints, rest[None] + trans[:, None], atol=1e-5)
    assert m.fps == 120.0 and m.meta["gender"] == "male" and m.meta["num_betas"] == 16


def test_betas_shape_the_rest_joints(tmp_path, model_dir) -> None:
    """All 16 betas act: joints = J_regressor @ (v_template + shapedirs · betas)."""
    betas = np.linspace(-2.0, 2.0, N_BETAS)
    path = amass_clip(tmp_path / "b_poses.npz", np.zeros((1, 156)), np.zeros((1, 3)), betas=betas)
    model = fake_smplh()
    v = model["v_template"] + model["shapedirs"] @ betas
    np.testing.assert_allclose(
        load_amass_motion(path, model_dir).joints[0], model["J_regressor"][:22] @ v, atol=1e-5
    )


@pytest.mark.parametrize("num_betas", [10, 16])
def test_posed_joints_match_smplx_lbs(tmp_path, model_dir, num_betas: int) -> None:
    """For random poses the joints equal smplx's full LBS joints 0..21 (plus trans)."""
    from smplx.lbs import lbs

    rng = np.random.default_rng(3)
    betas = rng.normal(size=N_BETAS)
    path = random_clip(tmp_path, betas=betas)
    got = load_amass_motion(path, model_dir, num_betas=num_betas).joints
    with np.load(path) as clip:
        poses, trans = clip["poses"], clip["trans"]
    m = fake_smplh()

    def t(a: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(np.array(a, dtype=np.float64))

    _, joints = lbs(
        t(np.broadcast_to(betas[:num_betas], (len(poses), num_betas))),
        t(poses),
        t(m["v_template"]),
        t(m["shapedirs"][:, :, :num_betas]),
        t(m["posedirs"].reshape(-1, (N_JOINTS - 1) * 9).T),
        t(m["J_regressor"]),
        torch.as_tensor(np.r_[-1, SMPLH_PARENTS[1:]]),
        t(m["weights"]),
    )
    np.testing.assert_allclose(got, joints[:, :22].numpy() + trans[:, None], atol=1e-5)


def test_fake_model_loads_in_smplx_smplh_class(model_dir) -> None:
    """The test model has every key smplx's SMPLH class reads (the format is exact)."""
    import smplx

    path = model_dir / "smplh" / "SMPLH_MALE.npz"
    body = smplx.SMPLH(model_path=str(path), ext="npz", use_pca=False, num_betas=N_BETAS)
    np.testing.assert_allclose(body.v_template.numpy(), fake_smplh()["v_template"], atol=1e-6)
    assert body.parents.tolist() == [-1] + SMPLH_PARENTS[1:]


def test_amass_and_pickle_layouts_are_found(tmp_path) -> None:
    """``<dir>/<gender>/model.npz`` (AMASS) and ``<dir>/SMPLH_FEMALE.pkl`` both resolve."""
    (tmp_path / "male").mkdir()
    np.savez(tmp_path / "male" / "model.npz", **fake_smplh())
    with open(tmp_path / "SMPLH_FEMALE.pkl", "wb") as fh:
        pickle.dump(fake_smplh(), fh)
    assert find_body_model(tmp_path, "smplh", "male") == tmp_path / "male" / "model.npz"
    assert find_body_model(tmp_path, "smplh", "female") == tmp_path / "SMPLH_FEMALE.pkl"
    clip = random_clip(tmp_path, gender=np.array(b"female"))
    assert load_amass_motion(clip, tmp_path).meta["gender"] == "female"


def test_smplx_style_frame_rate_key(tmp_path, model_dir) -> None:
    """``mocap_frame_rate`` (the SMPL-X files' spelling) is read too."""
    path = random_clip(tmp_path, mocap_framerate=None, mocap_frame_rate=np.array(60.0))
    assert load_amass_motion(path, model_dir).fps == 60.0


def test_missing_body_model_is_a_missing_asset(tmp_path) -> None:
    """No model file for the clip's gender raises MissingAssetError listing the paths tried."""
    with pytest.raises(MissingAssetError, match="SMPLH_MALE"):
        load_amass_motion(random_clip(tmp_path), tmp_path)


def test_shape_npz_without_poses_is_bad_header(tmp_path, model_dir) -> None:
    """An AMASS ``shape.npz`` (betas and gender only) is ``bad_header``."""
    path = tmp_path / "shape.npz"
    np.savez(path, betas=np.zeros(16), gender=np.array("male"))
    with pytest.raises(BadClipError) as err:
        load_amass_motion(path, model_dir)
    assert err.value.reason == "bad_header"


def test_wrong_pose_width_is_channel_count(tmp_path, model_dir) -> None:
    """A 165-wide (SMPL-X) poses array read as SMPL-H is ``channel_count``."""
    path = amass_clip(tmp_path / "x_poses.npz", np.zeros((2, 165)), np.zeros((2, 3)))
    with pytest.raises(BadClipError, match="156") as err:
        load_amass_motion(path, model_dir)
    assert err.value.reason == "channel_count"


def test_nan_pose_is_nan_values(tmp_path, model_dir) -> None:
    """A NaN in poses is ``nan_values``."""
    poses = np.zeros((2, 156))
    poses[1, 7] = np.nan
    path = amass_clip(tmp_path / "n_poses.npz", poses, np.zeros((2, 3)))
    with pytest.raises(BadClipError) as err:
        load_amass_motion(path, model_dir)
    assert err.value.reason == "nan_values"


def test_empty_clip_is_zero_frames(tmp_path, model_dir) -> None:
    """A clip with no frames is ``zero_frames``."""
    path = amass_clip(tmp_path / "e_poses.npz", np.zeros((0, 156)), np.zeros((0, 3)))
    with pytest.raises(BadClipError) as err:
        load_amass_motion(path, model_dir)
    assert err.value.reason == "zero_frames"


def test_non_npz_file_is_unreadable(tmp_path, model_dir) -> None:
    """A file that is not an npz archive is ``unreadable``."""
    path = tmp_path / "junk_poses.npz"
    path.write_bytes(b"not a zip file at all")
    with pytest.raises(BadClipError) as err:
        load_amass_motion(path, model_dir)
    assert err.value.reason == "unreadable"


# ----------------------------------------------------------------------------- HumanML3D texts

TEXTS = (
    "a person walks forward and then turns around.#a/DET person/NOUN walk/VERB forward/ADV "
    "and/CCONJ then/ADV turn/VERB around/ADV#0.0#0.0\n"
    "a man jumps twice.#a/DET man/NOUN jump/VERB twice/ADV#1.5#4.0\n"
    "\n"
    "someone waves #2.#someone/PRON wave/VERB#nan#nan\n"
)


def test_caption_lines_are_parsed(tmp_path: Path) -> None:
    """Each ``caption#tokens#start#end`` line becomes a Caption; NaN spans read as whole clip."""
    path = tmp_path / "012314.txt"
    path.write_text(TEXTS)
    caps = read_humanml3d_texts(path)
    assert [c.text for c in caps] == [
        "a person walks forward and then turns around.",
        "a man jumps twice.",
        "someone waves #2.",
    ]
    assert caps[0].tokens[:2] == ("a/DET", "person/NOUN") and caps[0].whole_clip
    assert (caps[1].start_s, caps[1].end_s) == (1.5, 4.0) and not caps[1].whole_clip
    assert caps[2].whole_clip and caps[2].tokens == ("someone/PRON", "wave/VERB")


def test_malformed_caption_line_is_bad_header(tmp_path: Path) -> None:
    """A line without the four ``#`` fields is ``bad_header`` naming the line."""
    path = tmp_path / "bad.txt"
    path.write_text("just a sentence\n")
    with pytest.raises(BadClipError, match="line 1") as err:
        read_humanml3d_texts(path)
    assert err.value.reason == "bad_header"


def test_real_index_rows(mocap: Path) -> None:
    """The official index.csv has 14,616 rows; 012314 is frames 149–320 of Eyes_Japan tennis."""
    rows = read_humanml3d_index(mocap / "humanml3d_sample" / "index.csv")
    assert len(rows) == 14616
    row = next(r for r in rows if r.new_name == "012314.npy")
    assert (row.start_frame, row.end_frame, row.sample_id) == (149, 320, "012314")
    assert "Eyes_Japan_Dataset" in row.source_path and row.lead_trim_s == 3.0
    act = next(r for r in rows if "humanact12" in r.source_path)
    assert act.end_frame == -1 and act.lead_trim_s == 0.0


def test_index_without_its_columns_is_bad_header(tmp_path: Path) -> None:
    """An index.csv lacking the four columns is ``bad_header``."""
    path = tmp_path / "index.csv"
    path.write_text("a,b\n1,2\n")
    with pytest.raises(BadClipError) as err:
        read_humanml3d_index(path)
    assert err.value.reason == "bad_header"
