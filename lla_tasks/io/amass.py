"""AMASS ``.npz`` → canonical SMPL-22 :class:`~lla_tasks.motion.clip.HumanMotion` through ``smplx``.

An AMASS clip holds ``poses (F, 156)`` axis-angle (radians) for SMPL-H (root, 21 body joints,
2 × 15 hand joints; SMPL-X files have 165, SMPL 72), ``trans (F, 3)`` metres, ``betas`` (16),
``gender`` and ``mocap_framerate`` (SMPL-H) or ``mocap_frame_rate`` (SMPL-X). The body model
(``SMPLH_MALE.npz``/``.pkl`` ...) is not redistributable and is supplied by the user.

Joints: the SMPL joints 0..21 are what ``smplx.lbs.lbs`` returns as posed joints: rest joints
``J_regressor @ (v_template + shapedirs · betas)`` moved by forward kinematics of the pose, plus
``trans``. Pose blend shapes and skinning only move vertices, so this reader evaluates just that
joint path with smplx's own functions (``blend_shapes``, ``vertices2joints``, ``batch_rodrigues``,
``batch_rigid_transform``) on the model arrays, which is exact and far cheaper than skinning
6890 vertices per frame. It also honours ``num_betas`` up to what the model holds, whereas
smplx's ``SMPLH`` class keeps at most 10 shape components of a model with fewer than 300 (the
AMASS SMPL-H models have 16). HumanML3D used 10 betas; pass ``num_betas=10`` to match it.

Frame: AMASS is already Z-up and right-handed (the mocap world; the SMPL body's own Y-up rest
frame is turned up by ``global_orient``), with no fixed facing. Our frame only requires Z-up
right-handed, so the positions are used as they are, with no rotation.
"""

from __future__ import annotations

import functools
import logging
import pickle
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from lla_tasks.errors import BadClipError, MissingAssetError
from lla_tasks.motion.clip import HumanMotion, validate_joints
from lla_tasks.motion.skeleton import NUM_JOINTS, standing_height

if TYPE_CHECKING:
    import torch

__all__ = ["POSE_DIMS", "find_body_model", "load_amass_motion"]

log = logging.getLogger(__name__)

#: Axis-angle values per frame in an AMASS ``poses`` array, by body model.
POSE_DIMS: dict[str, int] = {"smpl": 72, "smplh": 156, "smplx": 165}
_MAX_SHAPE = 300  # shape components; SMPL-X models store expression components after these


@dataclass(frozen=True)
class _BodyJoints:
    """The part of a body model the joints depend on, as float64 torch tensors."""

    v_template: torch.Tensor  # (V, 3)
    shapedirs: torch.Tensor  # (V, 3, B)
    j_regressor: torch.Tensor  # (22, V)
    parents: torch.Tensor  # (22,) int64
    path: str


def find_body_model(body_model_dir: str | Path, model_type: str, gender: str) -> Path:
    """Locate a body model file in the layouts smplx and AMASS use.

    Tried in order: ``<dir>`` itself when it is a file, ``<dir>/<type>/<TYPE>_<GENDER>.{npz,pkl}``
    (smplx), ``<dir>/<TYPE>_<GENDER>.{npz,pkl}``, ``<dir>/<type>/<gender>/model.npz`` and
    ``<dir>/<gender>/model.npz`` (AMASS / human_body_prior).

    Raises:
        MissingAssetError: none exists; the message lists the paths tried.
    """
    root = Path(body_model_dir)
    if root.is_file():
        return root
    stem = f"{model_type.upper()}_{gender.upper()}"
    tried = [
        root / model_type / f"{stem}.npz",
        root / model_type / f"{stem}.pkl",
        root / f"{stem}.npz",
        root / f"{stem}.pkl",
        root / model_type / gender / "model.npz",
        root / gender / "model.npz",
    ]
    for cand in tried:
        if cand.is_file():
            return cand
    raise MissingAssetError(
        f"no {model_type} body model for gender {gender!r}; tried: " + ", ".join(map(str, tried))
    )


@functools.lru_cache(maxsize=6)
def _load_body_joints(path: str, mtime: float, model_type: str, num_betas: int) -> _BodyJoints:
    """Read (and cache) a body model file; ``mtime`` only keys the cache."""
    import torch

    if path.endswith(".npz"):
        with np.load(path, allow_pickle=True) as f:
            data = {k: f[k] for k in ("v_template", "shapedirs", "J_regressor", "kintree_table")}
    else:
        with open(path, "rb") as fh:
            data = pickle.load(fh, encoding="latin1")  # smplx loads .pkl models the same way
    jreg = data["J_regressor"]
    jreg = np.asarray(jreg.toarray() if hasattr(jreg, "toarray") else jreg, dtype=np.float64)
    shapedirs = np.asarray(data["shapedirs"], dtype=np.float64)
    n_betas = min(num_betas, shapedirs.shape[-1], _MAX_SHAPE)
    parents = np.asarray(data["kintree_table"])[0, :NUM_JOINTS].astype(np.int64)
    parents[0] = -1
    if any(not 0 <= p < j for j, p in enumerate(parents[1:], start=1)):
        raise MissingAssetError(f"{path}: kintree_table is not a tree over joints 0..21")
    return _BodyJoints(
        v_template=torch.as_tensor(np.asarray(data["v_template"], dtype=np.float64)),
        shapedirs=torch.as_tensor(shapedirs[:, :, :n_betas].copy()),
        j_regressor=torch.as_tensor(jreg[:NUM_JOINTS].copy()),
        parents=torch.as_tensor(parents),
        path=path,
    )


def _body_joints(
    body_model_dir: str | Path, model_type: str, gender: str, num_betas: int
) -> _BodyJoints:
    if model_type not in POSE_DIMS:
        raise ValueError(f"`model_type` must be one of {sorted(POSE_DIMS)}, got {model_type!r}")
    path = find_body_model(body_model_dir, model_type, gender)
    try:
        return _load_body_joints(str(path), path.stat().st_mtime, model_type, int(num_betas))
    except (OSError, KeyError, ValueError, pickle.UnpicklingError, zipfile.BadZipFile) as exc:
        raise MissingAssetError(f"{path}: not a usable {model_type} body model ({exc!r})") from exc


def _gender(value: np.ndarray) -> str:
    """Gender from AMASS's 0-d str or bytes array (``'male'``, ``b'female'``, ``'neutral'``)."""
    g = value.item() if isinstance(value, np.ndarray) else value
    g = g.decode() if isinstance(g, bytes) else str(g)
    return g.strip().lower()


def _read_amass(path: str | Path, model_type: str) -> dict[str, np.ndarray | float | str]:
    """Read and validate the arrays of an AMASS clip."""
    try:
        with np.load(path, allow_pickle=False) as f:
            arrays = {
                k: f[k]
                for k in f.files
                if k in ("poses", "trans", "betas", "gender", "mocap_framerate", "mocap_frame_rate")
            }
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as exc:
        raise BadClipError(path, "unreadable", f"not a readable .npz: {exc}") from None
    missing = [k for k in ("poses", "trans") if k not in arrays]
    fps_key = "mocap_framerate" if "mocap_framerate" in arrays else "mocap_frame_rate"
    if missing or fps_key not in arrays:
        raise BadClipError(
            path,
            "bad_header",
            f"missing {missing + ([] if fps_key in arrays else ['mocap_framerate'])}"
            " (an AMASS shape.npz has no motion)",
        )
    poses = np.asarray(arrays["poses"], dtype=np.float64)
    trans = np.asarray(arrays["trans"], dtype=np.float64)
    if poses.ndim != 2 or poses.shape[0] == 0:
        raise BadClipError(path, "zero_frames", f"poses has shape {poses.shape}")
    if poses.shape[1] != POSE_DIMS[model_type] or trans.shape != (poses.shape[0], 3):
        raise BadClipError(
            path,
            "channel_count",
            f"poses {poses.shape}, trans {trans.shape}; "
            f"{model_type} needs (F, {POSE_DIMS[model_type]}) and (F, 3)",
        )
    betas = np.asarray(arrays.get("betas", np.zeros(0)), dtype=np.float64).reshape(-1)
    for name, arr in (("poses", poses), ("trans", trans), ("betas", betas)):
        if not np.isfinite(arr).all():
            raise BadClipError(
                path, "nan_values", f"{int((~np.isfinite(arr)).sum())} NaN/inf in {name}"
            )
    fps = float(np.asarray(arrays[fps_key]).reshape(-1)[0])
    if not np.isfinite(fps) or fps <= 0:
        raise BadClipError(path, "bad_header", f"{fps_key} = {fps}")
    gender = _gender(arrays["gender"]) if "gender" in arrays else "neutral"
    return {"poses": poses, "trans": trans, "betas": betas, "fps": fps, "gender": gender}


def _posed_joints(
    model: _BodyJoints, poses: np.ndarray, trans: np.ndarray, betas: np.ndarray
) -> np.ndarray:
    """``(F, 22, 3)`` float64 posed SMPL joints (metres, AMASS world) via smplx's LBS functions."""
    import torch
    from smplx.lbs import batch_rigid_transform, batch_rodrigues, blend_shapes, vertices2joints

    n_b = model.shapedirs.shape[-1]
    b = np.zeros(n_b)
    b[: min(n_b, betas.size)] = betas[:n_b]
    with torch.no_grad():
        v_shaped = model.v_template[None] + blend_shapes(torch.as_tensor(b)[None], model.shapedirs)
        rest = vertices2joints(model.j_regressor, v_shaped)  # (1, 22, 3)
        n_f = poses.shape[0]
        rot = batch_rodrigues(torch.as_tensor(poses[:, : 3 * NUM_JOINTS]).reshape(-1, 3))
        posed, _ = batch_rigid_transform(
            rot.reshape(n_f, NUM_JOINTS, 3, 3),
            rest.expand(n_f, -1, -1),
            model.parents,
            dtype=torch.float64,
        )
    return posed.numpy() + trans[:, None, :]


def load_amass_motion(
    npz_path: str | Path,
    body_model_dir: str | Path,
    model_type: str = "smplh",
    num_betas: int = 16,
    gender: str | None = None,
    texts: tuple[str, ...] = (),
) -> HumanMotion:
    """Load an AMASS clip as SMPL-22 joint positions.

    Args:
        npz_path: The AMASS ``*_poses.npz`` (SMPL-H) or ``*_stageii.npz`` (SMPL-X) file.
        body_model_dir: Folder (or file) of the body model, see :func:`find_body_model`.
        model_type: ``"smplh"``, ``"smplx"`` or ``"smpl"``.
        num_betas: Shape components to use, capped by what the model holds (missing betas in
            the file count as 0).
        gender: Override the file's ``gender``.
        texts: Captions to attach (e.g. from :mod:`lla_tasks.io.humanml3d_texts`).

    Returns:
        ``HumanMotion`` with ``joints (F, 22, 3)`` float32 metres, Z-up world as recorded,
        ``fps = mocap_framerate``; ``meta`` holds ``source``, ``path``, ``model_type``,
        ``gender``, ``num_betas``, ``body_model``, ``height_m``.

    Raises:
        BadClipError: ``"unreadable"``, ``"bad_header"``, ``"zero_frames"``, ``"channel_count"``,
            ``"nan_values"``.
        MissingAssetError: the body model is missing or unusable.
    """
    clip = _read_amass(npz_path, model_type)
    g = (gender or str(clip["gender"])).lower()
    model = _body_joints(body_model_dir, model_type, g, num_betas)
    joints = _posed_joints(model, clip["poses"], clip["trans"], clip["betas"]).astype(np.float32)
    problem = validate_joints(joints)
    if problem is not None:
        raise BadClipError(npz_path, "nan_values", f"body model gave {problem}")
    meta = {
        "source": "amass",
        "path": str(npz_path),
        "model_type": model_type,
        "gender": g,
        "num_betas": int(model.shapedirs.shape[-1]),
        "body_model": model.path,
        "height_m": round(standing_height(joints), 4),
    }
    return HumanMotion(joints=joints, fps=float(clip["fps"]), texts=tuple(texts), meta=meta)
