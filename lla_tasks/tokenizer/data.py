"""Tokenizer data: paired clips, normalisation, left/right mirroring and window sampling.

Frames are 20 fps rows. A clip has human HumanML3D-263 features ``(T, 263)`` (the ingest
stage's ``T - 1`` rows) and, when paired, robot canonical features ``(T, D_r)`` of the same
clip (the retarget stage's 20 fps rows); the two are cropped to their common length.

Paired clips: every clip with robot features, restricted to the executable ones
(``executable`` true) when ``<filter_dir>/<robot>/executable.parquet`` exists and keeps at
least one clip (a filter that kept none — e.g. an untrained smoke teacher — is logged and
ignored rather than leaving the robot branch without data).

Mirroring is a signed permutation of the feature vector, ``mirror(x) = x[..., perm] * sign``:

- Human (HumanML3D's Y-up heading frame, x = lateral): joints swap by
  :data:`~lla_tasks.motion.skeleton.MIRROR_INDEX`; x components of ``root_lin_vel``, ``ric``
  and ``local_vel`` flip; ``root_rot_vel`` flips; each local rotation R becomes M R M with
  M = diag(-1, 1, 1), i.e. the 6D entries (R00, R10, R20, R01, R11, R21) get signs
  (+, -, -, -, +, +); foot contacts swap left/right.
- Robot (Z-up heading/root frames, y = lateral): see :func:`robot_mirror`.
"""

from __future__ import annotations

import functools
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lla_tasks.errors import LlaError
from lla_tasks.io import clip_store
from lla_tasks.motion.humanml3d import FEATURE_DIM, feature_slices
from lla_tasks.motion.skeleton import MIRROR_INDEX, NUM_JOINTS
from lla_tasks.tokenizer.config import TokenizerConfig

__all__ = [
    "FeatureMirror",
    "human_mirror",
    "robot_mirror",
    "Normalizer",
    "ClipData",
    "TokenizerData",
    "load_data",
    "robot_features_dir",
    "Batch",
    "WindowSampler",
    "clip_probabilities",
]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class FeatureMirror:
    """A left/right mirror of a feature vector as a signed permutation.

    ``apply(x)[..., i] = x[..., perm[i]] * sign[i]``; applying it twice is the identity.
    """

    perm: np.ndarray  # (D,) int64
    sign: np.ndarray  # (D,) float32, ±1

    def apply(self, x: np.ndarray) -> np.ndarray:
        """Mirror ``(..., D)`` features."""
        return (x[..., self.perm] * self.sign).astype(x.dtype, copy=False)

    def is_involution(self) -> bool:
        """Whether mirroring twice gives back the input exactly."""
        perm2 = self.perm[self.perm]
        sign2 = self.sign[self.perm] * self.sign
        return bool(np.array_equal(perm2, np.arange(len(self.perm))) and np.all(sign2 == 1))


def _joint_block(joint_perm: np.ndarray, width: int, signs: np.ndarray) -> tuple[np.ndarray,
                                                                                  np.ndarray]:
    """Signed permutation of a ``(J·width)`` block whose joints swap by ``joint_perm``."""
    perm = (joint_perm[:, None] * width + np.arange(width)[None]).reshape(-1)
    return perm, np.tile(signs, len(joint_perm))


def human_mirror() -> FeatureMirror:
    """The left/right mirror of HumanML3D-263 features (rules in the module docstring)."""
    sl = feature_slices()
    perm = np.arange(FEATURE_DIM)
    sign = np.ones(FEATURE_DIM, np.float32)
    sign[sl["root_rot_vel"]] = -1.0
    sign[sl["root_lin_vel"].start] = -1.0  # (x = lateral, z = forward)
    body = np.asarray(MIRROR_INDEX[1:]) - 1  # joints 1..21 → their mirror, 0-based in block
    flip_x = np.array([-1.0, 1.0, 1.0], np.float32)
    for name, width, signs in (("ric", 3, flip_x),
                               ("rot6d", 6, np.array([1, -1, -1, -1, 1, 1], np.float32))):
        p, s = _joint_block(body, width, signs)
        perm[sl[name]] = p + sl[name].start
        sign[sl[name]] = s
    p, s = _joint_block(np.asarray(MIRROR_INDEX), 3, flip_x)
    perm[sl["local_vel"]] = p + sl["local_vel"].start
    sign[sl["local_vel"]] = s
    fc = sl["foot_contact"].start  # (l_ankle, l_toe, r_ankle, r_toe)
    perm[fc:fc + 4] = fc + np.array([2, 3, 0, 1])
    assert len(body) == NUM_JOINTS - 1
    return FeatureMirror(perm.astype(np.int64), sign)


def _swap_side(name: str) -> str:
    """``left_x`` ↔ ``right_x`` (also ``Left_``/``Right_`` and ``_l``/``_r`` suffixes)."""
    for a, b in (("left", "right"), ("Left", "Right"), ("LEFT", "RIGHT")):
        if a in name:
            return name.replace(a, b)
        if b in name:
            return name.replace(b, a)
    return name


def _name_perm(names: list[str] | tuple[str, ...]) -> np.ndarray:
    """Index of each name's mirror partner (itself when it has no side); KeyError if missing."""
    index = {n: i for i, n in enumerate(names)}
    return np.array([index[_swap_side(n)] for n in names], np.int64)


@functools.lru_cache(maxsize=8)
def joint_mirror(robot: str) -> tuple[np.ndarray, np.ndarray]:
    """Left/right partner and sign of every actuated joint of ``robot`` (``joint_names`` order).

    Rule: partner by swapping ``left``/``right`` in the joint name; sign
    ``s = -a_partner · (M a)`` with ``a`` the joint's world axis at ``qpos0`` and
    ``M = diag(1, -1, 1)`` (reflection y → -y): a reflected rotation ``M R(a, q) M`` equals
    ``R(-M a, q)``, so a partner axis along ``-M a`` keeps the angle (pitch) and one along
    ``M a`` negates it (roll, yaw). Checked: ``|a_partner · M a| > 0.99`` and the partner's
    joint range equals ``s`` times this joint's range.

    Raises:
        LlaError: the robot is not left/right symmetric by these rules.
    """
    import mujoco

    from lla_tasks.robots import get_robot, load_robot_model

    spec = get_robot(robot)
    model = load_robot_model(spec, add_floor=False)
    data = mujoco.MjData(model)
    data.qpos[:] = model.qpos0
    mujoco.mj_kinematics(model, data)
    names = list(spec.joint_names)  # the feature blocks' joint order (= qpos order)
    try:
        partner = _name_perm(names)
    except KeyError as exc:
        raise LlaError(f"{robot}: joint {exc} has no left/right partner") from exc
    reflect = np.array([1.0, -1.0, 1.0])
    signs = np.ones(len(names), np.float32)
    for i, name in enumerate(names):
        j, k = model.joint(name).id, model.joint(names[partner[i]]).id
        dot = float(data.xaxis[k] @ (reflect * data.xaxis[j]))
        if abs(dot) < 0.99:
            raise LlaError(f"{robot}: axes of {name} and its partner are not mirror images")
        signs[i] = -np.sign(dot)
        lo, hi = sorted(signs[i] * model.jnt_range[j])
        if model.jnt_limited[j] and not np.allclose((lo, hi), model.jnt_range[k], atol=1e-3):
            raise LlaError(f"{robot}: range of {name} mirrored is not its partner's range")
    return partner, signs


def robot_mirror(robot: str, slices: dict[str, slice], key_bodies: tuple[str, ...]
                 ) -> FeatureMirror:
    """The left/right mirror of ``robot``'s canonical features (Z-up, y = lateral).

    A reflection y → -y of the whole motion maps every block as follows (blocks of
    :func:`lla_tasks.retarget.features.feature_slices`): ``root_height`` kept;
    ``root_velocity`` (heading frame) and ``gravity`` (root frame, ``R^T g`` with
    ``R' = M R M``) flip y; ``yaw_rate`` flips; ``joint_pos`` / ``joint_vel`` swap partners with
    the signs of :func:`joint_mirror`; ``key_body_pos`` (``(K, 3)``, heading frame) swap the
    left/right bodies of ``key_bodies`` and flip y; ``foot_contacts`` (left, right) swap.

    Raises:
        LlaError: a block has no rule or the robot is not symmetric (mirroring is then off).
    """
    dim = max(s.stop for s in slices.values())
    perm = np.arange(dim)
    sign = np.ones(dim, np.float32)
    for name, s in slices.items():
        width = s.stop - s.start
        if name.startswith("joint_"):
            partner, signs = joint_mirror(robot)
            if len(partner) != width:
                raise LlaError(f"{name!r} has {width} columns but {robot} {len(partner)} joints")
            perm[s], sign[s] = s.start + partner, signs
        elif name.startswith("key_body"):
            if width != 3 * len(key_bodies):
                raise LlaError(f"{name!r} has {width} columns, not 3 × {len(key_bodies)} bodies")
            p, sg = _joint_block(_name_perm(key_bodies), 3, np.array([1, -1, 1], np.float32))
            perm[s], sign[s] = s.start + p, sg
        elif "contact" in name:
            if width != 2:
                raise LlaError(f"{name!r} has {width} columns, expected (left, right)")
            perm[s] = s.start + np.array([1, 0])
        elif name in ("root_velocity", "gravity"):
            if width != 3:
                raise LlaError(f"robot feature block {name!r} has width {width}, expected 3")
            sign[s.start + 1] = -1.0
        elif name == "yaw_rate":
            sign[s] = -1.0
        elif name != "root_height":
            raise LlaError(f"robot feature block {name!r} has no mirror rule")
    return FeatureMirror(perm.astype(np.int64), sign)


@dataclass(frozen=True)
class Normalizer:
    """Per-feature z-score normalisation fitted on training frames."""

    mean: np.ndarray  # (D,) float32
    std: np.ndarray  # (D,) float32, >= the floor

    @classmethod
    def fit(cls, arrays: list[np.ndarray], std_floor: float) -> Normalizer:
        """Mean and std over all rows of ``arrays`` (each ``(T, D)``), std floored."""
        rows = np.concatenate(arrays, axis=0).astype(np.float64)
        return cls(rows.mean(0).astype(np.float32),
                   np.maximum(rows.std(0), std_floor).astype(np.float32))

    def normalize(self, x: np.ndarray) -> np.ndarray:
        return ((x - self.mean) / self.std).astype(np.float32)

    def denormalize(self, x: np.ndarray) -> np.ndarray:
        return (x * self.std + self.mean).astype(np.float32)


@dataclass(frozen=True)
class ClipData:
    """One clip's features for the tokenizer (raw, un-normalised)."""

    clip_id: str
    source: str
    split: str
    human: np.ndarray  # (T, 263) float32 HumanML3D features, 20 fps
    robot: np.ndarray | None  # (T, D_r) float32 robot canonical features, or None if unpaired

    @property
    def paired(self) -> bool:
        return self.robot is not None


@dataclass(frozen=True)
class TokenizerData:
    """All clips of the ingest table, with their robot pairs where they have one."""

    clips: tuple[ClipData, ...]
    robot_dim: int
    pairing: str
    """Where pairing came from: ``filter`` (executable subset) or ``retarget`` (all)."""

    def subset(self, splits: tuple[str, ...]) -> list[ClipData]:
        return [c for c in self.clips if c.split in splits]


def robot_features_dir(cfg: TokenizerConfig) -> Path:
    """``<retarget_dir>/<robot>/features`` (one ``<clip_id>.npy`` per retargeted clip)."""
    return Path(cfg.retarget_dir) / cfg.robot / "features"


def _executable(cfg: TokenizerConfig) -> set[str] | None:
    path = Path(cfg.filter_dir) / cfg.robot / "executable.parquet"
    if not path.exists():
        return None
    import pyarrow.parquet as pq

    rows = pq.read_table(path, columns=["clip_id", "executable"]).to_pylist()
    keep = {r["clip_id"] for r in rows if r["executable"]}
    if not keep:
        log.warning("%s keeps no clip; pairing every retargeted clip instead", path)
        return None
    return keep


def load_data(cfg: TokenizerConfig) -> TokenizerData:
    """Read every ingested clip and its robot features (when paired).

    Raises:
        LlaError: no clip table, or no clip has robot features (run ``lla retarget``).
    """
    records = clip_store.read_clip_table(Path(cfg.ingest_dir))
    executable = _executable(cfg)
    robot_dir = robot_features_dir(cfg)
    clips, robot_dim = [], 0
    for rec in records:
        human = clip_store.load_clip_features(Path(cfg.ingest_dir), rec.clip_id)
        robot = None
        path = robot_dir / f"{rec.clip_id}.npy"
        if path.exists() and (executable is None or rec.clip_id in executable):
            robot = np.load(path, allow_pickle=False).astype(np.float32)
            robot_dim = robot.shape[1]
            n = min(len(human), len(robot))
            human, robot = human[:n], robot[:n]
        clips.append(ClipData(rec.clip_id, rec.source, rec.split, human.astype(np.float32),
                              robot))
    if not any(c.paired for c in clips):
        raise LlaError(f"no robot features for any clip under {robot_dir}"
                       + (" (after the executable filter)" if executable is not None else "")
                       + "; run `lla retarget` first")
    return TokenizerData(tuple(clips), robot_dim, "filter" if executable is not None
                         else "retarget")


@dataclass
class Batch:
    """One training batch of normalised windows."""

    human: np.ndarray  # (B, W, 263) float32
    robot: np.ndarray  # (B, W, D_r) float32 (zeros where not paired)
    mask: np.ndarray  # (B, W) float32: 1 on real frames, 0 on padding
    paired: np.ndarray  # (B,) bool: the robot window is real


def clip_probabilities(clips: list[ClipData], source_balance: float, paired_share: float = 0.0
                       ) -> np.ndarray:
    """Sampling probability ``(C,)`` of each clip: ∝ frames within a source; source masses
    ∝ (source frames)^(1 - source_balance) (see ``TokenizerConfig.source_balance``). With
    ``paired_share`` in (0, 1] and both paired and unpaired clips present, the paired clips'
    probabilities are then scaled to sum to ``paired_share`` and the others to the rest
    (``TokenizerConfig.paired_share``)."""
    lengths = np.array([len(c.human) for c in clips], np.float64)
    sources = np.array([c.source for c in clips])
    prob = np.zeros(len(clips))
    for src in np.unique(sources):
        sel = sources == src
        total = lengths[sel].sum()
        prob[sel] = lengths[sel] / total * total ** (1.0 - source_balance)
    prob /= prob.sum()
    paired = np.array([c.paired for c in clips])
    if 0.0 < paired_share <= 1.0 and paired.any() and not paired.all():
        prob[paired] *= paired_share / prob[paired].sum()
        prob[~paired] *= (1.0 - paired_share) / prob[~paired].sum()
    return prob


class WindowSampler:
    """Random training windows: clip by :func:`clip_probabilities`, uniform start, mirroring.

    Clips shorter than the window are edge-padded and masked.
    """

    def __init__(self, clips: list[ClipData], window: int, human_norm: Normalizer,
                 robot_norm: Normalizer, human_mirror_: FeatureMirror,
                 robot_mirror_: FeatureMirror | None, mirror_prob: float,
                 source_balance: float = 0.0, paired_share: float = 0.0) -> None:
        if not clips:
            raise LlaError("no training clips")
        self.clips = clips
        self.window = window
        self.human_norm, self.robot_norm = human_norm, robot_norm
        self.mirrors = (human_mirror_, robot_mirror_)
        self.mirror_prob = mirror_prob
        self.prob = clip_probabilities(clips, source_balance, paired_share)
        self.robot_dim = len(robot_norm.mean)

    def _window(self, clip: ClipData, rng: np.random.Generator
                ) -> tuple[np.ndarray, np.ndarray | None, int]:
        t = len(clip.human)
        start = int(rng.integers(0, t - self.window + 1)) if t > self.window else 0
        stop = min(t, start + self.window)
        robot = clip.robot[start:stop] if clip.robot is not None else None
        return clip.human[start:stop], robot, stop - start

    def sample(self, batch_size: int, rng: np.random.Generator, keep: slice | None = None
               ) -> Batch:
        """Draw ``batch_size`` windows (draws from ``rng`` in a fixed order: deterministic).

        Args:
            batch_size: The global batch B.
            rng: The generator (every data-parallel rank holds the same one).
            keep: Rows of the global batch to return (a rank's shard, e.g. ``slice(8, 16)``);
                every window is still drawn, so ``rng`` advances exactly as for the whole
                batch and the shards of all ranks together are the one-process batch.
        """
        rows = range(batch_size)[keep] if keep is not None else range(batch_size)
        lo, n_rows = (rows.start, len(rows))
        w = self.window
        human = np.zeros((n_rows, w, FEATURE_DIM), np.float32)
        robot = np.zeros((n_rows, w, self.robot_dim), np.float32)
        mask = np.zeros((n_rows, w), np.float32)
        paired = np.zeros(n_rows, bool)
        picks = rng.choice(len(self.clips), size=batch_size, p=self.prob)
        for g, idx in enumerate(picks):
            h, r, n = self._window(self.clips[idx], rng)
            mirrored = rng.random() < self.mirror_prob
            b = g - lo
            if not 0 <= b < n_rows:
                continue
            if mirrored:
                h = self.mirrors[0].apply(h)
                r = self.mirrors[1].apply(r) if (r is not None and self.mirrors[1]) else None
            human[b, :n] = self.human_norm.normalize(h)
            human[b, n:] = human[b, n - 1]
            mask[b, :n] = 1.0
            if r is not None:
                robot[b, :n] = self.robot_norm.normalize(r)
                robot[b, n:] = robot[b, n - 1]
                paired[b] = True
        return Batch(human, robot, mask, paired)
