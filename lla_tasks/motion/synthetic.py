"""The embedded synthetic human motion source (the project's default data).

Procedural motions on the SMPL-22 skeleton with captions, needing nothing but numpy/scipy.
:func:`synthetic_specs` draws one :class:`SyntheticSpec` per clip from a seed; each spec fully
determines its clip, so :func:`generate_clip` can run anywhere (one Prefect task per spec) and
returns bit-identical joints for the same spec.

Joints are ``(T, 22, 3)`` float32, metres, Z-up world (x forward, y left, z up), HumanML3D joint
order, generated directly at ``fps``; every clip starts at the origin facing +x in a neutral
stance with the soles on the floor (``z = 0``). See :mod:`lla_tasks.motion.synthetic_body` for
the body and :mod:`lla_tasks.motion.synthetic_skills` for the skills.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from lla_tasks.motion.clip import HumanMotion
from lla_tasks.motion.synthetic_body import Track, make_body, pose_track
from lla_tasks.motion.synthetic_skills import (
    SKILLS,
    SkillSegment,
    default_reps,
    min_tempo,
    raise_arms_top,
    skill_track,
)

__all__ = [
    "SKILLS",
    "SkillSegment",
    "SyntheticConfig",
    "SyntheticSpec",
    "BLEND_SECONDS",
    "synthetic_specs",
    "generate_clip",
    "compose_track",
    "segment_phrases",
]

#: Length (s) of the cross-fade between composed segments.
BLEND_SECONDS = 0.3


@dataclass(frozen=True)
class SyntheticConfig:
    """The ``ingest.synthetic`` block of params.yaml."""

    enabled: bool = True
    """Generate the synthetic clips at all."""
    num_clips: int = 96
    """How many clips; 96 covers every skill six times and runs in seconds on one core."""
    seed: int = 0
    """Seed of the spec draw; the same seed gives identical specs."""
    fps: float = 20.0
    """Frame rate the clips are generated at (the project's canonical 20 fps)."""
    min_seconds: float = 2.0
    """Shortest single-skill clip (s); 2 s holds at least two steps of a walk."""
    max_seconds: float = 6.0
    """Longest single-skill clip (s); compositions chain 2–3 segments of up to the mid-range."""
    composition_fraction: float = 0.3
    """Share of clips that chain 2–3 skills ("walk forward, then wave")."""
    subject_height_range: tuple[float, float] = (1.55, 1.90)
    """Subject heights (m) drawn uniformly; bone lengths scale with height."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "subject_height_range", tuple(self.subject_height_range))
        if self.num_clips < 0:
            raise ValueError("`num_clips` must be >= 0")
        if not self.fps > 0:
            raise ValueError("`fps` must be > 0")
        if not 1.0 <= self.min_seconds <= self.max_seconds <= 30.0:
            raise ValueError("`min_seconds` and `max_seconds` must satisfy 1 <= min <= max <= 30")
        if not 0.0 <= self.composition_fraction <= 1.0:
            raise ValueError("`composition_fraction` must be in [0, 1]")
        lo, hi = self.subject_height_range
        if not 1.0 <= lo <= hi <= 2.3:
            raise ValueError("`subject_height_range` must satisfy 1.0 <= low <= high <= 2.3 (m)")


@dataclass(frozen=True)
class SyntheticSpec:
    """Everything that determines one synthetic clip.

    Attributes:
        clip_id: Stable id, e.g. ``"syn_0007"``.
        segments: The skills in order, with their parameters.
        height_m: Subject height (m).
        seed: Seed of the small per-clip variations (caption wording, sway phases, lead foot).
    """

    clip_id: str
    segments: tuple[SkillSegment, ...]
    height_m: float
    seed: int
    captions: tuple[str, ...] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not self.segments:
            raise ValueError("`segments` must hold at least one skill")
        object.__setattr__(self, "segments", tuple(self.segments))
        object.__setattr__(self, "captions", _captions(self))

    @property
    def skills(self) -> tuple[str, ...]:
        """The skill names in order."""
        return tuple(s.skill for s in self.segments)

    @property
    def duration_s(self) -> float:
        """Nominal length: the segments' durations less the blends between them."""
        return sum(s.duration_s for s in self.segments) - BLEND_SECONDS * (len(self.segments) - 1)


# ------------------------------------------------------------------------------------ specs


def _u(rng: np.random.Generator, lo: float, hi: float) -> float:
    return round(float(rng.uniform(lo, hi)), 3)


def _sample_segment(skill: str, duration: float, scale: float,
                    rng: np.random.Generator) -> SkillSegment:
    """Draw the parameters of one segment (speeds scale with the subject's height)."""
    side = str(rng.choice(["left", "right"]))
    kw: dict = {"amplitude": _u(rng, 0.5, 1.0), "speed": _u(rng, 0.8, 1.2)}
    if skill == "walk_forward":
        kw.update(speed=round(_u(rng, 0.6, 1.5) * scale, 3), amplitude=_u(rng, 0.7, 1.3))
    elif skill == "walk_backward":
        kw.update(speed=round(_u(rng, 0.4, 0.9) * scale, 3))
    elif skill == "walk_sideways":
        kw.update(speed=round(_u(rng, 0.2, 0.35) * scale, 3), side=side)
    elif skill == "turn":
        angle = float(rng.choice([45.0, 90.0, 135.0, 180.0], p=[0.15, 0.45, 0.15, 0.25]))
        kw.update(side=side, angle_deg=angle)
    elif skill == "run":
        top = min(3.0, 2.0 + 0.4 * (duration - 2.0))  # short runs cannot reach a sprint
        kw.update(speed=round(_u(rng, 1.8, max(top, 1.9)) * scale, 3))
    elif skill == "jump":
        far = rng.random() < 0.5
        kw.update(distance_m=round(_u(rng, 0.2, 0.6) * scale, 3) if far else 0.0)
    elif skill in ("kick", "punch"):
        kw.update(side=str(rng.choice(["left", "right", "both"])) if skill == "punch" else side)
    elif skill == "raise_arms":
        kw.update(style=str(rng.choice(["front", "side"])))
    elif skill == "idle":
        kw.update(amplitude=_u(rng, 0.5, 1.5), style="look" if rng.random() < 0.35 else "")
    # Rhythmic skills speed up (up to 1.6x) rather than shrink when one repetition is tight.
    kw["speed"] = round(max(kw["speed"], min(min_tempo(skill, duration), 1.6)), 3)
    reps = default_reps(skill, duration, kw["speed"])
    return SkillSegment(skill=skill, duration_s=round(duration, 3), reps=reps, **kw)


def _primary_skill(seed: int, index: int) -> str:
    """Skill of clip ``index``: a fresh shuffle of all skills per block, so each one appears."""
    block, pos = divmod(index, len(SKILLS))
    order = np.random.default_rng([seed, 7919, block]).permutation(len(SKILLS))
    return SKILLS[int(order[pos])]


def _spec(cfg: SyntheticConfig, index: int) -> SyntheticSpec:
    rng = np.random.default_rng([cfg.seed, index])
    height = round(float(rng.uniform(*cfg.subject_height_range)), 3)
    skills = [_primary_skill(cfg.seed, index)]
    if rng.random() < cfg.composition_fraction:
        for _ in range(1 if rng.random() < 0.7 else 2):
            skills.append(str(rng.choice([s for s in SKILLS if s != skills[-1]])))
    hi = cfg.max_seconds if len(skills) == 1 else 0.5 * (cfg.min_seconds + cfg.max_seconds)
    segments = tuple(
        _sample_segment(s, float(rng.uniform(cfg.min_seconds, hi)), height / 1.7, rng)
        for s in skills
    )
    return SyntheticSpec(f"syn_{index:04d}", segments, height, int(rng.integers(2**31 - 1)))


def synthetic_specs(cfg: SyntheticConfig) -> list[SyntheticSpec]:
    """The clip specs of a config, deterministic in ``cfg.seed``.

    Spec ``k`` depends only on ``(cfg.seed, k)`` and the duration/height/composition settings,
    never on ``num_clips``; every skill is the first skill of one clip in each block of
    ``len(SKILLS)`` clips. Returns an empty list when ``cfg.enabled`` is False.
    """
    if not cfg.enabled:
        return []
    return [_spec(cfg, k) for k in range(cfg.num_clips)]


# ------------------------------------------------------------------------------ composition


def _blend(a: np.ndarray, b: np.ndarray, w: np.ndarray) -> np.ndarray:
    if a.dtype == bool:
        return a | b
    w = w.reshape((-1,) + (1,) * (a.ndim - 1))
    return (1.0 - w) * a + w * b


def compose_track(spec: SyntheticSpec, fps: float = 20.0) -> tuple[Track, list[int]]:
    """Chain the segments of ``spec`` into one world-frame track.

    Each segment starts where the previous one ended (position and heading) and the two
    overlap for :data:`BLEND_SECONDS`, cross-faded with a smoothstep weight.

    Returns:
        ``(track, starts)``: the track over all frames and the first frame of each segment.
    """
    body = make_body(spec.height_m)
    n_blend = max(1, round(BLEND_SECONDS * fps))
    out: Track | None = None
    starts: list[int] = []
    for i, seg in enumerate(spec.segments):
        n = max(round(seg.duration_s * fps), n_blend + 2)
        t = np.arange(n) / fps
        tr = skill_track(seg, body, t, np.random.default_rng([spec.seed, i]))
        if out is None:
            out, starts = tr, [0]
            continue
        tr = tr.moved(out.root[-1, :2], float(out.yaw[-1]))
        k = min(n_blend, out.num_frames - 1, n - 1)
        w = (np.arange(1, k + 1) / (k + 1)) ** 2 * (3.0 - 2.0 * np.arange(1, k + 1) / (k + 1))
        starts.append(out.num_frames - k)
        merged = {}
        for f in dataclasses.fields(Track):
            a, b = getattr(out, f.name), getattr(tr, f.name)
            merged[f.name] = np.concatenate([a[:-k], _blend(a[-k:], b[:k], w), b[k:]])
        out = Track(**merged)
    assert out is not None
    return out, starts


def generate_clip(spec: SyntheticSpec, fps: float = 20.0) -> HumanMotion:
    """The clip of one spec (deterministic: the same spec gives bit-identical joints).

    Returns:
        A :class:`HumanMotion` with ``(T, 22, 3)`` float32 joints (m, Z-up), its captions as
        ``texts`` and the spec in ``meta``.
    """
    track, starts = compose_track(spec, fps)
    joints = pose_track(make_body(spec.height_m), track, fps).astype(np.float32)
    meta = {
        "source": "synthetic",
        "clip_id": spec.clip_id,
        "seed": spec.seed,
        "height_m": spec.height_m,
        "skills": list(spec.skills),
        "segments": [dataclasses.asdict(s) for s in spec.segments],
        "segment_start_frames": starts,
    }
    return HumanMotion(joints=joints, fps=float(fps), texts=spec.captions, meta=meta)


# --------------------------------------------------------------------------------- captions

_SUBJECTS = ("a person", "someone", "a man", "a woman", "the person", "a human")
_COUNT = {2: "twice", 3: "three times", 4: "four times", 5: "five times", 6: "six times",
          7: "seven times", 8: "eight times", 9: "nine times", 10: "ten times"}
_NUMBER = {2: "two", 3: "three", 4: "four", 5: "five", 6: "six", 7: "seven", 8: "eight",
           9: "nine", 10: "ten"}


def _locomotion_phrases(seg: SkillSegment, scale: float) -> list[str]:
    v, side = seg.speed / scale, seg.side
    if seg.skill == "walk_forward":
        if v < 0.85:
            return ["walks forward slowly", "takes a few slow steps forward",
                    "strolls forward at a leisurely pace", "walks slowly straight ahead"]
        if v > 1.25:
            return ["walks forward quickly", "walks briskly straight ahead",
                    "takes quick steps forward", "walks forward at a fast pace"]
        return ["walks forward", "walks straight ahead", "takes several steps forward",
                "walks forward at a steady pace"]
    if seg.skill == "walk_backward":
        if v < 0.6:
            return ["walks backward slowly", "takes a few slow steps backward",
                    "slowly steps back", "carefully walks backwards"]
        return ["walks backward", "takes several steps backward", "walks backwards",
                "backs up, stepping backward"]
    if seg.skill == "walk_sideways":
        return [f"walks sideways to the {side}", f"sidesteps to the {side}",
                f"shuffles sideways to the {side}", f"takes a few side steps to the {side}"]
    if seg.skill == "run":
        if v < 2.4:
            return ["jogs forward", "jogs ahead at an easy pace", "runs forward slowly",
                    "jogs straight ahead"]
        return ["runs forward", "runs straight ahead quickly", "runs forward fast",
                "runs ahead at a fast pace"]
    if seg.skill == "march_in_place":
        return ["marches in place", "marches in place, lifting the knees high",
                "steps in place with high knees", "marches on the spot, staying in place"]
    angle = round(seg.angle_deg)
    how = {45: ["turns slightly to the {s}", "turns 45 degrees to the {s}",
                "makes a small turn to the {s}"],
           90: ["turns {s}", "turns 90 degrees to the {s}", "makes a quarter turn to the {s}",
                "turns to face the {s}"],
           135: ["turns 135 degrees to the {s}", "turns most of the way around to the {s}",
                 "makes a wide turn to the {s}"],
           180: ["turns around to the {s}", "turns 180 degrees to the {s}",
                 "makes a half turn to the {s}", "turns around over the {s} shoulder"]}
    return [p.format(s=side) for p in how.get(angle, [f"turns {angle} degrees to the {{s}}"])]


def _rhythmic_phrases(seg: SkillSegment) -> list[str]:
    n = max(seg.reps, 1)
    if seg.skill == "jump":
        where = "forward" if seg.distance_m > 0 else "in place"
        if n > 1:
            return [f"jumps {where} {_COUNT[n]}", f"does {_NUMBER[n]} jumps {where}",
                    f"jumps {_COUNT[n]} with both feet"]
        if seg.distance_m > 0:
            return ["jumps forward", "leaps forward with both feet", "does a standing long jump"]
        high = ["jumps high in place"] if seg.amplitude > 0.85 else []
        return high + ["jumps in place", "jumps straight up", "does a vertical jump",
                       "hops up with both feet"]
    if seg.skill == "squat":
        if n > 1:
            return [f"does {_NUMBER[n]} squats", f"squats {_COUNT[n]}",
                    f"squats down and up {_COUNT[n]}"]
        deep = ["does a deep squat"] if seg.amplitude > 0.85 else []
        return deep + ["squats down and stands back up", "does a squat",
                       "crouches down into a squat and rises again"]
    if seg.skill == "bow":
        deep = ["bows deeply"] if seg.amplitude > 0.85 else []
        return deep + (["bows", "bows forward", "bends forward at the waist in a bow"] if n == 1
                       else [f"bows {_COUNT[n]}", f"bows forward {_COUNT[n]}"])
    if seg.skill == "clap":
        return ["claps", "claps the hands", f"claps {_COUNT.get(n, 'once')}",
                "applauds by clapping the hands"]
    if seg.skill == "kick":
        high = [f"kicks high with the {seg.side} leg"] if seg.amplitude > 0.85 else []
        times = f" {_COUNT[n]}" if n > 1 else ""
        return high + [f"kicks with the {seg.side} leg{times}",
                       f"kicks forward with the {seg.side} foot{times}",
                       f"does a front kick with the {seg.side} foot"]
    if seg.side == "both":
        return ["punches forward with both fists alternately", "throws a series of punches",
                "punches with alternating arms"]
    return [f"punches forward with the {seg.side} hand",
            f"throws {_NUMBER.get(n, 'one')} punch{'es' if n > 1 else ''} with the {seg.side} fist",
            f"punches with the {seg.side} arm"]


def segment_phrases(seg: SkillSegment, scale: float = 1.0) -> list[str]:
    """Third-person verb phrases describing one segment (``scale`` = height / 1.70 m)."""
    if seg.skill in ("walk_forward", "walk_backward", "walk_sideways", "run", "turn",
                     "march_in_place"):
        return _locomotion_phrases(seg, scale)
    if seg.skill in ("jump", "squat", "bow", "clap", "kick", "punch"):
        return _rhythmic_phrases(seg)
    if seg.skill.startswith("wave_"):
        s = "left" if seg.skill == "wave_left_hand" else "right"
        return [f"waves with the {s} hand", f"raises the {s} hand and waves",
                f"waves hello with the {s} hand", f"waves the {s} hand"]
    if seg.skill == "raise_arms":
        high = raise_arms_top(seg.amplitude) >= math.radians(140.0)
        if seg.style == "front":
            return (["raises both arms forward and up over the head",
                     "lifts the arms in front and up overhead", "raises both arms overhead"]
                    if high else ["raises both arms straight out in front",
                                  "lifts the arms forward to shoulder height",
                                  "raises both arms to the front"])
        return (["raises both arms above the head", "lifts both arms up over the head",
                 "raises the arms overhead from the sides"]
                if high else ["raises both arms out to the sides",
                              "lifts the arms sideways to shoulder height",
                              "raises both arms sideways"])
    if seg.style == "look":
        return ["stands and looks around", "stands still, looking left and right",
                "stands in place and looks around"]
    return ["stands still", "stands in place", "stands idle", "waits while standing still"]


def _join(subject: str, phrases: list[str], variant: int) -> str:
    if len(phrases) == 1:
        return f"{subject} {phrases[0]}"
    head, last = phrases[:-1], phrases[-1]
    if variant % 3 == 0:
        return f"{subject} {', '.join(head)}, then {last}"
    if variant % 3 == 1:
        return f"{subject} {', then '.join(head)} and then {last}"
    if len(phrases) == 2:
        return f"{subject} first {head[0]}, then {last}"
    return f"{subject} first {head[0]}, then {', then '.join(head[1:])}, and finally {last}"


def _captions(spec: SyntheticSpec) -> tuple[str, ...]:
    """2–3 caption variants of a spec, wording drawn from ``spec.seed``."""
    rng = np.random.default_rng([spec.seed, 1])
    banks = [segment_phrases(s, spec.height_m / 1.7) for s in spec.segments]
    offsets = [int(rng.integers(len(b))) for b in banks]
    subject0 = int(rng.integers(len(_SUBJECTS)))
    out: list[str] = []
    for v in range(3):
        phrases = [b[(o + v) % len(b)] for b, o in zip(banks, offsets, strict=True)]
        text = _join(_SUBJECTS[(subject0 + v) % len(_SUBJECTS)], phrases, v)
        if text not in out:
            out.append(text)
    return tuple(out)
