"""Gaze geometry: the egocentric error against the training pairs' reference, the clamp, and the kinematic eyes."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from neckhead.biomech.frames import angle_between, direction_angles
from neckhead.biomech.model import NeckModel
from neckhead.biomech.statics import StaticOptimizer
from neckhead.data.pairs import egocentric_error as pair_egocentric_error
from neckhead.data.pairs import forward_vectors
from neckhead.simulation.gaze import Eyes, clamp_error, egocentric_error


@pytest.mark.parametrize(
    ("yaw_i", "pitch_i", "yaw_j", "pitch_j"), [(0, 0, 20, 0), (30, -10, 10, 25), (-40, 35, -5, -30), (45, 45, -45, -45)]
)
def test_egocentric_error_of_a_posed_head_matches_the_training_pairs_reference(
    neck72: NeckModel, yaw_i: float, pitch_i: float, yaw_j: float, pitch_j: float
) -> None:
    """Pose the real head by IK at pose i (level shoulders); a far target along pose j's direction."""
    opt = StaticOptimizer(neck72)
    d = mujoco.MjData(neck72.mj)
    d.qpos[:] = opt.pose_qpos(math.radians(yaw_i), math.radians(pitch_i))
    mujoco.mj_kinematics(neck72.mj, d)
    eyes = Eyes(neck72)
    eye = eyes.eye_point(d)
    target = eye + 1e6 * forward_vectors(np.radians(yaw_j), np.radians(pitch_j))
    theta, phi = egocentric_error(eyes.head_frame(d), eye, target)
    ref_theta, ref_phi = pair_egocentric_error(
        np.radians(yaw_i), np.radians(pitch_i), np.radians(yaw_j), np.radians(pitch_j)
    )
    assert theta == pytest.approx(float(ref_theta), abs=1e-6)
    assert phi == pytest.approx(float(ref_phi), abs=1e-6)


def test_egocentric_error_is_zero_for_a_target_straight_ahead_of_the_neutral_head(neck72: NeckModel) -> None:
    d = mujoco.MjData(neck72.mj)
    mujoco.mj_kinematics(neck72.mj, d)
    eyes = Eyes(neck72)
    eye = eyes.eye_point(d)
    assert egocentric_error(eyes.head_frame(d), eye, eye + np.array([0.8, 0, 0])) == pytest.approx((0.0, 0.0))


def test_clamp_keeps_the_direction_and_bounds_the_norm() -> None:
    theta, phi = clamp_error(math.radians(30), math.radians(40), math.radians(10))
    assert math.hypot(theta, phi) == pytest.approx(math.radians(10))
    assert theta / phi == pytest.approx(30 / 40)
    assert clamp_error(0.01, -0.02, 1.0) == (0.01, -0.02)


def test_direction_angles_convention_is_yaw_left_pitch_up() -> None:
    assert direction_angles(np.array([1.0, 1.0, 0.0])) == pytest.approx((math.pi / 4, 0.0))
    assert direction_angles(np.array([1.0, 0.0, 1.0])) == pytest.approx((0.0, math.pi / 4))


def test_angle_between_is_exact_near_zero_and_pi() -> None:
    assert angle_between(np.array([1.0, 0, 0]), np.array([1.0, 1e-9, 0])) == pytest.approx(1e-9, rel=1e-6)
    assert angle_between(np.array([1.0, 0, 0]), np.array([-1.0, 1e-9, 0])) == pytest.approx(math.pi, abs=1e-8)


def test_eyes_fixate_a_target_within_their_range(neck72: NeckModel) -> None:
    d = mujoco.MjData(neck72.mj)
    mujoco.mj_kinematics(neck72.mj, d)
    eyes = Eyes(neck72)
    target = eyes.eye_point(d) + np.array([1.0, 0.3, -0.2])
    eyes.aim_at(d, target)
    mujoco.mj_kinematics(neck72.mj, d)
    assert math.degrees(eyes.gaze_error_rad(d, target)) < 1e-6


def test_saccade_is_speed_limited(neck72: NeckModel) -> None:
    d = mujoco.MjData(neck72.mj)
    mujoco.mj_kinematics(neck72.mj, d)
    eyes = Eyes(neck72, saccade_speed_deg_s=500.0, step_s=0.001)
    target = eyes.eye_point(d) + np.array([1.0, math.tan(math.radians(30)), 0.0])
    assert eyes.track(d, target)  # still moving after one step
    mujoco.mj_kinematics(neck72.mj, d)
    assert 29.0 < math.degrees(eyes.gaze_error_rad(d, target)) < 30.0
    for _ in range(80):
        eyes.track(d, target)
    mujoco.mj_kinematics(neck72.mj, d)
    assert math.degrees(eyes.gaze_error_rad(d, target)) < 1e-6


def test_eyes_stop_at_their_joint_range(neck72: NeckModel) -> None:
    d = mujoco.MjData(neck72.mj)
    mujoco.mj_kinematics(neck72.mj, d)
    eyes = Eyes(neck72)
    eyes.aim_at(d, eyes.eye_point(d) + np.array([0.1, 1.0, 0.0]))  # 84 deg to the left
    yaw = d.qpos[eyes.eyes[0].yaw.qpos_adr]
    assert yaw == pytest.approx(eyes.eyes[0].yaw.high_rad)
