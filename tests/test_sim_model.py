"""The simulation model: PD recipe, armature, actuators, and what PD alone can hold."""

from __future__ import annotations

import copy
import math

import mujoco
import numpy as np
import pytest

from lla_tasks.sim.config import MOTOR_CLASSES, PDConfig, SimConfig
from lla_tasks.sim.model import build_sim_model


@pytest.fixture(scope="module")
def g1(menagerie_root):
    """The G1 at BeyondMimic's 10 Hz (our default is 20 Hz; the recipe is the same)."""
    return build_sim_model(SimConfig(pd=PDConfig(natural_frequency_hz=10.0)))


def _joint(sim, name: str) -> int:
    return sim.joint_names.index(name)


def test_pd_gains_follow_natural_frequency_recipe(g1) -> None:
    """Kp = J ω² and Kd = 2 ζ J ω with ω = 2π·10 Hz, ζ = 2, for a 7520-14 hip pitch."""
    j = _joint(g1, "left_hip_pitch_joint")
    arm = MOTOR_CLASSES["7520-14"].armature
    omega = 2 * math.pi * 10.0
    assert g1.kp[j] == pytest.approx(arm * omega**2)
    assert g1.kd[j] == pytest.approx(2 * 2.0 * arm * omega)
    assert g1.action_scale[j] == pytest.approx(0.25 * 88.0 / (arm * omega**2))


def test_armature_set_per_motor_class(g1) -> None:
    """Ankles carry twice the 5020 armature, wrists pitch the 4010's, in the compiled model."""
    m = g1.model
    ankle, wrist = _joint(g1, "right_ankle_roll_joint"), _joint(g1, "left_wrist_pitch_joint")
    assert m.dof_armature[g1.dof_adr[ankle]] == pytest.approx(2 * 0.003609725)
    assert m.dof_armature[g1.dof_adr[wrist]] == pytest.approx(0.00425)


def test_actuators_are_force_limited_position_servos(g1) -> None:
    """One position actuator per hinge: gain Kp, bias −Kp·q − Kd·q̇, force range ±effort."""
    m = g1.model
    assert m.nu == g1.num_joints == 29
    np.testing.assert_allclose(m.actuator_gainprm[:, 0], g1.kp)
    np.testing.assert_allclose(m.actuator_biasprm[:, 1], -g1.kp)
    np.testing.assert_allclose(m.actuator_biasprm[:, 2], -g1.kd)
    np.testing.assert_allclose(m.actuator_forcerange[:, 1], g1.effort_limit)


def test_pd_settles_to_gravity_sag_with_pinned_root(g1) -> None:
    """With the pelvis held in the air, each joint settles where Kp·(target − q) equals its
    gravity torque (static equilibrium of the PD servo)."""
    m = copy.deepcopy(g1.model)
    m.dof_armature[:6] = 1e9  # an immovable root: the free joint is effectively welded
    d = mujoco.MjData(m)
    d.qpos[:] = g1.nominal_qpos
    d.qpos[2] += 0.5  # feet off the floor
    d.ctrl[:] = g1.nominal_q
    for _ in range(800):  # 4 s: the slowest coupled mode settles within ~3 s
        mujoco.mj_step(m, d)
    mujoco.mj_forward(m, d)
    q = d.qpos[g1.qpos_adr]
    servo = g1.kp * (g1.nominal_q - q)
    gravity = d.qfrc_bias[g1.dof_adr]
    np.testing.assert_allclose(servo, gravity, atol=0.02 * np.abs(gravity).max())
    assert np.abs(d.qvel[g1.dof_adr]).max() < 1e-2


def test_stiff_pd_holds_nominal_stance_two_seconds(menagerie_root) -> None:
    """PD alone at a 30 Hz natural frequency keeps the G1 standing on the floor for 2 s."""
    sim = build_sim_model(SimConfig(pd=PDConfig(natural_frequency_hz=30.0, damping_ratio=1.0)))
    m, d = sim.model, mujoco.MjData(sim.model)
    d.qpos[:] = sim.nominal_qpos
    d.ctrl[:] = sim.nominal_q
    for _ in range(100):  # 100 control steps of 4 × 5 ms
        mujoco.mj_step(m, d, nstep=4)
    assert abs(d.qpos[2] - sim.nominal_qpos[2]) < 0.03
    assert np.abs(d.qpos[sim.qpos_adr] - sim.nominal_q).max() < 0.1


def test_recipe_pd_alone_cannot_balance(g1) -> None:
    """At the recipe's 10 Hz the ankles (2·28.5 N·m/rad) are softer than m·g·h, so the
    robot tips over within 2 s without a policy: balance is the teacher's job."""
    m, d = g1.model, mujoco.MjData(g1.model)
    d.qpos[:] = g1.nominal_qpos
    d.ctrl[:] = g1.nominal_q
    for _ in range(100):
        mujoco.mj_step(m, d, nstep=4)
    assert d.qpos[2] < g1.nominal_qpos[2] - 0.2


def test_booster_t1_builds_with_its_floor(menagerie_root) -> None:
    """The T1 compiles with one PD actuator per hinge (its own motors replaced) and a floor."""
    sim = build_sim_model(SimConfig(robot="booster_t1"))
    assert sim.model.nu == sim.num_joints == 21
    assert sim.model.geom(sim.floor_geom).name == "floor"
    assert sim.foot_geoms.any() and sim.contact_ok_geoms[sim.floor_geom]


def test_self_collisions_switch(menagerie_root) -> None:
    """Off (default): robot geoms pair with the floor only; on: robot–robot pairs exist too."""
    def pairs(sim):
        m = sim.model
        robot = [g for g in range(m.ngeom) if (m.geom_contype[g] or m.geom_conaffinity[g])
                 and g != sim.floor_geom]
        def collide(a, b):
            return bool(m.geom_contype[a] & m.geom_conaffinity[b]
                        or m.geom_contype[b] & m.geom_conaffinity[a])
        same = sum(collide(a, b) for i, a in enumerate(robot) for b in robot[i + 1:])
        floor = sum(collide(a, sim.floor_geom) for a in robot)
        return same, floor, len(robot)

    same, floor, n = pairs(build_sim_model(SimConfig()))
    assert same == 0 and floor == n > 0
    same_on, floor_on, _ = pairs(build_sim_model(SimConfig(self_collisions=True)))
    assert same_on > 0 and floor_on == n
