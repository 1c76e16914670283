"""Per-clip work with quarantine: the loop every per-clip stage shares.

``map_clips`` applies a per-clip function to a list of items, sequentially or in a process
pool, with a tqdm progress bar. The per-clip function returns a row (dict); a clip that raises
becomes a quarantine row ``{"clip_id", "path", "reason", "detail"}`` and the stage goes on.
"""

from __future__ import annotations

import logging
import traceback
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import Any, TypeVar

from tqdm.auto import tqdm

from lla_tasks.errors import BadClipError

__all__ = ["ClipOutcome", "map_clips", "quarantine_row", "run_guarded"]

log = logging.getLogger(__name__)
Item = TypeVar("Item")


@dataclass
class ClipOutcome:
    """Result of a per-clip stage: good rows and quarantined rows, in input order."""

    rows: list[dict] = field(default_factory=list)
    quarantined: list[dict] = field(default_factory=list)

    def reason_counts(self) -> dict[str, int]:
        counts: dict[str, int] = {}
        for q in self.quarantined:
            counts[q["reason"]] = counts.get(q["reason"], 0) + 1
        return dict(sorted(counts.items()))


def quarantine_row(clip_id: str, path: str, reason: str, detail: str) -> dict:
    """The quarantine record of one clip (``quarantined`` is True)."""
    return {"clip_id": clip_id, "path": path, "reason": reason, "detail": detail,
            "quarantined": True}


def run_guarded(fn: Callable[[Any], dict], item: Any, clip_id: str, path: str) -> dict:
    """Call ``fn(item)``; turn a failure into a quarantine row instead of raising.

    ``BadClipError`` keeps its reason; any other exception is quarantined as
    ``unexpected_error`` with its type and message (and logged with a traceback), so one bad
    clip never kills a stage but a bug is still visible in the report.
    """
    try:
        row = fn(item)
        row.setdefault("quarantined", False)
        return row
    except BadClipError as exc:
        return quarantine_row(clip_id, exc.path or path, exc.reason, exc.detail or str(exc))
    except Exception as exc:  # noqa: BLE001 - one clip must not kill the stage
        log.warning("clip %s failed unexpectedly:\n%s", clip_id, traceback.format_exc())
        return quarantine_row(clip_id, path, "unexpected_error", f"{type(exc).__name__}: {exc}")


def map_clips(
    fn: Callable[[Item], dict],
    items: Sequence[Item],
    describe: Callable[[Item], tuple[str, str]],
    workers: int = 1,
    desc: str = "clips",
) -> ClipOutcome:
    """Apply ``fn`` to every item with quarantine, keeping input order.

    Args:
        fn: Per-clip function returning a row dict; must be picklable when ``workers > 1``.
        items: Work items.
        describe: ``item -> (clip_id, path)`` for quarantine rows.
        workers: Process-pool size; 1 runs in this process.
        desc: Progress-bar label.
    """
    outcome = ClipOutcome()
    results: list[dict]
    if workers <= 1 or len(items) <= 1:
        results = [
            run_guarded(fn, it, *describe(it)) for it in tqdm(items, desc=desc, unit="clip")
        ]
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            futures = [pool.submit(run_guarded, fn, it, *describe(it)) for it in items]
            results = [f.result() for f in tqdm(futures, desc=desc, unit="clip")]
    for r in results:
        (outcome.quarantined if r.get("quarantined") else outcome.rows).append(r)
    return outcome
