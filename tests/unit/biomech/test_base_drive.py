"""The driven shoulder base: the variant every model gets, its statics, and the computed-torque drive."""

from __future__ import annotations

import copy
import math

import mujoco
import numpy as np
import pytest

from neckhead.biomech import names
from neckhead.biomech.base_drive import BaseDrive
from neckhead.biomech.model import ModelError, NeckModel
from neckhead.biomech.statics import StaticOptimizer, gravity_load

DT_S = 0.001


def _drive(model: NeckModel) -> tuple[NeckModel, mujoco.MjModel, mujoco.MjData, BaseDrive]:
    driven = model.driven_base()
    mj = copy.deepcopy(driven.mj)
    mj.opt.timestep = DT_S
    d = mujoco.MjData(mj)
    return driven, mj, d, BaseDrive(driven, mj, DT_S)


def test_every_registered_model_gets_a_driven_variant_with_the_same_neck(registered_model: NeckModel) -> None:
    driven = registered_model.driven_base()
    m, dm = registered_model.mj, driven.mj
    assert [dm.joint(j).name for j in driven.base_joint_ids] == list(names.BASE_JOINTS)
    assert dm.nq == m.nq + 5 and dm.nbody == m.nbody and dm.nmocap == m.nmocap - 1
    assert [dm.joint(j).name for j in driven.chain_joint_ids] == [
        m.joint(j).name for j in registered_model.chain_joint_ids
    ]
    assert driven.muscle_names == registered_model.muscle_names
    assert driven.anatomy_hash == registered_model.anatomy_hash
    assert registered_model.driven_base() is driven and driven.driven_base() is driven


def test_the_driven_bases_hinges_give_the_mocap_tilt(registered_model: NeckModel) -> None:
    driven = registered_model.driven_base()
    d0, d1 = mujoco.MjData(registered_model.mj), mujoco.MjData(driven.mj)
    registered_model.set_shoulder_tilt(d0, 0.3, -0.2)
    driven.set_shoulder_tilt(d1, 0.3, -0.2)
    mujoco.mj_kinematics(registered_model.mj, d0)
    mujoco.mj_kinematics(driven.mj, d1)
    assert np.allclose(d0.xquat, d1.xquat, atol=1e-12) and np.allclose(d0.xpos, d1.xpos, atol=1e-12)


def test_statics_hold_the_base_fixed_whichever_form_it_has(registered_model: NeckModel) -> None:
    """The neck's degrees of freedom exclude the base: the driven variant's moment balance is the mocap model's."""
    a, b = StaticOptimizer(registered_model), StaticOptimizer(registered_model.driven_base())
    yaw, pitch = math.radians(10.0), math.radians(-8.0)
    pa, pb = a.problem(a.pose_qpos(yaw, pitch), 0.2, -0.1), b.problem(b.pose_qpos(yaw, pitch), 0.2, -0.1)
    assert np.allclose(pa.E, pb.E, atol=1e-10) and np.allclose(pa.r, pb.r, atol=1e-10)


def test_the_effective_gravity_load_is_the_tilt_and_the_magnitude(neck72: NeckModel) -> None:
    opt = StaticOptimizer(neck72)
    qpos = opt.pose_qpos(0.3, 0.1)
    tilted = opt.problem(qpos, 0.2, -0.3, 1.3)
    g_base = 1.3 * np.array([math.sin(0.2), -math.cos(0.2) * math.sin(-0.3), -math.cos(0.2) * math.cos(-0.3)])
    pitch, roll, scale = gravity_load(g_base)
    assert (pitch, roll, scale) == pytest.approx((0.2, -0.3, 1.3), abs=1e-12)
    assert np.allclose(opt.problem_under(qpos, g_base).r, tilted.r, atol=1e-10)


def test_the_drive_holds_the_base_at_rest_and_its_accelerometer_reads_1_g(registered_model: NeckModel) -> None:
    driven, _mj, d, drive = _drive(registered_model)
    drive.hold(d, np.array([0.0, 0.0, 0.0, 0.1, -0.05]))
    g = drive.gravity_m_s2
    sensed = drive.specific_force_base(d) / g
    expected = -np.array([math.sin(0.1), -math.cos(0.1) * math.sin(-0.05), -math.cos(0.1) * math.cos(-0.05)])
    assert np.allclose(sensed, expected, atol=1e-6)
    assert np.max(np.abs(d.qacc[driven.base_dofs])) < 1e-6


def test_the_drive_follows_a_shaking_path_within_0_1_mm_and_0_05_deg(registered_model: NeckModel) -> None:
    """3 m/s² vertical and lateral shaking, 20°/s² rolling, the neck passive (no muscles): the hardest case."""
    _, mj, d, drive = _drive(registered_model)
    t = np.arange(-1, 1002) * DT_S
    w = 2 * math.pi * 3.0
    path = np.zeros((len(t), 5))
    path[:, 1] = 3.0 / w**2 * (1 - np.cos(w * t.clip(0))) * 0.5
    path[:, 2] = 3.0 / w**2 * np.sin(w * t.clip(0)) ** 2
    path[:, 4] = math.radians(20.0) / w**2 * (1 - np.cos(w * t.clip(0)))
    drive.hold(d, path[1])
    worst_m = worst_rad = 0.0
    for k in range(1000):
        mujoco.mj_step1(mj, d)
        drive.apply(d, path[k], path[k + 1], path[k + 2])
        mujoco.mj_step2(mj, d)
        miss = drive.pose(d) - path[k + 2]
        worst_m, worst_rad = max(worst_m, float(np.linalg.norm(miss[:3]))), max(worst_rad, float(np.hypot(*miss[3:])))
    assert worst_m < 1e-4 and math.degrees(worst_rad) < 0.05


def test_a_mocap_base_model_cannot_be_driven(neck72: NeckModel) -> None:
    with pytest.raises(ModelError, match="driven_base"):
        BaseDrive(neck72, neck72.mj, DT_S)


def test_a_planned_run_of_steps_applies_the_same_forces_as_step_by_step(neck72: NeckModel) -> None:
    """`plan` + `apply_planned` (the loop's per-tick path) against `apply`: the same floats, to the last bit."""
    _, mj, d_step, drive = _drive(neck72)
    d_plan = mujoco.MjData(mj)
    t = np.arange(-1, 52) * DT_S
    w = 2 * math.pi * 3.0
    path = np.zeros((len(t), 5))
    path[:, 0] = 0.02 * np.sin(w * t)
    path[:, 2] = 0.01 * np.sin(w * t) ** 2
    path[:, 3] = math.radians(5.0) * np.sin(w * t)
    for d in (d_step, d_plan):
        drive.hold(d, path[1])
    drive.plan(path[: 50 + 2])
    for k in range(50):
        mujoco.mj_step1(mj, d_step)
        drive.apply(d_step, path[k], path[k + 1], path[k + 2])
        mujoco.mj_step1(mj, d_plan)
        drive.apply_planned(d_plan, k)
        np.testing.assert_array_equal(d_plan.qfrc_applied, d_step.qfrc_applied)
        assert np.any(d_plan.qfrc_applied[drive.dofs] != 0.0)
        mujoco.mj_step2(mj, d_step)
        mujoco.mj_step2(mj, d_plan)
    np.testing.assert_array_equal(d_plan.qpos, d_step.qpos)
