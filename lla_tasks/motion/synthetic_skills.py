"""The skills of the synthetic motion source: one short function per skill.

Every skill function has the signature ``fn(seg, body, t, rng) -> Track``: ``t`` is the
``(T,)`` frame times in seconds from 0, the track is in the segment's own frame (it starts at
the origin facing +x in the neutral stance) and ends in the neutral stance again, so segments
chain without jumps. The lower body is static during the first :data:`HOLD_START` and the last
:data:`HOLD_END` seconds, where :func:`lla_tasks.motion.synthetic.compose_track` blends.

Locomotion (walks, turn, run, march) goes through :func:`gait_track`: a step schedule, footholds
taken from the planned pelvis path at mid-stance, planted feet fixed in the world, swing feet
lifted on a smooth arc, and the pelvis bobbing and swaying with the steps.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from lla_tasks.motion.synthetic_body import (
    LEG_EXTENSION,
    REST_ARM_ABD,
    REST_ARM_ELBOW,
    TOE_OUT,
    Body,
    Track,
    arm_pose,
    rot_z,
    standing_track,
    toe_pivot_ankle,
)

__all__ = [
    "SKILLS",
    "SIDES",
    "HOLD_START",
    "HOLD_END",
    "SkillSegment",
    "Gait",
    "SKILL_FUNCTIONS",
    "default_reps",
    "min_tempo",
    "gait_track",
    "skill_track",
]

SKILLS: tuple[str, ...] = (
    "walk_forward",
    "walk_backward",
    "walk_sideways",
    "turn",
    "run",
    "jump",
    "squat",
    "wave_left_hand",
    "wave_right_hand",
    "raise_arms",
    "kick",
    "punch",
    "bow",
    "idle",
    "clap",
    "march_in_place",
)
SIDES: tuple[str, ...] = ("", "left", "right", "both")

#: Seconds of static lower body at the start and end of every skill (≥ the 0.3 s blend).
HOLD_START = 0.3
HOLD_END = 0.35
_G = 9.81  # m/s²


@dataclass(frozen=True)
class SkillSegment:
    """One skill of a clip with the parameters that fully determine its motion.

    Attributes:
        skill: One of :data:`SKILLS`.
        duration_s: Length of the segment (s).
        speed: Locomotion speed (m/s) for walks and runs, else a tempo factor (1 = typical).
        amplitude: Size of the movement relative to a typical one (jump height, squat depth,
            bow angle, arm height, kick height, wave width, knee lift, sway).
        side: ``left``/``right`` (sideways walk, turn, kick, punch), ``both`` (alternating
            punches) or empty.
        angle_deg: Turn angle magnitude (degrees); the side gives its sign (left = ccw).
        distance_m: Forward distance of a jump (m), 0 = in place.
        reps: Repetitions (squats, jumps, bows, kicks, punches, claps); 0 = as many as fit.
        style: Variant: ``front``/``side`` for raise_arms, ``look`` for idle, else empty.
    """

    skill: str
    duration_s: float
    speed: float = 1.0
    amplitude: float = 1.0
    side: str = ""
    angle_deg: float = 0.0
    distance_m: float = 0.0
    reps: int = 0
    style: str = ""

    def __post_init__(self) -> None:
        if self.skill not in SKILLS:
            raise ValueError(f"`skill` must be one of {list(SKILLS)}, got {self.skill!r}")
        if not self.duration_s > 0:
            raise ValueError("`duration_s` must be > 0")
        if not (self.speed > 0 and self.amplitude > 0):
            raise ValueError("`speed` and `amplitude` must be > 0")
        if self.side not in SIDES:
            raise ValueError(f"`side` must be one of {list(SIDES)}, got {self.side!r}")
        if self.reps < 0 or self.distance_m < 0 or self.angle_deg < 0:
            raise ValueError("`reps`, `distance_m` and `angle_deg` must be >= 0")


# ----------------------------------------------------------------------------- small curves


def minjerk(x: np.ndarray) -> np.ndarray:
    """Minimum-jerk ramp 0 → 1 on ``x`` in [0, 1] (clipped), zero velocity at both ends."""
    x = np.clip(x, 0.0, 1.0)
    return x**3 * (10.0 - 15.0 * x + 6.0 * x**2)


def bump(x: np.ndarray, peak: float = 0.5) -> np.ndarray:
    """Smooth 0 → 1 → 0 bump on ``x`` in [0, 1] with its maximum at ``peak``."""
    x = np.clip(x, 0.0, 1.0) ** (math.log(0.5) / math.log(peak))
    return 16.0 * x**2 * (1.0 - x) ** 2


def hermite(t: np.ndarray, ts: list[float], ys: list, vs: list | None = None) -> np.ndarray:
    """Cubic Hermite curve through knots ``(ts[k], ys[k])`` with slopes ``vs`` (default 0).

    Args:
        t: ``(T,)`` query times (s); outside the knots the end values are held.
        ts: ``(K,)`` increasing knot times. ys: ``(K, ...)`` values. vs: slopes per second.

    Returns:
        ``(T, ...)`` values.
    """
    kt = np.asarray(ts, dtype=np.float64)
    ky = np.asarray(ys, dtype=np.float64)
    kv = np.zeros_like(ky) if vs is None else np.asarray(vs, dtype=np.float64)
    tc = np.clip(t, kt[0], kt[-1])
    k = np.clip(np.searchsorted(kt, tc, side="right") - 1, 0, len(kt) - 2)
    h = np.maximum(kt[k + 1] - kt[k], 1e-9)
    u = (tc - kt[k]) / h
    shape = (-1,) + (1,) * (ky.ndim - 1)
    u, h = u.reshape(shape), h.reshape(shape)
    h00, h10 = 2 * u**3 - 3 * u**2 + 1, u**3 - 2 * u**2 + u
    h01, h11 = -2 * u**3 + 3 * u**2, u**3 - u**2
    return h00 * ky[k] + h10 * h * kv[k] + h01 * ky[k + 1] + h11 * h * kv[k + 1]


def _window(t: np.ndarray, t0: float, t1: float, ramp: float) -> np.ndarray:
    """Weight rising 0 → 1 over ``[t0, t0 + ramp]`` and falling back over ``[t1 - ramp, t1]``."""
    ramp = max(min(ramp, 0.5 * (t1 - t0)), 1e-3)
    return hermite(t, [t0, t0 + ramp, t1 - ramp, t1], [0.0, 1.0, 1.0, 0.0])


def _side_index(side: str) -> int:
    return 1 if side == "right" else 0


def _sign(side: int) -> float:
    return 1.0 if side == 0 else -1.0


def _toe_floor(body: Body, side: int, pitch: np.ndarray) -> np.ndarray:
    """Lowest ankle height (m) that keeps the toe joint at its rest height for ``pitch``."""
    toe = body.toe_offset(side)
    return body.ankle_z + toe[2] * (1.0 - np.cos(pitch)) + toe[0] * np.sin(pitch)


#: Rhythmic skills: (seconds per repetition at tempo 1, fixed overhead in s, most repetitions).
_REPS = {
    "squat": (2.0, 0.7, 4),
    "jump": (1.75, 0.7, 4),
    "bow": (2.4, 0.6, 2),
    "kick": (2.2, 0.7, 3),
    "punch": (0.6, 1.6, 8),
    "clap": (0.5, 1.4, 10),
}


def default_reps(skill: str, duration_s: float, speed: float = 1.0) -> int:
    """Repetitions of a rhythmic skill that fit ``duration_s`` at tempo ``speed`` (0 if n/a)."""
    if skill not in _REPS:
        return 0
    rep, overhead, most = _REPS[skill]
    return int(np.clip(math.floor((duration_s - overhead) * speed / rep), 1, most))


def min_tempo(skill: str, duration_s: float) -> float:
    """Lowest tempo at which one repetition of ``skill`` fits ``duration_s`` (0 if n/a)."""
    if skill not in _REPS:
        return 0.0
    rep, overhead, _ = _REPS[skill]
    return rep / max(duration_s - overhead, 1e-3)


# ------------------------------------------------------------------------------------- gait


@dataclass(frozen=True)
class Gait:
    """Parameters of a stepping pattern (lengths in m, times in s, angles in rad).

    ``travel`` is the unit direction of pelvis travel in the starting heading frame and
    ``speed`` its peak speed; ``turn`` the total heading change. Footholds are the neutral
    stance of the pelvis pose at each step's mid-stance, moved ``bias_back`` against the travel
    direction and ``extra_width`` outwards (both scaled by the gait's speed envelope).
    """

    period: float
    duty: float
    duty_start: float
    clearance: float
    lead: int
    travel: tuple[float, float] = (0.0, 0.0)
    speed: float = 0.0
    turn: float = 0.0
    roll: float = 0.0
    toe_up: float = 0.0
    bias_back: float = 0.0
    extra_width: float = 0.0
    swing_peak: float = 0.5
    swing_forward: float = 0.0
    bob: float = 0.0
    crouch: float = 0.0
    sway: float = 0.0
    max_step_turn: float = math.radians(70.0)


@dataclass(frozen=True, eq=False)
class _Path:
    """Planned pelvis path on a fine time grid: position, heading and speed envelope."""

    tf: np.ndarray  # (N,) s
    xy: np.ndarray  # (N, 2) m
    yaw: np.ndarray  # (N,) rad
    env: np.ndarray  # (N,) 0..1

    def at(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Position ``(..., 2)``, heading and envelope at times ``t`` (linear interpolation)."""
        x = np.interp(t, self.tf, self.xy[:, 0])
        y = np.interp(t, self.tf, self.xy[:, 1])
        yaw, env = np.interp(t, self.tf, self.yaw), np.interp(t, self.tf, self.env)
        return np.stack([x, y], -1), yaw, env


@dataclass(frozen=True, eq=False)
class _Step:
    foot: int
    lift: float
    land: float
    xy: np.ndarray  # (2,) landing ankle position
    yaw: float
    roll: float  # heel-up pitch at lift-off (rad)
    roll_time: float  # s of heel roll before lift-off


def _schedule(gait: Gait, D: float) -> tuple[float, list[tuple[int, float, float]]]:
    """Step timing: the period, refitted so the steps fill the time between the holds exactly,
    and ``(foot, lift, land)`` per step."""
    avail = max(D - HOLD_END - HOLD_START, 0.2)
    per_step = 0.5 * gait.period
    n_min = max(2, math.ceil(2.0 * abs(gait.turn) / gait.max_step_turn))
    n = max(n_min, round((avail - (1.0 - gait.duty_start) * gait.period) / per_step) + 1)
    P = avail / (0.5 * (n - 1) + 1.0 - gait.duty_start)
    steps = []
    for k in range(n):
        w = min(1.0, k / 2.0, (n - 1 - k) / 2.0)
        duty = gait.duty_start + (gait.duty - gait.duty_start) * w
        lift = HOLD_START + 0.5 * k * P
        steps.append(((gait.lead + k) % 2, lift, lift + (1.0 - duty) * P))
    return P, steps


def _plan_path(gait: Gait, D: float, t_stop: float, P: float) -> _Path:
    """Pelvis path: speed envelope rising after the start hold, zero from ``t_stop``."""
    tf = np.linspace(0.0, D, max(int(D * 200) + 1, 2))
    span = max(t_stop - HOLD_START, 1e-3)
    up = hermite(tf, [HOLD_START, HOLD_START + min(0.75 * P, 0.5 * span)], [0.0, 1.0])
    dn = hermite(tf, [t_stop - min(0.9 * P, 0.5 * span), t_stop], [1.0, 0.0])
    env = up * dn
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (env[1:] + env[:-1]) * np.diff(tf))])
    xy = gait.speed * cum[:, None] * np.asarray(gait.travel)[None, :]
    yaw = gait.turn * cum / max(cum[-1], 1e-9)
    return _Path(tf, xy, yaw, env)


def _footholds(body: Body, gait: Gait, path: _Path, P: float, sched: list) -> list[_Step]:
    """Landing place, heading and heel roll of every scheduled step."""
    n = len(sched)
    t_stop = max(land for _, _, land in sched)
    last_land = [0.0, 0.0]
    steps = []
    for k, (foot, lift, land) in enumerate(sched):
        mid = 0.5 * (land + lift + P)
        ref = t_stop if k >= n - 2 else min(mid, t_stop)
        xy, yaw, env = path.at(ref)
        outward = np.array([0.0, _sign(foot)])
        off = body.neutral_foot(foot) + env * (
            -gait.bias_back * np.asarray(gait.travel) + gait.extra_width * outward
        )
        pos = xy + rot_z(np.array(yaw))[:2, :2] @ off
        _, _, env_lift = path.at(lift)
        roll_time = min(0.22 * P, 0.45 * (lift - last_land[foot]))
        steps.append(
            _Step(foot, lift, land, pos, float(yaw + _sign(foot) * TOE_OUT),
                  float(gait.roll * env_lift), roll_time)
        )
        last_land[foot] = land
    return steps


def _swing(body: Body, gait: Gait, path: _Path, st: _Step, start: np.ndarray, yaw0: float,
           t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ankle ``(n, 3)``, yaw and pitch ``(n,)`` of a swing foot at times ``t`` in its swing."""
    tau = (t - st.lift) / (st.land - st.lift)
    a = minjerk(tau)[:, None]
    world = start[:2] + (st.xy - start[:2]) * a  # straight line in the world
    r0, y0, _ = path.at(st.lift)
    r1, y1, _ = path.at(st.land)
    rel0 = rot_z(np.array(-y0))[:2, :2] @ (start[:2] - r0)
    rel1 = rot_z(np.array(-y1))[:2, :2] @ (st.xy - r1)
    rel = rel0 + (rel1 - rel0) * a
    rel[:, 0] += gait.swing_forward * bump(tau)
    rt, yt, _ = path.at(t)
    carried = rt + np.einsum("tij,tj->ti", rot_z(yt)[:, :2, :2], rel)  # carried by the pelvis
    xy = world + np.sin(np.pi * tau)[:, None] * (carried - world)
    pitch = st.roll * (1.0 - minjerk(tau / 0.5)) - gait.toe_up * bump(tau, 0.7)
    z = start[2] + (body.ankle_z - start[2]) * a[:, 0] + gait.clearance * bump(tau, gait.swing_peak)
    z = np.maximum(z, _toe_floor(body, st.foot, pitch))
    return np.column_stack([xy, z]), yaw0 + (st.yaw - yaw0) * a[:, 0], pitch


def _foot_arrays(body: Body, gait: Gait, path: _Path, side: int, steps: list[_Step],
                 t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(T, 3)`` ankle targets, ``(T,)`` yaw and pitch of one foot over its steps."""
    T = t.shape[0]
    cur_xy = path.xy[0] + body.neutral_foot(side)
    cur_yaw = _sign(side) * TOE_OUT
    ankle = np.empty((T, 3))
    ankle[:, :2], ankle[:, 2] = cur_xy, body.ankle_z
    yaw, pitch = np.full(T, cur_yaw), np.zeros(T)
    for st in (s for s in steps if s.foot == side):
        flat = np.array([[cur_xy[0], cur_xy[1], body.ankle_z]])
        if st.roll > 0 and st.roll_time > 0:
            r0 = st.lift - st.roll_time
            m = (t >= r0) & (t < st.lift)
            p = st.roll * minjerk((t[m] - r0) / st.roll_time)
            ankle[m] = toe_pivot_ankle(body, side, flat, np.full(m.sum(), cur_yaw), p)
            pitch[m] = p
        start = toe_pivot_ankle(body, side, flat, np.array([cur_yaw]), np.array([st.roll]))[0]
        m = (t >= st.lift) & (t < st.land)
        if m.any():
            ankle[m], yaw[m], pitch[m] = _swing(body, gait, path, st, start, cur_yaw, t[m])
        after = t >= st.land
        ankle[after, :2], ankle[after, 2] = st.xy, body.ankle_z
        yaw[after], pitch[after] = st.yaw, 0.0
        cur_xy, cur_yaw = st.xy, st.yaw
    return ankle, yaw, pitch


@dataclass(frozen=True)
class ArmSwing:
    """Arm swing driven by the feet: flexion = base ± gain·(fore-aft foot offset difference)."""

    base_flex: float = 0.0
    gain: float = 0.5  # rad per metre of (left − right) ankle offset along the heading
    lift_gain: float = 0.0  # rad per metre of (left − right) ankle lift
    elbow: float = 0.25
    elbow_gain: float = 0.3  # extra elbow flexion per rad of forward flexion
    lean: float = 0.0  # forward spine lean at full speed (rad)


def gait_track(body: Body, t: np.ndarray, gait: Gait, arms: ArmSwing) -> Track:
    """A stepping motion: feet, pelvis and arm swing for ``gait`` over frame times ``t``.

    Returns:
        A :class:`Track` in the segment frame; stance feet are exactly fixed in the world.
    """
    D = float(t[-1])
    P, sched = _schedule(gait, D)
    t_stop = max(land for _, _, land in sched)
    path = _plan_path(gait, D, t_stop, P)
    steps = _footholds(body, gait, path, P, sched)
    tr = standing_track(body, t.shape[0])
    for side in (0, 1):
        tr.ankles[:, side], tr.foot_yaw[:, side], tr.foot_pitch[:, side] = _foot_arrays(
            body, gait, path, side, steps, t
        )
    xy, yaw, env = path.at(t)
    first = steps[0]
    phase = 2.0 * np.pi * (t - 0.5 * (first.land + first.lift + P)) / P
    sway = gait.sway * env * np.cos(phase) * _sign(first.foot)
    lateral = np.stack([-np.sin(yaw), np.cos(yaw)], -1)
    tr.root[:, :2] = xy + sway[:, None] * lateral
    tr.root[:, 2] = body.stand_pelvis_z - gait.crouch * env + gait.bob * env * np.cos(2 * phase)
    heading = np.stack([np.cos(yaw), np.sin(yaw)], -1)
    rel = tr.ankles[..., :2] - tr.root[:, None, :2]
    fwd = np.einsum("tkj,tj->tk", rel, heading)  # (T, 2) ankle offsets along the heading
    d = (fwd[:, 0] - fwd[:, 1]) / body.scale
    lift = (tr.ankles[:, 0, 2] - tr.ankles[:, 1, 2]) / body.scale
    tr.yaw = yaw - 0.10 * d
    tr.spine[:, 2] = 0.14 * d
    tr.spine[:, 0] = arms.lean * env
    tr.head[:, 0] = -0.6 * arms.lean * env
    tr.pelvis_tilt[:, 0] = 0.3 * arms.lean * env
    swing = arms.gain * d + arms.lift_gain * lift
    abd = REST_ARM_ABD + 0.02 * env
    for side, flex in ((0, arms.base_flex * env - swing), (1, arms.base_flex * env + swing)):
        elbow = REST_ARM_ELBOW + (arms.elbow - REST_ARM_ELBOW) * env
        elbow = elbow + arms.elbow_gain * np.maximum(flex, 0.0)
        tr.hands[:, side], tr.elbow_pole[:, side] = arm_pose(body, side, flex, abd, elbow)
    return tr


# ------------------------------------------------------------------------------- locomotion


def _walk_forward(seg: SkillSegment, body: Body, t: np.ndarray, rng: np.random.Generator) -> Track:
    """Walk along the facing at ``speed`` m/s: heel roll at toe-off, arm swing."""
    s, v = body.scale, seg.speed
    gait = Gait(
        period=2.0 / (1.15 + 0.6 * v / s), duty=0.6, duty_start=0.62,
        clearance=(0.05 + 0.02 * seg.amplitude) * s, lead=int(rng.integers(2)),
        travel=(1.0, 0.0), speed=v, roll=0.8 * min(1.0, v / (1.1 * s)), toe_up=0.15,
        bias_back=0.1 * s, bob=0.02 * s, crouch=0.01 * s, sway=0.02 * s,
    )
    return gait_track(body, t, gait, ArmSwing(gain=0.45 * seg.amplitude, lean=0.04))


def _walk_backward(seg: SkillSegment, body: Body, t: np.ndarray, rng: np.random.Generator) -> Track:
    """Walk backwards at ``speed`` m/s with shorter, flatter steps."""
    s, v = body.scale, seg.speed
    gait = Gait(
        period=2.0 / (1.3 + 0.5 * v / s), duty=0.62, duty_start=0.64,
        clearance=0.05 * s, lead=int(rng.integers(2)), travel=(-1.0, 0.0), speed=v,
        bias_back=0.05 * s, bob=0.012 * s, crouch=0.015 * s, sway=0.015 * s,
    )
    return gait_track(body, t, gait, ArmSwing(gain=0.3, lean=0.05))


def _walk_sideways(seg: SkillSegment, body: Body, t: np.ndarray, rng: np.random.Generator) -> Track:
    """Side-step towards ``side`` at ``speed`` m/s, the leading foot first."""
    s, v = body.scale, seg.speed
    side = _side_index(seg.side)
    P = 1.25 * math.sqrt(s)
    # Footholds at the mid-stance pelvis position alternate narrow/wide by v·P/2; widen them so
    # the narrow stance keeps 0.14 m between the ankles and the feet never cross.
    width = max(body.stance_half_width, 0.5 * (0.14 * s + 0.5 * v * P))
    gait = Gait(
        period=P, duty=0.62, duty_start=0.64, clearance=0.05 * s, lead=side,
        travel=(0.0, _sign(side)), speed=v, extra_width=width - body.stance_half_width,
        bob=0.01 * s, crouch=0.01 * s,
    )
    return gait_track(body, t, gait, ArmSwing(gain=0.1))


def _turn(seg: SkillSegment, body: Body, t: np.ndarray, rng: np.random.Generator) -> Track:
    """Turn in place by ``angle_deg`` towards ``side`` (left = counter-clockwise)."""
    s = body.scale
    side = _side_index(seg.side)
    gait = Gait(
        period=1.05 / seg.speed, duty=0.6, duty_start=0.6, clearance=0.045 * s, lead=side,
        turn=_sign(side) * math.radians(seg.angle_deg), bob=0.008 * s,
    )
    tr = gait_track(body, t, gait, ArmSwing(gain=0.1))
    ahead = np.interp(t + 0.3, t, tr.yaw) - tr.yaw
    tr.head[:, 1] = np.clip(0.8 * ahead, -0.6, 0.6)  # the head leads the turn
    return tr


def _run(seg: SkillSegment, body: Body, t: np.ndarray, rng: np.random.Generator) -> Track:
    """Run at ``speed`` m/s: short stance, flight phases, bent arms, forward lean."""
    s, v = body.scale, seg.speed
    gait = Gait(
        period=2.0 / ((2.55 + 0.15 * v / s) / math.sqrt(s)), duty=0.3, duty_start=0.5,
        clearance=(0.12 + 0.02 * v / s) * s, lead=int(rng.integers(2)), travel=(1.0, 0.0),
        speed=v, roll=0.55, bias_back=0.05 * s, swing_peak=0.6, bob=-0.03 * s,
        crouch=0.03 * s, sway=0.01 * s,
    )
    arms = ArmSwing(base_flex=0.35, gain=0.55, elbow=1.2, elbow_gain=0.2, lean=0.16)
    return gait_track(body, t, gait, arms)


def _march(seg: SkillSegment, body: Body, t: np.ndarray, rng: np.random.Generator) -> Track:
    """March in place, lifting the knees by ``amplitude``."""
    s = body.scale
    gait = Gait(
        period=2.0 / (1.7 * seg.speed), duty=0.55, duty_start=0.55,
        clearance=(0.12 + 0.14 * seg.amplitude) * s, lead=int(rng.integers(2)), roll=0.15,
        swing_forward=0.07 * seg.amplitude * s, bob=0.012 * s, sway=0.025 * s,
    )
    return gait_track(body, t, gait, ArmSwing(gain=0.0, lift_gain=2.0, elbow=0.6))


# ------------------------------------------------------------------------------ upper body


def _fit(avail: float, needed: float) -> float:
    """Amplitude factor in [0.35, 1] that keeps limb speeds sane when a skill is squeezed."""
    return float(np.clip(avail / needed, 0.35, 1.0))


def _rep_plan(seg: SkillSegment, D: float, rep_s: float, lead_in: float,
              lead_out: float) -> tuple[int, float, float, float]:
    """``(N, rep_len, start, fit)``: N repetitions filling ``[lead_in, D - lead_out]``.

    ``rep_s`` is the length of one repetition at tempo 1; ``fit`` < 1 shrinks the movement
    when the repetitions must run faster than 1/0.35 of their tempo.
    """
    n = seg.reps or default_reps(seg.skill, seg.duration_s, seg.speed)
    avail = max(D - lead_in - lead_out, 0.3)
    rep = min(avail / n, 1.4 * rep_s / seg.speed)
    return n, rep, lead_in, _fit(rep, rep_s / seg.speed)


def _set_arms(tr: Track, body: Body, flex: np.ndarray, abd: np.ndarray, elbow: np.ndarray,
              sides: tuple[int, ...] = (0, 1)) -> None:
    """Set the arms ``sides`` of ``tr`` from shoulder flexion/abduction and elbow angles."""
    for side in sides:
        tr.hands[:, side], tr.elbow_pole[:, side] = arm_pose(body, side, flex, abd, elbow)


def _blend_hand(tr: Track, side: int, w: np.ndarray, hand: np.ndarray, pole: np.ndarray) -> None:
    """Blend arm ``side`` from its current targets to ``hand``/``pole`` with weight ``w``."""
    w = w[:, None]
    tr.hands[:, side] = (1.0 - w) * tr.hands[:, side] + w * hand
    tr.elbow_pole[:, side] = (1.0 - w) * tr.elbow_pole[:, side] + w * pole


def _squat(seg: SkillSegment, body: Body, t: np.ndarray, rng: np.random.Generator) -> Track:
    """Squat ``reps`` times, heels down, hips back, arms forward."""
    s = body.scale
    n, L, t0, fit = _rep_plan(seg, float(t[-1]), 2.0, HOLD_START, HOLD_END)
    amp = min(seg.amplitude, 1.2) * fit
    knots = [t0 + r * L + f * L for r in range(n) for f in (0.0, 0.4, 0.52, 0.92)]
    w = hermite(t, knots, [0.0, 1.0, 1.0, 0.0] * n)
    depth = (0.2 + 0.2 * amp) * s
    tr = standing_track(body, t.shape[0])
    tr.root[:, 2] -= depth * w
    tr.root[:, 0] -= 0.35 * depth * w  # hips go back, heels stay down
    tr.spine[:, 0] = 0.45 * amp * w
    tr.pelvis_tilt[:, 0] = 0.25 * fit * w
    tr.head[:, 0] = -0.4 * fit * w
    _set_arms(tr, body, 1.35 * fit * w, np.full_like(w, 0.08), 0.2 + 0.1 * w)  # arms forward
    return tr


def _bow(seg: SkillSegment, body: Body, t: np.ndarray, rng: np.random.Generator) -> Track:
    """Bow ``reps`` times by flexing hips and spine, hands along the body."""
    s = body.scale
    n, L, t0, fit = _rep_plan(seg, float(t[-1]), 2.4, HOLD_START, HOLD_END)
    angle = (0.45 + 0.6 * min(seg.amplitude, 1.1)) * fit  # rad of hip + spine flexion
    knots = [t0 + r * L + f * L for r in range(n) for f in (0.0, 0.35, 0.6, 0.95)]
    w = hermite(t, knots, [0.0, 1.0, 1.0, 0.0] * n)
    tr = standing_track(body, t.shape[0])
    tr.spine[:, 0] = 0.65 * angle * w
    tr.pelvis_tilt[:, 0] = 0.35 * angle * w
    tr.root[:, 0] -= 0.07 * s * angle * w  # the hips shift back to balance
    tr.root[:, 2] -= 0.01 * s * w
    tr.head[:, 0] = 0.15 * w
    return tr


def _wave(seg: SkillSegment, body: Body, t: np.ndarray, side: int) -> Track:
    """Raise one hand above the shoulder and wave it side to side."""
    s, D, sign = body.scale, float(t[-1]), _sign(side)
    ramp = min(0.55 / seg.speed, 0.25 * D)
    t_up, t_dn = 0.2 + ramp, D - 0.25 - ramp
    w = hermite(t, [0.2, t_up, t_dn, t_dn + ramp], [0.0, 1.0, 1.0, 0.0])
    cycles = max(1, round((t_dn - t_up) * 2.0 * seg.speed))
    osc = np.sin(2.0 * np.pi * cycles * np.clip((t - t_up) / (t_dn - t_up), 0.0, 1.0))
    amp = 0.09 * min(seg.amplitude, 1.5) * s
    hand = np.array([0.10, sign * 0.20, 0.24]) * s + osc[:, None] * np.array([0.0, sign * amp, 0.0])
    hand[:, 2] -= 0.2 * amp * osc**2  # the hand swings on a slight arc
    tr = standing_track(body, t.shape[0])
    _blend_hand(tr, side, w, hand, np.array([0.0, sign, -0.7]))
    return tr


def _wave_left(seg: SkillSegment, body: Body, t: np.ndarray, rng: np.random.Generator) -> Track:
    """Wave with the left hand."""
    return _wave(seg, body, t, 0)


def _wave_right(seg: SkillSegment, body: Body, t: np.ndarray, rng: np.random.Generator) -> Track:
    """Wave with the right hand."""
    return _wave(seg, body, t, 1)


def raise_arms_top(amplitude: float) -> float:
    """Arm elevation (rad) at the top of ``raise_arms``: 90° at amplitude ≤ 0.5, 170° at ≥ 1."""
    return math.radians(90.0 + 80.0 * float(np.clip((amplitude - 0.5) / 0.5, 0.0, 1.0)))


def _raise_arms(seg: SkillSegment, body: Body, t: np.ndarray, rng: np.random.Generator) -> Track:
    """Raise both arms to the front or the sides, hold, lower them."""
    D = float(t[-1])
    w = _window(t, 0.25, D - 0.3, 0.9 / seg.speed)
    fit = _fit(D - 0.55, 2.0 / seg.speed)
    angle = raise_arms_top(seg.amplitude) * fit * w
    tr = standing_track(body, t.shape[0])
    rest = np.full_like(w, 0.06)
    if seg.style == "front":
        _set_arms(tr, body, angle, rest, np.full_like(w, 0.15))
    else:
        _set_arms(tr, body, 0.15 * w, rest + angle, np.full_like(w, 0.15))
    tr.spine[:, 0] = -0.05 * w
    tr.head[:, 0] = -0.12 * w
    return tr


def _punch(seg: SkillSegment, body: Body, t: np.ndarray, rng: np.random.Generator) -> Track:
    """Guard up, ``reps`` straight punches (one side or alternating), guard down."""
    s, D = body.scale, float(t[-1])
    n, L, t0, fit = _rep_plan(seg, D, 0.6, 0.75, 0.8)
    first = int(rng.integers(2)) if seg.side == "both" else _side_index(seg.side)
    sides = [(first + r) % 2 if seg.side == "both" else first for r in range(n)]
    guard_w = _window(t, 0.2, D - 0.25, 0.45)
    tr = standing_track(body, t.shape[0])
    twist = np.zeros_like(t)
    ext = np.zeros((t.shape[0], 2))
    for r, side in enumerate(sides):
        a = t0 + r * L
        e = hermite(t, [a, a + 0.25 * L, a + 0.6 * L], [0.0, 1.0, 0.0])
        ext[:, side] += e
        twist += 0.25 * e * (1.0 if side == 1 else -1.0)  # the punching shoulder comes forward
    for side in (0, 1):
        sign = _sign(side)
        guard = np.array([0.22, -sign * 0.08, -0.02]) * s
        strike = guard + fit * (np.array([0.50, -sign * 0.06, 0.02]) * s - guard)
        hand = guard + ext[:, side : side + 1] * (strike - guard)
        _blend_hand(tr, side, guard_w, hand, np.array([-0.3, sign * 0.4, -1.0]))
    tr.spine[:, 2] = twist
    return tr


def _clap(seg: SkillSegment, body: Body, t: np.ndarray, rng: np.random.Generator) -> Track:
    """Bring the hands together in front of the chest ``reps`` times."""
    s, D = body.scale, float(t[-1])
    n = seg.reps or default_reps(seg.skill, seg.duration_s, seg.speed)
    c0, c1 = 0.7, max(D - 0.7, 0.8)
    g = _window(t, 0.2, D - 0.2, 0.45)
    phase = np.clip((t - c0) / (c1 - c0), 0.0, 1.0)
    closed = 0.5 * (1.0 - np.cos(2.0 * np.pi * n * phase))
    tr = standing_track(body, t.shape[0])
    for side in (0, 1):
        sign = _sign(side)
        opened = np.array([0.28, -sign * 0.05, -0.16]) * s
        shut = np.array([0.30, -sign * 0.17, -0.15]) * s
        hand = opened + closed[:, None] * (shut - opened)
        _blend_hand(tr, side, g, hand, np.array([-0.3, sign * 1.0, -0.8]))
    return tr


def _kick(seg: SkillSegment, body: Body, t: np.ndarray, rng: np.random.Generator) -> Track:
    """Shift the weight, chamber, front-kick with ``side`` and put the foot back."""
    s, D = body.scale, float(t[-1])
    side = _side_index(seg.side)
    n, L, t0, fit = _rep_plan(seg, D, 2.2, HOLD_START, HOLD_END)
    sign, amp = _sign(side), min(seg.amplitude, 1.2)
    tr = standing_track(body, t.shape[0])
    foot = tr.ankles[0, side].copy()
    hip = body.offsets[side + 1] + np.array([0.0, 0.0, body.stand_pelvis_z])
    h_kick = (0.3 + 0.4 * amp) * s
    fwd = math.sqrt(max((1.05 * body.leg) ** 2 - (hip[2] - h_kick) ** 2, 0.0))
    chamber = foot + fit * np.array([0.18 * s, 0.0, 0.3 * s])
    strike = foot + fit * (np.array([hip[0] + fwd, foot[1], h_kick]) - foot)
    shift, ankle_w = np.zeros_like(t), np.zeros((t.shape[0], 3))
    for r in range(n):
        a = t0 + r * L
        shift += _window(t, a, a + L, 0.3 * L)
        fr = [0.25, 0.42, 0.52, 0.64, 0.74, 0.86]
        pts = [foot, chamber, strike, chamber, chamber + [0.0, 0.0, -0.1 * s], foot]
        ts = [a + f * L for f in fr]
        inside = (t > ts[0]) & (t < ts[-1])
        ankle_w[inside] = hermite(t[inside], ts, pts)
        tr.foot_pitch[inside, side] = hermite(t[inside], ts, [0.0, 0.3, 0.6, 0.3, 0.2, 0.0])
        tr.must_reach[inside, side] = False
        tr.pelvis_tilt[:, 0] -= 0.15 * hermite(t, ts[1:4], [0.0, 1.0, 0.0])
    kicking = ~tr.must_reach[:, side]
    tr.ankles[kicking, side] = ankle_w[kicking]
    tr.ankles[:, side, 2] = np.maximum(
        tr.ankles[:, side, 2], _toe_floor(body, side, tr.foot_pitch[:, side])
    )
    tr.root[:, 1] -= sign * 0.07 * s * shift  # weight over the support foot
    _set_arms(tr, body, np.zeros_like(t), 0.06 + 0.35 * shift, np.full_like(t, 0.3))
    return tr


def _idle(seg: SkillSegment, body: Body, t: np.ndarray, rng: np.random.Generator) -> Track:
    """Stand with a slight sway and breathing; ``look`` style turns the head around."""
    s, D, amp = body.scale, float(t[-1]), min(seg.amplitude, 2.0)
    w = _window(t, 0.0, D, 0.6)
    f1, f2, fb = rng.uniform(0.2, 0.35), rng.uniform(0.15, 0.3), rng.uniform(0.25, 0.35)
    p1, p2, pb = rng.uniform(0.0, 2.0 * np.pi, 3)
    tr = standing_track(body, t.shape[0])
    tr.root[:, 1] += 0.012 * s * amp * w * np.sin(2 * np.pi * f1 * t + p1)
    tr.root[:, 0] += 0.006 * s * amp * w * np.sin(2 * np.pi * f2 * t + p2)
    tr.spine[:, 0] = 0.012 * w * np.sin(2 * np.pi * fb * t + pb)  # breathing
    if seg.style == "look":
        look = 0.55 * min(amp, 1.3) * (1.0 if rng.random() < 0.5 else -1.0)
        ts = list(D * np.array([0.1, 0.3, 0.45, 0.65, 0.8, 0.95]))
        tr.head[:, 1] = hermite(t, ts, [0.0, look, look, -look, -look, 0.0])
        tr.spine[:, 2] = 0.25 * tr.head[:, 1]
    return tr


@dataclass(frozen=True, eq=False)
class _Jump:
    """Timing (s) and key positions (m) of one jump; ``k`` is the tempo scale of its phases."""

    a: float  # start of the crouch
    k: float
    t_to: float  # take-off
    t_td: float  # touch-down
    v0: float  # vertical pelvis speed at take-off (m/s)
    z_to: float  # pelvis height at take-off and touch-down
    crouch: float
    x: tuple[float, float, float, float]  # pelvis x at start, take-off, touch-down, end
    flat: tuple[np.ndarray, np.ndarray]  # (2, 3) flat ankles before and after
    toes_up: tuple[np.ndarray, np.ndarray]  # (2, 3) ankles on the toes at take-off, landing

    @property
    def v_h(self) -> float:
        """Horizontal pelvis speed in flight (m/s)."""
        return (self.x[2] - self.x[1]) / (self.t_td - self.t_to)


_JUMP_TOE_PITCH = 0.75  # rad, heels up at take-off and landing


def _plan_jump(body: Body, a: float, k: float, x0: float, dist: float, amp: float) -> _Jump:
    """Timing and key poses of a jump starting at ``a`` from ``x0`` covering ``dist`` metres."""
    s = body.scale
    h = (0.10 + 0.15 * amp) * s  # pelvis rise above take-off
    T_f, v0 = 2.0 * math.sqrt(2.0 * h / _G), math.sqrt(2.0 * _G * h)
    xs = (x0, x0 + 0.05 * dist, x0 + 0.95 * dist, x0 + dist)
    reach, hip = LEG_EXTENSION * body.leg, body.offsets[1]
    flats, ups, z_to = [], [], np.inf
    for x_feet, x_pelvis in ((xs[0], xs[1]), (xs[3], xs[2])):
        flat = np.array([[x_feet + body.neutral_foot(side)[0], body.neutral_foot(side)[1],
                          body.ankle_z] for side in (0, 1)])
        up = np.stack([toe_pivot_ankle(body, side, flat[side : side + 1],
                                       np.array([_sign(side) * TOE_OUT]),
                                       np.array([_JUMP_TOE_PITCH]))[0] for side in (0, 1)])
        horiz = np.abs(x_pelvis + hip[0] - up[:, 0])
        z_to = min(z_to, float(np.min(up[:, 2] + np.sqrt(reach**2 - horiz**2))) - hip[2] - 0.004)
        flats.append(flat)
        ups.append(up)
    t_to = a + 0.63 * k
    return _Jump(a, k, t_to, t_to + T_f, v0, z_to, (0.10 + 0.08 * amp) * s, xs,
                 (flats[0], flats[1]), (ups[0], ups[1]))


def _jump_pelvis(tr: Track, body: Body, t: np.ndarray, jp: _Jump) -> None:
    """Crouch, push off, ballistic flight and absorbing landing of the pelvis (in place)."""
    Z, k, (x0, x_to, x_td, x1) = body.stand_pelvis_z, jp.k, jp.x
    pre = (t >= jp.a) & (t < jp.t_to)
    ts = [jp.a, jp.a + 0.45 * k, jp.t_to]
    tr.root[pre, 2] = hermite(t[pre], ts, [Z, Z - jp.crouch, jp.z_to], [0, 0, jp.v0])
    tr.root[pre, 0] = hermite(t[pre], ts, [x0, x0 - 0.02 * body.scale, x_to], [0, 0, jp.v_h])
    fl = (t >= jp.t_to) & (t < jp.t_td)
    dt = t[fl] - jp.t_to
    tr.root[fl, 2] = jp.z_to + jp.v0 * dt - 0.5 * _G * dt**2
    tr.root[fl, 0] = x_to + jp.v_h * dt
    post = (t >= jp.t_td) & (t <= jp.t_td + 0.7 * k)
    ts = [jp.t_td, jp.t_td + 0.35 * k, jp.t_td + 0.7 * k]
    tr.root[post, 2] = hermite(t[post], ts, [jp.z_to, Z - 0.8 * jp.crouch, Z], [-jp.v0, 0, 0])
    tr.root[post, 0] = hermite(t[post], ts, [x_td, x1, x1], [jp.v_h, 0, 0])
    tr.root[t > jp.t_td + 0.7 * k, 0] = x1


def _jump_feet(tr: Track, body: Body, t: np.ndarray, jp: _Jump) -> None:
    """Heels rise before take-off, feet tuck in flight and land on the toes (in place)."""
    k, p_to = jp.k, _JUMP_TOE_PITCH
    rise = (t >= jp.t_to - 0.15 * k) & (t < jp.t_to)
    land = (t >= jp.t_td) & (t < jp.t_td + 0.12 * k)
    fl = (t >= jp.t_to) & (t < jp.t_td)
    tau = (t[fl] - jp.t_to) / (jp.t_td - jp.t_to)
    pitch_rise = p_to * minjerk((t[rise] - jp.t_to) / (0.15 * k) + 1.0)
    pitch_land = p_to * (1.0 - minjerk((t[land] - jp.t_td) / (0.12 * k)))
    for side in (0, 1):
        yaw = _sign(side) * TOE_OUT
        for m, flat, pitch in ((rise, jp.flat[0], pitch_rise), (land, jp.flat[1], pitch_land)):
            tr.ankles[m, side] = toe_pivot_ankle(body, side, flat[side : side + 1],
                                                 np.full(m.sum(), yaw), pitch)
            tr.foot_pitch[m, side] = pitch
        up0, up1 = jp.toes_up[0][side], jp.toes_up[1][side]
        tr.ankles[fl, side, :2] = up0[:2] + (up1[:2] - up0[:2]) * minjerk(tau)[:, None]
        tuck = 0.08 * body.scale * np.sin(np.pi * tau)
        tr.ankles[fl, side, 2] = up0[2] + tr.root[fl, 2] - jp.z_to + tuck
        tr.foot_pitch[fl, side] = p_to
        after = t >= jp.t_td + 0.12 * k
        tr.ankles[after, side], tr.foot_pitch[after, side] = jp.flat[1][side], 0.0


def _jump_keys(jp: _Jump) -> list[tuple[float, float, float]]:
    """(time, spine pitch, arm flexion) keys: arms swing back in the crouch, forward to fly."""
    a, k, t_to, t_td = jp.a, jp.k, jp.t_to, jp.t_td
    return [(a, 0.0, 0.0), (a + 0.3 * k, 0.3, -0.4), (a + 0.45 * k, 0.35, -0.35),
            (t_to, 0.1, 0.5), (0.5 * (t_to + t_td), 0.05, 1.1), (t_td, 0.1, 0.6),
            (t_td + 0.35 * k, 0.3, 0.25), (t_td + 0.7 * k, 0.0, 0.0)]


def _jump(seg: SkillSegment, body: Body, t: np.ndarray, rng: np.random.Generator) -> Track:
    """Two-footed jumps (``reps``, in place or ``distance_m`` forward)."""
    D = float(t[-1])
    n = seg.reps or default_reps(seg.skill, seg.duration_s, seg.speed)
    avail = max(D - HOLD_START - HOLD_END, 0.5)
    fit = _fit(avail / n, 1.75 / seg.speed)
    amp = min(seg.amplitude, 1.2) * fit
    h = (0.10 + 0.15 * amp) * body.scale
    T_f = 2.0 * math.sqrt(2.0 * h / _G)
    k = float(np.clip((avail / n - T_f) / 1.33, 0.35, 1.0 / seg.speed))
    tr = standing_track(body, t.shape[0])
    keys: list[tuple[float, float, float]] = []
    for r in range(n):
        jp = _plan_jump(body, HOLD_START + r * avail / n, k, r * seg.distance_m,
                        seg.distance_m, amp)
        _jump_pelvis(tr, body, t, jp)
        _jump_feet(tr, body, t, jp)
        keys += _jump_keys(jp)
    ts, spine, arm = (list(v) for v in zip(*keys, strict=True))
    tr.spine[:, 0] = fit * hermite(t, ts, spine)
    tr.head[:, 0] = -0.5 * tr.spine[:, 0]
    flex = fit * hermite(t, ts, arm)
    _set_arms(tr, body, flex, np.full_like(flex, 0.1), 0.2 + 0.15 * np.abs(flex))
    return tr


SkillFn = Callable[[SkillSegment, Body, np.ndarray, np.random.Generator], Track]

#: The function that builds each skill's track.
SKILL_FUNCTIONS: dict[str, SkillFn] = {
    "walk_forward": _walk_forward,
    "walk_backward": _walk_backward,
    "walk_sideways": _walk_sideways,
    "turn": _turn,
    "run": _run,
    "jump": _jump,
    "squat": _squat,
    "wave_left_hand": _wave_left,
    "wave_right_hand": _wave_right,
    "raise_arms": _raise_arms,
    "kick": _kick,
    "punch": _punch,
    "bow": _bow,
    "idle": _idle,
    "clap": _clap,
    "march_in_place": _march,
}


def skill_track(seg: SkillSegment, body: Body, t: np.ndarray, rng: np.random.Generator) -> Track:
    """The track of one segment over frame times ``t`` (s), in the segment's own frame."""
    return SKILL_FUNCTIONS[seg.skill](seg, body, t, rng)
