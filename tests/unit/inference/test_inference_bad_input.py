"""Bad input: always a 4xx with a precise message (problem+json on /v1, the OIP {"error"} body on /v2), never a
5xx, and the app keeps answering good requests afterwards."""

from __future__ import annotations

import asyncio
import gzip
import math
import zlib
from typing import Any

import numpy as np
import orjson
import pytest
from fastapi.testclient import TestClient
from inference_fixtures import DEEP, SHALLOW, asgi_post

GOOD_V1 = {"gaze_error_deg": [10.0, -5.0], "activations": [0.1] * 72}
INFER = f"/v2/models/{DEEP}/infer"


def tensor(
    shape: list[Any], data: Any = None, datatype: str = "FP32", name: str = "input", **extra: Any
) -> dict[str, Any]:
    t: dict[str, Any] = {"name": name, "shape": shape, "datatype": datatype, **extra}
    if data is not None:
        t["data"] = data
    return t


def oip(*inputs: dict[str, Any], **extra: Any) -> bytes:
    return orjson.dumps({"inputs": list(inputs), **extra})


def binary(
    x: np.ndarray, size: int | None = None, header_length: int | None = None, trailing: bytes = b""
) -> tuple[bytes, dict[str, str]]:
    raw = x.astype("<f4").tobytes()
    header = orjson.dumps(
        {"inputs": [tensor(list(x.shape), parameters={"binary_data_size": len(raw) if size is None else size})]}
    )
    length = len(header) if header_length is None else header_length
    return header + raw + trailing, {"Inference-Header-Content-Length": str(length)}


def row(n: int = 74, value: float = 0.1) -> list[float]:
    return [value] * n


V1_CASES: list[tuple[str, bytes, int, str]] = [
    ("malformed-json", b'{"gaze_error_deg": [1, 2', 400, "malformed JSON"),
    ("empty-body", b"", 400, "malformed JSON"),
    ("not-an-object", b"[1, 2, 3]", 400, "JSON object"),
    ("nan-literal", b'{"gaze_error_deg": [NaN, 0], "activations": []}', 400, "no NaN or Infinity"),
    ("infinity-literal", b'{"gaze_error_deg": [Infinity, 0]}', 400, "no NaN or Infinity"),
    ("number-beyond-double", b'{"gaze_error_deg": [1e400, 0], "activations": []}', 400, "malformed JSON"),
    ("unknown-model", orjson.dumps({**GOOD_V1, "model": "nope"}), 404, "no model named 'nope'"),
    ("unknown-version", orjson.dumps({**GOOD_V1, "version": 7}), 404, "no loaded version"),
    ("version-not-integer", orjson.dumps({**GOOD_V1, "version": "2"}), 422, "version must be an integer"),
    ("version-boolean", orjson.dumps({**GOOD_V1, "version": True}), 422, "version must be an integer"),
    ("model-not-string", orjson.dumps({**GOOD_V1, "model": 3}), 422, "model must be a string"),
    (
        "missing-field",
        orjson.dumps({"gaze_error_deg": [1, 2]}),
        422,
        "takes gaze_error_deg [2] (degrees), activations [72] (activation 0..1): missing activations",
    ),
    ("unknown-field", orjson.dumps({**GOOD_V1, "target_forward": [1, 0, 0]}), 422, "unknown field target_forward"),
    ("wrong-width", orjson.dumps({**GOOD_V1, "activations": [0.1] * 71}), 422, "activations must be 72 numbers"),
    ("scalar-instead-of-array", orjson.dumps({**GOOD_V1, "gaze_error_deg": 5}), 422, "must be an array"),
    ("string-value", orjson.dumps({**GOOD_V1, "gaze_error_deg": ["10", 0]}), 422, "numbers only, found a string"),
    ("boolean-value", orjson.dumps({**GOOD_V1, "gaze_error_deg": [True, 0]}), 422, "found a boolean"),
    ("null-value", orjson.dumps({**GOOD_V1, "gaze_error_deg": [None, 0]}), 422, "found null"),
    ("nested-too-deep", orjson.dumps({**GOOD_V1, "gaze_error_deg": [[[1, 2]]]}), 422, "must be 2 numbers"),
    ("empty-batch", orjson.dumps({"gaze_error_deg": [], "activations": []}), 422, "is empty"),
    (
        "ragged-batch",
        orjson.dumps({"gaze_error_deg": [[1, 2], [3]], "activations": [row(72), row(72)]}),
        422,
        "gaze_error_deg[1] must be 2 numbers",
    ),
    (
        "batch-and-single-mixed",
        orjson.dumps({"gaze_error_deg": [[1, 2]], "activations": row(72)}),
        422,
        "send every field the same way",
    ),
    (
        "rows-disagree",
        orjson.dumps({"gaze_error_deg": [[1, 2], [3, 4]], "activations": [row(72)]}),
        422,
        "has 1 rows but gaze_error_deg has 2",
    ),
    (
        "activation-above-one",
        orjson.dumps({**GOOD_V1, "activations": [0.1] * 71 + [1.5]}),
        422,
        "activations[71] = 1.5 is out of range",
    ),
    (
        "gaze-pitch-beyond-90",
        orjson.dumps({**GOOD_V1, "gaze_error_deg": [0, 95]}),
        422,
        "gaze_error_deg[1] = 95 is out of range",
    ),
    ("huge-finite-value", orjson.dumps({**GOOD_V1, "gaze_error_deg": [1e300, 0]}), 422, "out of range"),
    (
        "shallow-non-unit-vector",
        orjson.dumps({"model": SHALLOW, "target_forward": [1, 1, 0]}),
        422,
        "must be a unit vector",
    ),
    (
        "batch-over-the-limit",
        orjson.dumps({"gaze_error_deg": [[0, 0]] * 4097, "activations": [row(72)] * 4097}),
        413,
        "exceeds the limit of 4096",
    ),
]


@pytest.mark.parametrize(("body", "status", "message"), [c[1:] for c in V1_CASES], ids=[c[0] for c in V1_CASES])
def test_v1_activations_refuses(client: TestClient, body: bytes, status: int, message: str) -> None:
    r = client.post("/v1/activations", content=body)
    assert r.status_code == status, r.text
    assert r.headers["content-type"] == "application/problem+json"
    problem = r.json()
    assert problem["status"] == status and problem["instance"] == "/v1/activations"
    assert message in problem["detail"], problem["detail"]
    assert problem["request_id"] == r.headers["x-request-id"]


def test_v1_422_names_the_fields_the_model_needs(client: TestClient) -> None:
    r = client.post("/v1/activations", content=orjson.dumps({"model": SHALLOW, "gaze_error_deg": [1, 2]}))
    assert r.status_code == 422
    assert [f["name"] for f in r.json()["fields"]] == ["target_forward"]
    assert (
        "takes target_forward [3] (unit vector): missing target_forward; unknown field gaze_error_deg"
        in r.json()["detail"]
    )


def test_v1_invalid_query_flag_is_422(client: TestClient) -> None:
    r = client.post("/v1/activations?muscles=maybe", content=orjson.dumps(GOOD_V1))
    assert r.status_code == 422 and r.headers["content-type"] == "application/problem+json"
    assert "muscles" in r.json()["detail"]


X1 = np.full((1, 74), 0.1, dtype=np.float32)
NAN = X1.copy()
NAN[0, 5] = np.nan
INF = X1.copy()
INF[0, 0] = np.inf

V2_CASES: list[tuple[str, str, bytes, dict[str, str], int, str]] = [
    ("unknown-model", "/v2/models/nope/infer", oip(tensor([1, 74], row())), {}, 404, "no model named 'nope'"),
    (
        "unknown-version",
        f"/v2/models/{DEEP}/versions/9/infer",
        oip(tensor([1, 74], row())),
        {},
        404,
        "no loaded version '9'",
    ),
    (
        "non-numeric-version",
        f"/v2/models/{DEEP}/versions/latest/infer",
        oip(tensor([1, 74], row())),
        {},
        404,
        "no loaded version 'latest'",
    ),
    ("malformed-json", INFER, b'{"inputs": [', {}, 400, "not valid JSON"),
    ("not-an-object", INFER, b'"hello"', {}, 400, "must be a JSON object"),
    ("no-inputs", INFER, b'{"outputs": []}', {}, 400, "request needs 'inputs'"),
    ("inputs-not-a-list", INFER, b'{"inputs": {"name": "input"}}', {}, 400, "request.inputs must be an array"),
    ("id-not-a-string", INFER, oip(tensor([1, 74], row()), id=5), {}, 400, "request.id must be a string"),
    (
        "wrong-datatype-fp64",
        INFER,
        oip(tensor([1, 74], row(), "FP64")),
        {},
        400,
        "datatype 'FP64'; model 'sda-tiny' v2 takes FP32",
    ),
    ("wrong-datatype-int32", INFER, oip(tensor([1, 74], [1] * 74, "INT32")), {}, 400, "datatype 'INT32'"),
    ("shape-data-length-mismatch", INFER, oip(tensor([2, 74], row())), {}, 400, "needs 148 values, data has 74"),
    ("wrong-feature-width", INFER, oip(tensor([1, 73], row(73))), {}, 400, "takes [batch, 74]"),
    ("shape-rank-1", INFER, oip(tensor([74], row())), {}, 400, "must be [batch, 74]"),
    ("shape-not-integers", INFER, oip(tensor([1.0, 74], row())), {}, 400, "two integers"),
    ("empty-batch", INFER, oip(tensor([0, 74], [])), {}, 400, "empty batch"),
    ("huge-batch", INFER, oip(tensor([100_000, 74], [])), {}, 413, "exceeds the limit of 4096"),
    (
        "string-in-data",
        INFER,
        oip(tensor([1, 74], ["0.1"] * 74)),
        {},
        400,
        "must hold numbers for FP32, found a string",
    ),
    ("boolean-in-data", INFER, oip(tensor([1, 74], [True, *row(73)])), {}, 400, "found a boolean"),
    ("null-in-data", INFER, oip(tensor([1, 74], [None, *row(73)])), {}, 400, "found null"),
    ("ragged-nested-data", INFER, oip(tensor([2, 74], [row(), [0.1]])), {}, 400, "needs 148 values, data has 75"),
    (
        "json-value-beyond-float32",
        INFER,
        oip(tensor([1, 74], [1e39, *row(73)])),
        {},
        400,
        "row 0, column 0 (ego_yaw_error_rad) is infinite",
    ),
    (
        "nan-literal",
        INFER,
        b'{"inputs": [{"name": "input", "shape": [1, 1], "datatype": "FP32", "data": [NaN]}]}',
        {},
        400,
        "not valid JSON",
    ),
    ("binary-nan", INFER, *binary(NAN), 400, "row 0, column 5"),
    ("binary-inf", INFER, *binary(INF), 400, "is infinite"),
    ("binary-size-mismatch", INFER, *binary(X1, size=100), 400, "binary_data_size is 100 bytes but shape [1, 74]"),
    ("binary-trailing-bytes", INFER, *binary(X1, trailing=b"\x00" * 8), 400, "add up to 296"),
    ("binary-missing-bytes", INFER, binary(X1)[0][:-8], binary(X1)[1], 400, "only 288 follow"),
    ("binary-without-header-length", INFER, binary(X1)[0], {}, 400, "needs the Inference-Header-Content-Length"),
    (
        "header-length-beyond-body",
        INFER,
        binary(X1)[0],
        {"Inference-Header-Content-Length": "99999"},
        400,
        "but the body has only",
    ),
    (
        "header-length-not-a-number",
        INFER,
        binary(X1)[0],
        {"Inference-Header-Content-Length": "12a"},
        400,
        "must be a non-negative integer",
    ),
    (
        "binary-and-data-both",
        INFER,
        oip(tensor([1, 74], row(), parameters={"binary_data_size": 296})),
        {},
        400,
        "both binary_data_size and data",
    ),
    (
        "unknown-input-name",
        INFER,
        oip(tensor([1, 74], row(), name="x")),
        {},
        400,
        "unexpected input 'x': model 'sda-tiny' v2 takes one input, 'input' (FP32, shape [-1, 74])",
    ),
    ("two-inputs", INFER, oip(tensor([1, 74], row()), tensor([1, 74], row())), {}, 400, "exactly one input"),
    (
        "unknown-output-name",
        INFER,
        oip(tensor([1, 74], row()), outputs=[{"name": "logits"}]),
        {},
        400,
        "unknown output 'logits'",
    ),
    (
        "classification-extension",
        INFER,
        oip(tensor([1, 74], row()), outputs=[{"name": "activations", "parameters": {"classification": 3}}]),
        {},
        400,
        "classification extension",
    ),
    (
        "binary-output-flag-not-boolean",
        INFER,
        oip(tensor([1, 74], row()), parameters={"binary_data_output": "yes"}),
        {},
        400,
        "binary_data_output must be a boolean",
    ),
    ("unsupported-content-encoding", INFER, b"xx", {"Content-Encoding": "br"}, 415, "unsupported Content-Encoding"),
    ("corrupt-gzip", INFER, b"not gzip at all", {"Content-Encoding": "gzip"}, 400, "not valid gzip data"),
    (
        "truncated-deflate",
        INFER,
        zlib.compress(oip(tensor([1, 74], row())))[:-6],
        {"Content-Encoding": "deflate"},
        400,
        "truncated",
    ),
    (
        "gzip-bomb",
        INFER,
        gzip.compress(b" " * (9 << 20)),
        {"Content-Encoding": "gzip"},
        413,
        "decompressed body exceeds the limit",
    ),
]


@pytest.mark.parametrize(
    ("path", "body", "headers", "status", "message"), [c[1:] for c in V2_CASES], ids=[c[0] for c in V2_CASES]
)
def test_oip_infer_refuses(
    client: TestClient, path: str, body: bytes, headers: dict[str, str], status: int, message: str
) -> None:
    r = client.post(path, content=body, headers=headers)
    assert r.status_code == status, r.text
    assert r.headers["content-type"] == "application/json"
    assert set(r.json()) == {"error"}
    assert message in r.json()["error"], r.json()["error"]


@pytest.mark.parametrize(
    ("method", "path", "status", "shape"),
    [
        ("GET", "/v2/models/nope", 404, "oip"),
        ("GET", "/v2/models/nope/ready", 404, "oip"),
        ("GET", f"/v2/models/{DEEP}/versions/5", 404, "oip"),
        ("GET", "/v2/nothing/here", 404, "oip"),
        ("GET", INFER, 405, "oip"),
        ("GET", "/v1/models/nope", 404, "problem"),
        ("GET", "/v1/nothing", 404, "problem"),
        ("PUT", "/v1/activations", 405, "problem"),
    ],
    ids=[
        "oip-metadata-unknown-model",
        "oip-ready-unknown-model",
        "oip-metadata-unknown-version",
        "oip-unknown-route",
        "oip-wrong-method",
        "v1-unknown-model",
        "v1-unknown-route",
        "v1-wrong-method",
    ],
)
def test_unknown_models_routes_and_methods(client: TestClient, method: str, path: str, status: int, shape: str) -> None:
    r = client.request(method, path)
    assert r.status_code == status
    if shape == "oip":
        assert r.headers["content-type"] == "application/json" and set(r.json()) == {"error"}
    else:
        assert r.headers["content-type"] == "application/problem+json" and r.json()["status"] == status


def test_body_over_the_limit_is_413_by_content_length(client: TestClient) -> None:
    big = b"[" + b"0," * (5 << 20) + b"0]"
    for path in ("/v1/activations", INFER):
        r = client.post(path, content=big)
        assert r.status_code == 413 and "the limit is 8388608 bytes" in r.text


def _asgi_call(
    app: Any, headers: list[tuple[bytes, bytes]], chunks: list[bytes], path: str = "/v1/activations"
) -> tuple[int, bytes, int]:
    """Drive the ASGI app directly: (status, body, how many body chunks it read)."""
    read = 0

    async def receive() -> dict[str, Any]:
        nonlocal read
        if read < len(chunks):
            read += 1
            return {"type": "http.request", "body": chunks[read - 1], "more_body": read < len(chunks)}
        await asyncio.sleep(3600)
        return {"type": "http.disconnect"}

    status, body = asgi_post(app, path, headers, receive)
    return status, body, read


def test_a_declared_oversize_body_is_refused_before_any_of_it_is_read(loaded_app: Any) -> None:
    status, body, read = _asgi_call(loaded_app, [(b"content-length", str(1 << 30).encode())], [b"x" * 1024])
    assert status == 413 and read == 0
    assert b"the body is 1073741824 bytes; the limit is 8388608 bytes" in body


def test_a_chunked_body_is_cut_off_as_soon_as_it_passes_the_limit(loaded_app: Any) -> None:
    chunk = b"0" * (1 << 20)
    status, body, read = _asgi_call(loaded_app, [(b"transfer-encoding", b"chunked")], [chunk] * 20)
    assert status == 413 and read == 9  # 9 MiB read, then refused; the other 11 chunks never
    assert b"exceeds the limit of 8388608 bytes" in body


def test_an_invalid_content_length_is_400(loaded_app: Any) -> None:
    status, body, _ = _asgi_call(loaded_app, [(b"content-length", b"12abc")], [b"{}"], path=INFER)
    assert status == 400 and orjson.loads(body) == {"error": "invalid Content-Length '12abc'"}


def test_the_app_keeps_answering_after_every_kind_of_bad_input(client: TestClient) -> None:
    for _, body, *_ in V1_CASES:
        assert client.post("/v1/activations", content=body).status_code < 500
    for _, path, body, headers, *_ in V2_CASES:
        assert client.post(path, content=body, headers=headers).status_code < 500
    r = client.post("/v1/activations", content=orjson.dumps(GOOD_V1))
    assert r.status_code == 200 and len(r.json()["activations"]) == 72
    x = [math.sin(i) * 0.1 for i in range(74)]
    assert client.post(INFER, content=oip(tensor([1, 74], x))).status_code == 200
    text = client.get("/metrics").text
    assert 'status="500"' not in text
