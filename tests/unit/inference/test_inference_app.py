"""The app in process (real models, real ONNX Runtime): every endpoint's answer, against a direct ONNX Runtime call."""

from __future__ import annotations

import json
import logging
import math
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import orjson
import pytest
from fastapi.testclient import TestClient
from inference_fixtures import (
    API_KEY,
    DEEP,
    SHALLOW,
    STATE,
    ModelSet,
    copy_registry,
    make_settings,
    ort_run,
    raw_inputs,
)

from neckhead.inference.app import build_manager, create_app
from neckhead.inference.models import ModelManager
from neckhead.modelcard.registry import Registry

ARCH_N_IN = {DEEP: 74, SHALLOW: 3, STATE: 7}


def onnx_of(models: ModelSet, name: str, version: int = 1) -> Path:
    return Registry(models.registry).version(name, version).onnx_path


def oip_json(x: np.ndarray, **extra: object) -> bytes:
    return orjson.dumps(
        {"inputs": [{"name": "input", "shape": list(x.shape), "datatype": "FP32", "data": x.ravel().tolist()}], **extra}
    )


def oip_binary(x: np.ndarray, binary_output: bool = True) -> tuple[bytes, dict[str, str]]:
    raw = x.astype("<f4").tobytes()
    header = orjson.dumps(
        {
            "inputs": [
                {
                    "name": "input",
                    "shape": list(x.shape),
                    "datatype": "FP32",
                    "parameters": {"binary_data_size": len(raw)},
                }
            ],
            "parameters": {"binary_data_output": binary_output},
        }
    )
    return header + raw, {"Inference-Header-Content-Length": str(len(header))}


def decode_binary(content: bytes, header_length: str) -> tuple[dict[str, object], np.ndarray]:
    n = int(header_length)
    header = json.loads(content[:n])
    (out,) = header["outputs"]
    y = np.frombuffer(content[n:], dtype="<f4").reshape(out["shape"])
    assert out["parameters"]["binary_data_size"] == len(content) - n
    return header, y


# ---- /v1/activations ---------------------------------------------------------------------------------------------
def test_v1_activations_one_state_equals_onnx_runtime_on_the_converted_input(
    client: TestClient, models: ModelSet
) -> None:
    gaze = [12.5, -7.25]
    acts = np.linspace(0.0, 0.5, 72).round(4).tolist()
    r = client.post("/v1/activations", content=orjson.dumps({"gaze_error_deg": gaze, "activations": acts}))
    assert r.status_code == 200, r.text
    body = r.json()
    x = np.concatenate([np.asarray(gaze) * (math.pi / 180.0), acts]).astype(np.float32)[None, :]
    expected = ort_run(onnx_of(models, DEEP, 2), x)[0]
    assert body["model"] == DEEP and body["version"] == 2  # the newest: nothing promoted
    assert np.array_equal(np.asarray(body["activations"], dtype=np.float32), expected)
    assert "muscles" not in body


def test_v1_activations_batch_returns_one_row_per_state(client: TestClient, models: ModelSet) -> None:
    rng = np.random.default_rng(3)
    gaze, acts = rng.uniform(-30, 30, (5, 2)), rng.uniform(0, 0.4, (5, 72))
    r = client.post(
        "/v1/activations", content=orjson.dumps({"gaze_error_deg": gaze.tolist(), "activations": acts.tolist()})
    )
    assert r.status_code == 200, r.text
    got = np.asarray(r.json()["activations"], dtype=np.float32)
    x = np.concatenate([gaze * (math.pi / 180.0), acts], axis=1).astype(np.float32)
    assert got.shape == (5, 72)
    assert np.array_equal(got, ort_run(onnx_of(models, DEEP, 2), x))


def test_v1_activations_muscles_flag_returns_the_card_muscle_order(client: TestClient, models: ModelSet) -> None:
    r = client.post(
        "/v1/activations?muscles=true", content=orjson.dumps({"gaze_error_deg": [0, 0], "activations": [0.1] * 72})
    )
    card = Registry(models.registry).version(DEEP, 1).card
    assert r.json()["muscles"] == card["outputs"][0]["columns"]
    assert len(r.json()["muscles"]) == 72


def test_v1_activations_for_the_shallow_model_take_the_target_forward_vector(
    client: TestClient, models: ModelSet
) -> None:
    forward = [0.9, 0.3, math.sqrt(1 - 0.81 - 0.09)]
    r = client.post("/v1/activations", content=orjson.dumps({"model": SHALLOW, "target_forward": forward}))
    assert r.status_code == 200, r.text
    expected = ort_run(onnx_of(models, SHALLOW), np.asarray([forward], dtype=np.float32))[0]
    assert np.array_equal(np.asarray(r.json()["activations"], dtype=np.float32), expected)


def test_v1_activations_for_the_state_model_take_head_direction_and_gravity(
    client: TestClient, models: ModelSet
) -> None:
    body = {
        "model": STATE,
        "gaze_error_deg": [5.0, 2.0],
        "head_direction_deg": [-10.0, 20.0],
        "gravity_base": [0.1, 0.0, -math.sqrt(0.99)],
    }
    r = client.post("/v1/activations", content=orjson.dumps(body))
    assert r.status_code == 200, r.text
    x = np.concatenate([np.asarray([5.0, 2.0, -10.0, 20.0]) * (math.pi / 180.0), body["gravity_base"]])
    expected = ort_run(onnx_of(models, STATE), x.astype(np.float32)[None, :])[0]
    assert np.array_equal(np.asarray(r.json()["activations"], dtype=np.float32), expected)


@pytest.mark.parametrize("norm_g", [0.6, 1.4, 1.9])
def test_v1_activations_for_the_state_model_take_a_wagon_s_effective_gravity(
    client: TestClient, models: ModelSet, norm_g: float
) -> None:
    """Under a bump or braking the sensed specific force is not 1 g long; the state model must still be served."""
    body = {"model": STATE, "gaze_error_deg": [0, 0], "head_direction_deg": [0, 0], "gravity_base": [0, 0, -norm_g]}
    r = client.post("/v1/activations", content=orjson.dumps(body))
    assert r.status_code == 200, r.text


@pytest.mark.parametrize("norm_g", [0.1, 2.5])
def test_v1_activations_refuse_an_implausible_effective_gravity(client: TestClient, norm_g: float) -> None:
    vector = [0.0, 0.0, -norm_g] if norm_g <= 2 else [1.5, 0.0, -2.0]
    body = {"model": STATE, "gaze_error_deg": [0, 0], "head_direction_deg": [0, 0], "gravity_base": vector}
    r = client.post("/v1/activations", content=orjson.dumps(body))
    assert r.status_code == 422 and "gravity_base must have a norm within [0.25, 2] g" in r.text, r.text


def test_v1_activations_for_a_pinned_version_use_that_version(tmp_path: Path, models: ModelSet) -> None:
    registry = copy_registry(models, tmp_path / "registry")
    settings = make_settings(registry, models=[DEEP])
    manager = build_manager(settings)
    manager.load_all(settings.models)  # serves v2, the newest
    manager.install(manager.load(Registry(registry).version(DEEP, 1), f"{DEEP}@v1"))  # v1 loaded beside it
    manager.install(manager.load(Registry(registry).version(DEEP, 2), f"{DEEP}@v2"))  # v2 served again
    with TestClient(create_app(settings, manager)) as c:
        body = {"gaze_error_deg": [3.0, 4.0], "activations": [0.2] * 72}
        default = c.post("/v1/activations", content=orjson.dumps(body)).json()
        pinned = c.post("/v1/activations", content=orjson.dumps({**body, "version": 1})).json()
    assert default["version"] == 2 and pinned["version"] == 1
    assert default["activations"] != pinned["activations"]


# ---- /v1/models ----------------------------------------------------------------------------------------------
def test_v1_models_lists_every_served_model_with_columns_and_fields(client: TestClient, models: ModelSet) -> None:
    listing = client.get("/v1/models").json()
    assert listing["default"] == DEEP and listing["ready"] is True
    by_name = {m["name"]: m for m in listing["models"]}
    assert set(by_name) == {DEEP, SHALLOW, STATE}
    deep = by_name[DEEP]
    card = Registry(models.registry).version(DEEP, 2).card
    assert deep["version"] == 2  # the newest, nothing promoted
    assert deep["arch"] == "sda" and deep["anatomy_hash"] == card["anatomy_hash"]
    assert deep["output_columns"] == card["outputs"][0]["columns"] and len(deep["output_columns"]) == 72
    assert deep["input_columns"] == card["inputs"][0]["columns"]
    assert [f["name"] for f in deep["v1_fields"]] == ["gaze_error_deg", "activations"]
    assert deep["registry_versions"] == [1, 2] and deep["sha256"] == card["onnx"]["sha256"]
    assert [f["name"] for f in by_name[SHALLOW]["v1_fields"]] == ["target_forward"]
    assert [f["name"] for f in by_name[STATE]["v1_fields"]] == ["gaze_error_deg", "head_direction_deg", "gravity_base"]
    assert client.get(f"/v1/models/{SHALLOW}").json()["arch"] == "shallow"


# ---- OIP v2 -------------------------------------------------------------------------------------------------------
def test_oip_server_metadata_and_health(client: TestClient) -> None:
    assert client.get("/v2").json() == {"name": "neckhead", "version": "0.1.0", "extensions": ["binary_tensor_data"]}
    assert client.get("/v2/health/live").status_code == 200
    assert client.get("/v2/health/ready").json() == {"ready": True}


@pytest.mark.parametrize("name", [DEEP, SHALLOW])
def test_oip_model_metadata_comes_from_the_onnx_session(client: TestClient, name: str) -> None:
    meta = client.get(f"/v2/models/{name}").json()
    assert meta["platform"] == "onnx_onnxv1" and meta["name"] == name
    assert meta["inputs"] == [{"name": "input", "datatype": "FP32", "shape": [-1, ARCH_N_IN[name]]}]
    assert meta["outputs"] == [{"name": "activations", "datatype": "FP32", "shape": [-1, 72]}]
    version = meta["versions"][-1]
    assert client.get(f"/v2/models/{name}/versions/{version}").json()["inputs"] == meta["inputs"]
    assert client.get(f"/v2/models/{name}/ready").json()["ready"] is True


@pytest.mark.parametrize("name", [DEEP, SHALLOW])
def test_oip_infer_json_equals_onnx_runtime_bit_for_bit_and_echoes_the_id(
    client: TestClient, models: ModelSet, name: str
) -> None:
    x = raw_inputs(ARCH_N_IN[name], 4, seed=11)
    r = client.post(f"/v2/models/{name}/infer", content=oip_json(x, id="req-7"))
    assert r.status_code == 200, r.text
    body = r.json()
    version = 2 if name == DEEP else 1
    assert body["id"] == "req-7" and body["model_name"] == name and body["model_version"] == str(version)
    (out,) = body["outputs"]
    assert out["name"] == "activations" and out["datatype"] == "FP32" and out["shape"] == [4, 72]
    y = np.asarray(out["data"], dtype=np.float32).reshape(4, 72)
    assert np.array_equal(y, ort_run(onnx_of(models, name, version), x))


@pytest.mark.parametrize("name", [DEEP, SHALLOW])
def test_oip_infer_binary_extension_equals_onnx_runtime_bit_for_bit(
    client: TestClient, models: ModelSet, name: str
) -> None:
    x = raw_inputs(ARCH_N_IN[name], 256, seed=5)
    body, headers = oip_binary(x)
    r = client.post(f"/v2/models/{name}/infer", content=body, headers=headers)
    assert r.status_code == 200, r.text
    assert r.headers["content-type"] == "application/octet-stream"
    header, y = decode_binary(r.content, r.headers["inference-header-content-length"])
    assert header["outputs"][0]["shape"] == [256, 72]  # type: ignore[index]
    assert np.array_equal(y, ort_run(onnx_of(models, name, 2 if name == DEEP else 1), x))


def test_oip_binary_input_with_json_output(client: TestClient, models: ModelSet) -> None:
    x = raw_inputs(74, 2, seed=8)
    body, headers = oip_binary(x, binary_output=False)
    r = client.post(f"/v2/models/{DEEP}/infer", content=body, headers=headers)
    assert r.status_code == 200 and "inference-header-content-length" not in r.headers
    y = np.asarray(r.json()["outputs"][0]["data"], dtype=np.float32).reshape(2, 72)
    assert np.array_equal(y, ort_run(onnx_of(models, DEEP, 2), x))


def test_oip_infer_on_a_version_route_uses_that_version(client: TestClient, models: ModelSet) -> None:
    x = raw_inputs(74, 3, seed=2)
    r = client.post(f"/v2/models/{DEEP}/versions/2/infer", content=oip_json(x))
    assert r.status_code == 200 and r.json()["model_version"] == "2"
    y = np.asarray(r.json()["outputs"][0]["data"], dtype=np.float32).reshape(3, 72)
    assert np.array_equal(y, ort_run(onnx_of(models, DEEP, 2), x))


def test_oip_nested_row_major_data_is_accepted(client: TestClient, models: ModelSet) -> None:
    x = raw_inputs(3, 2, seed=4)
    body = {"inputs": [{"name": "input", "shape": [2, 3], "datatype": "FP32", "data": x.tolist()}]}
    r = client.post(f"/v2/models/{SHALLOW}/infer", content=orjson.dumps(body))
    y = np.asarray(r.json()["outputs"][0]["data"], dtype=np.float32).reshape(2, 72)
    assert np.array_equal(y, ort_run(onnx_of(models, SHALLOW), x))


def test_oip_gzip_request_body_is_decompressed(client: TestClient, models: ModelSet) -> None:
    import gzip

    x = raw_inputs(74, 2, seed=9)
    r = client.post(
        f"/v2/models/{DEEP}/infer", content=gzip.compress(oip_json(x)), headers={"Content-Encoding": "gzip"}
    )
    assert r.status_code == 200, r.text
    y = np.asarray(r.json()["outputs"][0]["data"], dtype=np.float32).reshape(2, 72)
    assert np.array_equal(y, ort_run(onnx_of(models, DEEP, 2), x))


# ---- live vs ready -------------------------------------------------------------------------------------------
class GatedManager(ModelManager):
    """Loads only once the test opens the gate: the app is up (live) while its models are still loading."""

    def __init__(self, gate: threading.Event, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.gate = gate

    def load_all(self, refs: Sequence[str]) -> None:
        assert self.gate.wait(30)
        super().load_all(refs)


def test_live_is_not_ready_while_models_load_then_ready_once_warm(models: ModelSet) -> None:
    settings = make_settings(models.registry, models=[DEEP])
    gate = threading.Event()
    base = build_manager(settings)
    manager = GatedManager(gate, base.registry, base.ort_options, warmup_iterations=2)
    with TestClient(create_app(settings, manager), raise_server_exceptions=False) as c:
        assert c.get("/v2/health/live").status_code == 200
        ready = c.get("/v2/health/ready")
        assert ready.status_code == 503 and "loading" in ready.json()["error"]
        infer = c.post(f"/v2/models/{DEEP}/infer", content=oip_json(raw_inputs(74, 1)))
        assert infer.status_code == 503 and "not ready" in infer.json()["error"]
        v1 = c.post("/v1/activations", content=b"{}")
        assert v1.status_code == 503 and v1.headers["content-type"] == "application/problem+json"
        assert c.get(f"/v2/models/{DEEP}/ready").status_code == 503
        gate.set()
        deadline = time.monotonic() + 30
        while c.get("/v2/health/ready").status_code != 200 and time.monotonic() < deadline:
            time.sleep(0.02)
        assert c.get("/v2/health/ready").json() == {"ready": True}
        assert c.post(f"/v2/models/{DEEP}/infer", content=oip_json(raw_inputs(74, 1))).status_code == 200


def test_the_lifespan_loads_and_warms_the_models_then_reports_ready(models: ModelSet) -> None:
    settings = make_settings(models.registry, models=[DEEP, SHALLOW])
    app = create_app(settings)
    with TestClient(app) as c:
        for _ in range(200):
            if c.get("/v2/health/ready").status_code == 200:
                break
            time.sleep(0.05)
        assert c.get("/v2/health/ready").status_code == 200
        assert {m["name"] for m in c.get("/v1/models").json()["models"]} == {DEEP, SHALLOW}


def test_a_failed_load_is_reported_and_fatal(models: ModelSet, tmp_path: Path) -> None:
    registry = copy_registry(models, tmp_path / "registry")
    onnx = registry / DEEP / "v2" / "model.onnx"
    onnx.chmod(0o644)
    onnx.write_bytes(onnx.read_bytes()[:-1] + b"\x00")  # the card's sha256 no longer matches
    settings = make_settings(registry, models=[DEEP])
    fatal: list[BaseException] = []
    app = create_app(settings, on_fatal=fatal.append)
    with TestClient(app) as c:
        for _ in range(200):
            if fatal:
                break
            time.sleep(0.05)
        ready = c.get("/v2/health/ready")
    assert fatal and "sha256" in str(fatal[0])
    assert ready.status_code == 503 and "sha256" in ready.json()["error"]


# ---- request ids, logs, metrics ------------------------------------------------------------------------------
def test_request_id_is_echoed_or_generated(client: TestClient) -> None:
    assert client.get("/v2/health/live", headers={"X-Request-ID": "abc-123"}).headers["x-request-id"] == "abc-123"
    generated = client.get("/v2/health/live").headers["x-request-id"]
    assert len(generated) == 32 and generated != "abc-123"
    bad = client.get("/v2/health/live", headers={"X-Request-ID": "no spaces allowed"}).headers["x-request-id"]
    assert bad != "no spaces allowed"


def test_access_log_lines_carry_the_request_id(models: ModelSet, caplog: pytest.LogCaptureFixture) -> None:
    settings = make_settings(models.registry, models=[SHALLOW], access_log=True)
    manager = build_manager(settings)
    manager.load_all(settings.models)
    with TestClient(create_app(settings, manager)) as c, caplog.at_level(logging.INFO, "neckhead.inference.access"):
        c.post("/v1/activations", content=b"{not json", headers={"X-Request-ID": "trace-42"})
    records = [r for r in caplog.records if r.name == "neckhead.inference.access"]
    assert records, "no access log record"
    from neckhead.inference.logs import JsonFormatter

    line = json.loads(JsonFormatter().format(records[-1]))
    assert line["request_id"] == "trace-42" and line["status"] == 400 and line["route"] == "/v1/activations"
    assert line["method"] == "POST" and line["duration_ms"] >= 0


def test_metrics_count_requests_by_route_and_status_and_report_models(client: TestClient) -> None:
    client.post("/v1/activations", content=orjson.dumps({"gaze_error_deg": [1, 1], "activations": [0.1] * 72}))
    client.post(f"/v2/models/{DEEP}/infer", content=b"nope")
    text = client.get("/metrics").text
    assert 'neckhead_http_requests_total{method="POST",route="/v1/activations",status="200"}' in text
    assert 'neckhead_http_requests_total{method="POST",route="/v2/models/{name}/infer",status="400"}' in text
    assert 'neckhead_inference_batch_size_bucket{le="1.0",model="sda-tiny"}' in text
    assert 'neckhead_model_serving_version{model="sda-tiny"} 2.0' in text
    assert "neckhead_http_request_duration_seconds_bucket" in text and "neckhead_ready 1.0" in text


def test_openapi_documents_every_route_and_the_docs_page_renders(client: TestClient) -> None:
    spec = client.get("/openapi.json").json()
    for path in (
        "/v1/activations",
        "/v1/models",
        "/v1/models/{name}/promote",
        "/v2",
        "/v2/health/live",
        "/v2/health/ready",
        "/v2/models/{name}",
        "/v2/models/{name}/ready",
        "/v2/models/{name}/infer",
        "/v2/models/{name}/versions/{version}/infer",
        "/metrics",
    ):
        assert path in spec["paths"], path
    body = spec["paths"]["/v1/activations"]["post"]["requestBody"]["content"]["application/json"]["schema"]
    assert set(body["properties"]) >= {"gaze_error_deg", "activations", "target_forward"}
    assert "application/octet-stream" in spec["paths"]["/v2/models/{name}/infer"]["post"]["requestBody"]["content"]
    assert client.get("/docs").status_code == 200


# ---- admin: promote ------------------------------------------------------------------------------------------
@pytest.fixture
def admin_client(models: ModelSet, tmp_path: Path) -> TestClient:
    registry = copy_registry(models, tmp_path / "registry")
    settings = make_settings(registry, models=[f"{DEEP}@v1", SHALLOW])
    manager = build_manager(settings)
    manager.load_all(settings.models)
    return TestClient(create_app(settings, manager), raise_server_exceptions=False)


def test_promote_needs_the_api_key(admin_client: TestClient) -> None:
    missing = admin_client.post(f"/v1/models/{DEEP}/promote", json={"version": 2})
    assert missing.status_code == 401 and missing.headers["www-authenticate"] == "Bearer"
    assert missing.headers["content-type"] == "application/problem+json"
    wrong = admin_client.post(
        f"/v1/models/{DEEP}/promote", json={"version": 2}, headers={"Authorization": "Bearer " + "x" * 24}
    )
    assert wrong.status_code == 401 and wrong.json()["detail"] == "invalid API key"
    assert admin_client.get("/v1/models").json()["models"][0]["version"] == 1


@pytest.mark.parametrize("header", ["Authorization", "X-API-Key"])
def test_promote_with_the_key_swaps_the_served_version_and_persists_it(
    admin_client: TestClient, models: ModelSet, header: str
) -> None:
    value = f"Bearer {API_KEY}" if header == "Authorization" else API_KEY
    x = raw_inputs(74, 1, seed=1)
    before = admin_client.post(f"/v2/models/{DEEP}/infer", content=oip_json(x)).json()
    r = admin_client.post(f"/v1/models/{DEEP}/promote", json={"version": 2}, headers={header: value})
    assert r.status_code == 200, r.text
    assert r.json()["version"] == 2 and r.json()["previous_version"] == 1
    after = admin_client.post(f"/v2/models/{DEEP}/infer", content=oip_json(x)).json()
    assert before["model_version"] == "1" and after["model_version"] == "2"
    assert np.array_equal(
        np.asarray(after["outputs"][0]["data"], dtype=np.float32).reshape(1, 72), ort_run(onnx_of(models, DEEP, 2), x)
    )
    service = admin_client.app.state.service  # type: ignore[attr-defined]
    assert Registry(service.manager.registry.root).promoted(DEEP) == 2
    pinned_old = admin_client.post(f"/v2/models/{DEEP}/versions/1/infer", content=oip_json(x))
    assert pinned_old.status_code == 200 and pinned_old.json()["model_version"] == "1"  # the predecessor stays loaded
    assert 'neckhead_model_swaps_total{model="sda-tiny"} 1.0' in admin_client.get("/metrics").text


def test_promote_to_an_unknown_version_is_404_and_changes_nothing(admin_client: TestClient) -> None:
    r = admin_client.post(f"/v1/models/{DEEP}/promote", json={"version": 9}, headers={"X-API-Key": API_KEY})
    assert r.status_code == 404 and "has no v9 in the registry" in r.json()["detail"]
    assert admin_client.get(f"/v1/models/{DEEP}").json()["version"] == 1


def test_promote_an_unknown_model_is_404(admin_client: TestClient) -> None:
    r = admin_client.post("/v1/models/nope/promote", json={"version": 1}, headers={"X-API-Key": API_KEY})
    assert r.status_code == 404 and "nope" in r.json()["detail"]


def test_promote_without_a_version_takes_the_newest(admin_client: TestClient) -> None:
    r = admin_client.post(f"/v1/models/{DEEP}/promote", headers={"X-API-Key": API_KEY})
    assert r.status_code == 200 and r.json()["version"] == 2


def test_promote_with_a_malformed_body_is_422(admin_client: TestClient) -> None:
    r = admin_client.post(f"/v1/models/{DEEP}/promote", json={"version": "two"}, headers={"X-API-Key": API_KEY})
    assert r.status_code == 422 and r.headers["content-type"] == "application/problem+json"
    r = admin_client.post(
        f"/v1/models/{DEEP}/promote", json={"version": 2, "force": True}, headers={"X-API-Key": API_KEY}
    )
    assert r.status_code == 422 and "force" in r.json()["detail"]


def test_promote_a_model_loaded_from_a_path_is_a_conflict(models: ModelSet) -> None:
    settings = make_settings(models.registry, models=[str(models.runs["shallow-v1"])])
    manager = build_manager(settings)
    manager.load_all(settings.models)
    with TestClient(create_app(settings, manager)) as c:
        name = c.get("/v1/models").json()["models"][0]["name"]
        r = c.post(f"/v1/models/{name}/promote", json={"version": 1}, headers={"X-API-Key": API_KEY})
    assert r.status_code == 409 and "from a path" in r.json()["detail"]


def test_admin_routes_are_disabled_in_dev_without_a_key(models: ModelSet) -> None:
    settings = make_settings(models.registry, models=[SHALLOW], api_key=None)
    manager = build_manager(settings)
    manager.load_all(settings.models)
    with TestClient(create_app(settings, manager)) as c:
        r = c.post(f"/v1/models/{SHALLOW}/promote", json={"version": 1}, headers={"X-API-Key": "anything"})
    assert r.status_code == 403 and "NECKHEAD_API_KEY" in r.json()["detail"]


def test_promote_reads_a_json_body_whatever_its_content_type(admin_client: TestClient) -> None:
    """curl -d sends application/x-www-form-urlencoded; the body is still JSON and must be read as such."""
    r = admin_client.post(
        f"/v1/models/{DEEP}/promote",
        content=b'{"version": 2}',
        headers={"X-API-Key": API_KEY, "Content-Type": "application/x-www-form-urlencoded"},
    )
    assert r.status_code == 200 and r.json()["version"] == 2
    bad = admin_client.post(f"/v1/models/{DEEP}/promote", content=b'{"version": 2', headers={"X-API-Key": API_KEY})
    assert bad.status_code == 400 and bad.headers["content-type"] == "application/problem+json"
