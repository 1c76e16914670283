"""Typed configuration of the tracking simulator, the PPO teacher and the executability filter.

Three frozen dataclasses mirror params.yaml blocks (``SimConfig`` is nested in both stage
blocks): ``TeacherConfig`` (``teacher:``) and ``FilterConfig`` (``filter:``). Defaults follow
the BeyondMimic / mjlab tracking recipe (``docs/REFERENCE_RECIPES.md``): physics dt 0.005 s,
decimation 4 (50 Hz control), PD gains ``Kp = J ω²``, ``Kd = 2 ζ J ω`` with ω = 2π·10 Hz,
ζ = 2 and the rotor armature ``J`` of each motor class, action scale ``0.25 · effort / Kp``,
exponential tracking rewards ``exp(-(e/σ)²)``, BeyondMimic's terminations and PPO settings.
Budgets (envs, iterations) default to the small CPU smoke run.

The motor table (armature and limits per motor class) lives here too, as code: hardware
facts, not tunable parameters. Which joint has which motor class, the nominal pose and the
tracked bodies come from the robot registry (``lla_tasks.robots``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

__all__ = [
    "MotorClass",
    "MOTOR_CLASSES",
    "DEFAULT_MOTOR",
    "ROBOTS",
    "PDConfig",
    "RewardConfig",
    "TerminationConfig",
    "ResetConfig",
    "RandomizationConfig",
    "SimConfig",
    "PPOConfig",
    "SamplingConfig",
    "TeacherConfig",
    "FilterConfig",
]


# ----------------------------------------------------------------------------------------
# Hardware tables
# ----------------------------------------------------------------------------------------

ROBOTS: tuple[str, ...] = ("unitree_g1", "booster_t1")
"""Robot names the simulator supports (registered in ``lla_tasks.robots``)."""


@dataclass(frozen=True)
class MotorClass:
    """One actuator type: reflected rotor inertia and limits at the joint."""

    armature: float
    """Reflected rotor inertia J (kg·m²), added to the joint's diagonal inertia."""
    effort_limit: float
    """Peak joint torque (N·m); also the PD actuator's force range."""
    velocity_limit: float
    """Joint speed limit (rad/s), informative (not enforced by the simulator)."""


_ARM_5020 = 0.003609725
_ARM_7520_14 = 0.010177520
_ARM_7520_22 = 0.025101925
_ARM_4010 = 0.00425

G1_MOTORS: dict[str, MotorClass] = {
    "5020": MotorClass(_ARM_5020, 25.0, 37.0),
    "7520-14": MotorClass(_ARM_7520_14, 88.0, 32.0),
    "7520-22": MotorClass(_ARM_7520_22, 139.0, 20.0),
    "4010": MotorClass(_ARM_4010, 5.0, 22.0),
    # Ankles and waist roll/pitch are driven by two 5020 motors through a linkage.
    "2x5020": MotorClass(2.0 * _ARM_5020, 50.0, 37.0),
}
"""Unitree G1 motor classes (BeyondMimic ``robots/g1.py``, mjlab ``g1_constants``)."""


MOTOR_CLASSES: dict[str, MotorClass] = {
    **G1_MOTORS,
    # Booster publishes the T1's torque limits (its model's motor ranges) but no rotor inertia:
    # these armatures are assumptions, by analogy with G1 motors of similar torque.
    "knee_65Nm": MotorClass(_ARM_7520_22, 65.0, 20.0),
    "hip_45Nm": MotorClass(_ARM_7520_14, 45.0, 20.0),
    "hip_waist_30Nm": MotorClass(_ARM_7520_14, 30.0, 20.0),
    "ankle_pitch_24Nm": MotorClass(2.0 * _ARM_5020, 24.0, 20.0),
    "ankle_roll_15Nm": MotorClass(2.0 * _ARM_5020, 15.0, 20.0),
    "arm_18Nm": MotorClass(_ARM_5020, 18.0, 20.0),
}
"""Motor classes by the names the robot registry's ``ActuatorGroup.motor`` uses."""

DEFAULT_MOTOR = MotorClass(_ARM_5020, 25.0, 37.0)
"""Used for a hinge that no actuator group names (a 5020; logged as a warning)."""


# ----------------------------------------------------------------------------------------
# Simulator
# ----------------------------------------------------------------------------------------


def _check_positive(**values: float) -> None:
    for name, v in values.items():
        if not v > 0:
            raise ValueError(f"`{name}` must be > 0, got {v}")


def _check_range(name: str, lo_hi: tuple[float, float]) -> None:
    if lo_hi[0] > lo_hi[1]:
        raise ValueError(f"`{name}` must be [low, high] with low <= high, got {list(lo_hi)}")


@dataclass(frozen=True)
class PDConfig:
    """The PD recipe: gains from a natural frequency and damping ratio per joint armature."""

    natural_frequency_hz: float = 40.0
    """Closed-loop natural frequency f (Hz); ω = 2πf, ``Kp = J ω²``, still torque-limited by
    each motor's effort limit. BeyondMimic uses 10 Hz with 4096 GPU environments, where PPO
    learns the balance. On the CPU budget it does not: at 20 Hz the G1 standing through a
    one-armed wave under open-loop replay tips backwards (CoM 0.34 m behind the feet after
    2 s): two ankle-pitch servos of 114 N·m/rad, in series with knees and hips, are softer
    than gravity's m·g·h ≈ 210 N·m/rad, and 150 PPO iterations did not learn to catch it
    (teacher and replay both complete 4 of the 96 default clips). 40 Hz (4× the stiffness,
    ankles 456 N·m/rad) stands passively: 26 of 96 for the teacher, 28 for replay, same
    training budget. 20 Hz was chosen earlier because DeepMimic punch's first PPO iteration
    failed less often than at 10 Hz."""
    damping_ratio: float = 2.0
    """Damping ratio ζ; ``Kd = 2 ζ J ω`` (over-damped, as BeyondMimic)."""
    action_scale_factor: float = 0.25
    """Action scale per joint = factor · effort_limit / Kp (rad per unit action)."""

    def __post_init__(self) -> None:
        _check_positive(natural_frequency_hz=self.natural_frequency_hz,
                        damping_ratio=self.damping_ratio,
                        action_scale_factor=self.action_scale_factor)

    @property
    def omega(self) -> float:
        """Natural angular frequency ω (rad/s)."""
        return 2.0 * math.pi * self.natural_frequency_hz


@dataclass(frozen=True)
class RewardConfig:
    """Weights and widths of the reward terms; the total is Σ wᵢ·termᵢ · control dt.

    Tracking terms are ``exp(-(e/σ)²)`` with ``e`` the root-mean-square error over the tracked
    bodies (BeyondMimic's ``exp(-mean(err²)/σ²)``), so a term is 1 at zero error and exp(-1)
    at ``e = σ``.
    """

    anchor_pos_weight: float = 0.5
    """Anchor (torso) world position tracking."""
    anchor_pos_sigma: float = 0.3
    """Width (m)."""
    anchor_ori_weight: float = 0.5
    """Anchor world orientation tracking."""
    anchor_ori_sigma: float = 0.4
    """Width (rad)."""
    body_pos_weight: float = 1.0
    """Tracked-body positions relative to the anchor (heading-aligned)."""
    body_pos_sigma: float = 0.3
    """Width (m)."""
    body_ori_weight: float = 1.0
    """Tracked-body orientations relative to the anchor's heading."""
    body_ori_sigma: float = 0.4
    """Width (rad)."""
    body_lin_vel_weight: float = 1.0
    """Tracked-body linear velocities (world)."""
    body_lin_vel_sigma: float = 1.0
    """Width (m/s)."""
    body_ang_vel_weight: float = 1.0
    """Tracked-body angular velocities (world)."""
    body_ang_vel_sigma: float = 3.14
    """Width (rad/s)."""
    joint_pos_weight: float = 0.5
    """Joint-angle tracking."""
    joint_pos_sigma: float = 0.5
    """Width (rad, RMS over joints)."""
    action_rate_weight: float = -0.1
    """Regularisation: ‖a_t − a_{t−1}‖², with ``a`` in the units of
    ``action_rate_reference_hz``."""
    action_rate_reference_hz: float = 10.0
    """The action-rate penalty measures the change of the joint targets in the normalised
    units the PD recipe at this natural frequency (and action scale factor 0.25) would give
    them: ``a_ref = a · (factor / 0.25) · (f_ref / f)²`` (``a_ref = scale ⊙ a / scale_ref``;
    Kp = J·ω², so the ratio is the same for every joint). BeyondMimic's −0.1 weight is
    calibrated for its 10 Hz recipe; in the policy's own units a stiffer recipe makes the same
    target motion cost (f / 10 Hz)⁴ as much: at 40 Hz the reference's own motion cost −0.3 to
    −0.9 per step against at most +0.09 of tracking, so ``only_positive`` clipped nearly
    every moving step's reward to 0 and PPO learned nothing over PD replay. 0 = the policy's
    own units."""
    joint_limit_weight: float = -10.0
    """Regularisation: Σ distance (rad) beyond the soft joint limits."""
    soft_limit_factor: float = 0.9
    """Soft joint limits are this share of each joint's range, centred."""
    undesired_contact_weight: float = -0.1
    """Penalty per contact of a body outside ``contact_ok_bodies``."""
    termination_weight: float = -10.0
    """Penalty on a step that ends the episode by failure (not a time-out)."""
    only_positive: bool = True
    """Clip the per-step total of the other terms at 0 before adding the termination penalty
    (legged_gym's ``only_positive_rewards``): early in training the action-rate penalty of a
    std-1 policy (≈ −0.1·2·nj per second) outweighs the tracking terms, and a negative step
    reward teaches the policy to fall early on purpose (measured: episodes shrank from 40 to
    9 steps over 150 iterations without the clip)."""

    def __post_init__(self) -> None:
        if self.action_rate_reference_hz < 0:
            raise ValueError("`action_rate_reference_hz` must be >= 0 (0: the policy's units)")
        _check_positive(anchor_pos_sigma=self.anchor_pos_sigma,
                        anchor_ori_sigma=self.anchor_ori_sigma,
                        body_pos_sigma=self.body_pos_sigma, body_ori_sigma=self.body_ori_sigma,
                        body_lin_vel_sigma=self.body_lin_vel_sigma,
                        body_ang_vel_sigma=self.body_ang_vel_sigma,
                        joint_pos_sigma=self.joint_pos_sigma)
        if not 0 < self.soft_limit_factor <= 1:
            raise ValueError("`soft_limit_factor` must be in the range (0, 1]")


@dataclass(frozen=True)
class TerminationConfig:
    """Early termination (BeyondMimic's thresholds), each switchable."""

    anchor_height: float = 0.25
    """End when |z_anchor − ẑ_anchor| exceeds this (m); 0 disables."""
    anchor_orientation: float = 0.8
    """End when the anchor's projected-gravity z differs from the reference's by more; 0 off."""
    end_effector_height: float = 0.25
    """End when an end-effector body's height error exceeds this (m); 0 disables."""
    ground_contact: bool = True
    """End when a body other than the feet touches the floor."""

    def __post_init__(self) -> None:
        if min(self.anchor_height, self.anchor_orientation, self.end_effector_height) < 0:
            raise ValueError("termination thresholds must be >= 0 (0 disables)")
        if self.anchor_orientation > 2:
            raise ValueError("`anchor_orientation` must be in the range [0, 2]")


@dataclass(frozen=True)
class ResetConfig:
    """Reference-state initialisation (RSI)."""

    random_start: bool = True
    """Start at a random frame (adaptive bins); false starts every episode at frame 0."""
    joint_noise: float = 0.05
    """Uniform noise (rad) added to the reference joint angles at reset."""
    root_pos_noise: float = 0.02
    """Uniform noise (m) added to the reference root x, y at reset."""
    max_episode_seconds: float = 10.0
    """Time limit (s); episodes also end (time-out) at the clip's last frame."""

    def __post_init__(self) -> None:
        if self.joint_noise < 0 or self.root_pos_noise < 0:
            raise ValueError("reset noise must be >= 0")
        _check_positive(max_episode_seconds=self.max_episode_seconds)


@dataclass(frozen=True)
class RandomizationConfig:
    """Switchable domain randomisation, sampled per environment at every reset."""

    enabled: bool = True
    """Master switch (off: nominal model, no pushes)."""
    friction_range: tuple[float, float] = (0.3, 1.6)
    """Sliding friction of the floor and the robot's geoms."""
    mass_scale_range: tuple[float, float] = (0.9, 1.1)
    """Scale of every robot body's mass and inertia."""
    com_offset: float = 0.03
    """Uniform torso centre-of-mass shift (m) per axis."""
    push_interval_s: tuple[float, float] = (1.0, 3.0)
    """Seconds between pushes (uniform); a push sets a random root velocity increment."""
    push_lin_vel: float = 0.5
    """Max horizontal push (m/s), uniform per axis; vertical is a third of it."""
    push_ang_vel: float = 0.5
    """Max angular push (rad/s), uniform per axis."""

    def __post_init__(self) -> None:
        _check_range("friction_range", self.friction_range)
        _check_range("mass_scale_range", self.mass_scale_range)
        _check_range("push_interval_s", self.push_interval_s)
        if self.friction_range[0] <= 0 or self.mass_scale_range[0] <= 0:
            raise ValueError("`friction_range` and `mass_scale_range` must be > 0")
        if min(self.com_offset, self.push_lin_vel, self.push_ang_vel) < 0:
            raise ValueError("`com_offset`, `push_lin_vel`, `push_ang_vel` must be >= 0")
        _check_positive(push_interval_low=self.push_interval_s[0])


@dataclass(frozen=True)
class SimConfig:
    """The MuJoCo motion-tracking environment."""

    robot: str = "unitree_g1"
    """Registered robot name (``unitree_g1``, ``booster_t1``)."""
    physics_dt: float = 0.005
    """Physics step (s): 200 Hz."""
    decimation: int = 4
    """Physics steps per control step: 4 → 50 Hz control, the reference rate."""
    integrator: Literal["implicitfast", "euler", "rk4", "implicit"] = "implicitfast"
    """MuJoCo integrator (implicitfast treats the PD damping implicitly, as mjlab)."""
    solver_iterations: int = 10
    """Constraint solver iterations (mjlab's G1 setting)."""
    ls_iterations: int = 20
    """Line-search iterations of the solver."""
    self_collisions: bool = False
    """Robot–robot contacts. Off by default: retargeted human motion often interpenetrates
    (crossed legs, a hand at the hip) and the contact impulses then throw the robot off its
    feet at the first step; robot–floor contacts are always on (mjlab's
    ``FULL_COLLISION_WITHOUT_SELF``)."""
    pd: PDConfig = field(default_factory=PDConfig)
    """PD gains recipe."""
    rewards: RewardConfig = field(default_factory=RewardConfig)
    """Reward weights and widths."""
    terminations: TerminationConfig = field(default_factory=TerminationConfig)
    """Early termination."""
    reset: ResetConfig = field(default_factory=ResetConfig)
    """Reference-state initialisation."""
    randomization: RandomizationConfig = field(default_factory=RandomizationConfig)
    """Domain randomisation."""

    def __post_init__(self) -> None:
        if self.robot not in ROBOTS:
            raise ValueError(f"`robot` must be one of {list(ROBOTS)}, got {self.robot!r}")
        _check_positive(physics_dt=self.physics_dt)
        if self.decimation < 1:
            raise ValueError("`decimation` must be >= 1")
        if self.solver_iterations < 1 or self.ls_iterations < 1:
            raise ValueError("`solver_iterations` and `ls_iterations` must be >= 1")

    @property
    def control_dt(self) -> float:
        """Control period (s) = physics_dt · decimation."""
        return self.physics_dt * self.decimation


# ----------------------------------------------------------------------------------------
# Teacher (PPO)
# ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class PPOConfig:
    """rsl-rl PPO and model settings (BeyondMimic's, networks sized by ``actor_hidden``)."""

    learning_rate: float = 3.0e-4
    """Adam learning rate (start value under the adaptive schedule)."""
    schedule: Literal["adaptive", "fixed"] = "fixed"
    """Adaptive: the learning rate follows the KL to ``desired_kl`` (rsl-rl). Fixed by default:
    the KL is summed over the 29 action dimensions and scales with 1/σ², so with σ = 0.15 a
    ``desired_kl`` of 0.01 allows mean moves of ~0.004 units per iteration, and rsl-rl drove the
    rate to its 1e-5 floor at the first update and kept it there (measured)."""
    desired_kl: float = 0.01
    """Target KL of the adaptive schedule."""
    clip_param: float = 0.2
    """PPO ratio clip."""
    entropy_coef: float = 0.001
    """Entropy bonus. BeyondMimic's 0.005 doubled the action std (0.15 → 0.31) within 540
    iterations of the CPU-budget run (measured), adding noise the robot cannot balance
    through; 0.001 keeps exploration from collapsing without inflating it."""
    value_loss_coef: float = 1.0
    """Value loss weight."""
    num_learning_epochs: int = 5
    """Epochs per update."""
    num_mini_batches: int = 4
    """Mini-batches per epoch."""
    gamma: float = 0.99
    """Discount."""
    lam: float = 0.95
    """GAE λ."""
    max_grad_norm: float = 1.0
    """Gradient clip."""
    actor_hidden: tuple[int, ...] = (512, 256, 128)
    """Actor MLP hidden sizes."""
    critic_hidden: tuple[int, ...] = (512, 256, 128)
    """Critic MLP hidden sizes."""
    activation: str = "elu"
    """Hidden activation."""
    init_std: float = 0.15
    """Initial action standard deviation (normalised action units). BeyondMimic starts at 1.0
    from a random actor with 4096 environments; here the actor starts from the open-loop
    replay (``reference_skip``) and a small noise explores around it without knocking the robot
    over at once (measured on the CPU budget: 1.0 and 0.5 learn slower than 0.3 and 0.15)."""
    obs_normalization: bool = True
    """Running mean/std normalisation of the observations."""
    reference_skip: bool = True
    """Actor = MLP + the fixed open-loop replay action ``(q̂_{t+1} − q_nominal) / scale`` read
    from the goal observation (``lla_tasks.sim.actor``); the action is still the paper's
    residual around the nominal pose. Off: a plain MLP (then use the warm start)."""

    def __post_init__(self) -> None:
        _check_positive(learning_rate=self.learning_rate, desired_kl=self.desired_kl,
                        clip_param=self.clip_param, init_std=self.init_std)
        if not 0 < self.gamma <= 1 or not 0 <= self.lam <= 1:
            raise ValueError("`gamma` must be in (0, 1] and `lam` in [0, 1]")
        if self.num_learning_epochs < 1 or self.num_mini_batches < 1:
            raise ValueError("`num_learning_epochs` and `num_mini_batches` must be >= 1")
        if not self.actor_hidden or not self.critic_hidden:
            raise ValueError("`actor_hidden` and `critic_hidden` need at least one layer")


@dataclass(frozen=True)
class SamplingConfig:
    """Adaptive sampling of reset states: ~1 s bins over all clips, weighted by failures."""

    enabled: bool = True
    """Off: uniform over bins."""
    bin_seconds: float = 1.0
    """Bin length (s)."""
    uniform_ratio: float = 0.1
    """Share of the sampling probability spread uniformly over bins."""
    ema_decay: float = 0.9
    """Per-iteration decay of the failure statistics."""

    def __post_init__(self) -> None:
        _check_positive(bin_seconds=self.bin_seconds)
        if not 0 <= self.uniform_ratio <= 1:
            raise ValueError("`uniform_ratio` must be in the range [0, 1]")
        if not 0 <= self.ema_decay < 1:
            raise ValueError("`ema_decay` must be in the range [0, 1)")


@dataclass(frozen=True)
class TeacherConfig:
    """The ``teacher`` block: PPO tracking policy on retargeted clips."""

    robot: str = "unitree_g1"
    """Robot name; reads ``<retarget_dir>/<robot>/`` and writes ``<out_dir>/<robot>/``."""
    retarget_dir: str = "data/retarget"
    """Retarget stage output root (``<robot>/qpos/<clip_id>.npy`` at 50 Hz)."""
    out_dir: str = "models/teacher"
    """Output root: checkpoints, curves, resolved config."""
    clips: tuple[str, ...] = ()
    """Clip ids to train on (empty: every retargeted clip, up to ``max_clips``)."""
    max_clips: int = 0
    """Cap on the number of clips (0: no cap), taken in sorted id order."""
    sim: SimConfig = field(default_factory=SimConfig)
    """Environment."""
    ppo: PPOConfig = field(default_factory=PPOConfig)
    """Algorithm."""
    sampling: SamplingConfig = field(default_factory=SamplingConfig)
    """Adaptive reset-state sampling."""
    num_envs: int = 64
    """Parallel environments."""
    workers: int = 1
    """Processes stepping the environments (1: in the training process)."""
    num_steps_per_env: int = 24
    """Rollout length per iteration."""
    iterations: int = 150
    """PPO iterations (the total, counting resumed ones)."""
    max_minutes: float = 0.0
    """Wall-clock budget of this call (0: none): training stops after the first iteration past
    it, with a checkpoint, as if ``iterations`` had been reached."""
    save_interval: int = 25
    """Checkpoint every this many iterations (and at the end)."""
    resume: bool = True
    """Continue from the newest checkpoint in the output folder when there is one."""
    device: Literal["cpu", "cuda", "auto"] = "cpu"
    """Torch device for PPO; auto = cuda when available."""
    torch_threads: int = 1
    """Torch CPU threads (the simulator uses the other cores)."""
    seed: int = 0
    """Seed of torch, the environments and the sampler."""
    eval_threshold_mm: float = 100.0
    """MPJPE success threshold of the evaluation (the filter's default)."""
    eval_episodes: int = 16
    """Randomised evaluation episodes in total at the end (round-robin over the clips), besides
    one deterministic episode per clip; teacher and PD replay alike (0: no evaluation)."""
    warm_start_steps: int = 0
    """For a plain-MLP actor (``ppo.reference_skip: false``): before PPO, regress the actor's
    mean onto the open-loop PD-replay action ``(q̂_{t+1} − q_nominal) / scale`` on this many
    steps per environment of replay data (0: start from the random initialisation). The
    action stays the paper's residual around the nominal pose; the regression only gives PPO
    a policy that already moves the joints along the reference, so that it spends its samples
    on balance. Skipped on resume."""
    warm_start_epochs: int = 30
    """Passes over the warm-start data (Adam, lr 1e-3, mini-batches of 256)."""

    def __post_init__(self) -> None:
        if self.robot not in ROBOTS:
            raise ValueError(f"`robot` must be one of {list(ROBOTS)}, got {self.robot!r}")
        if self.sim.robot != self.robot:
            raise ValueError(f"`sim.robot` ({self.sim.robot!r}) must equal `robot` "
                             f"({self.robot!r})")
        for name in ("num_envs", "workers", "num_steps_per_env", "iterations", "save_interval",
                     "torch_threads"):
            if getattr(self, name) < 1:
                raise ValueError(f"`{name}` must be >= 1")
        if self.workers > self.num_envs:
            raise ValueError("`workers` must be <= `num_envs`")
        if min(self.max_clips, self.eval_episodes, self.warm_start_steps,
               self.warm_start_epochs, self.max_minutes) < 0:
            raise ValueError("`max_clips`, `eval_episodes`, `warm_start_*`, `max_minutes` must "
                             "be >= 0")
        _check_positive(eval_threshold_mm=self.eval_threshold_mm)


@dataclass(frozen=True)
class FilterConfig:
    """The ``filter`` block: deterministic teacher rollouts decide which clips are executable."""

    robot: str = "unitree_g1"
    """Robot name."""
    retarget_dir: str = "data/retarget"
    """Retarget stage output root."""
    teacher_dir: str = "models/teacher"
    """Teacher stage output root (``<robot>/policy.pt``)."""
    ingest_dir: str = "data/ingest"
    """Ingest output (clip texts for the rollout logs); optional."""
    out_dir: str = "data/filter"
    """Output root: ``<robot>/executable.parquet``, ``report.json``, ``rollouts/*.mcap``."""
    mpjpe_threshold_mm: float = 100.0
    """Success needs the root-relative MPJPE over the tracked bodies below this (mm)."""
    controller: Literal["teacher", "pd_replay"] = "teacher"
    """Who acts: the trained teacher, or open-loop PD replay of the reference (baseline)."""
    sim: SimConfig = field(default_factory=SimConfig)
    """Simulator of ``pd_replay`` rollouts; teacher rollouts use the config saved with the
    policy (what it was trained in)."""
    batch_size: int = 16
    """Clips rolled out side by side in one process."""
    workers: int = 1
    """Processes (each takes batches of clips)."""
    log_rollouts: int = 2
    """Write an MCAP rollout log for this many clips (the first ones, by id)."""
    seed: int = 0
    """Seed (rollouts are deterministic: no randomisation, frame-0 starts)."""

    def __post_init__(self) -> None:
        if self.robot not in ROBOTS:
            raise ValueError(f"`robot` must be one of {list(ROBOTS)}, got {self.robot!r}")
        _check_positive(mpjpe_threshold_mm=self.mpjpe_threshold_mm)
        if self.sim.robot != self.robot:
            raise ValueError(f"`sim.robot` ({self.sim.robot!r}) must equal `robot` "
                             f"({self.robot!r})")
        if self.batch_size < 1 or self.workers < 1 or self.log_rollouts < 0:
            raise ValueError("`batch_size`, `workers` must be >= 1 and `log_rollouts` >= 0")
