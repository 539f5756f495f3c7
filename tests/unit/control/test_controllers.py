"""Voluntary controllers: inputs built as in training, the card checked against the anatomy, ORT in the loop."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import onnxruntime as ort
import pytest

from neckhead.biomech.model import NeckModel
from neckhead.control.controllers import ControllerError, build_controller, input_row, onnx_controller
from neckhead.data.pairs import input_columns
from neckhead.simulation.loop import ClosedLoop, OracleController, ReflexOnlyController
from neckhead.simulation.scenario import load_scenario


@pytest.mark.parametrize("arch", ["sda", "state", "shallow"])
def test_onnx_controller_answers_what_onnx_runtime_answers(
    model72: NeckModel, tiny_runs: dict[str, Path], arch: str
) -> None:
    controller = onnx_controller(tiny_runs[arch], model72)
    loop = ClosedLoop(model72, controller)
    loop.reset(_world())
    obs = loop.observe()
    session = ort.InferenceSession(str(tiny_runs[arch] / "model.onnx"), providers=["CPUExecutionProvider"])
    want = session.run(None, {"input": input_row(arch, obs)})[0][0]
    np.testing.assert_array_equal(controller.activations(obs), want.astype(np.float64))


def _world():
    from neckhead.simulation.loop import World

    return World(load_scenario("tilt_left_25"))


def test_input_row_of_the_paper_net_is_error_then_current_activations(model72: NeckModel) -> None:
    loop = ClosedLoop(model72, OracleController())
    loop.reset(_world())
    obs = loop.observe()
    row = input_row("sda", obs)
    assert row.shape == (1, len(input_columns("activations", model72.muscle_names)))
    np.testing.assert_allclose(row[0, :2], obs.ego_error_rad, rtol=1e-6)
    np.testing.assert_allclose(row[0, 2:], obs.activations, rtol=1e-6)


def test_state_input_carries_gravity_in_the_base_frame(model72: NeckModel) -> None:
    loop = ClosedLoop(model72, OracleController())
    loop.reset(_world())  # roll +25 deg (left shoulder up): in the base frame gravity gains a -y component
    obs = loop.observe()
    g = input_row("state", obs)[0, 4:]
    assert g == pytest.approx([0.0, -math.sin(math.radians(25)), -math.cos(math.radians(25))], abs=1e-5)


def test_shallow_baseline_assumes_level_shoulders(model72: NeckModel, tiny_runs: dict[str, Path]) -> None:
    assert onnx_controller(tiny_runs["shallow"], model72).preferred_setpoint == "level"
    assert onnx_controller(tiny_runs["sda"], model72).preferred_setpoint == "sensed"


def test_a_model_card_of_another_anatomy_is_refused_naming_the_hash(
    model72: NeckModel, tiny_runs: dict[str, Path], tmp_path: Path
) -> None:
    other = tmp_path / "other"
    shutil.copytree(tiny_runs["sda"], other)
    card = json.loads((other / "model.json").read_text())
    card["anatomy_hash"] = "0" * 64
    (other / "model.json").write_text(json.dumps(card))
    with pytest.raises(ControllerError, match="anatomy_hash"):
        onnx_controller(other, model72)


def test_a_tampered_onnx_file_is_refused(model72: NeckModel, tiny_runs: dict[str, Path], tmp_path: Path) -> None:
    other = tmp_path / "tampered"
    shutil.copytree(tiny_runs["sda"], other)
    with (other / "model.onnx").open("ab") as fh:
        fh.write(b"\0")
    with pytest.raises(ControllerError, match=r"sha256|bytes"):
        onnx_controller(other, model72)


def test_missing_model_files_are_a_clear_error(model72: NeckModel, tmp_path: Path) -> None:
    with pytest.raises(ControllerError, match="no ONNX model"):
        build_controller(str(tmp_path / "nothing"), model72)


def test_named_controllers_resolve(model72: NeckModel) -> None:
    assert isinstance(build_controller("oracle", model72), OracleController)
    assert isinstance(build_controller("reflex", model72), ReflexOnlyController)
