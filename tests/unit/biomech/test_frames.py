"""The frame conventions: properties over the whole valid domain (hypothesis), and the signs of the conventions."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from neckhead.biomech import frames

PROPERTY = settings(deadline=None, database=None)
"""No deadline (the CPUs are shared), no example database written into the checkout."""
YAW = st.floats(-math.pi, math.pi)
PITCH = st.floats(-math.pi / 2 + 1e-6, math.pi / 2 - 1e-6)
"""Pitch strictly inside ±90°, where (yaw, pitch) of a direction is unique."""
TILT = st.floats(-math.pi, math.pi)
COORD = st.floats(-10.0, 10.0, allow_subnormal=False)
VECTOR = arrays(np.float64, 3, elements=COORD).filter(lambda v: np.linalg.norm(v) > 1e-3)
VECTORS = arrays(np.float64, (5, 3), elements=COORD).filter(lambda v: bool(np.all(np.linalg.norm(v, axis=1) > 1e-3)))
"""Rows of non-zero vectors (the angle to a zero vector is undefined: ±0 signs decide it)."""


def _mujoco_product(q1: np.ndarray, q2: np.ndarray) -> np.ndarray:
    out = np.zeros(4)
    mujoco.mju_mulQuat(out, q1, q2)
    return out


def _matrix(quat: np.ndarray) -> np.ndarray:
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, quat)
    return mat.reshape(3, 3)


@PROPERTY
@given(YAW, PITCH)
def test_direction_is_a_unit_vector(yaw: float, pitch: float) -> None:
    assert np.linalg.norm(frames.direction(yaw, pitch)) == pytest.approx(1.0, abs=1e-15)


@PROPERTY
@given(YAW, PITCH)
def test_angles_to_direction_to_angles_round_trips_inside_90_deg_of_pitch(yaw: float, pitch: float) -> None:
    back_yaw, back_pitch = frames.direction_angles(frames.direction(yaw, pitch))
    assert back_pitch == pytest.approx(pitch, abs=1e-9)
    assert math.remainder(back_yaw - yaw, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)  # ±π is one direction


@PROPERTY
@given(VECTOR, st.floats(1e-3, 1e3))
def test_direction_angles_do_not_depend_on_the_vector_length(v: np.ndarray, scale: float) -> None:
    assert frames.direction_angles(scale * v) == pytest.approx(frames.direction_angles(v), abs=1e-12)


@PROPERTY
@given(VECTOR)
def test_direction_to_angles_to_direction_round_trips_for_any_vector(v: np.ndarray) -> None:
    unit = v / np.linalg.norm(v)
    np.testing.assert_allclose(frames.direction(*frames.direction_angles(v)), unit, atol=1e-12)


@PROPERTY
@given(arrays(np.float64, 6, elements=YAW), arrays(np.float64, 6, elements=PITCH))
def test_vectorized_directions_match_the_scalar_direction(yaw: np.ndarray, pitch: np.ndarray) -> None:
    expected = np.array([frames.direction(float(a), float(b)) for a, b in zip(yaw, pitch, strict=True)])
    np.testing.assert_allclose(frames.directions(yaw, pitch), expected, atol=1e-15)


@PROPERTY
@given(VECTORS)
def test_vectorized_direction_angles_match_the_scalar_ones(v: np.ndarray) -> None:
    yaw, pitch = frames.directions_angles(v)
    expected = np.array([frames.direction_angles(row) for row in v])
    np.testing.assert_allclose(np.column_stack([yaw, pitch]), expected, atol=1e-14)


def test_positive_yaw_turns_left_and_positive_pitch_turns_up() -> None:
    assert frames.direction(0.1, 0.0)[1] > 0.0
    assert frames.direction(0.0, 0.1)[2] > 0.0
    assert frames.direction_angles(np.array([1.0, 1.0, 0.0])) == pytest.approx((math.pi / 4, 0.0))
    assert frames.direction_angles(np.array([1.0, 0.0, 1.0])) == pytest.approx((0.0, math.pi / 4))


@PROPERTY
@given(VECTOR, VECTOR)
def test_angle_between_is_symmetric(a: np.ndarray, b: np.ndarray) -> None:
    assert frames.angle_between(a, b) == frames.angle_between(b, a)


@PROPERTY
@given(VECTOR, VECTOR)
def test_angle_between_lies_in_zero_to_pi(a: np.ndarray, b: np.ndarray) -> None:
    assert 0.0 <= frames.angle_between(a, b) <= math.pi


@PROPERTY
@given(VECTOR, st.floats(1e-3, 1e3))
def test_angle_between_a_direction_and_itself_is_zero(v: np.ndarray, scale: float) -> None:
    assert frames.angle_between(v, scale * v) == pytest.approx(0.0, abs=1e-7)


@PROPERTY
@given(YAW, YAW)
def test_angle_between_two_level_directions_is_their_yaw_difference(yaw_a: float, yaw_b: float) -> None:
    expected = abs(math.remainder(yaw_a - yaw_b, 2 * math.pi))
    assert frames.angle_between(frames.direction(yaw_a, 0.0), frames.direction(yaw_b, 0.0)) == pytest.approx(
        expected, abs=1e-9
    )


@PROPERTY
@given(st.floats(1e-12, 1e-3))
def test_angle_between_is_exact_for_nearly_parallel_and_nearly_opposite_vectors(angle: float) -> None:
    ahead, turned = np.array([1.0, 0.0, 0.0]), frames.direction(angle, 0.0)
    assert frames.angle_between(ahead, turned) == pytest.approx(angle, rel=1e-9)
    assert frames.angle_between(-ahead, turned) == pytest.approx(math.pi - angle, rel=1e-12)


@PROPERTY
@given(VECTORS, VECTORS)
def test_vectorized_angles_between_match_the_scalar_angle_between(a: np.ndarray, b: np.ndarray) -> None:
    expected = np.array([frames.angle_between(u, v) for u, v in zip(a, b, strict=True)])
    np.testing.assert_allclose(frames.angles_between(a, b), expected, atol=1e-12)


@PROPERTY
@given(TILT, TILT)
def test_base_rotation_is_orthonormal_with_determinant_one(pitch: float, roll: float) -> None:
    rot = frames.base_rotation(pitch, roll)
    np.testing.assert_allclose(rot.T @ rot, np.eye(3), atol=1e-14)
    assert np.linalg.det(rot) == pytest.approx(1.0, abs=1e-14)


@PROPERTY
@given(TILT, TILT)
def test_base_rotation_is_the_matrix_of_the_base_quaternion(pitch: float, roll: float) -> None:
    np.testing.assert_allclose(frames.base_rotation(pitch, roll), _matrix(frames.base_quat(pitch, roll)), atol=1e-14)


@PROPERTY
@given(TILT, TILT)
def test_base_quat_is_the_product_of_the_pitch_and_roll_quaternions(pitch: float, roll: float) -> None:
    qp = np.array([math.cos(pitch / 2), 0.0, math.sin(pitch / 2), 0.0])
    qr = np.array([math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0])
    assert np.array_equal(frames.base_quat(pitch, roll), _mujoco_product(qp, qr))


@PROPERTY
@given(arrays(np.float64, 4, elements=TILT), arrays(np.float64, 4, elements=TILT))
def test_vectorized_base_rotations_match_the_scalar_base_rotation(pitch: np.ndarray, roll: np.ndarray) -> None:
    expected = np.array([frames.base_rotation(float(p), float(r)) for p, r in zip(pitch, roll, strict=True)])
    np.testing.assert_allclose(frames.base_rotations(pitch, roll), expected, atol=1e-15)


def test_positive_base_pitch_tips_the_top_forward_and_positive_roll_raises_the_left_shoulder() -> None:
    assert (frames.base_rotation(0.3, 0.0) @ np.array([0.0, 0.0, 1.0]))[0] > 0.0
    assert (frames.base_rotation(0.0, 0.3) @ np.array([0.0, 1.0, 0.0]))[2] > 0.0


@PROPERTY
@given(VECTORS, arrays(np.float64, 5, elements=TILT), arrays(np.float64, 5, elements=TILT))
def test_world_to_base_then_base_to_world_is_the_identity(v: np.ndarray, pitch: np.ndarray, roll: np.ndarray) -> None:
    np.testing.assert_allclose(frames.base_to_world(frames.world_to_base(v, pitch, roll), pitch, roll), v, atol=1e-12)


@PROPERTY
@given(VECTORS, arrays(np.float64, 5, elements=TILT), arrays(np.float64, 5, elements=TILT))
def test_world_to_base_applies_the_transposed_base_rotation(v: np.ndarray, pitch: np.ndarray, roll: np.ndarray) -> None:
    expected = np.einsum("kji,kj->ki", frames.base_rotations(pitch, roll), v)
    np.testing.assert_allclose(frames.world_to_base(v, pitch, roll), expected, atol=1e-12)


@PROPERTY
@given(YAW, PITCH)
def test_head_quat_is_the_product_of_the_yaw_and_the_negative_pitch_quaternions(yaw: float, pitch: float) -> None:
    qz = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
    qy = np.array([math.cos(-pitch / 2), 0.0, math.sin(-pitch / 2), 0.0])
    assert np.array_equal(frames.head_quat(yaw, pitch), _mujoco_product(qz, qy))


@PROPERTY
@given(YAW, PITCH)
def test_head_quat_turns_the_forward_axis_to_the_direction_of_its_angles(yaw: float, pitch: float) -> None:
    forward = _matrix(frames.head_quat(yaw, pitch))[:, 0]
    np.testing.assert_allclose(forward, frames.direction(yaw, pitch), atol=1e-14)


@PROPERTY
@given(YAW, PITCH)
def test_quat_angle_of_an_orientation_with_itself_is_zero_whatever_its_sign(yaw: float, pitch: float) -> None:
    q = frames.head_quat(yaw, pitch)
    assert frames.quat_angle(q, q) == pytest.approx(0.0, abs=1e-7)
    assert frames.quat_angle(q, -q) == pytest.approx(0.0, abs=1e-7)


@PROPERTY
@given(YAW)
def test_rotation_angle_of_a_pure_yaw_is_its_magnitude(yaw: float) -> None:
    assert frames.rotation_angle(frames.head_quat(yaw, 0.0)) == pytest.approx(abs(yaw), abs=1e-7)
