"""A network learned with a tone input, end to end on a tiny tone grid: 75 inputs with the tone last (the card says
so), exported to ONNX, driven by the loop's tone, and served by the inference API's /v1 `tone` field."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import onnxruntime as ort
import orjson
import pytest
from fastapi.testclient import TestClient

from neckhead.bench.tiny_model import SMOKE_TRAINING, tiny_dataset, train_tiny
from neckhead.biomech.model import NeckModel, builtin_model
from neckhead.control.controllers import onnx_controller
from neckhead.data.grid import parse_grid
from neckhead.inference.app import build_manager, create_app
from neckhead.inference.settings import InferenceSettings
from neckhead.modelcard.card import read_card
from neckhead.simulation.loop import ClosedLoop, Observation
from neckhead.simulation.scenario import parse_scenario


@pytest.fixture(scope="module")
def model() -> NeckModel:
    return builtin_model()


@pytest.fixture(scope="module")
def tone_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("tone-train")
    data = tiny_dataset(root / "data", parse_grid("head=-50:50:10,shoulders=-25:25:25,shard=11,tone=0:1:1"))
    return train_tiny(data, root / "run", recipe=SMOKE_TRAINING, hidden=(64, 64), seed=0)


def test_the_card_says_75_inputs_with_the_tone_last(tone_run: Path) -> None:
    card = read_card(tone_run / "model.json")
    spec = card["inputs"][0]
    assert spec["shape"] == [None, 75] and spec["columns"][-1] == "tone" and "tone" in spec["units"]
    session = ort.InferenceSession(str(tone_run / "model.onnx"), providers=["CPUExecutionProvider"])
    assert session.get_inputs()[0].shape[-1] == 75


def test_the_loop_feeds_the_network_its_tone(tone_run: Path, model: NeckModel) -> None:
    controller = onnx_controller(tone_run, model)
    assert controller.takes_tone and controller.describe()["tone_input"] is True
    seen: list[np.ndarray] = []
    infer = controller._infer

    def recording(x: np.ndarray) -> np.ndarray:  # what the network is given
        seen.append(x.copy())
        return infer(x)

    controller._infer = recording
    scenario = parse_scenario(
        {
            "name": "tense",
            "duration_s": 0.2,
            "target": {"keys": [[0.0, 1.0, 0.0, 0.17]]},
            "shoulders": {"keys": [[0.0, 0.0, 0.0]]},
            "tone": {"keys": [[0.0, 0.8]]},
        }
    )
    rollout = ClosedLoop(model, controller).run(scenario)
    assert not rollout.collapsed and seen
    assert all(x.shape == (1, 75) and x[0, -1] == np.float32(0.8) for x in seen)


def test_the_inference_api_serves_it_with_the_optional_tone_field(tone_run: Path, tmp_path: Path) -> None:
    settings = InferenceSettings(
        models=[str(tone_run / "model.onnx")],
        registry_dir=tmp_path / "registry",
        access_log=False,
        warmup_iterations=2,
    )
    manager = build_manager(settings)
    manager.load_all(settings.models)
    session = ort.InferenceSession(str(tone_run / "model.onnx"), providers=["CPUExecutionProvider"])
    gaze, acts = [10.0, -5.0], [0.1] * 72
    with TestClient(create_app(settings, manager), raise_server_exceptions=False) as client:
        for body, tone in (({"tone": 0.9}, 0.9), ({}, 0.0)):
            r = client.post(
                "/v1/activations", content=orjson.dumps({"gaze_error_deg": gaze, "activations": acts, **body})
            )
            assert r.status_code == 200, r.text
            x = np.array([[gaze[0] * math.pi / 180.0, gaze[1] * math.pi / 180.0, *acts, tone]], dtype=np.float32)
            expected = session.run(None, {session.get_inputs()[0].name: x})[0][0]
            assert np.array_equal(np.asarray(r.json()["activations"], dtype=np.float32), expected)
        bad = client.post(
            "/v1/activations", content=orjson.dumps({"gaze_error_deg": gaze, "activations": acts, "tone": 2})
        )
        assert 400 <= bad.status_code < 500 and "tone" in bad.text
        fields = client.get("/v1/models").json()["models"][0]["v1_fields"]
        assert [f["name"] for f in fields] == ["gaze_error_deg", "activations", "tone"]


def test_the_network_input_of_an_observation_ends_with_its_tone(tone_run: Path, model: NeckModel) -> None:
    controller = onnx_controller(tone_run, model)
    obs = Observation(
        t_s=0.0,
        ego_error_rad=np.zeros(2),
        activations=np.zeros(72),
        head_yaw_rad=0.0,
        head_pitch_rad=0.0,
        gravity_base=np.array([0.0, 0.0, -1.0]),
        desired_yaw_rad=0.0,
        desired_pitch_rad=0.0,
        desired_forward_world=np.array([1.0, 0.0, 0.0]),
        shoulder_pitch_rad=0.0,
        shoulder_roll_rad=0.0,
        desired_lengths=np.zeros(72),
        tone=0.3,
    )
    row = controller.network_input(obs)
    assert row.shape == (1, 75) and row[0, -1] == np.float32(0.3)
