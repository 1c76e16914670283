"""Errors raised at the boundaries of the library.

A ``BadClipError`` means one input clip cannot be used; stage runners catch it per clip and
write it to the stage's quarantine report. A ``ConfigError`` means params.yaml (or an
override) is wrong; it is raised before any expensive work starts.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["LlaError", "BadClipError", "ConfigError", "MissingAssetError"]


class LlaError(Exception):
    """Base class of every error this package raises on purpose."""


class BadClipError(LlaError):
    """One input clip is unusable.

    Args:
        path: The file (or synthetic id) the clip came from.
        reason: A short machine-friendly category, e.g. ``"truncated"``, ``"nan_values"``,
            ``"zero_frames"``, ``"channel_count"``, ``"unknown_skeleton"``, ``"unreadable"``.
        detail: Human-readable explanation naming what was wrong.
    """

    def __init__(self, path: str | Path, reason: str, detail: str = "") -> None:
        self.path = str(path)
        self.reason = reason
        self.detail = detail
        msg = f"{self.path}: {reason}"
        if detail:
            msg += f" ({detail})"
        super().__init__(msg)


class ConfigError(LlaError):
    """A parameter block is invalid; the message names the key and what is allowed."""


class MissingAssetError(LlaError):
    """A robot model, body, joint or data folder that a config names does not exist."""
