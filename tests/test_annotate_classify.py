"""Caption kind: atomic vs abstract/compositional, measured on the labelled caption set."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from lla_tasks.annotate.classify import action_classes, classify_caption, evaluate

LABELLED = Path(__file__).parent / "fixtures" / "annotate" / "captions_labelled.csv"


def _rows(split: str | None = None) -> list[dict]:
    with open(LABELLED, newline="") as fh:
        rows = list(csv.DictReader(fh))
    return [r for r in rows if split is None or r["split"] == split]


def test_labelled_set_is_well_formed() -> None:
    """At least 60 captions, both labels, every style (HumanML3D, CMU, DeepMimic, synthetic)."""
    rows = _rows()
    assert len(rows) >= 60
    assert {r["label"] for r in rows} == {"atomic", "compositional"}
    assert {r["style"] for r in rows} >= {"humanml3d", "cmu", "deepmimic", "synthetic"}
    assert {r["split"] for r in rows} == {"dev", "heldout"}


@pytest.mark.parametrize(("split", "min_accuracy"), [("dev", 0.95), ("heldout", 0.85)])
def test_accuracy_on_labelled_set(split: str, min_accuracy: float) -> None:
    """The stated rules classify the labelled captions (dev: written with the rules)."""
    result = evaluate((r["caption"], r["label"]) for r in _rows(split))
    assert result["accuracy"] >= min_accuracy, result["errors"]
    assert result["precision"] >= 0.85


def test_synthetic_captions_match_their_segments() -> None:
    """Synthetic captions are compositional exactly when the clip has several segments."""
    from lla_tasks.motion.synthetic import SyntheticConfig, synthetic_specs

    labelled = [(c, "compositional" if len(s.segments) > 1 else "atomic")
                for s in synthetic_specs(SyntheticConfig(num_clips=48)) for c in s.captions]
    assert evaluate(labelled)["accuracy"] >= 0.97


@pytest.mark.parametrize(("caption", "rule"), [
    ("a person walks forward and then turns around", "sequence"),
    ("walk, 90-degree left turn", "actions"),
    ("a man is dancing happily", "abstract"),
    ("soccer - kick ball", "abstract"),
])
def test_compositional_rules(caption: str, rule: str) -> None:
    """Each rule fires on its kind of caption and names itself."""
    kind = classify_caption(caption)
    assert kind.kind == "compositional" and kind.reasons[0].startswith(rule)


@pytest.mark.parametrize("caption", [
    "walk", "a person squats down and stands back up", "a woman raises the right hand and waves",
    "someone marches in place, lifting the knees high", "a person throws three punches",
    "a man jumps up and down in place",
])
def test_atomic_captions_pass_through(caption: str) -> None:
    """One action, however phrased (preparation and return folded in), is atomic."""
    assert classify_caption(caption).kind == "atomic"


def test_action_classes_fold_phrases() -> None:
    """Folding turns multi-verb phrasings of one action into one class."""
    assert action_classes("raises the left hand and waves") == ("wave",)
    assert action_classes("spin kick") == ("kick",)
    assert action_classes("crouches down and crawls forward") == ("crawl", "squat")
