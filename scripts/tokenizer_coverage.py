"""How far each held-out clip's poses are from the nearest training pose (data coverage).

A reconstruction error can come from the tokenizer or from poses the training set never
showed. For every held-out clip this prints the median and 90th percentile, over its frames,
of the distance to the nearest training frame: the mean per-joint distance (mm) of HumanML3D's
``ric`` block (21 joints relative to the root, heading frame; body shape included). Compare it
with the tokenizer report's per-clip MPJPE: when the two are alike, more (real) training data is
what would lower the error.

    .venv/bin/python scripts/tokenizer_coverage.py /tmp/lla_tokenizer/ingest --sources bvh deepmimic
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from lla_tasks.motion.humanml3d import feature_slices


def ric(features: np.ndarray) -> np.ndarray:
    """``(T, 21, 3)`` root-relative joint positions (heading frame, m) of ``(T, 263)`` features."""
    return features[:, feature_slices()["ric"]].reshape(len(features), -1, 3)


def nearest_distance_mm(query: np.ndarray, bank: np.ndarray, chunk: int = 64) -> np.ndarray:
    """``(Tq,)`` mean per-joint distance (mm) of each query pose ``(Tq, J, 3)`` to its nearest
    pose in ``bank`` ``(Tb, J, 3)``."""
    out = []
    for lo in range(0, len(query), chunk):
        q = query[lo:lo + chunk]
        d = np.linalg.norm(q[:, None] - bank[None], axis=-1).mean(-1)  # (c, Tb)
        out.append(d.min(1))
    return np.concatenate(out) * 1000.0


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("ingest_dir", type=Path,
                   help="an ingest output folder (clips.parquet, features/)")
    p.add_argument("--sources", nargs="*", default=None,
                   help="held-out sources to report (default: every source)")
    args = p.parse_args()
    t = pq.read_table(args.ingest_dir / "clips.parquet", columns=["clip_id", "split", "source"])
    rows = t.to_pylist()
    feats = {r["clip_id"]: ric(np.load(args.ingest_dir / "features" / f"{r['clip_id']}.npy"))
             for r in rows}
    bank = np.concatenate([feats[r["clip_id"]] for r in rows if r["split"] == "train"])
    report = {}
    for r in rows:
        if r["split"] == "train" or (args.sources and r["source"] not in args.sources):
            continue
        d = nearest_distance_mm(feats[r["clip_id"]], bank)
        report[r["clip_id"]] = {"source": r["source"], "frames": len(d),
                                "median_mm": round(float(np.median(d)), 1),
                                "p90_mm": round(float(np.percentile(d, 90)), 1)}
    print(json.dumps({"train_frames": len(bank), "heldout": report}, indent=1))


if __name__ == "__main__":
    main()
