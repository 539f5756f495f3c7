"""The loop's API controller against a real `neckhead serve`: the same run as the in-process ONNX controller."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "unit" / "inference"))  # the shared model fixtures

from inference_fixtures import DEEP, ModelSet, Server, build_models, running_server

from neckhead.biomech.model import NeckModel, builtin_model
from neckhead.control.controllers import ControllerError, api_controller, onnx_controller
from neckhead.modelcard.registry import Registry
from neckhead.simulation.loop import ClosedLoop, LoopSettings
from neckhead.simulation.scenario import load_scenario


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Server, ModelSet]]:
    models = build_models(tmp_path_factory.getbasetemp() / "inference-models")
    with running_server([DEEP], models.registry, tmp_path_factory.mktemp("api-loop") / "server.log") as server:
        yield server, models


@pytest.fixture(scope="module")
def model72() -> NeckModel:
    return builtin_model()


def test_api_controller_gives_the_same_run_as_in_process_onnx(
    served: tuple[Server, ModelSet], model72: NeckModel
) -> None:
    server, models = served
    latest = Registry(models.registry).latest(DEEP)
    scenario = load_scenario("tilt_left_25")
    settings = LoopSettings(physics_dt_s=0.002)
    remote = ClosedLoop(model72, api_controller(f"{server.url}/{DEEP}", model72), settings).run(scenario, until_s=1.0)
    local = ClosedLoop(model72, onnx_controller(latest.onnx_path.parent, model72), settings).run(scenario, until_s=1.0)
    assert remote.controller["kind"] == "api" and local.controller["kind"] == "onnx"
    np.testing.assert_array_equal(remote.head_error_deg, local.head_error_deg)


def test_api_controller_pinned_to_a_version(served: tuple[Server, ModelSet], model72: NeckModel) -> None:
    server, _ = served
    controller = api_controller(f"{server.url}/{DEEP}@v2", model72)
    assert controller.arch == "sda"


def test_api_controller_for_an_unknown_model_is_a_clear_error(
    served: tuple[Server, ModelSet], model72: NeckModel
) -> None:
    server, _ = served
    with pytest.raises(ControllerError, match="not served"):
        api_controller(f"{server.url}/no-such-model", model72)


def test_api_controller_needs_a_model_in_the_url(model72: NeckModel) -> None:
    with pytest.raises(ControllerError, match="MODEL"):
        api_controller("http://", model72)
