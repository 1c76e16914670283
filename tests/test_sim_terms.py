"""Observation, reward and termination terms on hand-built batched states (analytic values)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from lla_tasks.sim.config import RewardConfig, TerminationConfig
from lla_tasks.sim.observations import KinematicState, proprioception, tracking_goal
from lla_tasks.sim.quat import quat_from_axis_angle, quat_mul
from lla_tasks.sim.rewards import (
    TERM_NAMES,
    body_pos_error,
    compute_rewards,
    exp_kernel,
    joint_limit_violation,
    relative_targets,
)
from lla_tasks.sim.terminations import REASONS, check_terminations, reason_names

K, NJ = 3, 4  # bodies: 0 = root, 1 = anchor, 2 = an end effector


def _state(yaw: float = 0.0, pitch: float = 0.0, offset=(0.0, 0.0, 0.0)) -> KinematicState:
    """One robot: root at 0.8 m, anchor 0.3 m above, a hand 0.5 m ahead, all rotated alike."""
    q = quat_from_axis_angle(np.array([0.0, 0.0, 1.0]), yaw)
    if pitch:
        q = quat_mul(q, quat_from_axis_angle(np.array([0.0, 1.0, 0.0]), pitch))
    pos = np.array([[0.0, 0.0, 0.8], [0.0, 0.0, 1.1], [0.5, 0.0, 1.0]]) + np.array(offset)
    return KinematicState(
        body_pos=pos[None].copy(), body_quat=np.tile(q, (1, K, 1)),
        body_lin_vel=np.zeros((1, K, 3)), body_ang_vel=np.zeros((1, K, 3)),
        joint_pos=np.zeros((1, NJ)), joint_vel=np.zeros((1, NJ)))


def _rewards(cfg: RewardConfig, robot: KinematicState, ref: KinematicState,
             failed: bool = False) -> dict[str, float]:
    _, terms = compute_rewards(cfg, robot, ref, 1, np.zeros((1, NJ)), np.zeros((1, NJ)),
                               np.tile([-1.0, 1.0], (NJ, 1)), np.zeros(1), np.array([failed]), 1.0,
                               action_unit=1.0)
    return dict(zip(TERM_NAMES, terms[0], strict=True))


def test_exp_kernel_is_one_at_zero_and_inverse_e_at_sigma() -> None:
    """exp(-ē²/σ²) is 1 at zero error and exp(−1) when the RMS error equals σ."""
    assert exp_kernel(np.array(0.0), 0.3) == 1.0
    assert exp_kernel(np.array(0.3**2), 0.3) == pytest.approx(np.exp(-1.0))


def test_tracking_terms_equal_weights_at_perfect_tracking() -> None:
    """When the robot is exactly on the reference each tracking term pays its full weight."""
    cfg = RewardConfig()
    terms = _rewards(cfg, _state(), _state())
    assert terms["anchor_pos"] == pytest.approx(cfg.anchor_pos_weight)
    assert terms["body_pos"] == pytest.approx(cfg.body_pos_weight)
    assert terms["body_ang_vel"] == pytest.approx(cfg.body_ang_vel_weight)
    assert terms["action_rate"] == 0.0 and terms["termination"] == 0.0


def test_anchor_offset_of_sigma_pays_inverse_e() -> None:
    """An anchor σ away from its reference scores weight · exp(−1) on anchor position."""
    cfg = RewardConfig()
    terms = _rewards(cfg, _state(offset=(cfg.anchor_pos_sigma, 0.0, 0.0)), _state())
    assert terms["anchor_pos"] == pytest.approx(cfg.anchor_pos_weight * np.exp(-1.0))


def test_relative_targets_follow_robot_heading_and_position() -> None:
    """A reference turned 90° and shifted 2 m re-anchors exactly onto an identical robot pose."""
    robot, ref = _state(), _state(yaw=np.pi / 2, offset=(2.0, 1.0, 0.0))
    ref.body_pos[0] = ref.body_pos[0, 1] + (ref.body_pos[0] - ref.body_pos[0, 1]) @ np.array(
        [[0, 1, 0], [-1, 0, 0], [0, 0, 1.0]])  # rotate the body layout by +90° about z
    pos, _ = relative_targets(robot, ref, anchor=1)
    assert body_pos_error(robot, pos)[0] == pytest.approx(0.0, abs=1e-12)


def test_joint_limit_violation_is_distance_beyond_soft_limits() -> None:
    """Angles 0.1 rad past the upper and 0.2 rad past the lower soft limit sum to 0.3."""
    soft = np.array([[-1.0, 1.0], [-1.0, 1.0]])
    assert joint_limit_violation(np.array([[1.1, -1.2]]), soft)[0] == pytest.approx(0.3)


def test_only_positive_clips_the_step_total_but_not_the_failure_penalty() -> None:
    """A large action-rate penalty clips the total to 0; a failure still costs its weight."""
    cfg = RewardConfig(action_rate_weight=-100.0)
    total, _ = compute_rewards(cfg, _state(), _state(), 1, np.ones((1, NJ)), np.zeros((1, NJ)),
                               np.tile([-1.0, 1.0], (NJ, 1)), np.zeros(1), np.array([True]), 1.0,
                               action_unit=1.0)
    assert total[0] == pytest.approx(cfg.termination_weight)


def test_action_rate_costs_the_same_joint_target_motion_at_any_pd_stiffness(
        menagerie_root) -> None:
    """One joint-target trajectory (rad) costs the same action-rate penalty under the 10 Hz
    and the 40 Hz PD recipe, although its normalised actions differ 16x; at 10 Hz (the
    reference) the penalty is BeyondMimic's -0.1 * |a_t - a_(t-1)|^2 * dt of those actions."""
    from lla_tasks.sim.config import PDConfig, SimConfig
    from lla_tasks.sim.model import build_sim_model
    from lla_tasks.sim.rewards import action_rate_unit_scale

    cfg = RewardConfig()
    dq = np.full((1, 29), 0.02)  # every joint target moves 0.02 rad in one control step
    costs = {}
    for hz in (10.0, 40.0):
        pd = PDConfig(natural_frequency_hz=hz)
        sim = build_sim_model(SimConfig(pd=pd))
        a0 = np.zeros((1, sim.num_joints))
        a1 = dq / sim.action_scale  # normalised actions of the moved targets
        _, terms = compute_rewards(cfg, _state(), _state(), 1, a1, a0,
                                   np.tile([-9.0, 9.0], (NJ, 1)), np.zeros(1),
                                   np.array([False]), 0.02, action_rate_unit_scale(cfg, pd))
        costs[hz] = dict(zip(TERM_NAMES, terms[0], strict=True))["action_rate"]
        if hz == 10.0:
            assert costs[hz] == pytest.approx(-0.1 * float(np.sum(a1 ** 2)) * 0.02)
    assert costs[40.0] == pytest.approx(costs[10.0], rel=1e-9)
    own_units = RewardConfig(action_rate_reference_hz=0.0)
    assert action_rate_unit_scale(own_units, PDConfig(natural_frequency_hz=40.0)) == 1.0
    assert action_rate_unit_scale(cfg, PDConfig(natural_frequency_hz=40.0)) == 1.0 / 16.0


def test_goal_is_identity_when_reference_equals_robot() -> None:
    """g_t has zero root offset and the identity 6-D rotation when reference equals robot."""
    goal = tracking_goal(_state(yaw=0.7), _state(yaw=0.7), root=0)
    np.testing.assert_allclose(goal[0, 2 * NJ:2 * NJ + 3], 0.0, atol=1e-12)
    np.testing.assert_allclose(goal[0, 2 * NJ + 3:], [1, 0, 0, 1, 0, 0], atol=1e-12)


def test_goal_offset_is_in_robot_frame() -> None:
    """A reference 1 m along world x, seen by a robot facing +y, is 1 m to its right (−y)."""
    goal = tracking_goal(_state(yaw=np.pi / 2), _state(yaw=np.pi / 2, offset=(1.0, 0, 0)), root=0)
    np.testing.assert_allclose(goal[0, 2 * NJ:2 * NJ + 3], [0.0, -1.0, 0.0], atol=1e-12)


def test_proprioception_velocities_in_root_frame() -> None:
    """World +x velocity of a robot facing +y reads as −y in s_t."""
    robot = _state(yaw=np.pi / 2)
    robot.body_lin_vel[0, 0] = [1.0, 0.0, 0.0]
    s = proprioception(robot, 0, np.zeros((1, NJ)))
    np.testing.assert_allclose(s[0, :3], [0.0, -1.0, 0.0], atol=1e-12)
    assert s.shape == (1, 6 + 3 * NJ)


def test_reference_tilted_ninety_degrees_terminates_on_orientation() -> None:
    """An upright robot against a reference whose anchor pitched 90° fails the orientation check."""
    cfg = TerminationConfig(anchor_height=0.0, end_effector_height=0.0, ground_contact=False)
    flags = check_terminations(cfg, _state(), _state(pitch=np.pi / 2), 1, np.array([2]),
                               np.zeros(1, bool), np.zeros((1, 7)), np.zeros((1, 6)))
    assert reason_names(flags[0]) == ["anchor_orientation"]


def test_matching_state_does_not_terminate() -> None:
    """A robot on its reference passes every check (flags 0)."""
    flags = check_terminations(TerminationConfig(), _state(), _state(), 1, np.array([2]),
                               np.zeros(1, bool), np.zeros((1, 7)), np.zeros((1, 6)))
    assert flags[0] == 0


def test_height_and_contact_checks_set_their_bits() -> None:
    """A 0.3 m anchor drop and a floor contact set the anchor-height and ground-contact bits."""
    cfg = dataclasses.replace(TerminationConfig(), anchor_orientation=0.0)
    flags = check_terminations(cfg, _state(offset=(0, 0, -0.3)), _state(), 1, np.array([2]),
                               np.ones(1, bool), np.zeros((1, 7)), np.zeros((1, 6)))
    assert flags[0] & REASONS["anchor_height"] and flags[0] & REASONS["ground_contact"]
