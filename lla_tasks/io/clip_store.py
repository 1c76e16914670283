"""The ingest stage's on-disk clip store: one Parquet table plus per-clip ``.npy`` arrays.

Layout under the ingest output folder (``data/ingest/`` by default)::

    clips.parquet              one row per ingested clip (schema below)
    joints/<clip_id>.npy       (T, 22, 3) float32, metres, Z-up world, at 20 fps
    joints_native/<clip_id>.npy (T_src, 22, 3) float32, same frame, at the source rate
    features/<clip_id>.npy     (T - 1, 263) float32 HumanML3D features of joints/<clip_id>.npy
    report.json                counts, per-source counts, quarantine (path + reason + detail)

Large arrays live in per-clip ``.npy`` files referenced from the table (the one choice made
for the whole project; later stages follow it): a clip can be read without the others and a
per-clip task writes only its own files.

Table schema (``CLIP_SCHEMA``): ``clip_id`` str, ``source`` str (synthetic | bvh | deepmimic |
amass), ``path`` str (source file, or ``synthetic:<seed>:<index>``), ``fps`` float64 (20),
``frames`` int32 (at ``fps``), ``native_fps`` float64, ``native_frames`` int32, ``texts``
list<str> (at least one caption), ``split`` str (train | val | test), ``height_m`` float64
(estimated standing height), ``content_sha256`` str (of the 20 fps joints bytes); sanity
figures: ``floor_shift_m`` (vertical shift applied by floor placement), ``bone_dev_mm`` (largest
change of any bone length over the native-rate clip), ``roundtrip_mm`` (mean joint error of
positions → HumanML3D-263 → positions).
"""

from __future__ import annotations

import hashlib
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from lla_tasks.errors import LlaError

__all__ = [
    "ClipRecord",
    "CLIP_SCHEMA",
    "TABLE_NAME",
    "joints_path",
    "native_joints_path",
    "features_path",
    "read_clip_table",
    "write_clip_table",
    "load_clip_joints",
    "load_clip_features",
    "assign_split",
    "array_sha256",
]

TABLE_NAME = "clips.parquet"


@dataclass(frozen=True)
class ClipRecord:
    """One row of the clip table (see the module docstring for units)."""

    clip_id: str
    source: str
    path: str
    fps: float
    frames: int
    native_fps: float
    native_frames: int
    texts: tuple[str, ...]
    split: str
    height_m: float
    content_sha256: str
    floor_shift_m: float = 0.0
    bone_dev_mm: float = 0.0
    roundtrip_mm: float = 0.0


def _schema():  # pyarrow imported lazily: it is slow to import
    import pyarrow as pa

    return pa.schema(
        [
            ("clip_id", pa.string()),
            ("source", pa.string()),
            ("path", pa.string()),
            ("fps", pa.float64()),
            ("frames", pa.int32()),
            ("native_fps", pa.float64()),
            ("native_frames", pa.int32()),
            ("texts", pa.list_(pa.string())),
            ("split", pa.string()),
            ("height_m", pa.float64()),
            ("content_sha256", pa.string()),
            ("floor_shift_m", pa.float64()),
            ("bone_dev_mm", pa.float64()),
            ("roundtrip_mm", pa.float64()),
        ]
    )


CLIP_SCHEMA = _schema


def joints_path(root: Path, clip_id: str) -> Path:
    return Path(root) / "joints" / f"{clip_id}.npy"


def native_joints_path(root: Path, clip_id: str) -> Path:
    return Path(root) / "joints_native" / f"{clip_id}.npy"


def features_path(root: Path, clip_id: str) -> Path:
    return Path(root) / "features" / f"{clip_id}.npy"


def write_clip_table(root: Path, records: list[ClipRecord]) -> Path:
    """Write ``clips.parquet`` atomically, rows sorted by clip id (deterministic bytes)."""
    import pyarrow as pa

    from lla_tasks.io.atomic import atomic_write_parquet

    rows = sorted(records, key=lambda r: r.clip_id)
    cols = {name: [getattr(r, name) for r in rows] for name in _schema().names}
    cols["texts"] = [list(t) for t in cols["texts"]]
    table = pa.Table.from_pydict(cols, schema=_schema())
    out = Path(root) / TABLE_NAME
    atomic_write_parquet(out, table)
    return out


def read_clip_table(root: Path) -> list[ClipRecord]:
    """Read the clip table of an ingest output folder.

    Raises:
        LlaError: the table is missing (run ``lla ingest`` first).
    """
    import pyarrow.parquet as pq

    path = Path(root) / TABLE_NAME
    if not path.exists():
        raise LlaError(f"{path}: clip table not found; run `lla ingest` first")
    data = pq.read_table(path).to_pylist()
    return [ClipRecord(**{**row, "texts": tuple(row["texts"])}) for row in data]


def load_clip_joints(root: Path, clip_id: str, native: bool = False) -> np.ndarray:
    """Joint positions of one clip: ``(T, 22, 3)`` float32 metres, Z-up world.

    Args:
        root: The ingest output folder.
        clip_id: The clip's id.
        native: If True, the source-rate joints (``ClipRecord.native_fps``), else 20 fps.
    """
    path = native_joints_path(root, clip_id) if native else joints_path(root, clip_id)
    return np.load(path, allow_pickle=False)


def load_clip_features(root: Path, clip_id: str) -> np.ndarray:
    """HumanML3D-263 features of one clip, ``(T - 1, 263)`` float32."""
    return np.load(features_path(root, clip_id), allow_pickle=False)


def assign_split(clip_id: str, seed: int, val_fraction: float, test_fraction: float) -> str:
    """Deterministic split of a clip by a hash of (seed, clip id): train, val or test."""
    digest = hashlib.sha256(f"{seed}:{clip_id}".encode()).digest()
    u = int.from_bytes(digest[:8], "big") / 2**64
    if u < test_fraction:
        return "test"
    if u < test_fraction + val_fraction:
        return "val"
    return "train"


def array_sha256(array: np.ndarray) -> str:
    """SHA-256 of an array's dtype, shape and bytes."""
    h = hashlib.sha256()
    h.update(str(array.dtype).encode())
    h.update(str(array.shape).encode())
    h.update(np.ascontiguousarray(array).tobytes())
    return h.hexdigest()


def record_as_dict(record: ClipRecord) -> dict:
    """Plain-dict form of a record (texts as a list)."""
    d = asdict(record)
    d["texts"] = list(record.texts)
    return d
