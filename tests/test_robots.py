"""Robot registry, model loading through mujoco_menagerie, and sole geometry."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from lla_tasks.errors import ConfigError, MissingAssetError
from lla_tasks.robots import (
    FootGeometry,
    get_robot,
    hinge_joint_names,
    load_robot_model,
    nominal_qpos,
    robot_names,
)

ROBOTS = ("unitree_g1", "booster_t1")


@pytest.fixture(scope="module")
def models(menagerie_root) -> dict[str, mujoco.MjModel]:
    return {name: load_robot_model(get_robot(name)) for name in ROBOTS}


def _floor_distance(model: mujoco.MjModel, data: mujoco.MjData, geo: FootGeometry) -> np.ndarray:
    """MuJoCo's signed distance from the floor plane to each foot's nearest collision geom."""
    floor = model.geom("floor").id
    out = []
    for bid in geo.body_ids:
        geoms = [
            g
            for g in range(model.ngeom)
            if model.geom_bodyid[g] == bid and (model.geom_contype[g] or model.geom_conaffinity[g])
        ]
        out.append(min(mujoco.mj_geomDistance(model, data, floor, g, 1.0, None) for g in geoms))
    return np.array(out)


def test_both_robots_are_registered() -> None:
    """The registry knows the G1 and the T1 by name."""
    assert set(ROBOTS) <= set(robot_names())


def test_unknown_robot_names_itself() -> None:
    """Asking for an unregistered robot raises MissingAssetError naming it."""
    with pytest.raises(MissingAssetError, match="no_such_robot"):
        get_robot("no_such_robot")


@pytest.mark.parametrize(
    "field, value, needle",
    [
        ("torso_body", "no_such_link", "no_such_link"),
        ("nominal_pose", (("no_such_joint", 0.1),), "no_such_joint"),
        ("model_name", "no_such_entry", "no_such_entry"),
    ],
)
def test_missing_asset_error_names_the_missing_thing(menagerie_root, field, value, needle) -> None:
    """A body, joint or model entry the spec names but the model lacks is named in the error."""
    spec = dataclasses.replace(get_robot("unitree_g1"), **{field: value})
    with pytest.raises(MissingAssetError, match=needle):
        load_robot_model(spec)


def test_spec_without_a_required_human_joint_is_rejected() -> None:
    """A body map lacking a required human joint fails when the spec is built."""
    spec = get_robot("unitree_g1")
    body_map = tuple(b for b in spec.body_map if b.human_joint != "left_elbow")
    key_bodies = tuple(b for b in spec.key_bodies if b != "left_elbow_link")
    with pytest.raises(ConfigError, match="left_elbow"):
        dataclasses.replace(spec, body_map=body_map, key_bodies=key_bodies)


@pytest.mark.parametrize("name", ROBOTS)
def test_spec_joint_order_matches_model(models, name) -> None:
    """The spec's joint_names are the model's hinges in qpos order; nq is 7 + joints."""
    spec = get_robot(name)
    assert tuple(hinge_joint_names(models[name])) == spec.joint_names
    assert models[name].nq == spec.nq


@pytest.mark.parametrize("name", ROBOTS)
def test_nominal_pose_soles_rest_on_the_floor(models, name) -> None:
    """At the nominal pose the geom-based lowest sole point is 0 and MuJoCo agrees."""
    model, spec = models[name], get_robot(name)
    data = mujoco.MjData(model)
    data.qpos[:] = nominal_qpos(model, spec)
    mujoco.mj_forward(model, data)
    geo = FootGeometry(model, spec.foot_bodies)
    np.testing.assert_allclose(geo.lowest_z(data), 0.0, atol=1e-9)
    np.testing.assert_allclose(_floor_distance(model, data, geo), 0.0, atol=1e-6)


@pytest.mark.parametrize("name", ROBOTS)
def test_lowest_point_matches_mujoco_in_random_poses(models, name) -> None:
    """For random joint angles and a tilted root, lowest sole z equals MuJoCo's floor distance."""
    model, spec = models[name], get_robot(name)
    rng = np.random.default_rng(0)
    geo = FootGeometry(model, spec.foot_bodies)
    data = mujoco.MjData(model)
    lo, hi = model.jnt_range[1:, 0], model.jnt_range[1:, 1]
    for _ in range(5):
        q = nominal_qpos(model, spec)
        q[7:] = rng.uniform(lo, hi)
        q[2] = 0.8
        axis = rng.normal(size=3)
        mujoco.mju_axisAngle2Quat(q[3:7], axis / np.linalg.norm(axis), 0.4)
        data.qpos[:] = q
        mujoco.mj_forward(model, data)
        np.testing.assert_allclose(geo.lowest_z(data), _floor_distance(model, data, geo), atol=1e-6)


def test_t1_feet_collide_through_boxes_not_meshes(models) -> None:
    """The T1 soles are the box geoms of its foot links (its meshes do not collide)."""
    model, spec = models["booster_t1"], get_robot("booster_t1")
    for body in spec.foot_bodies:
        bid = model.body(body).id
        kinds = {
            int(model.geom_type[g])
            for g in range(model.ngeom)
            if model.geom_bodyid[g] == bid and (model.geom_contype[g] or model.geom_conaffinity[g])
        }
        assert kinds == {int(mujoco.mjtGeom.mjGEOM_BOX)}
