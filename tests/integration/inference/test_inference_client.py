"""neckhead.clients.inference.InferenceClient against a real server: the API the simulation loop builds on."""

from __future__ import annotations

import math

import numpy as np
import pytest
from inference_fixtures import DEEP, SHALLOW, ModelSet, Server, free_port, ort_session, raw_inputs

from neckhead.clients.inference import InferenceClient, InferenceError
from neckhead.modelcard.registry import Registry


def direct(models: ModelSet, name: str, version: int, x: np.ndarray) -> np.ndarray:
    out: np.ndarray = ort_session(Registry(models.registry).version(name, version).onnx_path).run(None, {"input": x})[0]
    return out


@pytest.mark.parametrize("binary", [True, False], ids=["binary", "json"])
@pytest.mark.parametrize(("name", "n_in", "version"), [(DEEP, 74, 2), (SHALLOW, 3, 1)])
def test_infer_equals_a_direct_onnx_runtime_run_bit_for_bit(
    server: Server, models: ModelSet, binary: bool, name: str, n_in: int, version: int
) -> None:
    x = raw_inputs(n_in, 9, seed=n_in)
    with InferenceClient(server.url, name, binary=binary) as client:
        batch = client.infer(x)
        single = client.infer(x[0])
    assert batch.dtype == np.float32 and batch.shape == (9, 72)
    assert np.array_equal(batch, direct(models, name, version, x))
    assert single.shape == (72,) and np.array_equal(single, direct(models, name, version, x[:1])[0])


def test_infer_converts_float64_inputs_to_the_float32_contract(server: Server, models: ModelSet) -> None:
    x = raw_inputs(74, 2).astype(np.float64)
    with InferenceClient(server.url, DEEP) as client:
        assert np.array_equal(client.infer(x), direct(models, DEEP, 2, x.astype(np.float32)))


def test_a_pinned_version(server: Server, models: ModelSet) -> None:
    x = raw_inputs(74, 2)
    with InferenceClient(server.url, DEEP, version=2) as client:
        assert np.array_equal(client.infer(x), direct(models, DEEP, 2, x))
        assert client.model_info()["version"] == 2


def test_activations_one_state_and_a_batch(server: Server, models: ModelSet) -> None:
    gaze, acts = np.array([8.0, -3.0]), np.full(72, 0.12)
    with InferenceClient(server.url, DEEP) as client:
        one = client.activations(gaze, acts)
        two = client.activations(np.stack([gaze, -gaze]), np.stack([acts, acts]))
    x = np.concatenate([gaze * (math.pi / 180.0), acts]).astype(np.float32)[None]
    assert one.shape == (72,) and np.array_equal(one, direct(models, DEEP, 2, x)[0])
    assert two.shape == (2, 72) and np.array_equal(two[0], one)


def test_model_info_names_the_muscle_order_and_columns(server: Server, models: ModelSet) -> None:
    card = Registry(models.registry).version(DEEP, 2).card
    with InferenceClient(server.url, DEEP) as client:
        info = client.model_info()
    assert info["name"] == DEEP and info["version"] == 2 and info["arch"] == "sda"
    assert info["anatomy_hash"] == card["anatomy_hash"]
    assert info["output_columns"] == card["outputs"][0]["columns"] and len(info["output_columns"]) == 72
    assert info["input_columns"] == card["inputs"][0]["columns"]


def test_ready(server: Server) -> None:
    with InferenceClient(server.url, DEEP) as client:
        assert client.ready()
    with InferenceClient(server.url, "nope") as client:
        assert not client.ready()
    with InferenceClient(f"http://127.0.0.1:{free_port()}", DEEP, timeout_s=1.0) as client:
        assert not client.ready()


def test_server_errors_raise_inference_error_with_the_server_message(server: Server) -> None:
    with InferenceClient(server.url, DEEP) as client:
        with pytest.raises(InferenceError, match="model 'sda-tiny' v2 takes \\[batch, 74\\]") as err:
            client.infer(np.zeros((1, 73), np.float32))
        assert err.value.status == 400
        with pytest.raises(InferenceError, match="activations must be 72 numbers") as err:
            client.activations([1.0, 2.0], np.zeros(71))
        assert err.value.status == 422
        with pytest.raises(InferenceError, match="non-finite"):
            client.infer(np.full((1, 74), np.nan, np.float32))
    with InferenceClient(server.url, "nope") as client:
        with pytest.raises(InferenceError, match="no model named 'nope'") as err:
            client.infer(np.zeros((1, 74), np.float32))
        assert err.value.status == 404
        with pytest.raises(InferenceError, match="is not served"):
            client.model_info()


def test_a_connection_failure_raises_inference_error_naming_the_url() -> None:
    url = f"http://127.0.0.1:{free_port()}"
    with InferenceClient(url, DEEP, timeout_s=1.0) as client, pytest.raises(InferenceError, match=url) as err:
        client.infer(np.zeros((1, 74), np.float32))
    assert err.value.status is None and err.value.url is not None and err.value.url.startswith(url)
