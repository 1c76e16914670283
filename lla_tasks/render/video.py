"""Frames → mp4 (OpenCV, ``mp4v``), the frame grid PNG for the VLM, and reading frames back.

Frames are ``(H, W, 3)`` uint8 **RGB** everywhere in this package; OpenCV's BGR order is
handled here and nowhere else. Every file is written atomically (temporary file in the same
folder with the ``.tmp-`` prefix, then renamed).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from lla_tasks.io.atomic import TMP_PREFIX, atomic_write_bytes

__all__ = [
    "write_mp4",
    "grid_indices",
    "frame_grid",
    "encode_png",
    "write_png",
    "read_video_frames",
]


def write_mp4(path: str | Path, frames: Sequence[np.ndarray], fps: float) -> Path:
    """Write RGB frames as an mp4 (``mp4v`` codec) atomically.

    Args:
        path: Output ``.mp4`` path.
        frames: ``(H, W, 3)`` uint8 RGB images, all the same size (at least one).
        fps: Playback frame rate.

    Raises:
        ValueError: no frames, or frames of different sizes.
        OSError: OpenCV could not open a writer (no mp4v encoder).
    """
    path = Path(path)
    if not frames:
        raise ValueError(f"{path}: no frames to write")
    h, w = frames[0].shape[:2]
    path.parent.mkdir(parents=True, exist_ok=True)
    # OpenCV picks the container from the suffix, so the temporary name must end in .mp4.
    tmp = path.with_name(f"{TMP_PREFIX}{path.stem}.{os.getpid()}.mp4")
    writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*"mp4v"), float(fps), (w, h))
    if not writer.isOpened():
        raise OSError(f"{path}: OpenCV could not open an mp4v video writer")
    try:
        for k, f in enumerate(frames):
            if f.shape[:2] != (h, w):
                raise ValueError(f"{path}: frame {k} is {f.shape[:2]}, expected {(h, w)}")
            writer.write(cv2.cvtColor(np.ascontiguousarray(f), cv2.COLOR_RGB2BGR))
        writer.release()
        os.replace(tmp, path)
    finally:
        writer.release()
        tmp.unlink(missing_ok=True)
    return path


def grid_indices(n_frames: int, count: int) -> np.ndarray:
    """``count`` frame indices evenly spaced over ``[0, n_frames - 1]`` (repeats if short)."""
    if n_frames < 1:
        raise ValueError("need at least one frame")
    return np.round(np.linspace(0, n_frames - 1, count)).astype(int)


def frame_grid(frames: Sequence[np.ndarray], rows: int, cols: int,
               labels: Sequence[str] | None = None) -> np.ndarray:
    """Tile ``rows × cols`` frames evenly spaced over the clip into one RGB image.

    Args:
        frames: ``(H, W, 3)`` uint8 RGB frames in time order.
        rows, cols: Grid shape; tiles are read left to right, top to bottom.
        labels: One label per *input* frame (e.g. ``"t=1.5s"``), drawn in each tile's corner.

    Returns:
        ``(rows·H, cols·W, 3)`` uint8 RGB.
    """
    idx = grid_indices(len(frames), rows * cols)
    h, w = frames[0].shape[:2]
    out = np.zeros((rows * h, cols * w, 3), np.uint8)
    for k, i in enumerate(idx):
        tile = np.ascontiguousarray(frames[i]).copy()
        if labels is not None:
            text = f"{k + 1}  {labels[i]}"
            scale = max(h / 480.0, 0.35)
            cv2.putText(tile, text, (6, int(18 * scale / 0.5)), cv2.FONT_HERSHEY_SIMPLEX, scale,
                        (0, 0, 0), 3, cv2.LINE_AA)
            cv2.putText(tile, text, (6, int(18 * scale / 0.5)), cv2.FONT_HERSHEY_SIMPLEX, scale,
                        (255, 255, 255), 1, cv2.LINE_AA)
        r, c = divmod(k, cols)
        out[r * h:(r + 1) * h, c * w:(c + 1) * w] = tile
    return out


def encode_png(image: np.ndarray) -> bytes:
    """PNG bytes of an ``(H, W, 3)`` uint8 RGB image (deterministic for equal pixels)."""
    ok, buf = cv2.imencode(".png", cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2BGR))
    if not ok:
        raise OSError("OpenCV could not encode a PNG")
    return buf.tobytes()


def write_png(path: str | Path, image: np.ndarray) -> Path:
    """Write an RGB image as PNG atomically."""
    atomic_write_bytes(path, encode_png(image))
    return Path(path)


def read_video_frames(path: str | Path, count: int) -> list[np.ndarray]:
    """Read ``count`` frames evenly spaced over a video as ``(H, W, 3)`` uint8 RGB.

    Raises:
        OSError: the video cannot be opened or holds no frames.
    """
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise OSError(f"{path}: cannot open video")
    try:
        frames = []
        while True:
            ok, bgr = cap.read()
            if not ok:
                break
            frames.append(bgr)
    finally:
        cap.release()
    if not frames:
        raise OSError(f"{path}: no frames")
    return [cv2.cvtColor(frames[i], cv2.COLOR_BGR2RGB) for i in grid_indices(len(frames), count)]
