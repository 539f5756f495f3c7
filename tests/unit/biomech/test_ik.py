"""Inverse kinematics: the split IK of anatomy models and the numeric IK of any model."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from neckhead.biomech import names
from neckhead.biomech.anatomy import Anatomy
from neckhead.biomech.frames import direction_angles, head_quat
from neckhead.biomech.ik import NumericIK, PoseRangeError
from neckhead.biomech.model import NeckModel
from neckhead.biomech.split_ik import SplitIK

GRID_YAW_DEG = (-70.0, -50.0, -20.0, 0.0, 20.0, 50.0, 70.0)
GRID_PITCH_DEG = (-60.0, -50.0, -20.0, 0.0, 20.0, 50.0, 59.0, 60.0)
SMALL_TARGETS_DEG = ((5.0, 0.0), (-5.0, 0.0), (0.0, 5.0), (0.0, -5.0), (5.0, -5.0))


def _rotation_angle(q1: np.ndarray, q2: np.ndarray) -> float:
    """Angle (rad) of q1^-1 q2, accurate near zero (unlike acos of the dot product)."""
    inv = np.zeros(4)
    rel = np.zeros(4)
    mujoco.mju_negQuat(inv, q1)
    mujoco.mju_mulQuat(rel, inv, q2)
    return 2.0 * math.atan2(float(np.linalg.norm(rel[1:])), abs(float(rel[0])))


def _relative_to_base(model: NeckModel, data: mujoco.MjData) -> np.ndarray:
    inv = np.zeros(4)
    out = np.zeros(4)
    mujoco.mju_negQuat(inv, data.xquat[model.base_body_id])
    mujoco.mju_mulQuat(out, inv, data.xquat[model.head_body_id])
    return out


def _level_angles(quats: np.ndarray) -> np.ndarray:
    return np.array([_rotation_angle(np.array([1.0, 0.0, 0.0, 0.0]), q) for q in quats])


@pytest.fixture(scope="module")
def split_ik(anatomy: Anatomy) -> SplitIK:
    return SplitIK(anatomy)


def test_head_quat_yaw_turns_forward_axis_left_and_pitch_turns_it_up() -> None:
    for yaw_deg, pitch_deg in ((30.0, 0.0), (0.0, 30.0), (-40.0, -20.0)):
        forward = np.zeros(3)
        mujoco.mju_rotVecQuat(
            forward, np.array([1.0, 0.0, 0.0]), head_quat(math.radians(yaw_deg), math.radians(pitch_deg))
        )
        yaw, pitch = direction_angles(forward)
        assert (math.degrees(yaw), math.degrees(pitch)) == pytest.approx((yaw_deg, pitch_deg), abs=1e-9)


def test_split_ik_levels_are_bottom_up(split_ik: SplitIK) -> None:
    assert tuple(j.name for j in split_ik.joints) == names.LEVELS


def test_split_ik_reproduces_head_orientation_over_the_range(split_ik: SplitIK, neck72: NeckModel) -> None:
    mj = neck72.mj
    data = mujoco.MjData(mj)
    level_qadr = [mj.jnt_qposadr[mj.joint(name).id] for name in names.LEVELS]
    worst = 0.0
    for yaw_deg in GRID_YAW_DEG:
        for pitch_deg in GRID_PITCH_DEG:
            yaw, pitch = math.radians(yaw_deg), math.radians(pitch_deg)
            for adr, quat in zip(level_qadr, split_ik.solve(yaw, pitch), strict=True):
                data.qpos[adr : adr + 4] = quat
            mujoco.mj_kinematics(mj, data)
            error = _rotation_angle(_relative_to_base(neck72, data), head_quat(yaw, pitch))
            worst = max(worst, error)
    assert worst < 1e-12, worst  # README documents < 1e-12 rad


def test_split_ik_poses_stay_inside_the_joint_cones(split_ik: SplitIK) -> None:
    limits = np.radians([j.limit_deg for j in split_ik.joints])
    for yaw_deg in GRID_YAW_DEG:
        for pitch_deg in GRID_PITCH_DEG:
            angles = _level_angles(split_ik.solve(math.radians(yaw_deg), math.radians(pitch_deg)))
            assert np.all(angles <= limits), (yaw_deg, pitch_deg)


@pytest.mark.parametrize(("yaw_deg", "pitch_deg"), [(60.0, 0.0), (0.0, 50.0), (0.0, -50.0), (-50.0, 50.0)])
def test_split_ik_distributes_the_rotation_over_every_level(
    split_ik: SplitIK, yaw_deg: float, pitch_deg: float
) -> None:
    yaw, pitch = math.radians(yaw_deg), math.radians(pitch_deg)
    total = _rotation_angle(np.array([1.0, 0.0, 0.0, 0.0]), head_quat(yaw, pitch))
    shares = _level_angles(split_ik.solve(yaw, pitch)) / total
    assert np.all(shares > 0.02)
    assert np.all(shares < 0.6)


def test_c1_c2_takes_the_largest_share_of_yaw(split_ik: SplitIK) -> None:
    angles = _level_angles(split_ik.solve(math.radians(60.0), 0.0))
    assert names.LEVELS[int(np.argmax(angles))] == "c1_c2"


@pytest.mark.parametrize(
    ("yaw_deg", "pitch_deg"),
    [
        (71.0, 0.0),
        (-71.0, 0.0),
        (0.0, 61.0),
        (0.0, -61.0),
        (math.nan, 0.0),
        (0.0, math.nan),
        (math.inf, 0.0),
    ],
)
def test_split_ik_rejects_out_of_range_or_non_finite_angles(
    split_ik: SplitIK, yaw_deg: float, pitch_deg: float
) -> None:
    with pytest.raises(PoseRangeError):
        split_ik.solve(math.radians(yaw_deg), math.radians(pitch_deg))


def test_split_ik_accepts_the_range_limits(split_ik: SplitIK, anatomy: Anatomy) -> None:
    hr = anatomy.head_range
    quats = split_ik.solve(math.radians(hr.yaw_deg), math.radians(hr.pitch_up_deg))
    assert quats.shape == (len(names.LEVELS), 4)


@pytest.mark.parametrize(("yaw_deg", "pitch_deg"), SMALL_TARGETS_DEG)
def test_numeric_ik_reaches_small_targets_on_neck6d(neck6d: NeckModel, yaw_deg: float, pitch_deg: float) -> None:
    ik = NumericIK(neck6d)
    yaw, pitch = math.radians(yaw_deg), math.radians(pitch_deg)
    qpos = ik.solve(yaw, pitch)
    data = mujoco.MjData(neck6d.mj)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(neck6d.mj, data)
    assert _rotation_angle(ik.relative_head_quat(data), head_quat(yaw, pitch)) < 1e-6


@pytest.mark.parametrize(("yaw_deg", "pitch_deg"), SMALL_TARGETS_DEG)
def test_numeric_ik_respects_the_joint_couplings(neck6d: NeckModel, yaw_deg: float, pitch_deg: float) -> None:
    assert len(neck6d.couplings) > 0
    """MuJoCo's joint equality: q[dep] - q0[dep] = polycoef(q[ind] - q0[ind])."""
    qpos = NumericIK(neck6d).solve(math.radians(yaw_deg), math.radians(pitch_deg))
    qpos0 = neck6d.mj.qpos0
    for c in neck6d.couplings:
        x = qpos[c.independent_qadr] - qpos0[c.independent_qadr]
        expected = qpos0[c.dependent_qadr] + sum(k * x**p for p, k in enumerate(c.polycoef))
        assert qpos[c.dependent_qadr] == pytest.approx(expected, abs=1e-12)


def test_numeric_ik_solution_satisfies_mujocos_equality_constraints(neck6d: NeckModel) -> None:
    data = mujoco.MjData(neck6d.mj)
    data.qpos[:] = NumericIK(neck6d).solve(math.radians(5.0), math.radians(-5.0))
    mujoco.mj_forward(neck6d.mj, data)
    equality = data.efc_type == int(mujoco.mjtConstraint.mjCNSTR_EQUALITY)
    assert equality.sum() == len(neck6d.couplings)
    assert np.max(np.abs(data.efc_pos[equality])) < 1e-12


def test_numeric_ik_reaches_a_small_target_on_every_registered_model(registered_model: NeckModel) -> None:
    ik = NumericIK(registered_model)
    yaw, pitch = math.radians(4.0), math.radians(-3.0)
    data = mujoco.MjData(registered_model.mj)
    data.qpos[:] = ik.solve(yaw, pitch)
    mujoco.mj_kinematics(registered_model.mj, data)
    assert _rotation_angle(ik.relative_head_quat(data), head_quat(yaw, pitch)) < 1e-6


@pytest.mark.parametrize(("yaw_deg", "pitch_deg"), [(8.0, 0.0), (0.0, 8.0)])
def test_numeric_ik_yaw_and_pitch_are_the_world_angles_at_level_shoulders(
    registered_model: NeckModel, yaw_deg: float, pitch_deg: float
) -> None:
    """Positive yaw turns the head's forward axis left about the vertical, positive pitch raises it."""
    data = mujoco.MjData(registered_model.mj)
    data.qpos[:] = NumericIK(registered_model).solve(math.radians(yaw_deg), math.radians(pitch_deg))
    registered_model.set_shoulder_tilt(data, 0.0, 0.0)
    mujoco.mj_kinematics(registered_model.mj, data)
    forward = data.xmat[registered_model.head_body_id].reshape(3, 3) @ registered_model.head_forward_local
    world = tuple(math.degrees(a) for a in direction_angles(forward))
    assert world == pytest.approx((yaw_deg, pitch_deg), abs=1e-6)


@pytest.mark.parametrize(("yaw_deg", "pitch_deg"), [(math.nan, 0.0), (0.0, math.inf), (80.0, 0.0)])
def test_numeric_ik_rejects_unreachable_or_non_finite_targets(
    neck6d: NeckModel, yaw_deg: float, pitch_deg: float
) -> None:
    with pytest.raises(PoseRangeError):
        NumericIK(neck6d).solve(math.radians(yaw_deg), math.radians(pitch_deg))
