"""Acceptance check: does the kinematic CoT name the main activity of each CMU clip?

For every clip of the CMU manifest (``<shared>/mocap/cmu_bvh/manifest.csv``), the *main
activity word* is the activity word of :data:`ACTIVITIES` that occurs first in the official
description ("soccer - kick ball" → kick, "walk, 90-degree left turn" → walk, "Start Hop
Stop" → hop; "start"/"stop" are not activities). A clip is a hit when the kinematic CoT
(:func:`lla_tasks.annotate.kinematic.kinematic_steps`, which never sees the description)
contains a form of that word (walks, running, hops …; the run group accepts jog, as the
description "run/jog" does). Also listed per clip: the other activity words the CoT uses.

Usage (prints JSON; exit status 0 when the share reaches ``--min-share``)::

    python scripts/check_kinematic_cot.py            # ingests the manifest's BVH into a temp dir
    python scripts/check_kinematic_cot.py --ingest-dir /tmp/real_ingest
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import re
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from lla_tasks.annotate.kinematic import kinematic_steps  # noqa: E402
from lla_tasks.io.clip_store import load_clip_joints, read_clip_table  # noqa: E402

#: Activity word → (pattern in the description, pattern of its forms in the CoT).
ACTIVITIES: dict[str, tuple[str, str]] = {
    "walk": (r"\bwalk", r"\bwalk(?:s|ed|ing)?\b"),
    "run": (r"\brun\b|\bjog", r"\b(?:runs?|running|jogs?|jogging)\b"),
    "jump": (r"\bjump", r"\bjump(?:s|ed|ing)?\b"),
    "hop": (r"\bhop", r"\bhop(?:s|ped|ping)?\b"),
    "kick": (r"\bkick", r"\bkick(?:s|ed|ing)?\b"),
    "punch": (r"\bpunch", r"\bpunch(?:es|ed|ing)?\b"),
    "dance": (r"\bdanc", r"\bdanc(?:e|es|ed|ing)\b"),
    "turn": (r"\bturn", r"\bturn(?:s|ed|ing)?\b"),
    "squat": (r"\bsquat", r"\bsquat(?:s|ted|ting)?\b"),
    "wave": (r"\bwav", r"\bwav(?:e|es|ed|ing)\b"),
    "bow": (r"\bbow", r"\bbow(?:s|ed|ing)?\b"),
    "clap": (r"\bclap", r"\bclap(?:s|ped|ping)?\b"),
}


def main_activity(description: str) -> str | None:
    """The activity word occurring first in ``description`` (None if there is none)."""
    text = description.lower()
    found = [(m.start(), word) for word, (pat, _) in ACTIVITIES.items()
             for m in [re.search(pat, text)] if m]
    return min(found)[1] if found else None


def mentioned(cot: str) -> list[str]:
    """Activity words whose forms occur in a CoT text."""
    return [w for w, (_, forms) in ACTIVITIES.items() if re.search(forms, cot, re.IGNORECASE)]


def _ingest(manifest: Path, out_dir: Path) -> None:
    from lla_tasks.io.sources import BvhSourceConfig
    from lla_tasks.motion.synthetic import SyntheticConfig
    from lla_tasks.stages.ingest import IngestConfig, run

    run(IngestConfig(out_dir=str(out_dir), synthetic=SyntheticConfig(enabled=False),
                     bvh=BvhSourceConfig(enabled=True, paths=(str(manifest.parent),))))


def check(manifest: Path, ingest_dir: Path) -> dict:
    """Per-clip hit/miss and the share of hits over the manifest's clips."""
    records = {r.clip_id: r for r in read_clip_table(ingest_dir)}
    rows = []
    with open(manifest, newline="") as fh:
        for item in csv.DictReader(fh):
            clip_id = f"bvh_{item['trial']}"
            if clip_id not in records:
                rows.append({"clip_id": clip_id, "description": item["description"],
                             "main_word": main_activity(item["description"]), "hit": False,
                             "error": "not in the ingest clip table"})
                continue
            rec = records[clip_id]
            steps = kinematic_steps(load_clip_joints(ingest_dir, clip_id), rec.fps, rec.height_m)
            cot = " ".join(steps)
            word = main_activity(item["description"])
            words = mentioned(cot)
            rows.append({"clip_id": clip_id, "description": item["description"],
                         "main_word": word, "hit": word in words,
                         "other_words": [w for w in words if w != word],
                         "cot": [f"{i + 1}. {s}" for i, s in enumerate(steps)]})
    hits = sum(r["hit"] for r in rows)
    return {"clips": len(rows), "hits": hits, "share": hits / max(len(rows), 1),
            "per_clip": rows}


def main(argv: list[str] | None = None) -> int:
    shared = Path(os.environ.get("LLA_SHARED_ROOT", Path(__file__).resolve().parents[2] / "shared"))
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--manifest", type=Path, default=shared / "mocap" / "cmu_bvh" / "manifest.csv")
    p.add_argument("--ingest-dir", type=Path, default=None,
                   help="ingest folder holding the CMU clips (default: ingest into a temp dir)")
    p.add_argument("--min-share", type=float, default=0.8)
    args = p.parse_args(argv)
    if args.ingest_dir is None:
        with tempfile.TemporaryDirectory() as tmp:
            _ingest(args.manifest, Path(tmp))
            result = check(args.manifest, Path(tmp))
    else:
        result = check(args.manifest, args.ingest_dir)
    print(json.dumps(result, indent=2))
    return 0 if result["share"] >= args.min_share else 1


if __name__ == "__main__":
    sys.exit(main())
