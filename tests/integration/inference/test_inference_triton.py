"""A real Open Inference Protocol client (tritonclient.http) against a real server: identical results to a direct
ONNX Runtime call, with binary and JSON tensors, versions, request ids, compression, metadata and health."""

from __future__ import annotations

import numpy as np
import pytest
import tritonclient.http as httpclient
from inference_fixtures import DEEP, SHALLOW, ModelSet, Server, ort_session, raw_inputs
from tritonclient.utils import InferenceServerException

from neckhead.modelcard.registry import Registry

N_IN = {DEEP: 74, SHALLOW: 3}
SERVED = {DEEP: 2, SHALLOW: 1}


@pytest.fixture
def triton(server: Server) -> httpclient.InferenceServerClient:
    client = httpclient.InferenceServerClient(url=f"127.0.0.1:{server.port}", connection_timeout=10, network_timeout=30)
    yield client
    client.close()


def direct(models: ModelSet, name: str, x: np.ndarray, version: int | None = None) -> np.ndarray:
    session = ort_session(Registry(models.registry).version(name, version or SERVED[name]).onnx_path)
    out: np.ndarray = session.run(None, {"input": x})[0]
    return out


def test_health_and_server_metadata(triton: httpclient.InferenceServerClient) -> None:
    assert triton.is_server_live() and triton.is_server_ready()
    meta = triton.get_server_metadata()
    assert meta["name"] == "neckhead" and "binary_tensor_data" in meta["extensions"]


@pytest.mark.parametrize("name", [DEEP, SHALLOW])
def test_model_metadata_and_readiness(triton: httpclient.InferenceServerClient, name: str) -> None:
    assert triton.is_model_ready(name)
    assert triton.is_model_ready(name, str(SERVED[name]))
    meta = triton.get_model_metadata(name)
    assert meta["platform"] == "onnx_onnxv1"
    assert meta["inputs"] == [{"name": "input", "datatype": "FP32", "shape": [-1, N_IN[name]]}]
    assert meta["outputs"] == [{"name": "activations", "datatype": "FP32", "shape": [-1, 72]}]


@pytest.mark.parametrize("binary_in", [True, False], ids=["binary-in", "json-in"])
@pytest.mark.parametrize("binary_out", [True, False], ids=["binary-out", "json-out"])
@pytest.mark.parametrize("name", [DEEP, SHALLOW])
@pytest.mark.parametrize("rows", [1, 7, 256])
def test_triton_client_results_equal_a_direct_onnx_runtime_call(
    triton: httpclient.InferenceServerClient, models: ModelSet, name: str, rows: int, binary_in: bool, binary_out: bool
) -> None:
    x = raw_inputs(N_IN[name], rows, seed=rows)
    inp = httpclient.InferInput("input", list(x.shape), "FP32")
    inp.set_data_from_numpy(x, binary_data=binary_in)
    out = httpclient.InferRequestedOutput("activations", binary_data=binary_out)
    result = triton.infer(name, [inp], outputs=[out], request_id=f"r-{rows}")
    y = result.as_numpy("activations")
    assert y.dtype == np.float32 and y.shape == (rows, 72)
    assert np.array_equal(y, direct(models, name, x))
    response = result.get_response()
    assert response["id"] == f"r-{rows}" and response["model_name"] == name
    assert response["model_version"] == str(SERVED[name])


def test_default_outputs_come_back_binary_and_equal(triton: httpclient.InferenceServerClient, models: ModelSet) -> None:
    x = raw_inputs(74, 3, seed=1)
    inp = httpclient.InferInput("input", list(x.shape), "FP32")
    inp.set_data_from_numpy(x)
    result = triton.infer(DEEP, [inp])  # no outputs: the client asks for binary_data_output
    assert result.get_output("activations")["parameters"]["binary_data_size"] == 3 * 72 * 4
    assert np.array_equal(result.as_numpy("activations"), direct(models, DEEP, x))


def test_an_explicit_model_version(triton: httpclient.InferenceServerClient, models: ModelSet) -> None:
    x = raw_inputs(74, 2, seed=4)
    inp = httpclient.InferInput("input", list(x.shape), "FP32")
    inp.set_data_from_numpy(x)
    result = triton.infer(DEEP, [inp], model_version="2")
    assert result.get_response()["model_version"] == "2"
    assert np.array_equal(result.as_numpy("activations"), direct(models, DEEP, x, 2))


@pytest.mark.parametrize("algorithm", ["gzip", "deflate"])
def test_compressed_requests(triton: httpclient.InferenceServerClient, models: ModelSet, algorithm: str) -> None:
    x = raw_inputs(74, 16, seed=6)
    inp = httpclient.InferInput("input", list(x.shape), "FP32")
    inp.set_data_from_numpy(x)
    result = triton.infer(DEEP, [inp], request_compression_algorithm=algorithm)
    assert np.array_equal(result.as_numpy("activations"), direct(models, DEEP, x))


def test_errors_reach_the_triton_client_with_the_server_message(triton: httpclient.InferenceServerClient) -> None:
    x = raw_inputs(74, 1)
    inp = httpclient.InferInput("input", list(x.shape), "FP32")
    inp.set_data_from_numpy(x)
    with pytest.raises(InferenceServerException, match="no model named 'nope'"):
        triton.infer("nope", [inp])
    with pytest.raises(InferenceServerException, match="no loaded version '7'"):
        triton.infer(DEEP, [inp], model_version="7")
    wrong = httpclient.InferInput("input", [1, 74], "FP64")
    wrong.set_data_from_numpy(x.astype(np.float64))
    with pytest.raises(InferenceServerException, match="datatype 'FP64'; model 'sda-tiny' v2 takes FP32"):
        triton.infer(DEEP, [wrong])
    assert not triton.is_model_ready("nope")
