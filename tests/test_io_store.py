"""Atomic writes, the clip table and the quarantining per-clip runner."""

from __future__ import annotations

import numpy as np
import pytest

from lla_tasks.errors import BadClipError
from lla_tasks.io import clip_store
from lla_tasks.io.atomic import (
    atomic_path,
    atomic_save_npy,
    atomic_write_json,
    remove_stale_temporaries,
)
from lla_tasks.stages.runner import map_clips


def test_atomic_write_leaves_old_file_on_failure(tmp_path) -> None:
    """An exception mid-write keeps the previous file and leaves no temporary."""
    target = tmp_path / "x.json"
    atomic_write_json(target, {"a": 1})
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            tmp.write_text("partial")
            raise RuntimeError("killed")
    assert target.read_text().strip().startswith("{")
    assert list(tmp_path.iterdir()) == [target]


def test_stale_temporaries_are_removed(tmp_path) -> None:
    """Temporaries of a killed run are found and deleted."""
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / ".tmp-a.npy.123").write_bytes(b"x")
    atomic_save_npy(tmp_path / "sub" / "a.npy", np.zeros(3))
    assert remove_stale_temporaries(tmp_path) == 1
    assert [p.name for p in (tmp_path / "sub").iterdir()] == ["a.npy"]


def test_clip_table_round_trip(tmp_path) -> None:
    """Records written to clips.parquet read back equal, sorted by id."""
    recs = [
        clip_store.ClipRecord("b", "bvh", "/x/b.bvh", 20.0, 40, 120.0, 240, ("walk",), "train",
                              1.7, "h1"),
        clip_store.ClipRecord("a", "synthetic", "synthetic:0:0", 20.0, 30, 20.0, 30,
                              ("wave", "a person waves"), "val", 1.8, "h2"),
    ]
    clip_store.write_clip_table(tmp_path, recs)
    back = clip_store.read_clip_table(tmp_path)
    assert back == sorted(recs, key=lambda r: r.clip_id)


def test_split_is_deterministic_and_proportional() -> None:
    """The hash split is stable per id and close to the requested fractions."""
    ids = [f"clip_{i}" for i in range(4000)]
    splits = [clip_store.assign_split(i, 0, 0.1, 0.2) for i in ids]
    assert splits == [clip_store.assign_split(i, 0, 0.1, 0.2) for i in ids]
    assert abs(splits.count("test") / 4000 - 0.2) < 0.03
    assert abs(splits.count("val") / 4000 - 0.1) < 0.03
    assert splits != [clip_store.assign_split(i, 1, 0.1, 0.2) for i in ids]


def _work(x: int) -> dict:
    if x == 2:
        raise BadClipError(f"f{x}", "nan_values", "frame 3 has NaN")
    if x == 3:
        raise ZeroDivisionError("boom")
    return {"clip_id": f"c{x}", "value": x * x}


def test_map_clips_quarantines_and_goes_on() -> None:
    """A bad clip and a crashing clip are quarantined with reasons; the others complete."""
    out = map_clips(_work, [0, 1, 2, 3, 4], lambda x: (f"c{x}", f"f{x}"))
    assert [r["value"] for r in out.rows] == [0, 1, 16]
    assert out.reason_counts() == {"nan_values": 1, "unexpected_error": 1}
    bad = {q["clip_id"]: q for q in out.quarantined}
    assert bad["c2"]["detail"] == "frame 3 has NaN" and bad["c2"]["path"] == "f2"
    assert "ZeroDivisionError" in bad["c3"]["detail"]


def test_map_clips_process_pool_matches_serial() -> None:
    """Two worker processes give the same rows in the same order as one."""
    serial = map_clips(_work, list(range(6)), lambda x: (f"c{x}", f"f{x}"))
    pooled = map_clips(_work, list(range(6)), lambda x: (f"c{x}", f"f{x}"), workers=2)
    assert serial.rows == pooled.rows and serial.quarantined == pooled.quarantined
