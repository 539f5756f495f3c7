"""Bring your own model through serving: a network trained on the third-party neck6d (72 muscles of its own, another
anatomy hash) registered and answered by the inference API with activations in neck6d's muscle order."""

from __future__ import annotations

import math
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import orjson
import pytest
from fastapi.testclient import TestClient
from inference_fixtures import make_settings, ort_run

from neckhead.biomech.model import NeckModel
from neckhead.biomech.registry import model_range, neck6d_path
from neckhead.biomech.statics import StaticsSettings
from neckhead.data.grid import parse_grid
from neckhead.data.storage import Storage
from neckhead.datagen.core import JobSpec, ModelRef, prepare_output, serial_run
from neckhead.inference.app import build_manager, create_app
from neckhead.modelcard.registry import Registry
from neckhead.trainer.config import preset_config
from neckhead.trainer.run import train_run

NAME = "sda-neck6d-tiny"


@pytest.fixture(scope="module")
def neck6d_registry(tmp_path_factory: pytest.TempPathFactory, neck6d: NeckModel) -> Path:
    """A tiny neck6d dataset inside its declared range (5 x 5 head poses x 9 tilts), a tiny SdA on it, registered."""
    base = tmp_path_factory.mktemp("byo")
    fit = model_range(neck6d)
    h, s = fit.head_deg, fit.shoulders_deg
    grid = parse_grid(f"head={-h:g}:{h:g}:{h / 2:g},shoulders={-s:g}:{s:g}:{s:g},shard=5")
    storage = Storage(str(base / "data"))
    spec = JobSpec(grid, ModelRef.of(neck6d, neck6d_path(), "skull", "spine"), StaticsSettings())
    manifest, _ = prepare_output(storage, spec, neck6d)
    serial_run(storage, manifest, neck6d)
    cfg = preset_config(
        "sda", "fast", hidden=(64, 64), pairs_per_epoch=4096, batch_size=256, finetune_max_epochs=2, val_pairs=500,
        test_pairs=500, threads=1, time_cap_s=0.0, device="cpu",
    )  # fmt: skip
    run = base / "run"
    train_run(str(base / "data"), run, cfg, progress=False)
    Registry(base / "registry").register(run, NAME)
    return base / "registry"


@pytest.fixture(scope="module")
def byo_client(neck6d_registry: Path) -> Iterator[TestClient]:
    settings = make_settings(neck6d_registry, models=[NAME])
    manager = build_manager(settings)
    manager.load_all(settings.models)
    with TestClient(create_app(settings, manager), raise_server_exceptions=False) as client:
        yield client


def test_inference_api_lists_a_neck6d_model_with_its_anatomy_and_muscles(
    byo_client: TestClient, neck6d: NeckModel
) -> None:
    listed = {m["name"]: m for m in byo_client.get("/v1/models").json()["models"]}
    assert listed[NAME]["anatomy_hash"] == neck6d.anatomy_hash
    assert listed[NAME]["output_columns"] == list(neck6d.muscle_names)
    assert len(listed[NAME]["input_columns"]) == 2 + neck6d.n_muscles


def test_inference_api_answers_a_neck6d_state_with_72_activations_in_its_muscle_order(
    byo_client: TestClient, neck6d_registry: Path, neck6d: NeckModel
) -> None:
    gaze, acts = [6.0, -4.0], np.linspace(0.0, 0.3, neck6d.n_muscles).round(4).tolist()
    r = byo_client.post(
        "/v1/activations?muscles=true",
        content=orjson.dumps({"model": NAME, "gaze_error_deg": gaze, "activations": acts}),
    )
    assert r.status_code == 200, r.text
    body = r.json()
    assert len(body["activations"]) == neck6d.n_muscles == 72
    assert body["muscles"] == list(neck6d.muscle_names)
    x = np.concatenate([np.asarray(gaze) * (math.pi / 180.0), acts]).astype(np.float32)[None, :]
    onnx = Registry(neck6d_registry).version(NAME, 1).onnx_path
    assert np.array_equal(np.asarray(body["activations"], dtype=np.float32), ort_run(onnx, x)[0])
