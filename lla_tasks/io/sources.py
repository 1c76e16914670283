"""Discovery of ingest work items from the configured sources (no parsing happens here).

Each enabled source expands to ``SourceItem``s, one per clip. Loading an item
(:func:`load_item`) dispatches to the reader of its source and returns a ``HumanMotion``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

from lla_tasks.errors import ConfigError
from lla_tasks.motion.clip import HumanMotion

__all__ = [
    "BvhSourceConfig",
    "DeepMimicSourceConfig",
    "AmassSourceConfig",
    "SourceItem",
    "discover_bvh",
    "discover_deepmimic",
    "discover_amass",
    "load_item",
]


@dataclass(frozen=True)
class BvhSourceConfig:
    """BVH files (CMU or LAFAN1 naming)."""

    enabled: bool = False
    """Ingest this source."""
    paths: tuple[str, ...] = ()
    """Files or folders (every ``*.bvh`` below a folder). A ``manifest.csv`` (columns ``file``,
    ``description``) next to the files supplies the captions; otherwise the file stem."""


@dataclass(frozen=True)
class DeepMimicSourceConfig:
    """DeepMimic humanoid3d motion files."""

    enabled: bool = False
    """Ingest this source."""
    paths: tuple[str, ...] = ()
    """Files or folders (every ``humanoid3d_*.txt`` but the character file)."""
    character: str = ""
    """The character file; empty = ``humanoid3d_character.txt`` next to each motion."""


@dataclass(frozen=True)
class AmassSourceConfig:
    """AMASS ``.npz`` sequences through ``smplx``, optionally with HumanML3D texts."""

    enabled: bool = False
    """Ingest this source."""
    root: str = ""
    """AMASS root folder (``<dataset>/<subject>/<name>_poses.npz``)."""
    body_model_dir: str = ""
    """Folder holding the SMPL-H/SMPL-X model files (user-supplied, licence-restricted)."""
    model_type: str = "smplh"
    """``smplh`` (AMASS' SMPL+H G) or ``smplx``."""
    humanml3d_root: str = ""
    """HumanML3D folder with ``index.csv`` and ``texts/``; when set, only indexed clips, cropped
    to their HumanML3D frame range, with their captions."""
    max_clips: int = 0
    """Cap on the number of clips (0 = all)."""

    def __post_init__(self) -> None:
        if self.model_type not in ("smplh", "smplx"):
            raise ValueError("`model_type` must be 'smplh' or 'smplx'")
        if self.max_clips < 0:
            raise ValueError("`max_clips` must be >= 0")


@dataclass(frozen=True)
class SourceItem:
    """One clip to ingest.

    Attributes:
        clip_id: Unique id, ``<source prefix>_<name>``.
        source: ``synthetic`` | ``bvh`` | ``deepmimic`` | ``amass``.
        path: The source file (or ``synthetic:<seed>:<index>``).
        texts: Captions known at discovery time (may be empty; the reader may add some).
        options: Source-specific extras (character file, frame range, synthetic spec, ...).
    """

    clip_id: str
    source: str
    path: str
    texts: tuple[str, ...] = ()
    options: dict = field(default_factory=dict, hash=False, compare=False)


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9]+", "_", text).strip("_")


def _expand(paths: tuple[str, ...], pattern: str, what: str) -> list[Path]:
    files: list[Path] = []
    for p in paths:
        path = Path(p).expanduser()
        if path.is_dir():
            files.extend(sorted(path.rglob(pattern)))
        elif path.is_file():
            files.append(path)
        else:
            raise ConfigError(f"ingest.{what}.paths: {path} does not exist")
    return files


def discover_bvh(cfg: BvhSourceConfig) -> list[SourceItem]:
    """Every BVH file of the configured paths, with its manifest caption when there is one."""
    from lla_tasks.io.mocap_bvh import read_cmu_manifest

    items = []
    manifests: dict[Path, dict[str, str]] = {}
    for f in _expand(cfg.paths, "*.bvh", "bvh"):
        if f.parent not in manifests:
            manifests[f.parent] = read_cmu_manifest(f.parent)
        desc = manifests[f.parent].get(f.name)
        texts = (desc,) if desc else ()
        items.append(SourceItem(f"bvh_{_slug(f.stem)}", "bvh", str(f), texts))
    return items


def discover_deepmimic(cfg: DeepMimicSourceConfig) -> list[SourceItem]:
    """Every DeepMimic motion file of the configured paths (character files excluded)."""
    items = []
    for f in _expand(cfg.paths, "humanoid3d_*.txt", "deepmimic"):
        if f.name.endswith("_character.txt"):
            continue
        character = Path(cfg.character) if cfg.character else f.parent / "humanoid3d_character.txt"
        name = f.stem.removeprefix("humanoid3d_")
        items.append(
            SourceItem(f"dm_{_slug(name)}", "deepmimic", str(f), (), {"character": str(character)})
        )
    return items


def discover_amass(cfg: AmassSourceConfig) -> list[SourceItem]:
    """AMASS sequences: all ``*.npz`` under the root, or the HumanML3D-indexed subset."""
    root = Path(cfg.root).expanduser()
    if not root.is_dir():
        raise ConfigError(f"ingest.amass.root: {root} is not a folder")
    if not Path(cfg.body_model_dir).expanduser().is_dir():
        raise ConfigError(f"ingest.amass.body_model_dir: {cfg.body_model_dir!r} is not a folder")
    opts = {"body_model_dir": cfg.body_model_dir, "model_type": cfg.model_type}
    if cfg.humanml3d_root:
        items = _discover_humanml3d(cfg, root, opts)
    else:
        items = [
            SourceItem(
                f"amass_{_slug(str(f.relative_to(root).with_suffix('')))}",
                "amass",
                str(f),
                (),
                dict(opts),
            )
            for f in sorted(root.rglob("*.npz"))
            if f.name != "shape.npz"
        ]
    return items[: cfg.max_clips] if cfg.max_clips else items


def _discover_humanml3d(cfg: AmassSourceConfig, root: Path, opts: dict) -> list[SourceItem]:
    from lla_tasks.io.humanml3d_texts import read_humanml3d_index, read_humanml3d_texts

    hml = Path(cfg.humanml3d_root).expanduser()
    index = read_humanml3d_index(hml / "index.csv")
    items = []
    for row in index:
        src = row.source_path.replace("\\", "/").removeprefix("./").removeprefix("pose_data/")
        if src.startswith("humanact12"):
            continue  # HumanAct12 is not part of AMASS
        npz = root / Path(src).with_suffix(".npz")
        text_file = hml / "texts" / (Path(row.new_name).stem + ".txt")
        if not npz.exists() or not text_file.exists():
            continue
        captions = read_humanml3d_texts(text_file)
        whole = tuple(c.text for c in captions if c.start_s == 0.0 and c.end_s == 0.0)
        if not whole:
            continue
        extra = {"start_frame_20fps": row.start_frame, "end_frame_20fps": row.end_frame,
                 "lead_trim_s": row.lead_trim_s}
        items.append(
            SourceItem(
                f"hml_{Path(row.new_name).stem}", "amass", str(npz), whole, {**opts, **extra}
            )
        )
    return items


def load_item(item: SourceItem) -> HumanMotion:
    """Load one item with its source's reader (raises ``BadClipError`` on bad input)."""
    if item.source == "synthetic":
        from lla_tasks.motion.synthetic import generate_clip

        return generate_clip(item.options["spec"], fps=item.options["fps"])
    if item.source == "bvh":
        from lla_tasks.io.mocap_bvh import load_bvh_motion

        return load_bvh_motion(item.path, texts=item.texts)
    if item.source == "deepmimic":
        from lla_tasks.io.deepmimic import load_deepmimic_motion

        return load_deepmimic_motion(item.path, item.options["character"])
    if item.source == "amass":
        return _load_amass_item(item)
    raise ConfigError(f"unknown source {item.source!r}")


def _load_amass_item(item: SourceItem) -> HumanMotion:
    from lla_tasks.io.amass import load_amass_motion
    from lla_tasks.motion.clip import resample_joints

    motion = load_amass_motion(
        item.path, item.options["body_model_dir"], model_type=item.options["model_type"]
    )
    if "start_frame_20fps" not in item.options:
        return motion
    # HumanML3D drops a dataset-specific lead (e.g. 3 s of Eyes_Japan) from the 20 fps
    # sequence, then its frame range indexes what remains (end -1 = to the end).
    joints = resample_joints(motion.joints, motion.fps, 20.0)
    joints = joints[int(round(item.options.get("lead_trim_s", 0.0) * 20.0)):]
    start, end = item.options["start_frame_20fps"], item.options["end_frame_20fps"]
    joints = joints[start:] if end < 0 else joints[start:end]
    return HumanMotion(joints, 20.0, item.texts, {**motion.meta, "humanml3d_range": [start, end]})
