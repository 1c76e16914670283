"""The physical humanoid motion set: robot canonical features ``(T, D)`` at 20 fps + captions.

Three sources (``MotionDataConfig.source``):

``teacher_rollouts`` — the *physical* set
    Simulated qpos of the teacher's rollouts of the executable clips:
    ``<filter_dir>/<robot>/executable.parquet`` (``executable`` column) and
    ``<filter_dir>/<robot>/<sim_qpos_subdir>/<clip>.npy`` ``(S, nq)`` at ``sim_fps`` (root
    position m, root quaternion wxyz, joint angles rad), turned into features by
    :func:`qpos_to_features` (resample to 20 fps, then the retarget stage's ``robot_features``).
``executable_retarget`` — a kinematic stand-in, only when named
    The kinematic retarget features of the clips the filter marked executable.
``retarget`` — the *kinematic fallback*
    Every kinematic retarget feature file ``<retarget_dir>/<robot>/features/<clip>.npy``.

``auto`` (:func:`choose_source`) takes ``teacher_rollouts`` when the filter kept at least
``min_physical_clips`` executable rollouts, else ``retarget``, and records why. Captions and
the train/val/test split come from the ingest clip table. :data:`SOURCE_LABELS` and
:data:`SOURCE_KINDS` are the wording every output uses to say which set the numbers rest on.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from lla_tasks.errors import ConfigError
from lla_tasks.evaluate.config import MotionDataConfig
from lla_tasks.io import clip_store

if TYPE_CHECKING:
    import mujoco

__all__ = [
    "SOURCE_LABELS",
    "SOURCE_KINDS",
    "MotionClip",
    "MotionSet",
    "SourceChoice",
    "choose_source",
    "resolve_source",
    "load_motion_set",
    "robot_model",
    "qpos_to_features",
]

SOURCE_LABELS: dict[str, str] = {
    "teacher_rollouts": "teacher rollouts (physically simulated, executable set)",
    "executable_retarget": "kinematic retarget of the teacher-executable set",
    "retarget": "kinematic retarget of every clip",
}
SOURCE_KINDS: dict[str, str] = {
    "teacher_rollouts": "physical",
    "executable_retarget": "kinematic fallback",
    "retarget": "kinematic fallback",
}
"""``physical`` (physically simulated motion, what the paper's evaluator trains on) or
``kinematic fallback`` (kinematic retarget standing in for it)."""


@dataclass(frozen=True)
class MotionClip:
    """One motion of the set."""

    clip_id: str
    split: str
    """``train`` | ``val`` | ``test`` (from the clip table)."""
    texts: tuple[str, ...]
    """Captions (at least one)."""
    features: np.ndarray
    """``(T, D)`` float32 robot canonical features at 20 fps (``feature_slices`` layout)."""


@dataclass(frozen=True)
class MotionSet:
    """Motions with captions, and the source they came from."""

    clips: tuple[MotionClip, ...]
    source: str
    """A key of :data:`SOURCE_LABELS`."""
    robot: str
    feature_dim: int
    reason: str = ""
    """Why this source was used (:attr:`SourceChoice.reason`)."""

    @property
    def label(self) -> str:
        """Human-readable name of the source (written into every report)."""
        return SOURCE_LABELS[self.source]

    @property
    def kind(self) -> str:
        """``physical`` or ``kinematic fallback`` (:data:`SOURCE_KINDS`)."""
        return SOURCE_KINDS[self.source]

    def split(self, splits: Sequence[str]) -> MotionSet:
        """The clips of the given splits only."""
        return replace(self, clips=tuple(c for c in self.clips if c.split in splits))

    def __len__(self) -> int:
        return len(self.clips)


def _executable_ids(cfg: MotionDataConfig) -> set[str] | None:
    path = Path(cfg.filter_dir) / cfg.robot / "executable.parquet"
    if not path.is_file():
        return None
    import pyarrow.parquet as pq

    t = pq.read_table(path, columns=["clip_id", "executable"]).to_pydict()
    return {c for c, ok in zip(t["clip_id"], t["executable"], strict=True) if ok}


def _npy_stems(folder: Path) -> set[str]:
    if not folder.is_dir():
        return set()
    return {p.stem for p in folder.glob("*.npy") if not p.name.startswith(".")}


def _table_ids(cfg: MotionDataConfig) -> set[str] | None:
    """Clip ids of the ingest clip table (None when there is no table)."""
    if not (Path(cfg.ingest_dir) / "clips.parquet").is_file():
        return None
    return {r.clip_id for r in clip_store.read_clip_table(Path(cfg.ingest_dir))}


@dataclass(frozen=True)
class SourceChoice:
    """Which motion set the evaluator uses, and why."""

    source: str
    """A key of :data:`SOURCE_LABELS`."""
    reason: str
    """One sentence for the reports (e.g. why the physical set was not used)."""
    physical_clips: int
    """Executable teacher rollouts with stored qpos (and a clip-table row)."""

    @property
    def kind(self) -> str:
        """``physical`` or ``kinematic fallback``."""
        return SOURCE_KINDS[self.source]


def choose_source(cfg: MotionDataConfig) -> SourceChoice:
    """The source ``cfg.source`` names, or for ``auto`` the physical set when the filter kept
    at least ``cfg.min_physical_clips`` executable rollouts, else the kinematic fallback.

    Raises:
        ConfigError: the named source (or, for ``auto``, every source) is missing.
    """
    exe = _executable_ids(cfg)
    sim = _npy_stems(Path(cfg.filter_dir) / cfg.robot / cfg.sim_qpos_subdir)
    kin = _npy_stems(Path(cfg.retarget_dir) / cfg.robot / "features")
    table = _table_ids(cfg)
    phys = (exe or set()) & sim & (table if table is not None else sim)
    counts = {"teacher_rollouts": len(phys), "executable_retarget": len((exe or set()) & kin),
              "retarget": len(kin)}
    if cfg.source != "auto":
        if not counts[cfg.source]:
            raise ConfigError(f"evaluator data source {cfg.source!r} is not available under "
                              f"{cfg.filter_dir} / {cfg.retarget_dir} for robot {cfg.robot}")
        return SourceChoice(cfg.source, f"source {cfg.source!r} named in params", len(phys))
    if len(phys) >= cfg.min_physical_clips:
        return SourceChoice("teacher_rollouts", f"the filter kept {len(phys)} executable "
                            f"teacher rollouts (>= min_physical_clips {cfg.min_physical_clips})",
                            len(phys))
    if not kin:
        raise ConfigError(f"no robot motions for {cfg.robot} under {cfg.retarget_dir}/"
                          f"{cfg.robot}/features or {cfg.filter_dir}/{cfg.robot} (run `lla "
                          f"retarget` first)")
    table_path = Path(cfg.filter_dir) / cfg.robot / "executable.parquet"
    if exe is None:
        why = f"no filter output ({table_path})"
    elif not sim:
        why = (f"the filter stored no rollout qpos ({cfg.filter_dir}/{cfg.robot}/"
               f"{cfg.sim_qpos_subdir})")
    else:
        why = (f"the filter kept {len(phys)} executable teacher rollouts, fewer than "
               f"min_physical_clips {cfg.min_physical_clips}")
    return SourceChoice("retarget", f"kinematic fallback: {why}", len(phys))


def resolve_source(cfg: MotionDataConfig) -> str:
    """The source key of :func:`choose_source`."""
    return choose_source(cfg).source


@functools.lru_cache(maxsize=4)
def robot_model(robot: str, menagerie_root: str | None = None) -> mujoco.MjModel:
    """The compiled robot model (cached per process; treat as read-only)."""
    from lla_tasks.robots.registry import get_robot, load_robot_model

    return load_robot_model(get_robot(robot), menagerie_root=menagerie_root)


def qpos_to_features(qpos: np.ndarray, robot: str, fps: float, feature_fps: float = 20.0,
                     menagerie_root: str | None = None) -> np.ndarray:
    """Robot canonical features ``(T20, D)`` float32 of a trajectory ``qpos (S, nq)`` at ``fps``.

    Resamples to ``feature_fps`` (root quaternion by slerp), then
    :func:`lla_tasks.retarget.features.robot_features` (velocities by forward differences).
    """
    from lla_tasks.retarget.features import resample_qpos, robot_features
    from lla_tasks.robots.registry import get_robot

    q = resample_qpos(np.asarray(qpos, dtype=np.float64), fps, feature_fps)
    return robot_features(robot_model(robot, menagerie_root), get_robot(robot), q, feature_fps)


def _load_features(cfg: MotionDataConfig, source: str, clip_id: str) -> np.ndarray:
    if source == "teacher_rollouts":
        path = Path(cfg.filter_dir) / cfg.robot / cfg.sim_qpos_subdir / f"{clip_id}.npy"
        return qpos_to_features(np.load(path, allow_pickle=False), cfg.robot, cfg.sim_fps,
                                cfg.feature_fps, cfg.menagerie_root)
    path = Path(cfg.retarget_dir) / cfg.robot / "features" / f"{clip_id}.npy"
    return np.load(path, allow_pickle=False).astype(np.float32)


def _check_sim_fps(cfg: MotionDataConfig) -> None:
    """The filter report's ``qpos_fps`` (when written) must be ``cfg.sim_fps``."""
    import json

    path = Path(cfg.filter_dir) / cfg.robot / "report.json"
    fps = json.loads(path.read_text()).get("qpos_fps") if path.is_file() else None
    if fps is not None and abs(float(fps) - cfg.sim_fps) > 1e-6:
        raise ConfigError(f"{path}: rollout qpos at {fps} Hz, evaluator.data.sim_fps is "
                          f"{cfg.sim_fps}")


def load_motion_set(cfg: MotionDataConfig, splits: Sequence[str] | None = None) -> MotionSet:
    """Load the physical motion set of ``cfg`` (every split unless ``splits`` is given).

    Clips shorter than ``cfg.min_frames`` feature frames, or with non-finite features, are
    left out. Clips are sorted by id.

    Raises:
        ConfigError: no source is available, or no clip survives.
    """
    choice = choose_source(cfg)
    source = choice.source
    if source == "teacher_rollouts":
        _check_sim_fps(cfg)
    records = {r.clip_id: r for r in clip_store.read_clip_table(Path(cfg.ingest_dir))}
    if source == "retarget":
        ids = _npy_stems(Path(cfg.retarget_dir) / cfg.robot / "features")
    else:
        sub = (Path(cfg.filter_dir) / cfg.robot / cfg.sim_qpos_subdir
               if source == "teacher_rollouts" else Path(cfg.retarget_dir) / cfg.robot / "features")
        ids = (_executable_ids(cfg) or set()) & _npy_stems(sub)
    clips = []
    for clip_id in sorted(ids & set(records)):
        rec = records[clip_id]
        if splits is not None and rec.split not in splits:
            continue
        feats = _load_features(cfg, source, clip_id)
        if len(feats) < cfg.min_frames or not np.isfinite(feats).all():
            continue
        clips.append(MotionClip(clip_id, rec.split, tuple(rec.texts), feats))
    if not clips:
        raise ConfigError(f"no usable {source} motions for {cfg.robot} (splits {splits})")
    return MotionSet(tuple(clips), source, cfg.robot, int(clips[0].features.shape[1]),
                     choice.reason)
