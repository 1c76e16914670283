"""Foot sole geometry: the lowest point of each foot from its collision geoms, and batched FK.

"Lowest point" of a foot is the lowest world-frame point of the collision geoms attached to the
foot body and its descendants (the soles; not the ankle joint). Each geom is reduced once to
support points in the foot body's frame plus a radius: capsule → its two segment end points
with the capsule radius, sphere → centre with radius, box → 8 corners, cylinder → 2 × 16 rim
points, ellipsoid → 26 surface points (approximate), mesh → its vertices. The lowest z of a
foot with body rotation ``R`` and position ``p`` is then ``p_z + min_i (R s_i)_z - r_i``, exact for
capsules, spheres, boxes and meshes.

World frame: Z-up, metres.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

__all__ = ["FootGeometry", "body_poses"]


def _geom_support(model: mujoco.MjModel, g: int) -> tuple[np.ndarray, np.ndarray]:
    """Support points ``(P, 3)`` in the geom frame and radii ``(P,)`` of geom ``g``."""
    gtype = model.geom_type[g]
    size = model.geom_size[g]
    t = mujoco.mjtGeom
    if gtype == t.mjGEOM_SPHERE:
        return np.zeros((1, 3)), np.full(1, size[0])
    if gtype == t.mjGEOM_CAPSULE:
        return np.array([[0, 0, -size[1]], [0, 0, size[1]]], float), np.full(2, size[0])
    if gtype == t.mjGEOM_BOX:
        signs = np.array(
            [[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float
        )
        return signs * size[:3], np.zeros(8)
    if gtype == t.mjGEOM_CYLINDER:
        ang = np.linspace(0, 2 * np.pi, 16, endpoint=False)
        rim = np.stack([size[0] * np.cos(ang), size[0] * np.sin(ang), np.zeros(16)], axis=1)
        pts = np.concatenate([rim + [0, 0, -size[1]], rim + [0, 0, size[1]]])
        return pts, np.zeros(len(pts))
    if gtype == t.mjGEOM_ELLIPSOID:
        dirs = np.array(
            [
                [a, b, c]
                for a in (-1, 0, 1)
                for b in (-1, 0, 1)
                for c in (-1, 0, 1)
                if (a, b, c) != (0, 0, 0)
            ],
            float,
        )
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        return dirs * size[:3], np.zeros(len(dirs))
    if gtype == t.mjGEOM_MESH:
        m = model.geom_dataid[g]
        start, n = model.mesh_vertadr[m], model.mesh_vertnum[m]
        return model.mesh_vert[start : start + n].astype(np.float64), np.zeros(n)
    raise ValueError(f"geom {model.geom(g).name!r}: unsupported sole geom type {gtype}")


def _descendants(model: mujoco.MjModel, body: int) -> list[int]:
    out = [body]
    for b in range(body + 1, model.nbody):
        if model.body_parentid[b] in out:
            out.append(b)
    return out


class FootGeometry:
    """Sole support points of the feet, for the lowest point of each foot from body poses.

    Args:
        model: Compiled robot model.
        foot_bodies: Names of the foot bodies (e.g. left, right).

    Raises:
        ValueError: a foot has no collision geom.
    """

    def __init__(self, model: mujoco.MjModel, foot_bodies: Sequence[str]) -> None:
        self.body_ids = np.array([model.body(b).id for b in foot_bodies])
        self.points: list[np.ndarray] = []  # per foot (P, 3) in the foot body frame
        self.radii: list[np.ndarray] = []  # per foot (P,)
        for name, bid in zip(foot_bodies, self.body_ids, strict=True):
            pts, rad = self._foot_support(model, int(bid))
            if not pts:
                raise ValueError(f"foot body {name!r} has no collision geoms")
            self.points.append(np.concatenate(pts))
            self.radii.append(np.concatenate(rad))

    @staticmethod
    def _foot_support(model: mujoco.MjModel, bid: int) -> tuple[list, list]:
        data = mujoco.MjData(model)
        mujoco.mj_kinematics(model, data)
        rb, pb = data.xmat[bid].reshape(3, 3), data.xpos[bid]
        pts, rad = [], []
        for body in _descendants(model, bid):
            for g in range(
                model.body_geomadr[body], model.body_geomadr[body] + model.body_geomnum[body]
            ):
                collides = model.geom_contype[g] != 0 or model.geom_conaffinity[g] != 0
                if not collides or model.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE:
                    continue
                local, r = _geom_support(model, g)
                rg, pg = data.geom_xmat[g].reshape(3, 3), data.geom_xpos[g]
                world = local @ rg.T + pg  # (P, 3)
                pts.append((world - pb) @ rb)  # into the foot body frame
                rad.append(r)
        return pts, rad

    def lowest_offsets(self, rot: np.ndarray) -> np.ndarray:
        """Lowest sole point relative to the foot body origin, given foot orientations.

        Args:
            rot: ``(..., F, 3, 3)`` world rotation of each foot body (F feet, in order).

        Returns:
            ``(..., F)`` z of the lowest sole point minus z of the foot body origin (metres).
        """
        out = []
        for k, (pts, rad) in enumerate(zip(self.points, self.radii, strict=True)):
            z = np.einsum("...j,pj->...p", rot[..., k, 2, :], pts) - rad  # (..., P)
            out.append(z.min(axis=-1))
        return np.stack(out, axis=-1)

    def lowest_z(self, data: mujoco.MjData) -> np.ndarray:
        """``(F,)`` world z of each foot's lowest sole point for a data after kinematics."""
        rot = data.xmat[self.body_ids].reshape(-1, 3, 3)
        return data.xpos[self.body_ids, 2] + self.lowest_offsets(rot)

    def lowest_z_batch(self, pos: np.ndarray, rot: np.ndarray) -> np.ndarray:
        """``(T, F)`` lowest sole z of feet at ``pos (T, F, 3)`` with rotations ``(T, F, 3, 3)``."""
        return pos[..., 2] + self.lowest_offsets(rot)


def body_poses(
    model: mujoco.MjModel, qpos: np.ndarray, body_ids: Sequence[int] | np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """World poses of some bodies along a trajectory (forward kinematics per frame).

    Args:
        model: Compiled model.
        qpos: ``(T, nq)`` configurations.
        body_ids: ``(B,)`` body ids.

    Returns:
        ``(T, B, 3)`` positions (m) and ``(T, B, 3, 3)`` rotation matrices, world frame.
    """
    ids = np.asarray(body_ids, dtype=int)
    data = mujoco.MjData(model)
    pos = np.empty((len(qpos), len(ids), 3))
    rot = np.empty((len(qpos), len(ids), 3, 3))
    for t, q in enumerate(qpos):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        pos[t] = data.xpos[ids]
        rot[t] = data.xmat[ids].reshape(-1, 3, 3)
    return pos, rot
