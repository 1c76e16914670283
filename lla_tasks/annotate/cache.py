"""Content-hash cache of backend answers: a rerun with the same inputs calls no backend.

The key is the SHA-256 of a canonical JSON document of everything the answer depends on:
backend name, model id (for the kinematic backend: its thresholds), system and user prompt,
caption, the clip's content hash (SHA-256 of its 20 fps joints, from the clip table) and the
SHA-256 of every image the backend is shown. Entries are JSON files
``<root>/<key[:2]>/<key>.json`` written atomically, so parallel or interrupted runs never
leave a partial entry.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from lla_tasks.io.atomic import atomic_write_json

__all__ = ["cache_key", "CotCache"]


def cache_key(backend: str, model_id: str, system: str, prompt: str, caption: str,
              clip_sha256: str, images: tuple[bytes, ...] = ()) -> str:
    """SHA-256 hex key of one request (see the module docstring)."""
    doc = {
        "backend": backend,
        "model_id": model_id,
        "system": system,
        "prompt": prompt,
        "caption": caption,
        "clip_sha256": clip_sha256,
        "images": [hashlib.sha256(b).hexdigest() for b in images],
    }
    blob = json.dumps(doc, sort_keys=True, separators=(",", ":"), ensure_ascii=False)
    return hashlib.sha256(blob.encode("utf-8")).hexdigest()


class CotCache:
    """JSON entries keyed by :func:`cache_key` under ``root``."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)

    def path(self, key: str) -> Path:
        return self.root / key[:2] / f"{key}.json"

    def get(self, key: str) -> dict[str, Any] | None:
        """The stored entry, or ``None`` (missing or unreadable entries count as missing)."""
        p = self.path(key)
        try:
            return json.loads(p.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            return None

    def put(self, key: str, entry: dict[str, Any]) -> None:
        """Store ``entry`` (JSON-serialisable) atomically."""
        atomic_write_json(self.path(key), {**entry, "key": key})

    def __len__(self) -> int:
        return sum(1 for _ in self.root.glob("*/*.json")) if self.root.exists() else 0
