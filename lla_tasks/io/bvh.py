"""BVH (Biovision Hierarchy) parsing and forward kinematics.

A BVH file holds a ``HIERARCHY`` (a tree of joints, each with an ``OFFSET`` from its parent in
the parent's rest frame and a list of ``CHANNELS``) and a ``MOTION`` section (``Frames:``,
``Frame Time:`` and one line of channel values per frame). This module reads the file as it is:
lengths stay in the file's own unit and axes stay in the file's own frame (conventionally Y up);
:mod:`lla_tasks.io.mocap_bvh` turns the result into a canonical SMPL-22 motion.

Conventions implemented by :func:`forward_kinematics`:

- Rotation channels are Euler angles in degrees, applied in the order listed: ``Zrotation
  Yrotation Xrotation`` means ``R = Rz @ Ry @ Rx`` (intrinsic Z-Y-X), acting on column vectors.
- A joint's local translation is its ``OFFSET``, unless the joint has position channels: then the
  channel values replace the offset (the usual reading of root ``Xposition Yposition Zposition``).
- ``p_j = p_parent + R_parent @ t_j`` and ``R_j = R_parent @ R_local_j``.

The motion block is parsed in bulk with numpy; only line counting touches Python per line.
"""

from __future__ import annotations

import logging
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from lla_tasks.errors import BadClipError

__all__ = [
    "BvhData",
    "read_bvh",
    "read_text",
    "local_rotations",
    "forward_kinematics",
    "end_site_positions",
]

log = logging.getLogger(__name__)

_AXIS = {"x": 0, "y": 1, "z": 2}
_MOTION_RE = re.compile(r"^[ \t]*MOTION[ \t]*\r?$", re.MULTILINE)
_FRAMES_RE = re.compile(r"^[ \t]*Frames:[ \t]*(\S+)[ \t]*\r?$", re.MULTILINE)
_FRAME_TIME_RE = re.compile(r"^[ \t]*Frame Time:[ \t]*(\S+)[ \t]*\r?$", re.MULTILINE)


@dataclass(frozen=True)
class BvhData:
    """The content of one BVH file, in the file's own units and axes.

    Attributes:
        path: The file it was read from.
        names: ``J`` joint names in depth-first hierarchy order (parents precede children).
        parents: ``(J,)`` int64 parent index of each joint, ``-1`` for the root.
        offsets: ``(J, 3)`` float64 joint offsets from the parent, in the parent's rest frame.
        channels: Per joint, its channel names as written (``"Xposition"``, ``"Zrotation"``, ...).
        channel_start: ``(J,)`` int64 column of each joint's first channel in ``motion``.
        end_parents: ``(E,)`` int64 joint index owning each ``End Site``.
        end_offsets: ``(E, 3)`` float64 offset of each end site from its joint.
        motion: ``(F, C)`` float64 channel values per frame (degrees for rotations, file units for
            positions), ``C = sum(len(c) for c in channels)``.
        frame_time: Seconds per frame (``Frame Time:``).
    """

    path: str
    names: tuple[str, ...]
    parents: np.ndarray
    offsets: np.ndarray
    channels: tuple[tuple[str, ...], ...]
    channel_start: np.ndarray
    end_parents: np.ndarray
    end_offsets: np.ndarray
    motion: np.ndarray
    frame_time: float

    @property
    def num_joints(self) -> int:
        return len(self.names)

    @property
    def num_frames(self) -> int:
        return int(self.motion.shape[0])

    @property
    def num_channels(self) -> int:
        return int(self.motion.shape[1])

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time

    def rotation_columns(self) -> np.ndarray:
        """Indices ``(R,)`` of every rotation channel column in ``motion``."""
        cols = [
            int(self.channel_start[j]) + k
            for j, chans in enumerate(self.channels)
            for k, c in enumerate(chans)
            if c.lower().endswith("rotation")
        ]
        return np.asarray(cols, dtype=np.int64)


def read_text(path: str | Path) -> str:
    """Read a text file as UTF-8, raising ``BadClipError(path, "unreadable")`` on any failure.

    Missing files, permission errors, NUL bytes (binary data) and invalid UTF-8 all count as
    unreadable; the detail says which.
    """
    try:
        raw = Path(path).read_bytes()
    except OSError as exc:
        raise BadClipError(path, "unreadable", f"cannot read file: {exc.strerror or exc}") from exc
    if b"\x00" in raw:
        raise BadClipError(path, "unreadable", f"binary data (NUL byte at offset {raw.index(0)})")
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise BadClipError(
            path,
            "unreadable",
            f"not UTF-8 text (byte 0x{raw[exc.start]:02x} at offset {exc.start})",
        ) from exc


def read_bvh(path: str | Path) -> BvhData:
    """Parse a BVH file.

    Args:
        path: The ``.bvh`` file.

    Returns:
        The parsed :class:`BvhData` (file units, file axes, degrees).

    Raises:
        BadClipError: ``"unreadable"`` (missing, binary, not UTF-8, non-numeric data),
            ``"bad_header"`` (malformed HIERARCHY or MOTION header, more data lines than
            ``Frames:``), ``"truncated"`` (no MOTION section, fewer data lines than ``Frames:``, a
            short last line), ``"channel_count"`` (a data line with the wrong number of values),
            ``"zero_frames"``, ``"nan_values"`` (NaN or inf in the data).
    """
    text = read_text(path)
    match = _MOTION_RE.search(text)
    if match is None:
        raise BadClipError(path, "truncated", "no MOTION section (file ends inside the HIERARCHY)")
    hier = _parse_hierarchy(path, text[: match.start()])
    frames, frame_time, data = _parse_motion_header(path, text[match.end() :])
    n_channels = sum(len(c) for c in hier.channels)
    motion = _parse_motion_data(path, data, frames, n_channels)
    starts = np.cumsum([0] + [len(c) for c in hier.channels[:-1]]).astype(np.int64)
    return BvhData(
        path=str(path),
        names=tuple(hier.names),
        parents=np.asarray(hier.parents, dtype=np.int64),
        offsets=np.asarray(hier.offsets, dtype=np.float64).reshape(-1, 3),
        channels=tuple(hier.channels),
        channel_start=starts,
        end_parents=np.asarray(hier.end_parents, dtype=np.int64),
        end_offsets=np.asarray(hier.end_offsets, dtype=np.float64).reshape(-1, 3),
        motion=motion,
        frame_time=frame_time,
    )


@dataclass
class _Hierarchy:
    names: list[str]
    parents: list[int]
    offsets: list[tuple[float, float, float]]
    channels: list[tuple[str, ...]]
    end_parents: list[int]
    end_offsets: list[tuple[float, float, float]]


_VALID_CHANNELS = {f"{a}{k}" for a in "xyz" for k in ("position", "rotation")}


def _parse_hierarchy(path: str | Path, text: str) -> _Hierarchy:
    """Parse the HIERARCHY block (everything before the MOTION line) with a token scanner."""
    tok = text.split()
    if not tok or tok[0].upper() != "HIERARCHY":
        raise BadClipError(path, "bad_header", "file does not start with HIERARCHY")
    h = _Hierarchy([], [], [], [], [], [])
    stack: list[tuple[str, int]] = []  # ("joint", joint index) or ("end", end-site index)
    i, n = 1, len(tok)

    def fail(what: str) -> BadClipError:
        return BadClipError(
            path, "bad_header", f"HIERARCHY token {i} ({tok[i] if i < n else 'EOF'}): {what}"
        )

    def xyz(start: int) -> tuple[float, float, float]:
        try:
            return float(tok[start]), float(tok[start + 1]), float(tok[start + 2])
        except (ValueError, IndexError):
            raise fail("expected three numbers") from None

    while i < n:
        word = tok[i]
        if word in ("ROOT", "JOINT"):
            if (word == "ROOT") != (not stack) or (stack and stack[-1][0] != "joint") or i + 2 >= n:
                raise fail(f"{word} not allowed here")
            if word == "ROOT" and h.names:
                raise fail("more than one ROOT")
            h.parents.append(stack[-1][1] if stack else -1)
            h.names.append(tok[i + 1])
            h.offsets.append((np.nan, np.nan, np.nan))
            h.channels.append(())
            stack.append(("joint", len(h.names) - 1))
            i += 2
            if tok[i] != "{":
                raise fail("expected '{'")
            i += 1
        elif word == "End":
            if not stack or stack[-1][0] != "joint" or tok[i + 1 : i + 3] != ["Site", "{"]:
                raise fail("misplaced End Site")
            h.end_parents.append(stack[-1][1])
            h.end_offsets.append((np.nan, np.nan, np.nan))
            stack.append(("end", len(h.end_parents) - 1))
            i += 3
        elif word == "OFFSET":
            if not stack:
                raise fail("misplaced OFFSET")
            kind, idx = stack[-1]
            target = h.offsets if kind == "joint" else h.end_offsets
            target[idx] = xyz(i + 1)
            i += 4
        elif word == "CHANNELS":
            if not stack or stack[-1][0] != "joint" or i + 1 >= n or not tok[i + 1].isdigit():
                raise fail("misplaced CHANNELS")
            k = int(tok[i + 1])
            names = tuple(tok[i + 2 : i + 2 + k])
            if len(names) != k or any(c.lower() not in _VALID_CHANNELS for c in names):
                raise fail(f"bad channel list {names}")
            h.channels[stack[-1][1]] = names
            i += 2 + k
        elif word == "}":
            if not stack:
                raise fail("unbalanced '}'")
            stack.pop()
            i += 1
        else:
            raise fail("unexpected token")
    _check_hierarchy(path, h, open_blocks=len(stack))
    return h


def _check_hierarchy(path: str | Path, h: _Hierarchy, open_blocks: int) -> None:
    if not h.names:
        raise BadClipError(path, "bad_header", "HIERARCHY has no ROOT joint")
    if open_blocks:
        raise BadClipError(path, "bad_header", f"HIERARCHY has {open_blocks} unclosed '{{'")
    missing = [h.names[j] for j, o in enumerate(h.offsets) if np.isnan(o[0])]
    if missing or any(np.isnan(o[0]) for o in h.end_offsets):
        raise BadClipError(
            path, "bad_header", f"joint(s) without OFFSET: {missing or ['End Site']}"
        )
    for name, chans in zip(h.names, h.channels, strict=True):
        if len({c.lower() for c in chans}) != len(chans):
            raise BadClipError(path, "bad_header", f"joint {name} repeats a channel: {chans}")
    if not any(h.channels):
        raise BadClipError(path, "bad_header", "HIERARCHY declares no CHANNELS")


def _parse_motion_header(path: str | Path, text: str) -> tuple[int, float, str]:
    """Return ``(frames, frame_time, data text)`` from the text after the MOTION line."""
    m_frames = _FRAMES_RE.search(text)
    m_time = _FRAME_TIME_RE.search(text)
    if m_frames is None or m_time is None:
        if not text.strip():
            raise BadClipError(path, "truncated", "file ends after MOTION (no Frames:/Frame Time:)")
        raise BadClipError(path, "bad_header", "MOTION section lacks 'Frames:' or 'Frame Time:'")
    try:
        frames = int(m_frames.group(1))
        frame_time = float(m_time.group(1))
    except ValueError:
        raise BadClipError(
            path, "bad_header", f"bad Frames:/Frame Time: ({m_frames.group(1)}, {m_time.group(1)})"
        ) from None
    if frames < 0 or not np.isfinite(frame_time) or frame_time <= 0.0:
        raise BadClipError(path, "bad_header", f"Frames: {frames}, Frame Time: {frame_time}")
    return frames, frame_time, text[max(m_frames.end(), m_time.end()) :]


def _parse_motion_data(path: str | Path, data: str, frames: int, n_channels: int) -> np.ndarray:
    """Parse ``frames`` data lines of ``n_channels`` numbers each into ``(F, C)`` float64."""
    if frames == 0:
        raise BadClipError(path, "zero_frames", "'Frames: 0' — the clip has no motion data")
    rows = [toks for toks in map(str.split, data.splitlines()) if toks]  # tokens per data line
    if not rows:
        raise BadClipError(path, "truncated", f"Frames: {frames} but no data lines")
    counts = np.fromiter(map(len, rows), dtype=np.int64, count=len(rows))
    bad = np.flatnonzero(counts != n_channels)
    if len(rows) < frames or (bad.size and bad[0] == len(rows) - 1 and counts[-1] < n_channels):
        raise BadClipError(
            path,
            "truncated",
            f"Frames: {frames}, {len(rows)} data lines, last line has {counts[-1]} of "
            f"{n_channels} values",
        )
    if bad.size:
        k = int(bad[0])
        raise BadClipError(
            path,
            "channel_count",
            f"data line {k + 1} has {counts[k]} values, the HIERARCHY declares {n_channels} "
            f"channels ({bad.size} bad line(s))",
        )
    if len(rows) > frames:
        raise BadClipError(path, "bad_header", f"Frames: {frames} but {len(rows)} data lines")
    motion = _to_floats(path, rows, n_channels)  # (F, C)
    finite = np.isfinite(motion)
    if not finite.all():
        f, c = np.argwhere(~finite)[0]
        raise BadClipError(
            path,
            "nan_values",
            f"{int((~finite).sum())} NaN/inf value(s), first at frame {f} channel {c}",
        )
    return motion


def _to_floats(path: str | Path, rows: list[list[str]], n_channels: int) -> np.ndarray:
    """Bulk-convert token rows to ``(F, C)`` float64 with Arrow's CSV reader (≈ 2.5× faster than
    ``np.fromstring``/``np.loadtxt``); name the first non-numeric token on failure."""
    import pyarrow as pa
    import pyarrow.csv as pa_csv

    body = ("\n".join(map(" ".join, rows)) + "\n").encode()
    convert = pa_csv.ConvertOptions(
        column_types={f"f{k}": pa.float64() for k in range(n_channels)},
        null_values=[],  # "NA", "null", ... are errors, not missing values
        quoted_strings_can_be_null=False,
    )
    try:
        table = pa_csv.read_csv(
            pa.py_buffer(body),
            read_options=pa_csv.ReadOptions(autogenerate_column_names=True, use_threads=False),
            parse_options=pa_csv.ParseOptions(delimiter=" ", quote_char=False),
            convert_options=convert,
        )
    except pa.ArrowInvalid as exc:
        for k, toks in enumerate(rows):
            for token in toks:
                try:
                    float(token)
                except ValueError:
                    raise BadClipError(
                        path, "unreadable", f"non-numeric value {token!r} on data line {k + 1}"
                    ) from None
        raise BadClipError(path, "unreadable", f"motion data: {exc}") from None
    return np.column_stack([col.to_numpy() for col in table.columns])  # (F, C) float64


def _axis_matrices(angles: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """Elementary rotations: ``angles (F, J)`` radians about ``axes (J,)`` → ``(F, J, 3, 3)``."""
    c, s = np.cos(angles), np.sin(angles)
    out = np.zeros(angles.shape + (3, 3))
    joint = np.arange(angles.shape[1])
    i, j = np.array([1, 2, 0])[axes], np.array([2, 0, 1])[axes]  # (J,) the plane each axis turns
    out[:, joint, axes, axes] = 1.0
    out[:, joint, i, i] = c
    out[:, joint, j, j] = c
    out[:, joint, i, j] = -s
    out[:, joint, j, i] = s
    return out


def local_rotations(bvh: BvhData) -> np.ndarray:
    """Local joint rotation matrices from the rotation channels.

    Returns:
        ``(F, J, 3, 3)`` float64; ``R = R_c1 @ R_c2 @ R_c3`` for the channels in file order
        (identity for joints without rotation channels).
    """
    n_f, n_j = bvh.num_frames, bvh.num_joints
    angles = np.zeros((n_f, n_j, 3))
    axes = np.zeros((n_j, 3), dtype=np.int64)
    for j, chans in enumerate(bvh.channels):
        rot = [(k, c) for k, c in enumerate(chans) if c.lower().endswith("rotation")]
        for slot, (k, c) in enumerate(rot):
            angles[:, j, slot] = bvh.motion[:, bvh.channel_start[j] + k]
            axes[j, slot] = _AXIS[c[0].lower()]
    angles = np.deg2rad(angles)
    out = _axis_matrices(angles[..., 0], axes[:, 0])
    for slot in (1, 2):
        out = out @ _axis_matrices(angles[..., slot], axes[:, slot])
    return out


def _local_translations(bvh: BvhData) -> np.ndarray:
    """``(F, J, 3)`` local translations: OFFSET, replaced by position channels where present."""
    trans = np.broadcast_to(bvh.offsets, (bvh.num_frames, bvh.num_joints, 3)).copy()
    for j, chans in enumerate(bvh.channels):
        for k, c in enumerate(chans):
            if c.lower().endswith("position"):
                trans[:, j, _AXIS[c[0].lower()]] = bvh.motion[:, bvh.channel_start[j] + k]
    return trans


def forward_kinematics(bvh: BvhData) -> tuple[np.ndarray, np.ndarray]:
    """Global joint positions and orientations of every frame.

    Args:
        bvh: A parsed file.

    Returns:
        ``(positions, rotations)``: ``(F, J, 3)`` float64 in the file's units and world axes, and
        ``(F, J, 3, 3)`` float64 global orientation of each joint's frame.
    """
    local_r = local_rotations(bvh)  # (F, J, 3, 3)
    trans = _local_translations(bvh)  # (F, J, 3)
    glob_r = np.empty_like(local_r)
    pos = np.empty_like(trans)
    for j, p in enumerate(bvh.parents):
        if p < 0:
            glob_r[:, j] = local_r[:, j]
            pos[:, j] = trans[:, j]
        else:
            glob_r[:, j] = glob_r[:, p] @ local_r[:, j]
            pos[:, j] = pos[:, p] + (glob_r[:, p] @ trans[:, j, :, None])[..., 0]
    return pos, glob_r


def end_site_positions(bvh: BvhData, positions: np.ndarray, rotations: np.ndarray) -> np.ndarray:
    """World positions ``(F, E, 3)`` of the end sites, from :func:`forward_kinematics` output."""
    par = bvh.end_parents
    return positions[:, par] + np.einsum("feab,eb->fea", rotations[:, par], bvh.end_offsets)
