"""Offline, deterministic motion chain-of-thought from kinematics alone (no model, no caption).

Input: SMPL-22 joints ``(T, 22, 3)`` in metres, Z-up world, at 20 fps. Every threshold below is
for a 1.7 m subject and scales with the clip's standing height (speeds and lengths alike).

1. **Features** (:func:`motion_features`): the ground level (5th percentile of the lower foot
   joint), per-foot height above it and contact, *airborne* frames (every joint above the
   ground by ``air_height``), the smoothed pelvis velocity, the facing yaw from hips and
   shoulders (unwrapped), velocity in the heading frame (forward / left), joints relative to
   the pelvis in the heading frame, trunk pitch (pelvis → neck against vertical) and pelvis drop
   below its standing height.
2. **Flights** (:func:`flight_events`): runs of airborne frames with the feet in contact just
   before (take-off) and just after (landing).
3. **Locomotion** (:func:`locomotion_segments`): per frame — *run* (≥ 2 one-footed flights with
   alternating take-off feet, or speed ≥ ``run_speed``), *hop* (a one-footed take-off that is
   not part of a run: one foot leaves the ground), *jump* (both feet leave the ground together),
   *walk* (speed ≥ ``walk_speed``; forward / backward / sideways from the heading-frame
   velocity), *march* (in place, feet lifted alternately), else *stand*; a stand whose facing
   changes by ≥ ``turn_min_deg`` is a *turn*; walking segments report their net turn.
4. **Limb actions** (:func:`limb_events`): *wave* (wrist above the shoulder, swinging side to
   side), *raise arms* (held above the shoulders, or forward / sideways at shoulder height),
   *punch* (fast forward wrist extension to a straight arm), *kick* (fast forward foot swing
   that rises in front of the pelvis), *clap* (wrists meeting repeatedly), *squat* (pelvis drop
   with an upright trunk), *bow* (trunk pitched forward), *lean back*, *leg raise* (a foot held
   high), *upside down* (head below pelvis: a flip when airborne).
5. **Steps** (:func:`kinematic_steps`): limb actions replace the stand time they happen in (or
   are reported "while walking"), neighbours with the same action merge, short segments fold
   into their neighbours, and each segment becomes one sentence in time order.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from lla_tasks.motion.skeleton import JOINT_INDEX, standing_height

__all__ = [
    "KinematicConfig",
    "MotionFeatures",
    "Flight",
    "Segment",
    "motion_features",
    "flight_events",
    "locomotion_segments",
    "limb_events",
    "kinematic_segments",
    "kinematic_steps",
    "describe_segment",
]

J = JOINT_INDEX
SIDES = ("left", "right")


@dataclass(frozen=True)
class KinematicConfig:
    """Thresholds of the kinematic annotator (the ``annotate.kinematic`` params block).

    Lengths (m) and speeds (m/s) are for a 1.7 m subject and scale with the clip's height.
    """

    contact_height: float = 0.05
    """A foot whose lower joint is below this above the ground is in contact (m)."""
    air_height: float = 0.05
    """Every joint above the ground by more than this = airborne (m)."""
    walk_speed: float = 0.15
    """Pelvis horizontal speed above which the subject walks, if a foot is stepping (m/s)."""
    step_speed: float = 0.4
    """Horizontal foot speed of a step (a foot must move this fast within 0.4 s) (m/s)."""
    run_speed: float = 2.0
    """Speed above which the subject runs even without detected flight phases (m/s)."""
    turn_min_deg: float = 35.0
    """Facing change that makes a stand a turn, and that a walk reports (degrees)."""
    min_segment_s: float = 0.5
    """Shorter locomotion segments fold into their neighbours (s)."""
    smooth_s: float = 0.3
    """Moving-average window of pelvis position and facing (s)."""
    punch_speed: float = 1.2
    """Forward wrist speed relative to the shoulder that starts a punch (m/s)."""
    kick_speed: float = 2.5
    """Forward foot speed relative to the pelvis that starts a kick (m/s)."""
    squat_drop: float = 0.2
    """Pelvis drop below standing height that makes a squat (m)."""
    bow_pitch_deg: float = 25.0
    """Forward trunk pitch that makes a bow (degrees)."""
    def __post_init__(self) -> None:
        positive = {k: getattr(self, k) for k in (
            "contact_height", "air_height", "walk_speed", "step_speed", "run_speed",
            "turn_min_deg",
            "min_segment_s", "smooth_s", "punch_speed", "kick_speed", "squat_drop",
            "bow_pitch_deg")}
        bad = [k for k, v in positive.items() if v <= 0]
        if bad:
            raise ValueError(f"kinematic thresholds must be > 0: {bad}")
        if self.run_speed <= self.walk_speed:
            raise ValueError("`run_speed` must be greater than `walk_speed`")


@dataclass(frozen=True)
class MotionFeatures:
    """Per-frame kinematic features of one clip (``T`` frames at ``fps``)."""

    fps: float
    scale: float  # standing height / 1.7 m
    foot_height: np.ndarray  # (T, 2) m above ground, (left, right)
    contact: np.ndarray  # (T, 2) bool
    airborne: np.ndarray  # (T,) bool
    velocity: np.ndarray  # (T, 2) m/s, world xy, smoothed
    speed: np.ndarray  # (T,) m/s
    yaw: np.ndarray  # (T,) rad, unwrapped, smoothed facing
    v_heading: np.ndarray  # (T, 2) m/s, (forward, left)
    rel: np.ndarray  # (T, 22, 3) m, joints - pelvis in the heading frame (fwd, left, up)
    height: np.ndarray  # (T, 22) m, joint height above the ground
    pitch: np.ndarray  # (T,) rad, trunk pitch, > 0 leaning forward
    pelvis_drop: np.ndarray  # (T,) m below the standing pelvis height
    arm_length: np.ndarray  # (2,) m, shoulder-elbow-wrist
    leg_length: float  # m, hip-knee-ankle
    foot_speed: np.ndarray  # (T, 2) m/s, horizontal ankle speed (left, right)


@dataclass(frozen=True)
class Flight:
    """One airborne phase: frames ``[start, end)``, the feet in contact before and after."""

    start: int
    end: int
    takeoff: tuple[bool, bool]  # (left, right) in contact just before
    landing: tuple[bool, bool]  # (left, right) in contact just after

    @property
    def one_footed(self) -> bool:
        """One foot left the ground (or the take-off is unknown: the clip starts airborne)."""
        return sum(self.takeoff) <= 1

    @property
    def known(self) -> bool:
        return sum(self.takeoff) > 0

    @property
    def takeoff_side(self) -> str:
        return "left" if self.takeoff[0] and not self.takeoff[1] else "right"


@dataclass
class Segment:
    """A time span ``[start, end)`` (frames) with one action and its measured details."""

    start: int
    end: int
    action: str
    detail: dict = field(default_factory=dict)
    event: bool = False  # a limb action or flight (kept however short)

    @property
    def length(self) -> int:
        return self.end - self.start


def _smooth(x: np.ndarray, n: int) -> np.ndarray:
    """Centred moving average over ``n`` frames along axis 0 (edges padded)."""
    if n <= 1 or len(x) < 2:
        return x.astype(np.float64).copy()
    x2 = x.reshape(len(x), -1).astype(np.float64)
    pad = np.pad(x2, ((n // 2, n - 1 - n // 2), (0, 0)), mode="edge")
    kernel = np.ones(n) / n
    out = np.stack([np.convolve(pad[:, d], kernel, mode="valid") for d in range(x2.shape[1])], 1)
    return out.reshape(x.shape)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """``[start, end)`` of every run of True values."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    d = np.diff(m.astype(np.int8))
    return list(zip(np.flatnonzero(d == 1).tolist(), np.flatnonzero(d == -1).tolist(),
                    strict=True))


def _facing(j: np.ndarray) -> np.ndarray:
    """Facing yaw (rad) per frame from hips and shoulders, unwrapped: ``(T,)``."""
    across = (j[:, J["left_hip"]] - j[:, J["right_hip"]]
              + j[:, J["left_shoulder"]] - j[:, J["right_shoulder"]])  # (T, 3)
    return np.unwrap(np.arctan2(-across[:, 0], across[:, 1]))  # forward = across x up


def motion_features(joints: np.ndarray, fps: float = 20.0, height_m: float | None = None,
                    cfg: KinematicConfig | None = None) -> MotionFeatures:
    """Kinematic features of a clip (see the module docstring).

    Args:
        joints: ``(T, 22, 3)`` joint positions (m, Z-up) at ``fps``, ``T >= 2``.
        fps: Frame rate.
        height_m: Standing height (m); estimated from the legs when ``None``.
        cfg: Thresholds.
    """
    cfg = cfg or KinematicConfig()
    j = np.asarray(joints, np.float64)
    if j.ndim != 3 or j.shape[1:] != (22, 3) or len(j) < 2:
        raise ValueError(f"joints must be (T >= 2, 22, 3), got {j.shape}")
    s = float(np.clip((height_m or standing_height(j)) / 1.7, 0.5, 1.5))
    low_foot = np.stack([np.minimum(j[:, J[f"{d}_ankle"], 2], j[:, J[f"{d}_foot"], 2])
                         for d in SIDES], axis=1)  # (T, 2)
    ground = float(np.percentile(low_foot.min(axis=1), 5))
    height = j[:, :, 2] - ground  # (T, 22)
    foot_h = low_foot - ground
    n = max(int(round(cfg.smooth_s * fps)), 1)
    pel = _smooth(j[:, 0, :2], n)  # (T, 2)
    vel = np.gradient(pel, axis=0) * fps
    yaw = _smooth(_facing(j), n)
    fwd = np.stack([np.cos(yaw), np.sin(yaw)], 1)  # (T, 2)
    left = np.stack([-np.sin(yaw), np.cos(yaw)], 1)
    v_h = np.stack([(vel * fwd).sum(1), (vel * left).sum(1)], 1)
    d = j - j[:, :1]  # (T, 22, 3) relative to the pelvis, world axes
    rel = np.stack([(d[..., :2] * fwd[:, None]).sum(-1), (d[..., :2] * left[:, None]).sum(-1),
                    d[..., 2]], axis=-1)
    trunk = rel[:, J["neck"]]  # (T, 3)
    pitch = np.arctan2(trunk[:, 0], np.maximum(trunk[:, 2], 1e-6))
    pel_z = height[:, 0]
    airborne = height.min(axis=1) > cfg.air_height * s
    standing_pelvis = np.percentile(pel_z[~airborne] if (~airborne).any() else pel_z, 75)
    foot_speed = np.stack([np.linalg.norm(np.gradient(j[:, J[f"{d}_ankle"], :2], axis=0), axis=1)
                           * fps for d in SIDES], axis=1)  # (T, 2)
    def seg_len(a: str, b: str) -> np.ndarray:
        return np.linalg.norm(j[:, J[a]] - j[:, J[b]], axis=1)  # (T,)

    arm = np.array([np.median(seg_len(f"{d}_shoulder", f"{d}_elbow")
                              + seg_len(f"{d}_elbow", f"{d}_wrist")) for d in SIDES])
    leg = float(np.median(seg_len("left_hip", "left_knee") + seg_len("left_knee", "left_ankle")))
    return MotionFeatures(
        fps=fps, scale=s, foot_height=foot_h, contact=foot_h < cfg.contact_height * s,
        airborne=airborne, velocity=vel,
        speed=np.linalg.norm(vel, axis=1), yaw=yaw, v_heading=v_h, rel=rel, height=height,
        pitch=pitch, pelvis_drop=standing_pelvis - pel_z, arm_length=arm,
        leg_length=leg, foot_speed=foot_speed)


def flight_events(f: MotionFeatures, max_seconds: float = 0.8) -> list[Flight]:
    """Airborne phases with the feet in contact in the last frame before and first after.

    A phase touching the clip's start or end has unknown take-off or landing feet (reported as
    neither foot). Phases longer than ``max_seconds`` are dropped: no human flight lasts that
    long (it would need a 0.8 m rise), so they mean the ground estimate is off (e.g. tiptoes).
    """
    out = []
    n = len(f.airborne)
    none = (False, False)
    for a, b in _runs(f.airborne):
        if (b - a) / f.fps > max_seconds:
            continue
        before = (bool(f.contact[a - 1, 0]), bool(f.contact[a - 1, 1])) if a > 0 else none
        after = (bool(f.contact[b, 0]), bool(f.contact[b, 1])) if b < n else none
        out.append(Flight(a, b, before, after))
    return out


def _flight_groups(flights: list[Flight], fps: float) -> list[tuple[str, list[Flight]]]:
    """Group flights less than 0.7 s apart into bouts: ``jump`` (two-footed take-offs),
    ``hop`` (one-footed, the same foot each time) or ``run`` (one-footed, alternating feet)."""
    groups: list[tuple[str, list[Flight]]] = []
    gap = int(round(0.7 * fps))
    for fl in flights:
        kind = "hop" if fl.one_footed else "jump"
        if groups and fl.start - groups[-1][1][-1].end <= gap:
            prev, members = groups[-1]
            last = members[-1]
            if kind == "jump" and prev == "jump":
                members.append(fl)
                continue
            if kind == "hop" and prev in ("hop", "run") and last.one_footed:
                alternating = (last.takeoff_side != fl.takeoff_side or not last.known
                               or not fl.known)
                joined = "run" if prev == "run" or alternating else "hop"
                groups[-1] = (joined, [*members, fl])
                continue
        groups.append((kind, [fl]))
    return groups


def _label_frames(f: MotionFeatures, flights: list[Flight], cfg: KinematicConfig) -> list[str]:
    """Per-frame locomotion label: run, hop, jump, walk, march or stand."""
    T, s, fps = len(f.speed), f.scale, f.fps
    labels = np.array(["stand"] * T, dtype=object)
    w = int(round(0.4 * fps))
    stepping = f.foot_speed.max(axis=1) > cfg.step_speed * s
    stepping = np.array([stepping[max(t - w, 0):t + w + 1].any() for t in range(T)])
    moving = (f.speed >= cfg.walk_speed * s) & stepping
    labels[moving] = "walk"
    near_flight = np.zeros(T, bool)
    for fl in flights:
        near_flight[max(fl.start - w, 0):fl.end + w] = True
    lifted = f.foot_height > 0.12 * s  # (T, 2) a knee-high step
    for a, b in _runs(~moving & ~near_flight):
        win = lifted[a:b]
        lifts = [len(_runs(win[:, k])) for k in range(2)]
        if min(lifts) >= 2 and (b - a) >= fps:
            labels[a:b] = "march"
    labels[f.speed >= cfg.run_speed * s] = "run"
    pad = int(round(0.15 * fps))
    for kind, members in _flight_groups(flights, fps):
        a, b = max(members[0].start - pad, 0), min(members[-1].end + pad, T)
        if kind == "hop" and np.mean(labels[a:b] == "run") > 0.5:
            kind = "run"  # a flight inside fast running is a running stride
        if kind == "run" and f.speed[a:b].mean() < 1.0 * s:
            kind = "hop"  # foot-to-foot bounces that go nowhere
        labels[a:b] = kind
    return list(labels)


def _segments_from_labels(labels: list[str]) -> list[Segment]:
    out: list[Segment] = []
    for t, lab in enumerate(labels):
        if out and out[-1].action == lab:
            out[-1].end = t + 1
        else:
            out.append(Segment(t, t + 1, lab, event=lab in ("hop", "jump")))
    return out


def _merge_short(segs: list[Segment], min_len: int) -> list[Segment]:
    """Fold non-event segments shorter than ``min_len`` into the longer neighbour."""
    segs = [Segment(x.start, x.end, x.action, dict(x.detail), x.event) for x in segs]
    while True:
        short = [i for i, x in enumerate(segs) if x.length < min_len and not x.event
                 and len(segs) > 1]
        if not short:
            break
        i = min(short, key=lambda k: segs[k].length)
        nbrs = [k for k in (i - 1, i + 1) if 0 <= k < len(segs)]
        k = max(nbrs, key=lambda q: (not segs[q].event, segs[q].length))
        lo, hi = min(segs[i].start, segs[k].start), max(segs[i].end, segs[k].end)
        keep = segs[k]
        segs[k] = Segment(lo, hi, keep.action, keep.detail, keep.event)
        del segs[i]
        segs = _join_same(segs)
    return segs


def _join_same(segs: list[Segment]) -> list[Segment]:
    out: list[Segment] = []
    for x in segs:
        if out and out[-1].action == x.action and not x.event and not out[-1].event:
            out[-1] = Segment(out[-1].start, x.end, x.action, out[-1].detail)
        else:
            out.append(x)
    return out


def locomotion_segments(f: MotionFeatures, cfg: KinematicConfig) -> list[Segment]:
    """Locomotion segments covering the clip, with direction, speed, distance and turn."""
    flights = flight_events(f)
    segs = _merge_short(_segments_from_labels(_label_frames(f, flights, cfg)),
                        max(int(round(cfg.min_segment_s * f.fps)), 1))
    for seg in segs:
        _describe_locomotion(f, seg, flights, cfg)
    return segs


def _turn(f: MotionFeatures, a: int, b: int) -> float:
    """Net facing change (deg, > 0 to the left) over frames ``[a, b)``."""
    return float(np.degrees(f.yaw[b - 1] - f.yaw[a]))


def _describe_locomotion(f: MotionFeatures, seg: Segment, flights: list[Flight],
                         cfg: KinematicConfig) -> None:
    """Fill ``seg.detail`` (and turn a turning stand into a ``turn``) in place."""
    a, b = seg.start, seg.end
    dur = (b - a) / f.fps
    turn = _turn(f, a, b)
    d = seg.detail
    d.update(seconds=dur, turn_deg=turn, speed=float(f.speed[a:b].mean()))
    d["distance"] = float(np.linalg.norm(f.velocity[a:b].sum(0) / f.fps))
    vf, vl = f.v_heading[a:b].mean(0)
    d["direction"] = ("forward" if vf >= abs(vl) else "backward" if -vf >= abs(vl)
                      else "sideways to the left" if vl > 0 else "sideways to the right")
    mine = [x for x in flights if a <= x.start < b]
    if seg.action in ("hop", "jump") and not mine:  # a piece of a split bout without a flight
        seg.action = "walk" if d["speed"] >= cfg.walk_speed * f.scale else "stand"
        seg.event = False
    if seg.action == "stand" and abs(turn) >= cfg.turn_min_deg:
        seg.action = "turn"
    if seg.action in ("hop", "jump"):
        d["count"] = len(mine)
        d["airborne_s"] = float(sum(x.end - x.start for x in mine) / f.fps)
        feet = [x.takeoff_side for x in mine if x.one_footed and x.known]
        lands = [("left" if x.landing[0] and not x.landing[1] else "right"
                  if x.landing[1] and not x.landing[0] else "both") for x in mine]
        d["takeoff"] = max(set(feet), key=feet.count) if feet else "one"
        d["landing"] = max(set(lands), key=lands.count) if lands else "both"


# ------------------------------------------------------------------------------ limb actions


def _peaks(x: np.ndarray, thr: float, min_gap: int) -> list[int]:
    """Frames of local maxima of ``x`` above ``thr``, at least ``min_gap`` frames apart."""
    idx = [t for t in range(len(x)) if x[t] > thr
           and x[t] >= x[max(t - 1, 0)] and x[t] >= x[min(t + 1, len(x) - 1)]]
    out: list[int] = []
    for t in idx:
        if out and t - out[-1] < min_gap:
            if x[t] > x[out[-1]]:
                out[-1] = t
            continue
        out.append(t)
    return out


def _group_times(times: list[tuple[int, str]], gap: int) -> list[list[tuple[int, str]]]:
    """Group ``(frame, side)`` instants closer than ``gap`` frames."""
    groups: list[list[tuple[int, str]]] = []
    for t in sorted(times):
        if groups and t[0] - groups[-1][-1][0] <= gap:
            groups[-1].append(t)
        else:
            groups.append([t])
    return groups


def _sided_events(action: str, hits: list[tuple[int, str]], f: MotionFeatures,
                  extra: dict | None = None) -> list[Segment]:
    """Bouts of instantaneous hits (e.g. punches) as events with count and side(s)."""
    out = []
    half = int(round(0.25 * f.fps))
    for g in _group_times(hits, int(round(1.5 * f.fps))):
        sides = sorted({s for _, s in g})
        side = sides[0] if len(sides) == 1 else "both"
        out.append(Segment(max(g[0][0] - half, 0), min(g[-1][0] + half + 1, len(f.speed)),
                           action, {"count": len(g), "side": side, **(extra or {})}, True))
    return out


def _punches(f: MotionFeatures, cfg: KinematicConfig) -> list[Segment]:
    """Fast forward extension of one arm to straight, at shoulder height, the other arm back."""
    hits = []
    reach = {d: f.rel[:, J[f"{d}_wrist"]] - f.rel[:, J[f"{d}_shoulder"]] for d in SIDES}
    win = int(round(0.2 * f.fps))
    for k, side in enumerate(SIDES):
        r, arm = reach[side], f.arm_length[k]
        other = reach[SIDES[1 - k]][:, 0] / f.arm_length[1 - k]  # (T,) forward reach, arms
        vf = np.gradient(r[:, 0]) * f.fps
        vz = np.gradient(r[:, 2]) * f.fps
        for p in _peaks(vf, cfg.punch_speed * f.scale, win):
            seg = slice(p, min(p + win + 1, len(vf)))
            k_end = seg.start + int(np.argmax(r[seg, 0]))
            straight = np.linalg.norm(r[k_end]) > 0.9 * arm and r[k_end, 0] > 0.75 * arm
            level = abs(r[k_end, 2]) < 0.25 * arm
            alone = other[k_end] < 0.5 and f.speed[p] < cfg.run_speed * f.scale
            if straight and level and alone and abs(vz[p]) < vf[p]:
                hits.append((p, side))
    return _sided_events("punch", hits, f)


def _kicks(f: MotionFeatures, cfg: KinematicConfig) -> list[Segment]:
    """Fast forward swing of one foot that ends high (≥ 0.3 m) and far in front of the pelvis."""
    hits = []
    win = int(round(0.25 * f.fps))
    for side in SIDES:
        a = J[f"{side}_ankle"]
        vf = np.gradient(f.rel[:, a, 0]) * f.fps
        for p in _peaks(vf, cfg.kick_speed * f.scale, int(round(0.3 * f.fps))):
            seg = slice(max(p - 2, 0), min(p + win + 1, len(vf)))
            ahead = f.rel[seg, a, 0].max() > 0.7 * f.leg_length
            high = f.height[seg, a].max() > 0.3 * f.scale
            if ahead and high:
                hits.append((p, side))
    events = _sided_events("kick", hits, f)
    for e in events:
        side = e.detail["side"]
        ankles = [J[f"{s}_ankle"] for s in SIDES if side in (s, "both")]
        e.detail["high"] = bool(f.height[e.start:e.end, ankles].max() > 0.6 * f.scale)
    return events


def _claps(f: MotionFeatures) -> list[Segment]:
    lw, rw = f.rel[:, J["left_wrist"]], f.rel[:, J["right_wrist"]]
    d = np.linalg.norm(lw - rw, axis=1)
    front = (lw[:, 0] + rw[:, 0]) / 2 > 0.05 * f.scale
    close, apart = 0.15 * f.scale, 0.25 * f.scale
    hits, armed = [], True
    for t in range(len(d)):
        if d[t] > apart:
            armed = True
        elif armed and d[t] < close and front[t]:
            hits.append((t, "both"))
            armed = False
    events = _sided_events("clap", hits, f)
    return [e for e in events if e.detail["count"] >= 2]


def _arm_holds(f: MotionFeatures) -> list[Segment]:
    """Waves, raised hands and arms held up, forward or sideways."""
    n_min = int(round(0.5 * f.fps))
    up = {}
    out: list[Segment] = []
    for side in SIDES:
        w, sh = J[f"{side}_wrist"], J[f"{side}_shoulder"]
        up[side] = f.rel[:, w, 2] > f.rel[:, sh, 2] + 0.05 * f.scale
        for a, b in _runs(up[side]):
            if b - a < n_min:
                continue
            lat = _smooth(f.rel[a:b, w, 1] - f.rel[a:b, sh, 1], 3)
            v = np.gradient(lat)
            turns = int(np.sum(np.diff(np.sign(v[np.abs(v) > 1e-4])) != 0))
            if turns >= 2 and np.ptp(lat) > 0.08 * f.scale:
                out.append(Segment(a, b, "wave", {"side": side}, True))
    both = up["left"] & up["right"]
    for a, b in _runs(both):
        if b - a >= n_min and not any(e.start < b and a < e.end for e in out):
            over = bool(np.all(f.rel[a:b, [J["left_wrist"], J["right_wrist"]], 2].mean(0)
                               > f.rel[a:b, J["head"], 2].mean()))
            out.append(Segment(a, b, "raise_arms", {"how": "above the head" if over else
                                                    "above the shoulders"}, True))
    out += _arms_level(f, n_min, out)
    return out


def _arms_level(f: MotionFeatures, n_min: int, taken: list[Segment]) -> list[Segment]:
    """Both arms held out straight at shoulder height (forward or to the sides)."""
    masks, dirs = [], []
    for k, side in enumerate(SIDES):
        reach = f.rel[:, J[f"{side}_wrist"]] - f.rel[:, J[f"{side}_shoulder"]]  # (T, 3)
        horiz = np.linalg.norm(reach[:, :2], axis=1)
        still = np.linalg.norm(np.gradient(reach, axis=0), axis=1) * f.fps < 1.0 * f.scale
        masks.append((np.abs(reach[:, 2]) < 0.15 * f.scale)
                     & (horiz > 0.75 * f.arm_length[k]) & still)
        dirs.append(reach)
    out = []
    for a, b in _runs(masks[0] & masks[1]):
        if b - a < n_min or any(e.start < b and a < e.end for e in taken):
            continue
        fwd = float(np.mean([abs(d[a:b, 0]).mean() for d in dirs]))
        lat = float(np.mean([abs(d[a:b, 1]).mean() for d in dirs]))
        out.append(Segment(a, b, "raise_arms", {"how": "forward to shoulder height"
                                                if fwd >= lat else "out to the sides"}, True))
    return out


def _trunk_events(f: MotionFeatures, flights: list[Flight], cfg: KinematicConfig) -> list[Segment]:
    """Squats (pelvis drop, upright trunk), bows (trunk forward), leaning back."""
    n_min = int(round(0.3 * f.fps))
    near_flight = np.zeros(len(f.speed), bool)
    for fl in flights:
        near_flight[max(fl.start - int(0.5 * f.fps), 0):fl.end + int(0.8 * f.fps)] = True
    pitch = np.degrees(f.pitch)
    upright = f.rel[:, J["neck"], 2] > 0.15 * f.scale  # pitch means nothing upside down
    masks = {
        "squat": (f.pelvis_drop > cfg.squat_drop * f.scale) & (pitch < 45.0) & ~near_flight,
        "bow": (pitch > cfg.bow_pitch_deg) & ~near_flight & upright,
        "lean_back": (pitch < -20.0) & upright,
    }
    out: list[Segment] = []
    for action, mask in masks.items():
        runs = [(a, b) for a, b in _runs(mask) if b - a >= n_min
                and not (action == "bow" and any(e.start < b and a < e.end for e in out))]
        for group in _group_runs(runs, int(round(1.0 * f.fps))):
            a, b = group[0][0], group[-1][1]
            depth = (float(f.pelvis_drop[a:b].max()) if action == "squat"
                     else float(abs(pitch[a:b]).max()))
            out.append(Segment(a, b, action, {"count": len(group), "depth": depth}, True))
    return out


def _group_runs(runs: list[tuple[int, int]], gap: int) -> list[list[tuple[int, int]]]:
    groups: list[list[tuple[int, int]]] = []
    for r in runs:
        if groups and r[0] - groups[-1][-1][1] <= gap:
            groups[-1].append(r)
        else:
            groups.append([r])
    return groups


def _leg_raises(f: MotionFeatures, kicks: list[Segment]) -> list[Segment]:
    """A foot held high (≥ 0.35 m, 0.4 s) while the other supports: leg raise."""
    out = []
    n_min = int(round(0.4 * f.fps))
    for k, side in enumerate(SIDES):
        high = (f.foot_height[:, k] > 0.35 * f.scale) & f.contact[:, 1 - k]
        for a, b in _runs(high):
            if b - a < n_min or any(e.start < b and a < e.end for e in kicks):
                continue
            x = float(f.rel[a:b, J[f"{side}_ankle"], 0].mean())
            where = ("in front" if x > 0.2 * f.scale else "behind the body"
                     if x < -0.2 * f.scale else "to the side")
            out.append(Segment(a, b, "leg_raise", {"side": side, "where": where}, True))
    return out


def _upside_down(f: MotionFeatures) -> list[Segment]:
    inverted = f.rel[:, J["head"], 2] < -0.1 * f.scale
    out = []
    for a, b in _runs(inverted):
        if b - a >= max(int(round(0.1 * f.fps)), 1):
            air = bool(f.airborne[a:b].mean() > 0.5)
            out.append(Segment(a, b, "flip" if air else "upside_down", {}, True))
    return out


def limb_events(f: MotionFeatures, cfg: KinematicConfig) -> list[Segment]:
    """Every limb and trunk action found in the clip, sorted by start frame."""
    flights = flight_events(f)
    kicks = _kicks(f, cfg)
    events = (_punches(f, cfg) + kicks + _claps(f) + _arm_holds(f)
              + _trunk_events(f, flights, cfg) + _leg_raises(f, kicks) + _upside_down(f))
    return sorted(events, key=lambda e: (e.start, e.action))


# ------------------------------------------------------------------------------ steps

LOCOMOTION = ("walk", "run", "march", "hop", "jump")
_GERUND = {"walk": "walking", "run": "running", "march": "marching", "hop": "hopping",
           "jump": "jumping"}


def _overlay(loco: list[Segment], events: list[Segment], f: MotionFeatures,
             cfg: KinematicConfig) -> list[Segment]:
    """Insert limb events into the locomotion timeline.

    An event during moving locomotion (pelvis ≥ 0.3 m/s) follows that segment as "… while
    walking"; an event during a stand (or a turn, or barely moving) replaces that time,
    splitting the segment around it.
    """
    min_len = max(int(round(cfg.min_segment_s * f.fps)), 1)
    flights = flight_events(f)
    segs = [Segment(x.start, x.end, x.action, dict(x.detail), x.event) for x in loco]
    limb: set[int] = set()
    for ev in events:
        new = Segment(ev.start, ev.end, ev.action, dict(ev.detail), True)
        overlaps = [(min(ev.end, x.end) - max(ev.start, x.start), i) for i, x in enumerate(segs)
                    if id(x) not in limb]
        best, i = max(overlaps) if overlaps else (0, len(segs) - 1)
        limb.add(id(new))
        host = segs[i] if segs else None
        if best <= 0 or host is None:
            segs.insert(i + 1, new)
            continue
        moving = f.speed[ev.start:ev.end].mean() >= 0.3 * f.scale
        if host.action in LOCOMOTION and moving:
            new.detail["while"] = _GERUND[host.action]
            j = i + 1
            while j < len(segs) and id(segs[j]) in limb:  # after earlier events of this host
                j += 1
            segs.insert(j, new)
            continue
        pieces = []
        if new.start - host.start >= min_len:
            pieces.append(Segment(host.start, new.start, _base(host.action)))
        pieces.append(new)
        if host.end - new.end >= min_len:
            pieces.append(Segment(new.end, host.end, _base(host.action)))
        for p in pieces:
            if p is not new:
                _describe_locomotion(f, p, flights, cfg)
        segs[i:i + 1] = pieces
    return segs


def _base(action: str) -> str:
    return "stand" if action == "turn" else action


def _limit(segs: list[Segment], max_steps: int) -> list[Segment]:
    """Drop the shortest stand segments, then the shortest others, down to ``max_steps``."""
    segs = list(segs)
    while len(segs) > max_steps:
        stands = [i for i, x in enumerate(segs) if x.action == "stand"]
        pool = stands or list(range(len(segs)))
        del segs[min(pool, key=lambda k: segs[k].length)]
    return segs


def kinematic_segments(joints: np.ndarray, fps: float = 20.0, height_m: float | None = None,
                       cfg: KinematicConfig | None = None, max_steps: int = 8) -> list[Segment]:
    """The ordered segments of a clip: locomotion with limb actions overlaid.

    Args:
        joints: ``(T, 22, 3)`` joint positions (m, Z-up) at ``fps``.
        fps: Frame rate.
        height_m: Standing height (m), estimated when ``None``.
        cfg: Thresholds.
        max_steps: At most this many segments (the shortest stands go first).
    """
    cfg = cfg or KinematicConfig()
    f = motion_features(joints, fps, height_m, cfg)
    segs = _overlay(locomotion_segments(f, cfg), limb_events(f, cfg), f, cfg)
    out: list[Segment] = []
    for x in segs:  # join neighbouring stands left over by the overlay
        if out and x.action == out[-1].action == "stand":
            out[-1] = Segment(out[-1].start, x.end, "stand")
            _describe_locomotion(f, out[-1], [], cfg)
        else:
            out.append(x)
    return _limit(out, max_steps)


def _side_word(side: str, part: str) -> str:
    return f"both {part}s alternately" if side == "both" else f"the {side} {part}"


def _times(n: int) -> str:
    return "" if n <= 1 else " twice" if n == 2 else f" {n} times"


def _turn_words(turn: float) -> str:
    return f"about {abs(turn):.0f} degrees to the {'left' if turn > 0 else 'right'}"


def _describe_moving(seg: Segment, cfg: KinematicConfig) -> str:
    d = seg.detail
    turns = abs(d["turn_deg"]) >= cfg.turn_min_deg
    turn = f", turning {_turn_words(d['turn_deg'])}" if turns else ""
    span = f"for {d['seconds']:.1f} s (about {d['distance']:.1f} m){turn}"
    if seg.action == "walk" and d["distance"] < 0.25 and abs(d["turn_deg"]) < cfg.turn_min_deg:
        return f"Shifts the weight and steps in place for {d['seconds']:.1f} s."
    if seg.action == "walk":
        return f"Walks {d['direction']} at about {d['speed']:.1f} m/s {span}."
    if seg.action == "run":
        pace = " at a jogging pace" if d["speed"] < 2.5 else ""
        return f"Runs {d['direction']}{pace} at about {d['speed']:.1f} m/s {span}."
    if seg.action == "march":
        return f"Marches in place, lifting the knees alternately, for {d['seconds']:.1f} s."
    n, air = d.get("count", 1), d.get("airborne_s", 0.0)
    move = (f" {d['direction']} about {d['distance']:.1f} m" if d["distance"] > 0.3
            else " in place")
    spin = f", turning {_turn_words(d['turn_deg'])}" if abs(d["turn_deg"]) >= 90 else ""
    if seg.action == "jump":
        return (f"Jumps{_times(n)} with both feet{move}, in the air for {air:.1f} s{spin}.")
    takeoff, landing = d.get("takeoff", "right"), d.get("landing", "left")
    if n > 1 and takeoff == landing:
        return f"Hops{_times(n)} on the {takeoff} foot{move}, the other foot off the ground{spin}."
    lands = "both feet" if landing == "both" else f"the {landing} foot"
    foot = "one foot" if takeoff == "one" else f"the {takeoff} foot"
    return (f"Hops{_times(n)}{move}: takes off from {foot} alone and lands on "
            f"{lands}, in the air for {air:.1f} s{spin}.")


def _describe_limb(seg: Segment) -> str:
    d = seg.detail
    n = d.get("count", 1)
    text = {
        "kick": lambda: f"Kicks {'high ' if d.get('high') else ''}forward with "
                        f"{_side_word(d['side'], 'foot').replace('foots', 'feet')}{_times(n)}",
        "punch": lambda: f"Punches forward with {_side_word(d['side'], 'hand')}"
                         f"{f' ({n} punches)' if n > 1 else ''}",
        "wave": lambda: f"Raises the {d['side']} hand above the shoulder and waves it from "
                        f"side to side",
        "raise_arms": lambda: f"Raises both arms {d['how']}",
        "clap": lambda: f"Claps the hands together{_times(n)} in front of the body",
        "squat": lambda: f"Squats down (the hips drop about {d['depth']:.2f} m) and stands back "
                         f"up{_times(n)}",
        "bow": lambda: f"Bows forward from the waist (upper body tilted about "
                       f"{d['depth']:.0f} degrees) and straightens up{_times(n)}",
        "lean_back": lambda: f"Bends the upper body backward (about {d['depth']:.0f} degrees)",
        "leg_raise": lambda: f"Raises the {d['side']} leg {d['where']} and holds it, balancing "
                             f"on the other foot",
        "flip": lambda: "Flips over in the air",
        "upside_down": lambda: "Turns upside down, supported on the hands",
    }[seg.action]()
    return f"{text}{' while ' + d['while'] if d.get('while') else ''}."


def describe_segment(seg: Segment, previous: Segment | None, cfg: KinematicConfig) -> str:
    """One sentence for a segment (``previous`` decides "Stops and stands" vs "Stands")."""
    d = seg.detail
    if seg.action == "stand":
        lead = "Stops and stands" if previous is not None and previous.action in LOCOMOTION \
            else "Stands"
        return f"{lead} still for {d['seconds']:.1f} s."
    if seg.action == "turn":
        verb = "Spins around" if abs(d["turn_deg"]) >= 300 else "Turns"
        return f"{verb} in place {_turn_words(d['turn_deg'])}."
    if seg.action in LOCOMOTION:
        return _describe_moving(seg, cfg)
    return _describe_limb(seg)


def kinematic_steps(joints: np.ndarray, fps: float = 20.0, height_m: float | None = None,
                    cfg: KinematicConfig | None = None, max_steps: int = 8) -> list[str]:
    """The motion chain-of-thought of a clip as ordered sentences (at most ``max_steps``).

    Args:
        joints: ``(T, 22, 3)`` joint positions (m, Z-up) at ``fps``, ``T >= 2``.
        fps: Frame rate (the project's clips are at 20 fps).
        height_m: Standing height (m), estimated from the legs when ``None``.
        cfg: Thresholds.
        max_steps: At most this many steps.
    """
    cfg = cfg or KinematicConfig()
    segs = kinematic_segments(joints, fps, height_m, cfg, max_steps)
    return [describe_segment(x, segs[i - 1] if i else None, cfg) for i, x in enumerate(segs)]
