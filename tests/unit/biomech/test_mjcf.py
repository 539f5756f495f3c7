"""The MJCF builder: the anatomy table -> a standalone, self-contained MuJoCo model."""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from neckhead.biomech import names
from neckhead.biomech.anatomy import Anatomy
from neckhead.biomech.mjcf import build_mjcf
from neckhead.biomech.split_ik import chain_order, split_head_rotation


@pytest.fixture(scope="module")
def xml(anatomy: Anatomy) -> str:
    return build_mjcf(anatomy)


@pytest.fixture(scope="module")
def mj(xml: str) -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(xml)


def _muscle_ids(mj: mujoco.MjModel) -> np.ndarray:
    return np.array([mj.actuator(name).id for name in names.MUSCLES])


def test_built_mjcf_compiles(mj: mujoco.MjModel) -> None:
    assert mj.nu == len(names.MUSCLES) + len(names.EYE_ACTUATORS)
    assert mj.ntendon == len(names.MUSCLES)


def test_actuators_follow_the_muscle_order_then_the_eyes(mj: mujoco.MjModel) -> None:
    assert tuple(mj.actuator(i).name for i in range(mj.nu)) == (*names.MUSCLES, *names.EYE_ACTUATORS)


def test_build_is_deterministic(anatomy: Anatomy, xml: str) -> None:
    assert build_mjcf(anatomy) == xml


def test_steps_from_neutral_without_nan(mj: mujoco.MjModel) -> None:
    data = mujoco.MjData(mj)
    ids = _muscle_ids(mj)
    data.ctrl[ids] = 0.1
    data.act[mj.actuator_actadr[ids]] = 0.1
    mujoco.mj_step(mj, data, nstep=200)
    assert data.time == pytest.approx(200 * mj.opt.timestep)
    for array in (data.qpos, data.qvel, data.act, data.actuator_force):
        assert np.all(np.isfinite(array))


def test_every_muscle_has_a_finite_length_range(mj: mujoco.MjModel) -> None:
    ranges = mj.actuator_lengthrange[_muscle_ids(mj)]
    assert np.all(np.isfinite(ranges))
    assert np.all(ranges[:, 0] > 0.0)
    assert np.all(ranges[:, 0] < ranges[:, 1])


def test_length_ranges_contain_neutral_and_extreme_head_poses(anatomy: Anatomy, mj: mujoco.MjModel) -> None:
    data = mujoco.MjData(mj)
    ids = _muscle_ids(mj)
    tendons = mj.actuator_trnid[ids, 0]
    lo, hi = mj.actuator_lengthrange[ids].T
    level_qadr = [mj.jnt_qposadr[mj.joint(j.name).id] for j in chain_order(anatomy)]
    hr = anatomy.head_range
    for yaw_deg in (-hr.yaw_deg, 0.0, hr.yaw_deg):
        for pitch_deg in (-hr.pitch_down_deg, 0.0, hr.pitch_up_deg):
            quats = split_head_rotation(anatomy, math.radians(yaw_deg), math.radians(pitch_deg))
            for adr, quat in zip(level_qadr, quats, strict=True):
                data.qpos[adr : adr + 4] = quat
            mujoco.mj_kinematics(mj, data)
            mujoco.mj_tendon(mj, data)
            lengths = data.ten_length[tendons]
            assert np.all((lo < lengths) & (lengths < hi)), (yaw_deg, pitch_deg)


def test_exported_xml_reloads_from_a_file(xml: str, mj: mujoco.MjModel, tmp_path: Path) -> None:
    path = tmp_path / "neck72.xml"
    path.write_text(xml)
    reloaded = mujoco.MjModel.from_xml_path(str(path))
    assert (reloaded.nq, reloaded.nv, reloaded.nu) == (mj.nq, mj.nv, mj.nu)
    np.testing.assert_array_equal(reloaded.actuator_lengthrange, mj.actuator_lengthrange)


def test_contacts_are_disabled(mj: mujoco.MjModel) -> None:
    assert mj.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
