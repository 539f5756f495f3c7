"""Loaded neck models: the built-in neck72, third-party MJCFs and their errors, shoulder tilt."""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from neckhead.biomech import names
from neckhead.biomech.model import ModelError, NeckModel, load_mjcf, load_model
from neckhead.biomech.registry import neck6d_path

NO_MUSCLE_MJCF = """
<mujoco model="no_muscles">
  <worldbody>
    <body name="base" mocap="true">
      <body name="head" pos="0 0 0.1">
        <joint name="nod" type="hinge" axis="0 1 0"/>
        <geom type="sphere" size="0.05" mass="1"/>
      </body>
    </body>
  </worldbody>
  <actuator>
    <motor name="nod_motor" joint="nod"/>
  </actuator>
</mujoco>
"""


@pytest.fixture(scope="module")
def neck72_file(neck72: NeckModel, tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("export") / "neck72.xml"
    path.write_text(neck72.xml)
    return path


def test_builtin_info_counts(neck72: NeckModel) -> None:
    info = neck72.info()
    assert info["muscles"]["total"] == 72
    assert info["muscles"]["by_layer"] == names.LAYER_COUNTS
    assert info["n_ball_joints"] == 8
    assert info["neck_dofs"] == 24
    assert info["independent_dofs"] == 24
    assert info["eyes"]["dofs"] == 4
    assert info["eyes"]["joints"] == list(names.EYE_JOINTS)


def test_builtin_chain_runs_bottom_up(neck72: NeckModel) -> None:
    assert [neck72.mj.joint(j).name for j in neck72.chain_joint_ids] == list(names.LEVELS)


def test_builtin_muscle_order_equals_names_muscles(neck72: NeckModel) -> None:
    assert neck72.muscle_names == names.MUSCLES


def test_builtin_hash_is_the_anatomy_digest(neck72: NeckModel) -> None:
    assert neck72.anatomy is not None
    assert neck72.anatomy_hash == neck72.anatomy.digest()


def test_neck6d_loads_with_documented_compat_fixes(neck6d: NeckModel) -> None:
    assert any("collision" in fix for fix in neck6d.compat_fixes)
    assert any("contacts disabled" in fix for fix in neck6d.compat_fixes)


def test_neck6d_has_6_independent_dofs_and_72_muscles(neck6d: NeckModel) -> None:
    info = neck6d.info()
    assert info["independent_dofs"] == 6
    assert info["muscles"]["total"] == 72
    assert len(neck6d.independent_qadr) == 6


def test_coupling_matrix_is_identity_without_couplings(neck72: NeckModel) -> None:
    np.testing.assert_array_equal(neck72.coupling_matrix(neck72.mj.qpos0), np.eye(24))


def test_coupling_matrix_maps_independent_to_all_neck_dofs(neck6d: NeckModel) -> None:
    mat = neck6d.coupling_matrix(neck6d.mj.qpos0)
    assert mat.shape == (len(neck6d.neck_dofs), 6)
    assert np.linalg.matrix_rank(mat) == 6


@pytest.mark.parametrize(("head", "base", "missing"), [("cranium", "thorax", "cranium"), ("skull", "pelvis", "pelvis")])
def test_unknown_body_in_exported_neck72_raises_listing_bodies(
    neck72_file: Path, head: str, base: str, missing: str
) -> None:
    with pytest.raises(ModelError, match=missing) as err:
        load_mjcf(neck72_file, head, base)
    assert "c7" in str(err.value) and "skull" in str(err.value)


@pytest.mark.parametrize(("head", "base", "missing"), [("head", "spine", "head"), ("skull", "torso", "torso")])
def test_unknown_body_in_neck6d_raises_listing_bodies(neck6d: NeckModel, head: str, base: str, missing: str) -> None:
    with pytest.raises(ModelError, match=missing) as err:
        load_mjcf(neck6d_path(), head, base)
    assert "cerv7" in str(err.value) and "skull" in str(err.value)


def test_exported_neck72_reloads_as_a_third_party_model(neck72: NeckModel, neck72_file: Path) -> None:
    again = load_mjcf(neck72_file, names.HEAD_BODY, names.BASE_BODY)
    assert again.muscle_names == neck72.muscle_names
    assert len(again.neck_dofs) == len(neck72.neck_dofs)
    assert again.has_ball_chain


def test_mjcf_without_muscles_raises(tmp_path: Path) -> None:
    path = tmp_path / "no_muscles.xml"
    path.write_text(NO_MUSCLE_MJCF)
    with pytest.raises(ModelError, match="no muscle actuators"):
        load_mjcf(path, "head", "base")


def test_missing_mjcf_file_raises(tmp_path: Path) -> None:
    with pytest.raises(ModelError, match="not found"):
        load_mjcf(tmp_path / "absent.xml", "skull", "thorax")


def test_load_model_with_mjcf_needs_both_body_names(neck72_file: Path) -> None:
    with pytest.raises(ModelError, match="head-body"):
        load_model(neck72_file, None, None)


def test_load_model_without_mjcf_is_the_builtin(neck72: NeckModel) -> None:
    assert load_model().xml == neck72.xml


def test_level_shoulders_keep_the_neutral_world_posture(registered_model: NeckModel) -> None:
    """Zero shoulder tilt is the model's own neutral posture: the head stays where the model file puts it."""
    mj = registered_model.mj
    neutral = mujoco.MjData(mj)
    mujoco.mj_kinematics(mj, neutral)
    level = mujoco.MjData(mj)
    registered_model.set_shoulder_tilt(level, 0.0, 0.0)
    mujoco.mj_kinematics(mj, level)
    head = registered_model.head_body_id
    np.testing.assert_allclose(level.xpos[head], neutral.xpos[head], atol=1e-9)


def test_positive_shoulder_pitch_moves_the_head_forward(neck72: NeckModel) -> None:
    neutral = mujoco.MjData(neck72.mj)
    mujoco.mj_kinematics(neck72.mj, neutral)
    tilted = mujoco.MjData(neck72.mj)
    neck72.set_shoulder_tilt(tilted, math.radians(20.0), 0.0)
    mujoco.mj_kinematics(neck72.mj, tilted)
    head = neck72.head_body_id
    assert tilted.xpos[head][0] - neutral.xpos[head][0] > 0.03


def test_positive_shoulder_roll_raises_the_left_side(neck72: NeckModel) -> None:
    data = mujoco.MjData(neck72.mj)
    neck72.set_shoulder_tilt(data, 0.0, math.radians(20.0))
    mujoco.mj_kinematics(neck72.mj, data)
    left, right = (data.xpos[neck72.mj.body(eye).id] for eye in names.EYES)
    assert left[2] > right[2]


def test_eye_midpoint_neutral_is_the_mean_of_the_eye_centres_at_qpos0(neck72: NeckModel) -> None:
    data = mujoco.MjData(neck72.mj)
    mujoco.mj_kinematics(neck72.mj, data)
    centres = [data.xpos[neck72.mj.body(eye).id] for eye in names.EYES]
    np.testing.assert_allclose(neck72.eye_midpoint_neutral_m, np.mean(centres, axis=0), atol=1e-15)
    assert not neck72.eye_midpoint_neutral_m.flags.writeable


def test_eye_midpoint_neutral_of_a_model_without_eyes_is_the_head_origin(neck6d: NeckModel) -> None:
    data = mujoco.MjData(neck6d.mj)
    mujoco.mj_kinematics(neck6d.mj, data)
    np.testing.assert_allclose(neck6d.eye_midpoint_neutral_m, data.xpos[neck6d.head_body_id], atol=1e-15)
