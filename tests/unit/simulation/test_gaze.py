"""Gaze geometry: the egocentric error against the training pairs' reference, the clamp; the eyes on the model (its
gyro, the VOR reading it, the joint range)."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from neckhead.biomech import names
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


def _gyro_adr(model: NeckModel) -> int:
    sensor = mujoco.mj_name2id(model.mj, mujoco.mjtObj.mjOBJ_SENSOR, names.HEAD_GYRO)
    assert sensor >= 0
    return int(model.mj.sensor_adr[sensor])


def test_the_skull_carries_a_gyro_reading_its_angular_velocity(neck72: NeckModel) -> None:
    m = neck72.mj
    sensor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, names.HEAD_GYRO)
    assert m.sensor_type[sensor] == mujoco.mjtSensor.mjSENS_GYRO
    assert m.site_bodyid[m.sensor_objid[sensor]] == neck72.head_body_id
    d = mujoco.MjData(m)
    d.qvel[neck72.neck_dofs[-3:]] = (0.0, 0.0, 1.5)  # the skull's own joint turning about its z
    mujoco.mj_forward(m, d)
    adr = _gyro_adr(neck72)
    assert d.sensordata[adr : adr + 3] == pytest.approx((0.0, 0.0, 1.5), abs=0.1)


def _eye_yaw_after(neck72: NeckModel, gyro_z_rad_s: float, true_qvel_z: float, steps: int = 100) -> float:
    """Eye yaw (deg) after `steps` ms with the head still in truth (or turning at true_qvel_z, as MuJoCo
    computes) and the gyro forced to read gyro_z_rad_s; the target straight ahead, far away."""
    m = neck72.mj
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    eyes = Eyes(neck72, step_s=0.001)
    target = eyes.eye_point(d) + np.array([1e4, 0.0, 0.0])
    eyes.aim_at(d, target)
    adr = _gyro_adr(neck72)
    d.qvel[neck72.neck_dofs[-3:]] = (0.0, 0.0, true_qvel_z)
    mujoco.mj_forward(m, d)
    for _ in range(steps):
        d.sensordata[adr : adr + 3] = (0.0, 0.0, gyro_z_rad_s)
        eyes.track(d, target)
    return math.degrees(float(d.qpos[eyes.eyes[0].yaw.qpos_adr]))


def test_the_vor_follows_the_gyro_not_the_true_head_motion(neck72: NeckModel) -> None:
    """The head is still but the gyro says it turns left at 1 rad/s: the eyes counter-rotate to the right (VOR,
    ~92 ms x 57°/s) although nothing moved; with the head really turning and the gyro reading zero, they do not."""
    fooled = _eye_yaw_after(neck72, gyro_z_rad_s=1.0, true_qvel_z=0.0)
    assert fooled == pytest.approx(-math.degrees(1.0) * (0.1 - 0.008), abs=0.5)
    blind = _eye_yaw_after(neck72, gyro_z_rad_s=0.0, true_qvel_z=1.0)
    assert abs(blind) < 0.05


def test_eyes_stop_at_their_joint_range(neck72: NeckModel) -> None:
    d = mujoco.MjData(neck72.mj)
    mujoco.mj_kinematics(neck72.mj, d)
    eyes = Eyes(neck72)
    eyes.aim_at(d, eyes.eye_point(d) + np.array([0.1, 1.0, 0.0]))  # 84 deg to the left
    assert eyes.oculomotor.yaw == pytest.approx(eyes.eyes[0].yaw.high_rad)  # the cyclopean eye at its limit
    yaws = [float(d.qpos[e.yaw.qpos_adr]) for e in eyes.eyes]
    assert all(y <= e.yaw.high_rad for y, e in zip(yaws, eyes.eyes, strict=True))
    assert max(yaws) == pytest.approx(eyes.eyes[0].yaw.high_rad)  # the far eye at its limit, the near one converging
