"""Caption kind: *atomic* (one primitive action) or *compositional* (abstract or compositional).

The paper (sec. 3.3) writes a motion chain-of-thought only for abstract or compositional
instructions; atomic commands pass through unchanged. This module decides which is which with
stated rules, applied to the lower-cased caption in order:

1. **Abstract** — the caption names an intent, activity, style or character rather than the
   body movement: any word of :data:`ABSTRACT_PATTERNS` (dance, greet, celebrate, exercise,
   act/pretend/imitate/like a …, play, a sport, an emotion or manner-of-character adverb such
   as happily, angrily, stealthy, zombie). → compositional.
2. **Sequence** — a temporal connective: ``then``, ``after``, ``before``, ``followed by``,
   ``finally``, ``afterwards``, ``next`` (not "next to"), ``until``, ``later``,
   ``proceeds to`` … (:data:`SEQUENCE_PATTERNS`). → compositional.
3. **Several actions** — after folding phrases that describe one action (``raises the hand and
   waves`` → wave, ``squats down and stands back up`` → squat, ``throws three punches`` →
   punch, ``steps in place with high knees`` → march, ``spin kick`` → kick …;
   :data:`FOLD_PATTERNS`), the words of at least two different action classes of
   :data:`ACTION_CLASSES` occur (walk + turn, run + stop, crouch + crawl, walk + look …).
   Posture words (stand, stay, wait, still) are not actions. → compositional.
4. Otherwise → atomic (including captions with no recognised action word at all).

:func:`evaluate` measures the rules on a labelled set (accuracy, precision, recall, F1, with
*compositional* as the positive class).
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Literal

__all__ = [
    "CaptionKind",
    "Kind",
    "ABSTRACT_PATTERNS",
    "SEQUENCE_PATTERNS",
    "FOLD_PATTERNS",
    "ACTION_CLASSES",
    "classify_caption",
    "action_classes",
    "evaluate",
]

Kind = Literal["atomic", "compositional"]

_V = r"(?:s|es|ed|d|ing)?"  # verb endings

#: Rule 1: intent / activity / style / character words.
ABSTRACT_PATTERNS: tuple[str, ...] = (
    r"\bdanc(?:e|es|ed|ing|er)\b", r"\bballet\b", r"\bwaltz", r"\bsalsa\b", r"\btango\b",
    rf"\bgreet{_V}\b", r"\bcelebrat(?:e|es|ed|ing|ion)\b", r"\bexercis(?:e|es|ed|ing)\b",
    r"\bwork(?:s|ing)? ?out\b", r"\bwarm(?:s|ing)?[ -]?up\b", r"\broutine\b",
    rf"\bact{_V} (?:like|as)\b", r"\bacts?\b(?= out)", rf"\bpretend{_V}\b",
    r"\bimitat(?:e|es|ed|ing)\b", r"\bmimic(?:s|ked|king)?\b", r"\bimpersonat\w*",
    r"\bas if\b", r"\blike an? (?!\w+ (?:step|walk|pace))\w+", r"\bplay(?:s|ed|ing)?\b",
    r"\bsoccer\b", r"\bfootball\b", r"\bbasketball\b", r"\btennis\b", r"\bgolf\w*\b",
    r"\bbaseball\b", r"\bvolleyball\b", r"\bbox(?:es|ing|er)\b", r"\bkarate\b",
    r"\bkung fu\b", r"\bmartial arts?\b", r"\byoga\b", rf"\bfight{_V}\b", r"\bzombie\b",
    r"\bdrunk\w*\b", r"\bstealth\w*\b", rf"\bsneak{_V}\b", r"\bhappy\b|\bhappily\b",
    r"\bangr(?:y|ily)\b", r"\bsad(?:ly)?\b", r"\bexcited(?:ly)?\b", r"\bproud(?:ly)?\b",
    r"\bscared\b", r"\bnervous(?:ly)?\b", r"\bcheer(?:s|ed|ing|fully)?\b",
    r"\bperform(?:s|ed|ing)?\b", r"\bshow(?:s|ing)? off\b", r"\bgesture\w*\b",
)

#: Rule 2: temporal connectives.
SEQUENCE_PATTERNS: tuple[str, ...] = (
    r"\bthen\b", r"\bafterwards?\b", r"\bafter\b", r"\bbefore\b", r"\bfollowed by\b",
    r"\bfinally\b", r"\bnext\b(?! to)", r"\buntil\b", r"\blater\b", r"\beventually\b",
    r"\bsubsequently\b", r"\bproceeds? to\b", r"\bgoes on to\b",
)

#: Rule 3 pre-processing: (pattern, replacement) folding phrases that describe one action.
FOLD_PATTERNS: tuple[tuple[str, str], ...] = (
    # returning to the start pose is part of the action it ends
    (r"\b(?:stands?|standing|gets?|comes?|getting) back (?:up|down)\b", " "),
    (r"\b(?:and )?ris(?:es|e|ing) (?:again|back up)\b", " "),
    (r"\breturn(?:s|ing)? to (?:a |the )?\w+(?: position| pose| stance)?\b", " "),
    # a hand raised to wave / punch / clap is the preparation of that gesture
    (r"\b(?:rais|lift)(?:es|e|s|ing) (?:the |his |her |their |one |both )?(?:left |right )?"
     r"(?:hand|arm)s? and (wav|punch|clap)", r"\1"),
    (r"\bthrow(?:s|ing)? (?:\w+ ){0,3}?(punch|jab)", r"\1"),
    (r"\b(?:lift|rais)(?:es|e|s|ing) (?:the |his |her |their )?knees?(?: high)?\b", "march"),
    (r"\bhigh knees\b", "march"), (r"\bstep(?:s|ping)? in place\b", "march"),
    (r"\bspin(?:ning)? kick", "kick"), (r"\bjumping jacks?\b", "jump"),
    (r"\bstanding (?:long |high |vertical )?jump", "jump"),
    (r"\bstand(?:s|ing)? on one (?:leg|foot)\b", "balance"),
    (r"\bback(?:s|ing)? up\b", "walk"), (r"\bwalk(?:s|ing)? back and forth\b", "walk"),
    (r"\bby clapping\b", "clap"),
    (r"\b(?:in|into|out of) (?:its |his |her |their |the )?place\b", " "),  # "in place": no verb
)

_POSTURE = (r"\b(?:stand(?:s|ing)?(?! up)|stay(?:s|ing)?|wait(?:s|ing)?|remain(?:s|ing)?"
            r"|still|idle)\b")

#: Rule 3: action classes and the word patterns of each (nouns and verbs alike).
ACTION_CLASSES: dict[str, tuple[str, ...]] = {
    "walk": (rf"\bwalk{_V}\b", r"\bsteps?\b|\bstepp(?:ed|ing)\b", r"\bsidestep\w*",
             rf"\bstride{_V}\b|\bstrid(?:es|ing)\b", rf"\bstroll{_V}\b",
             r"\bshuffl(?:e|es|ed|ing)\b",
             rf"\bwander{_V}\b", rf"\btiptoe{_V}\b", rf"\blimp{_V}\b", rf"\bstomp{_V}\b"),
    "march": (rf"\bmarch{_V}\b",),
    "run": (r"\bruns?\b|\brunning\b|\bran\b", rf"\bjog{_V}\b|\bjogg(?:ed|ing)\b",
            rf"\bsprint{_V}\b", r"\bdash(?:es|ed|ing)?\b"),
    "jump": (rf"\bjump{_V}\b", rf"\bleap{_V}\b|\bleapt\b", r"\bbounc(?:e|es|ed|ing)\b"),
    "hop": (r"\bhop(?:s|ped|ping)?\b",),
    "turn": (rf"\bturn{_V}\b", r"\brotat(?:e|es|ed|ing)\b", rf"\bpivot{_V}\b",
             r"\bspin(?:s|ning)?\b|\bspun\b", rf"\btwirl{_V}\b"),
    "kick": (rf"\bkick{_V}\b",),
    "punch": (rf"\bpunch{_V}\b|\bpunches\b", r"\bjabs?\b|\bjabb(?:ed|ing)\b", r"\buppercut"),
    "wave": (r"\bwav(?:e|es|ed|ing)\b",),
    "raise": (r"\brais(?:e|es|ed|ing)\b", rf"\blift{_V}\b", rf"\bstretch{_V}\b|\bstretches\b",
              rf"\blower{_V}\b", rf"\breach{_V}\b|\breaches\b"),
    "clap": (r"\bclap(?:s|ped|ping)?\b", rf"\bapplaud{_V}\b"),
    "squat": (rf"\bsquat{_V}\b|\bsquatting\b", rf"\bcrouch{_V}\b|\bcrouches\b",
              rf"\bkneel{_V}\b|\bknelt\b", rf"\bduck{_V}\b"),
    "bow": (rf"\bbow{_V}\b", rf"\bbend{_V}\b|\bbent\b", r"\blean(?:s|ed|ing)?\b"),
    "sit": (r"\bsits?\b|\bsitting\b|\bsat\b",),
    "rise": (r"\bstand(?:s|ing)? up\b|\bstood up\b", r"\bgets? up\b|\bgetting up\b",
             r"\bget up\b", r"\bris(?:e|es|ing)\b|\brose\b"),
    "lie": (r"\b(?:lies|lie|lying|lays?|laid) (?:down|on)\b",),
    "crawl": (rf"\bcrawl{_V}\b",),
    "roll": (rf"\broll{_V}\b", r"\bsomersault\w*"),
    "flip": (r"\b(?:back|side|front)? ?flips?\b", r"\bcartwheels?\b", r"\bhandstands?\b"),
    "throw": (r"\bthrow(?:s|ing|n)?\b|\bthrew\b", rf"\btoss{_V}\b|\btosses\b",),
    "catch": (r"\bcatch(?:es|ing)?\b|\bcaught\b",),
    "pick": (r"\bpick(?:s|ed|ing)? up\b", rf"\bgrab{_V}\b|\bgrabb(?:ed|ing)\b"),
    "place": (r"\bplac(?:e|es|ed|ing)\b", r"\bputs? (?:it |them )?down\b", r"\bsets? down\b"),
    "look": (rf"\blook{_V}\b", r"\bglanc(?:e|es|ed|ing)\b"),
    "point": (rf"\bpoint{_V}\b",),
    "climb": (rf"\bclimb{_V}\b",),
    "balance": (r"\bbalanc(?:e|es|ed|ing)\b",),
    "swing": (r"\bswing(?:s|ing)?\b|\bswung\b",),
    "push": (rf"\bpush{_V}\b|\bpushes\b", rf"\bpull{_V}\b"),
    "stop": (r"\bstop(?:s|ped|ping)?\b", rf"\bhalt{_V}\b"),
    "dribble": (r"\bdribbl(?:e|es|ed|ing)\b",),
    "shake": (r"\bshak(?:e|es|ing)\b",),
    "touch": (rf"\btouch{_V}\b|\btouches\b",),
}

_ABSTRACT_RE = [re.compile(p) for p in ABSTRACT_PATTERNS]
_SEQUENCE_RE = [re.compile(p) for p in SEQUENCE_PATTERNS]
_FOLD_RE = [(re.compile(p), r) for p, r in FOLD_PATTERNS]
_CLASS_RE = {c: re.compile("|".join(ps)) for c, ps in ACTION_CLASSES.items()}
_POSTURE_RE = re.compile(_POSTURE)


@dataclass(frozen=True)
class CaptionKind:
    """The kind of one caption and the rule(s) that decided it."""

    kind: Kind
    reasons: tuple[str, ...]
    """E.g. ``("abstract:dance",)``, ``("sequence:then",)``, ``("actions:turn+walk",)``,
    ``("single:walk",)`` or ``("no_action",)``."""
    actions: tuple[str, ...]
    """Action classes found after folding (sorted)."""


def _normalise(text: str) -> str:
    text = text.lower().replace("/", " / ").replace(" - ", " , ")
    return " ".join(re.sub(r"[^a-z0-9,.' -]", " ", text).split())


def action_classes(text: str) -> tuple[str, ...]:
    """Distinct action classes of a caption after the folding rules (sorted)."""
    s = _normalise(text)
    for rx, repl in _FOLD_RE:
        s = rx.sub(repl, s)
    s = _POSTURE_RE.sub(" ", s)
    found = {c for c, rx in _CLASS_RE.items() if rx.search(s)}
    if "march" in found and "walk" in found and not re.search(r"\bwalk", s):
        found.discard("walk")  # "marches ... steps" is one march
    return tuple(sorted(found))


def classify_caption(text: str) -> CaptionKind:
    """Classify one caption by rules 1–3 (module docstring); the first rule that fires wins."""
    s = _normalise(text)
    actions = action_classes(text)
    for rx in _ABSTRACT_RE:
        m = rx.search(s)
        if m:
            return CaptionKind("compositional", (f"abstract:{m.group(0).strip()}",), actions)
    for rx in _SEQUENCE_RE:
        m = rx.search(s)
        if m:
            return CaptionKind("compositional", (f"sequence:{m.group(0).strip()}",), actions)
    if len(actions) >= 2:
        return CaptionKind("compositional", (f"actions:{'+'.join(actions)}",), actions)
    return CaptionKind("atomic", (f"single:{actions[0]}",) if actions else ("no_action",),
                       actions)


def evaluate(labelled: Iterable[tuple[str, str]]) -> dict:
    """Accuracy, precision, recall and F1 (positive = compositional) on ``(caption, gold)``.

    Returns:
        ``{"n", "accuracy", "precision", "recall", "f1", "confusion": {"tp", "fp", "tn", "fn"},
        "errors": [{"caption", "gold", "predicted", "reasons"}]}``.
    """
    tp = fp = tn = fn = 0
    errors = []
    for caption, gold in labelled:
        pred = classify_caption(caption)
        pos, gpos = pred.kind == "compositional", gold == "compositional"
        tp += pos and gpos
        fp += pos and not gpos
        tn += (not pos) and (not gpos)
        fn += (not pos) and gpos
        if pos != gpos:
            errors.append({"caption": caption, "gold": gold, "predicted": pred.kind,
                           "reasons": list(pred.reasons)})
    n = tp + fp + tn + fn
    precision = tp / (tp + fp) if tp + fp else 0.0
    recall = tp / (tp + fn) if tp + fn else 0.0
    f1 = 2 * precision * recall / (precision + recall) if precision + recall else 0.0
    return {"n": n, "accuracy": (tp + tn) / n if n else 0.0, "precision": precision,
            "recall": recall, "f1": f1, "confusion": {"tp": tp, "fp": fp, "tn": tn, "fn": fn},
            "errors": errors}
