"""Tests of the embedded synthetic motion source (lla_tasks.motion.synthetic).

Every check measures the generated joints directly (heights, speeds, headings, angles); none
compares against stored snapshots.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from lla_tasks.motion.clip import HumanMotion
from lla_tasks.motion.skeleton import JOINT_INDEX, bone_lengths, standing_height
from lla_tasks.motion.synthetic import (
    SKILLS,
    SkillSegment,
    SyntheticConfig,
    SyntheticSpec,
    generate_clip,
    synthetic_specs,
)
from lla_tasks.motion.synthetic_body import align, two_bone_ik

J = JOINT_INDEX
ANKLES = (J["left_ankle"], J["right_ankle"])
FOOT = [J["left_ankle"], J["right_ankle"], J["left_foot"], J["right_foot"]]
FPS = 20.0
PLANTED_SKILLS = ("wave_left_hand", "wave_right_hand", "raise_arms", "punch", "bow", "squat",
                  "clap", "idle")
KEYWORDS = {
    "walk_forward": ("walk", "step", "stroll"),
    "walk_backward": ("walk", "step", "back"),
    "walk_sideways": ("sideways", "sidestep", "side step"),
    "turn": ("turn",),
    "run": ("run", "jog"),
    "jump": ("jump", "hop", "leap"),
    "squat": ("squat", "crouch"),
    "wave_left_hand": ("wave",),
    "wave_right_hand": ("wave",),
    "raise_arms": ("raise", "lift"),
    "kick": ("kick",),
    "punch": ("punch",),
    "bow": ("bow",),
    "idle": ("stand",),
    "clap": ("clap", "applaud"),
    "march_in_place": ("march", "in place"),
}


Corpus = tuple[list[SyntheticSpec], list[HumanMotion], float]


@pytest.fixture(scope="module")
def corpus() -> Corpus:
    """The default 96 specs, their clips and the seconds it took to generate them."""
    specs = synthetic_specs(SyntheticConfig())
    start = time.perf_counter()
    clips = [generate_clip(s, FPS) for s in specs]
    return specs, clips, time.perf_counter() - start


def _single(corpus: Corpus, skill: str) -> list[tuple[SyntheticSpec, np.ndarray]]:
    specs, clips, _ = corpus
    out = [(s, c.joints.astype(np.float64)) for s, c in zip(specs, clips, strict=True)
           if s.skills == (skill,)]
    assert out, f"no single-skill clip of {skill}"
    return out


def _heading(j: np.ndarray) -> np.ndarray:
    """``(T,)`` unwrapped facing angle (rad) from the hip and shoulder lines, seen from above."""
    across = (j[:, J["left_hip"]] - j[:, J["right_hip"]]
              + j[:, J["left_shoulder"]] - j[:, J["right_shoulder"]])
    return np.unwrap(np.arctan2(-across[:, 0], across[:, 1]))


def _pelvis_shift(j: np.ndarray) -> np.ndarray:
    """Pelvis displacement first → last frame in the first frame's (forward, left) axes."""
    h = _heading(j)[0]
    d = j[-1, 0, :2] - j[0, 0, :2]
    return np.array([np.cos(h) * d[0] + np.sin(h) * d[1], -np.sin(h) * d[0] + np.cos(h) * d[1]])


def _stance_phases(ankle: np.ndarray, rest_z: float) -> list[np.ndarray]:
    """Runs of ≥ 3 frames where an ``(T, 3)`` ankle moves < 0.1 m/s within 5 mm of ``rest_z``."""
    speed = np.r_[np.inf, np.linalg.norm(np.diff(ankle, axis=0), axis=-1) * FPS]
    ok = (speed < 0.1) & (ankle[:, 2] < rest_z + 0.005)
    phases, start = [], None
    for i, flag in enumerate(np.r_[ok, False]):
        if flag and start is None:
            start = i
        elif not flag and start is not None:
            if i - start >= 3:
                phases.append(np.arange(start, i))
            start = None
    return phases


def test_every_skill_appears_in_the_default_specs(corpus: Corpus) -> None:
    """All skills (at least 14) are the first skill of some clip among the default 96."""
    specs, _, _ = corpus
    assert len(SKILLS) >= 14 and len(specs) == 96
    assert {s.skills[0] for s in specs} == set(SKILLS)


def test_generation_is_fast(corpus: Corpus) -> None:
    """Generating the 96 default clips takes well under 10 s."""
    assert corpus[2] < 10.0


def test_joints_are_float32_metres_at_the_requested_rate(corpus: Corpus) -> None:
    """Clips are (T, 22, 3) float32 at 20 fps and their captions are the spec's."""
    specs, clips, _ = corpus
    for spec, clip in zip(specs, clips, strict=True):
        assert clip.joints.dtype == np.float32 and clip.joints.shape[1:] == (22, 3)
        assert clip.fps == FPS and clip.texts == spec.captions and 2 <= len(clip.texts) <= 3
        assert np.isfinite(clip.joints).all()


def test_bone_lengths_are_constant(corpus: Corpus) -> None:
    """Every bone keeps its length to 1e-5 m in every frame of every clip."""
    for clip in corpus[1]:
        bl = bone_lengths(clip.joints.astype(np.float64))
        assert np.abs(bl - bl[0]).max() < 1e-5


def test_standing_height_is_plausible_and_follows_the_spec(corpus: Corpus) -> None:
    """`standing_height` lies in 1.4–2.0 m and grows with the spec's subject height."""
    specs, clips, _ = corpus
    est = np.array([standing_height(c.joints.astype(np.float64)) for c in clips])
    heights = np.array([s.height_m for s in specs])
    assert est.min() > 1.4 and est.max() < 2.0
    assert np.corrcoef(est, heights)[0, 1] > 0.99


def test_rest_pose_has_human_proportions(corpus: Corpus) -> None:
    """First frame: pelvis at ~0.55·height, ankles ~0.08 m and toes 0.02–0.04 m (at 1.70 m)."""
    specs, clips, _ = corpus
    for spec, clip in zip(specs, clips, strict=True):
        j0, scale = clip.joints[0].astype(np.float64), spec.height_m / 1.7
        assert 0.50 < j0[J["pelvis"], 2] / spec.height_m < 0.60
        assert np.all(np.abs(j0[list(ANKLES), 2] / scale - 0.08) < 0.01)
        toes = j0[[J["left_foot"], J["right_foot"]], 2] / scale
        assert np.all((toes > 0.02) & (toes < 0.04))
        assert 0.78 < j0[J["left_shoulder"], 2] / spec.height_m < 0.86


def test_nothing_goes_below_the_floor(corpus: Corpus) -> None:
    """The lowest foot joint of every frame stays above −1 mm."""
    for clip in corpus[1]:
        assert clip.joints[:, FOOT, 2].min() > -1e-3


def test_planted_skills_keep_both_feet_still(corpus: Corpus) -> None:
    """In upper-body skills both ankles stay at their rest height and place within 2 mm."""
    for skill in PLANTED_SKILLS:
        for _, j in _single(corpus, skill):
            ankles = j[:, list(ANKLES)]
            assert np.abs(ankles[..., 2] - ankles[0, :, 2]).max() < 2e-3, skill
            assert np.linalg.norm(ankles[..., :2] - ankles[0, :, :2], axis=-1).max() < 2e-3, skill


def test_kick_moves_only_the_kicking_leg(corpus: Corpus) -> None:
    """A kick lifts the kicking ankle above 0.25 m while the support ankle stays planted."""
    for spec, j in _single(corpus, "kick"):
        kick = 0 if spec.segments[0].side == "left" else 1
        support = j[:, ANKLES[1 - kick]]
        assert np.linalg.norm(support - support[0], axis=-1).max() < 2e-3
        assert j[:, ANKLES[kick], 2].max() > 0.25


def test_knees_bend_forward_and_toes_point_forward(corpus: Corpus) -> None:
    """Knees never bend backwards and the toes always point ahead of the ankles."""
    for clip in corpus[1]:
        j = clip.joints.astype(np.float64)
        h = _heading(j)
        facing = np.stack([np.cos(h), np.sin(h), np.zeros_like(h)], -1)
        for side in ("left", "right"):
            hip, knee, ankle = (j[:, J[f"{side}_{n}"]] for n in ("hip", "knee", "ankle"))
            u = (ankle - hip) / np.linalg.norm(ankle - hip, axis=-1, keepdims=True)
            bend = (knee - hip) - np.sum((knee - hip) * u, -1, keepdims=True) * u
            assert np.einsum("tj,tj->t", bend, facing).min() > -1e-3
            toe = j[:, J[f"{side}_foot"]] - ankle
            assert np.einsum("tj,tj->t", toe, facing).min() > 0.03


def test_stance_feet_do_not_slide_in_walks(corpus: Corpus) -> None:
    """Ankles on the ground drift < 5 mm horizontally over each detected stance phase."""
    worst, count = 0.0, 0
    for skill in ("walk_forward", "walk_backward", "walk_sideways", "turn", "run",
                  "march_in_place"):
        for _, j in _single(corpus, skill):
            for a in ANKLES:
                ankle = j[:, a]
                for phase in _stance_phases(ankle, ankle[:, 2].min()):
                    xy = ankle[phase, :2]
                    worst = max(worst, float(np.linalg.norm(xy - xy[0], axis=-1).max()))
                    count += 1
    assert count > 50 and worst < 5e-3


def test_swing_feet_lift_clear_of_the_ground(corpus: Corpus) -> None:
    """In forward walks each ankle lifts 5–15 cm above its rest height at some point."""
    for _, j in _single(corpus, "walk_forward"):
        for a in ANKLES:
            lift = j[:, a, 2].max() - j[:, a, 2].min()
            assert 0.05 < lift < 0.15


def test_walks_move_the_pelvis_the_right_way(corpus: Corpus) -> None:
    """Forward walks advance along the first facing, backward ones retreat, sideways go sideways."""
    for _, j in _single(corpus, "walk_forward"):
        fwd, left = _pelvis_shift(j)
        assert fwd > 0.3 and abs(left) < 0.1 * fwd
    for _, j in _single(corpus, "walk_backward"):
        fwd, left = _pelvis_shift(j)
        assert fwd < -0.2 and abs(left) < 0.1 * abs(fwd)
    for spec, j in _single(corpus, "walk_sideways"):
        fwd, left = _pelvis_shift(j)
        sign = 1.0 if spec.segments[0].side == "left" else -1.0
        assert sign * left > 0.1 and abs(fwd) < 0.3 * abs(left)


def test_walking_pelvis_bobs_smoothly(corpus: Corpus) -> None:
    """A walking pelvis rises and falls by 1–8 cm and never jumps more than 3 cm per frame."""
    for _, j in _single(corpus, "walk_forward"):
        z = j[:, 0, 2]
        assert 0.01 < z.max() - z.min() < 0.08
        assert np.abs(np.diff(z)).max() < 0.03


def test_turns_change_heading_by_the_angle(corpus: Corpus) -> None:
    """A turn to the left changes the facing by +angle (counter-clockwise) within 10°."""
    for spec, j in _single(corpus, "turn"):
        seg = spec.segments[0]
        want = np.radians(seg.angle_deg) * (1.0 if seg.side == "left" else -1.0)
        h = _heading(j)
        assert abs((h[-1] - h[0]) - want) < np.radians(10.0)
        assert np.linalg.norm(j[-1, 0, :2] - j[0, 0, :2]) < 0.1


def test_runs_have_flight_phases(corpus: Corpus) -> None:
    """Runs contain frames with both ankles at least 3 cm above their rest height."""
    for _, j in _single(corpus, "run"):
        rest = j[0, list(ANKLES), 2]
        airborne = np.all(j[:, list(ANKLES), 2] > rest + 0.03, axis=1)
        assert airborne.sum() >= 2


def test_jumps_leave_the_ground_with_both_feet(corpus: Corpus) -> None:
    """Jumps raise the pelvis > 10 cm above standing while both ankles are off the ground."""
    for _, j in _single(corpus, "jump"):
        rest = j[0, list(ANKLES), 2]
        airborne = np.all(j[:, list(ANKLES), 2] > rest + 0.03, axis=1)
        rise = j[:, 0, 2] - j[0, 0, 2]
        assert airborne.any() and rise[airborne].max() > 0.10


def test_squats_lower_the_pelvis_by_bending_the_knees(corpus: Corpus) -> None:
    """Squats drop the pelvis > 20 cm with the knees bent > 60° at the bottom."""
    for _, j in _single(corpus, "squat"):
        bottom = int(np.argmin(j[:, 0, 2]))
        assert j[0, 0, 2] - j[bottom, 0, 2] > 0.2
        for hip, knee, ankle in (("left_hip", "left_knee", "left_ankle"),
                                 ("right_hip", "right_knee", "right_ankle")):
            thigh = j[bottom, J[knee]] - j[bottom, J[hip]]
            shin = j[bottom, J[ankle]] - j[bottom, J[knee]]
            cos = thigh @ shin / np.linalg.norm(thigh) / np.linalg.norm(shin)
            assert np.degrees(np.arccos(cos)) > 60.0


def test_bows_tilt_the_trunk_forward(corpus: Corpus) -> None:
    """Bows tip the pelvis→neck line forward by more than 30°."""
    for _, j in _single(corpus, "bow"):
        trunk = j[:, J["neck"]] - j[:, 0]
        tilt = np.degrees(np.arccos(trunk[:, 2] / np.linalg.norm(trunk, axis=-1)))
        assert tilt.max() > 30.0


@pytest.mark.parametrize("side", ["right", "left"])
def test_waving_hand_rises_above_the_shoulder_other_hand_still(corpus: Corpus, side: str) -> None:
    """The waving wrist goes above its shoulder; the other wrist stays within 2 cm."""
    other = "left" if side == "right" else "right"
    for _, j in _single(corpus, f"wave_{side}_hand"):
        above = j[:, J[f"{side}_wrist"], 2] - j[:, J[f"{side}_shoulder"], 2]
        assert above.max() > 0.1 and (above > 0).mean() > 0.3
        still = j[:, J[f"{other}_wrist"]]
        assert np.linalg.norm(still - still[0], axis=-1).max() < 0.02


def test_raise_arms_lifts_both_wrists_to_shoulder_height(corpus: Corpus) -> None:
    """Raising the arms brings both wrists at least to shoulder height."""
    for _, j in _single(corpus, "raise_arms"):
        for side in ("left", "right"):
            above = j[:, J[f"{side}_wrist"], 2] - j[:, J[f"{side}_shoulder"], 2]
            assert above.max() > -0.05


def test_punches_reach_forward(corpus: Corpus) -> None:
    """A punching wrist gets more than 0.4 m in front of the pelvis along the facing."""
    for _, j in _single(corpus, "punch"):
        h = _heading(j)
        facing = np.stack([np.cos(h), np.sin(h)], -1)
        reach = [np.einsum("tj,tj->t", j[:, J[w], :2] - j[:, 0, :2], facing).max()
                 for w in ("left_wrist", "right_wrist")]
        assert max(reach) > 0.4


def test_single_clip_durations_follow_the_config(corpus: Corpus) -> None:
    """Single-skill clips last between min_seconds and max_seconds."""
    specs, clips, _ = corpus
    cfg = SyntheticConfig()
    for spec, clip in zip(specs, clips, strict=True):
        if len(spec.segments) == 1:
            assert cfg.min_seconds - 1 / FPS <= clip.duration_s <= cfg.max_seconds + 1 / FPS


def test_captions_mention_the_skill(corpus: Corpus) -> None:
    """Every caption of a single-skill clip names its skill, and its side where one applies."""
    specs, _, _ = corpus
    for spec in specs:
        if len(spec.segments) != 1:
            continue
        seg = spec.segments[0]
        for text in spec.captions:
            assert any(k in text for k in KEYWORDS[seg.skill]), (seg.skill, text)
            if seg.skill in ("walk_sideways", "turn", "kick") or seg.skill.startswith("wave"):
                side = seg.side or seg.skill.split("_")[1]
                assert side in text, (seg.skill, text)


def test_captions_are_varied(corpus: Corpus) -> None:
    """Captions of a clip differ from each other and the corpus uses many distinct wordings."""
    specs, _, _ = corpus
    assert all(len(set(s.captions)) == len(s.captions) >= 2 for s in specs)
    assert len({c for s in specs for c in s.captions}) > 200


def test_compositions_say_then_and_are_continuous(corpus: Corpus) -> None:
    """Composed clips' captions contain "then", and joints never jump between frames."""
    specs, clips, _ = corpus
    composed = [(s, c) for s, c in zip(specs, clips, strict=True) if len(s.segments) > 1]
    assert len(composed) >= 15
    for spec, clip in composed:
        assert all("then" in text for text in spec.captions)
        step = np.linalg.norm(np.diff(clip.joints.astype(np.float64), axis=0), axis=-1)
        # 0.4 m/frame = 8 m/s, above the fastest limb (a running swing foot, ~2x run speed).
        assert step.max() < 0.4
        for start in clip.meta["segment_start_frames"][1:]:
            # At the joins the body is near rest: nothing moves faster than 3 m/s.
            assert step[start - 6 : start + 6].max() < 0.15, spec.clip_id


def test_all_clips_move_plausibly_fast(corpus: Corpus) -> None:
    """No joint moves more than 0.4 m between frames (8 m/s) in any clip."""
    for clip in corpus[1]:
        assert np.linalg.norm(np.diff(clip.joints, axis=0), axis=-1).max() < 0.4


def test_generation_is_deterministic(corpus: Corpus) -> None:
    """The same spec gives bit-identical joints and the same seed gives identical specs."""
    specs, clips, _ = corpus
    for k in (0, 7, 42):
        assert np.array_equal(generate_clip(specs[k], FPS).joints, clips[k].joints)
    again = synthetic_specs(SyntheticConfig())
    assert again == specs and [s.captions for s in again] == [s.captions for s in specs]


def test_different_seeds_give_different_specs() -> None:
    """Changing the seed changes the specs, and spec k does not depend on num_clips."""
    a = synthetic_specs(SyntheticConfig(seed=0, num_clips=20))
    b = synthetic_specs(SyntheticConfig(seed=1, num_clips=20))
    assert a != b
    assert synthetic_specs(SyntheticConfig(seed=0, num_clips=5)) == a[:5]


def test_clip_depends_only_on_its_spec() -> None:
    """A hand-built spec generates the same clip wherever it comes from."""
    seg = SkillSegment("walk_forward", 3.0, speed=1.2)
    spec = SyntheticSpec("syn_x", (seg,), 1.75, 3)
    again = SyntheticSpec("syn_x", (SkillSegment("walk_forward", 3.0, speed=1.2),), 1.75, 3)
    assert np.array_equal(generate_clip(spec).joints, generate_clip(again).joints)
    assert generate_clip(spec).num_frames == 60


def test_other_frame_rates_keep_the_duration() -> None:
    """Generating at 30 fps gives the same duration and the same bone lengths."""
    spec = synthetic_specs(SyntheticConfig(num_clips=1))[0]
    a, b = generate_clip(spec, 20.0), generate_clip(spec, 30.0)
    assert abs(a.duration_s - b.duration_s) < 0.1
    assert np.allclose(bone_lengths(a.joints)[0], bone_lengths(b.joints)[0], atol=1e-5)


def test_disabled_config_gives_no_specs() -> None:
    """`enabled: false` yields no clips."""
    assert synthetic_specs(SyntheticConfig(enabled=False)) == []


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"composition_fraction": 1.5}, "`composition_fraction` must be in [0, 1]"),
        ({"min_seconds": 5.0, "max_seconds": 3.0}, "`min_seconds`"),
        ({"subject_height_range": (2.0, 1.5)}, "`subject_height_range`"),
        ({"fps": 0.0}, "`fps` must be > 0"),
        ({"num_clips": -1}, "`num_clips` must be >= 0"),
    ],
)
def test_config_rejects_bad_values(kwargs: dict, message: str) -> None:
    """Out-of-range settings fail at construction with a message naming the key."""
    with pytest.raises(ValueError, match=message.replace("[", r"\[").replace("]", r"\]")):
        SyntheticConfig(**kwargs)


def test_segments_reject_unknown_skills() -> None:
    """A segment with an unknown skill or side is refused."""
    with pytest.raises(ValueError, match="`skill` must be one of"):
        SkillSegment("fly", 2.0)
    with pytest.raises(ValueError, match="`side` must be one of"):
        SkillSegment("kick", 2.0, side="up")


def test_two_bone_ik_reaches_targets_with_exact_bone_lengths() -> None:
    """Reachable targets are hit exactly, bones keep their lengths, the knee bends to the pole."""
    rng = np.random.default_rng(0)
    root = rng.normal(size=(200, 3))
    direction = rng.normal(size=(200, 3))
    direction /= np.linalg.norm(direction, axis=-1, keepdims=True)
    target = root + rng.uniform(0.05, 0.79, size=(200, 1)) * direction
    pole = rng.normal(size=(200, 3))
    mid, end = two_bone_ik(root, target, 0.38, 0.42, pole)
    assert np.allclose(end, target, atol=1e-9)
    assert np.allclose(np.linalg.norm(mid - root, axis=-1), 0.38)
    assert np.allclose(np.linalg.norm(end - mid, axis=-1), 0.42)
    u = direction
    bend = (mid - root) - np.sum((mid - root) * u, -1, keepdims=True) * u
    assert np.all(np.einsum("tj,tj->t", bend, pole) >= -1e-9)


def test_align_rotates_a_onto_b_even_when_opposite() -> None:
    """`align` returns proper rotations taking a onto b, including b = −a."""
    rng = np.random.default_rng(1)
    a = np.array([0.1, -0.2, -0.97])
    a /= np.linalg.norm(a)
    b = rng.normal(size=(100, 3))
    b = np.vstack([b / np.linalg.norm(b, axis=-1, keepdims=True), -a, a])
    R = align(a, b)
    assert np.allclose(R @ a, b, atol=1e-12)
    assert np.allclose(R @ np.swapaxes(R, 1, 2), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(R), 1.0)
