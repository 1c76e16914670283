"""Property tests of the quaternion, matrix and 6D rotation maths."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from lla_tasks.motion import rotations as rot

_floats = st.floats(-1.0, 1.0, allow_nan=False, allow_infinity=False)
_vec3 = (
    st.lists(_floats, min_size=3, max_size=3)
    .map(np.array)
    .filter(lambda v: np.linalg.norm(v) > 0.1)
)
_quat = (
    st.lists(_floats, min_size=4, max_size=4)
    .map(np.array)
    .filter(lambda q: np.linalg.norm(q) > 0.1)
    .map(lambda q: q / np.linalg.norm(q))
)
_few = settings(max_examples=60, deadline=None)


def _same_rotation(q: np.ndarray, r: np.ndarray, atol: float = 1e-9) -> bool:
    """Unit quaternions q and r describe the same rotation (q = ±r)."""
    return bool(np.allclose(q, r, atol=atol) or np.allclose(q, -r, atol=atol))


@_few
@given(_quat, _quat, _quat)
def test_quat_mul_is_associative(q: np.ndarray, r: np.ndarray, s: np.ndarray) -> None:
    """(q r) s = q (r s)."""
    np.testing.assert_allclose(
        rot.quat_mul(rot.quat_mul(q, r), s), rot.quat_mul(q, rot.quat_mul(r, s)), atol=1e-12
    )


@_few
@given(_quat)
def test_identity_is_neutral(q: np.ndarray) -> None:
    """1 q = q 1 = q."""
    one = rot.quat_identity()
    np.testing.assert_allclose(rot.quat_mul(one, q), q, atol=1e-15)
    np.testing.assert_allclose(rot.quat_mul(q, one), q, atol=1e-15)


@_few
@given(
    st.lists(_floats, min_size=4, max_size=4)
    .map(np.array)
    .filter(lambda q: np.linalg.norm(q) > 0.1)
)
def test_inverse_gives_identity(q: np.ndarray) -> None:
    """q q⁻¹ = q⁻¹ q = 1, also for quaternions that are not unit length."""
    np.testing.assert_allclose(rot.quat_mul(q, rot.quat_inv(q)), rot.quat_identity(), atol=1e-12)
    np.testing.assert_allclose(rot.quat_mul(rot.quat_inv(q), q), rot.quat_identity(), atol=1e-12)


@_few
@given(_quat, _quat, _vec3)
def test_rotate_composes_like_mul(q: np.ndarray, r: np.ndarray, v: np.ndarray) -> None:
    """Rotating by q r is rotating by r and then by q."""
    np.testing.assert_allclose(
        rot.quat_rotate(rot.quat_mul(q, r), v),
        rot.quat_rotate(q, rot.quat_rotate(r, v)),
        atol=1e-12,
    )


@_few
@given(_quat, _vec3, _vec3)
def test_rotate_preserves_lengths_and_angles(q: np.ndarray, u: np.ndarray, v: np.ndarray) -> None:
    """A rotation keeps dot products (so norms and angles) and handedness."""
    qu, qv = rot.quat_rotate(q, u), rot.quat_rotate(q, v)
    np.testing.assert_allclose(qu @ qv, u @ v, atol=1e-12)
    np.testing.assert_allclose(np.cross(qu, qv), rot.quat_rotate(q, np.cross(u, v)), atol=1e-12)


@_few
@given(_quat, _vec3)
def test_matrix_acts_like_quaternion(q: np.ndarray, v: np.ndarray) -> None:
    """quat_to_matrix(q) @ v equals quat_rotate(q, v) and the matrix is a proper rotation."""
    m = rot.quat_to_matrix(q)
    np.testing.assert_allclose(m @ v, rot.quat_rotate(q, v), atol=1e-12)
    np.testing.assert_allclose(m @ m.T, np.eye(3), atol=1e-12)
    assert np.isclose(np.linalg.det(m), 1.0)


@_few
@given(_quat)
def test_matrix_to_quat_round_trip(q: np.ndarray) -> None:
    """matrix_to_quat(quat_to_matrix(q)) = ±q, with w >= 0."""
    back = rot.matrix_to_quat(rot.quat_to_matrix(q))
    assert back[0] >= 0
    assert _same_rotation(back, q)


def test_matrix_to_quat_handles_half_turns() -> None:
    """Half turns (w = 0), where the naive trace formula breaks down, convert correctly."""
    for axis in np.eye(3):
        q = rot.quat_from_axis_angle(axis, np.pi)
        assert _same_rotation(rot.matrix_to_quat(rot.quat_to_matrix(q)), q)


@_few
@given(_quat)
def test_rot6d_round_trip(q: np.ndarray) -> None:
    """A rotation's 6D vector maps back to the same matrix and quaternion."""
    m = rot.quat_to_matrix(q)
    d6 = rot.matrix_to_rot6d(m)
    np.testing.assert_allclose(d6, np.concatenate((m[:, 0], m[:, 1])), atol=0)
    np.testing.assert_allclose(rot.rot6d_to_matrix(d6), m, atol=1e-12)
    assert _same_rotation(rot.rot6d_to_quat(rot.quat_to_rot6d(q)), q)


@_few
@given(
    st.lists(_floats, min_size=6, max_size=6)
    .map(np.array)
    .filter(lambda d: np.linalg.norm(np.cross(d[:3], d[3:])) > 0.05)
)
def test_rot6d_to_matrix_gives_a_rotation_for_any_input(d6: np.ndarray) -> None:
    """Gram-Schmidt turns any non-degenerate 6D vector into a proper rotation matrix."""
    m = rot.rot6d_to_matrix(d6)
    np.testing.assert_allclose(m @ m.T, np.eye(3), atol=1e-12)
    assert np.isclose(np.linalg.det(m), 1.0)
    np.testing.assert_allclose(m[:, 0], d6[:3] / np.linalg.norm(d6[:3]), atol=1e-12)


@_few
@given(_vec3, st.floats(-10.0, 10.0))
def test_axis_angle_rotates_about_the_axis(axis: np.ndarray, angle: float) -> None:
    """The axis is fixed and a perpendicular vector turns by the angle, right-handed."""
    q = rot.quat_from_axis_angle(axis, angle)
    n = axis / np.linalg.norm(axis)
    np.testing.assert_allclose(rot.quat_rotate(q, axis), axis, atol=1e-12)
    perp = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    perp /= np.linalg.norm(perp)
    expected = np.cos(angle) * perp + np.sin(angle) * np.cross(n, perp)
    np.testing.assert_allclose(rot.quat_rotate(q, perp), expected, atol=1e-12)


def test_axis_angle_z_quarter_turn_maps_x_to_y() -> None:
    """A +90° turn about z takes x to y (right-hand rule, w-first layout)."""
    q = rot.quat_from_axis_angle([0.0, 0.0, 1.0], np.pi / 2)
    np.testing.assert_allclose(q, [np.sqrt(0.5), 0.0, 0.0, np.sqrt(0.5)], atol=1e-15)
    np.testing.assert_allclose(rot.quat_rotate(q, [1.0, 0.0, 0.0]), [0.0, 1.0, 0.0], atol=1e-15)


@_few
@given(_vec3, _vec3)
def test_quat_between_maps_u_onto_v(u: np.ndarray, v: np.ndarray) -> None:
    """quat_between(u, v) turns u's direction onto v's, with w >= 0."""
    q = rot.quat_between(u, v)
    assert q[0] >= 0
    np.testing.assert_allclose(np.linalg.norm(q), 1.0, atol=1e-12)
    np.testing.assert_allclose(
        rot.quat_rotate(q, u) / np.linalg.norm(u), v / np.linalg.norm(v), atol=1e-9
    )


@_few
@given(_vec3)
def test_quat_between_opposite_directions_is_a_half_turn(u: np.ndarray) -> None:
    """Exactly opposite directions give a finite half turn that still maps u onto -u."""
    q = rot.quat_between(u, -2.0 * u)
    assert np.all(np.isfinite(q))
    np.testing.assert_allclose(rot.quat_rotate(q, u), -u, atol=1e-12)


def test_quat_between_broadcasts_mixed_cases() -> None:
    """A batch mixing ordinary, equal and opposite pairs is handled per row."""
    u = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
    v = np.array([[0.0, 1.0, 0.0], [0.0, 3.0, 0.0], [0.0, 0.0, -1.0]])
    q = rot.quat_between(u, v)
    assert q.shape == (3, 4)
    np.testing.assert_allclose(q[1], [1.0, 0.0, 0.0, 0.0], atol=1e-15)
    out = rot.quat_rotate(q, u)
    np.testing.assert_allclose(out, v / np.linalg.norm(v, axis=-1, keepdims=True), atol=1e-12)


def test_quat_fix_makes_sequences_sign_continuous() -> None:
    """After quat_fix consecutive quaternions have non-negative dot products, same rotations."""
    rng = np.random.default_rng(0)
    angles = np.linspace(0.0, 6.0, 50)
    q = rot.quat_from_axis_angle(np.array([[0.0, 1.0, 0.0], [1.0, 1.0, 0.0]]), angles[:, None])
    flipped = q * rng.choice([-1.0, 1.0], size=(50, 2, 1))  # (T, 2, 4) random signs
    fixed = rot.quat_fix(flipped)
    assert np.all(np.sum(fixed[1:] * fixed[:-1], axis=-1) >= 0)
    np.testing.assert_array_equal(fixed[0], flipped[0])
    np.testing.assert_allclose(np.abs(np.sum(fixed * q, axis=-1)), 1.0, atol=1e-12)


def test_quat_yaw_is_the_heading_under_pitch_and_roll() -> None:
    """Heading θ then a pitch and a roll (body frame) keep yaw θ; batched, in (−π, π]."""
    yaws = np.array([0.0, 0.7, -2.5, np.pi])
    axes = np.eye(3)
    heading = rot.quat_from_axis_angle(np.broadcast_to(axes[2], (4, 3)), yaws)
    pitch, roll = rot.quat_from_axis_angle(axes[1], 0.3), rot.quat_from_axis_angle(axes[0], -0.4)
    tilt = rot.quat_mul(pitch, roll)
    got = rot.quat_yaw(rot.quat_mul(heading, np.broadcast_to(tilt, (4, 4))))
    assert got.shape == (4,)
    assert np.allclose(np.angle(np.exp(1j * (got - yaws))), 0.0, atol=1e-12)
    assert np.all((got > -np.pi) & (got <= np.pi))
