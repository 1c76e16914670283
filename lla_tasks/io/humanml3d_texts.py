"""HumanML3D captions (``texts/<id>.txt``) and its ``index.csv``.

A caption file has one caption per line, ``caption#tok/POS tok/POS ...#start#end``: the sentence,
its spaCy tokens with part-of-speech tags, and the span of the motion it describes in seconds
(``0.0#0.0`` means the whole clip; some source lines hold ``nan``, read as 0.0 = whole clip).

``index.csv`` maps each HumanML3D sample to its source: ``source_path,start_frame,end_frame,
new_name``. The frames index HumanML3D's ``pose_data`` at 20 fps *after* its per-dataset lead
trims (:data:`HUMANML3D_LEAD_TRIM_S`: e.g. the first 3 s of Eyes_Japan_Dataset are dropped first);
HumanAct12 rows use ``end_frame = -1`` for "the whole clip, untrimmed".
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path

from lla_tasks.errors import BadClipError
from lla_tasks.io.bvh import read_text

__all__ = [
    "Caption",
    "IndexRow",
    "HUMANML3D_FPS",
    "HUMANML3D_LEAD_TRIM_S",
    "read_humanml3d_texts",
    "read_humanml3d_index",
]

#: Frame rate of HumanML3D's pose data, which ``index.csv`` frames refer to.
HUMANML3D_FPS = 20

#: Seconds HumanML3D's ``raw_pose_processing`` drops from the start of clips of these AMASS
#: datasets before applying ``start_frame:end_frame`` (HumanAct12 is never trimmed).
HUMANML3D_LEAD_TRIM_S: dict[str, float] = {
    "Eyes_Japan_Dataset": 3.0,
    "MPI_HDM05": 3.0,
    "TotalCapture": 1.0,
    "MPI_Limits": 1.0,
    "Transitions_mocap": 0.5,
}


@dataclass(frozen=True)
class Caption:
    """One HumanML3D caption.

    Attributes:
        text: The sentence as written.
        tokens: ``word/POS`` tokens (may be empty).
        start_s: Start of the described span in seconds (0.0 with ``end_s`` 0.0: whole clip).
        end_s: End of the span in seconds.
    """

    text: str
    tokens: tuple[str, ...]
    start_s: float
    end_s: float

    @property
    def whole_clip(self) -> bool:
        """Whether the caption describes the whole clip (``start_s == end_s == 0``)."""
        return self.start_s == 0.0 and self.end_s == 0.0


@dataclass(frozen=True)
class IndexRow:
    """One row of HumanML3D's ``index.csv``.

    Attributes:
        source_path: Source pose file as written (``./pose_data/<dataset>/.../<name>_poses.npy``).
        start_frame: First frame (20 fps, after the dataset's lead trim).
        end_frame: End frame, exclusive; ``-1`` for HumanAct12's whole clips.
        new_name: HumanML3D sample file name (``012314.npy``).
    """

    source_path: str
    start_frame: int
    end_frame: int
    new_name: str

    @property
    def sample_id(self) -> str:
        """The sample id, ``new_name`` without ``.npy`` (names the caption file)."""
        return Path(self.new_name).stem

    @property
    def lead_trim_s(self) -> float:
        """Seconds HumanML3D trims from the source's start before slicing (see module doc)."""
        if "humanact12" in self.source_path:
            return 0.0
        return next((s for k, s in HUMANML3D_LEAD_TRIM_S.items() if k in self.source_path), 0.0)


def _seconds(value: str) -> float:
    """A span bound; empty, ``nan`` or infinite → 0.0 (whole clip)."""
    v = float(value) if value.strip() else 0.0
    return v if math.isfinite(v) else 0.0


def read_humanml3d_texts(path: str | Path) -> list[Caption]:
    """Parse a HumanML3D caption file.

    Args:
        path: ``texts/<id>.txt``.

    Returns:
        One :class:`Caption` per non-empty line, in file order (empty for an empty file).

    Raises:
        BadClipError: ``"unreadable"`` (missing, not UTF-8) or ``"bad_header"`` (a line without
            the four ``#``-separated fields, or a non-numeric span), naming the line.
    """
    captions: list[Caption] = []
    for n, line in enumerate(read_text(path).splitlines(), start=1):
        if not line.strip():
            continue
        fields = line.rsplit("#", 3)  # the sentence itself may contain '#'
        if len(fields) != 4:
            raise BadClipError(path, "bad_header", f"line {n}: expected caption#tokens#start#end")
        text, tokens, start, end = fields
        try:
            start_s, end_s = _seconds(start), _seconds(end)
        except ValueError:
            raise BadClipError(path, "bad_header", f"line {n}: span {start!r}, {end!r}") from None
        captions.append(Caption(text.strip(), tuple(tokens.split()), start_s, end_s))
    return captions


def read_humanml3d_index(index_csv: str | Path) -> list[IndexRow]:
    """Parse HumanML3D's ``index.csv`` (``source_path,start_frame,end_frame,new_name``).

    Raises:
        BadClipError: ``"unreadable"`` or ``"bad_header"`` (columns missing, a non-integer frame),
            naming the row.
    """
    reader = csv.DictReader(io.StringIO(read_text(index_csv)))
    need = ("source_path", "start_frame", "end_frame", "new_name")
    if not reader.fieldnames or any(c not in reader.fieldnames for c in need):
        raise BadClipError(
            index_csv, "bad_header", f"needs columns {need}, has {reader.fieldnames}"
        )
    rows: list[IndexRow] = []
    for n, row in enumerate(reader, start=2):
        try:
            rows.append(
                IndexRow(
                    row["source_path"],
                    int(row["start_frame"]),
                    int(row["end_frame"]),
                    row["new_name"],
                )
            )
        except (TypeError, ValueError):
            raise BadClipError(
                index_csv, "bad_header", f"row {n}: bad frame numbers {row}"
            ) from None
    return rows
