"""The hot path (neckhead.inference.hotpath) answers exactly as the routed stack: the same status, headers and bytes
for every valid and every bad request, the same metrics and access log; what it leaves to the stack still answers."""

from __future__ import annotations

import logging
from collections.abc import Iterator
from typing import Any

import numpy as np
import orjson
import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient
from inference_fixtures import DEEP, SHALLOW, ModelSet, asgi_post, make_settings, raw_inputs
from test_inference_bad_input import GOOD_V1, INFER, V1_CASES, V2_CASES, binary, oip, tensor

from neckhead.inference.app import InferenceApp, create_app
from neckhead.inference.hotpath import HotPath

RID = {"X-Request-ID": "same-id-both-ways"}


@pytest.fixture(scope="module")
def stack_app(loaded_app: InferenceApp) -> FastAPI:
    """The same loaded models behind the whole stack only (no hot path)."""
    service = loaded_app.state.service
    return create_app(service.settings, service.manager, hot_path=False)


@pytest.fixture(scope="module")
def both(loaded_app: InferenceApp, stack_app: FastAPI) -> Iterator[tuple[TestClient, TestClient]]:
    assert loaded_app.hot_path is not None and getattr(stack_app, "hot_path", None) is None
    with (
        TestClient(loaded_app, raise_server_exceptions=False) as hot,
        TestClient(stack_app, raise_server_exceptions=False) as stack,
    ):
        yield hot, stack


def _same(both: tuple[TestClient, TestClient], path: str, body: bytes, headers: dict[str, str] | None = None) -> Any:
    """POST to both apps; assert the same status, headers and body; the hot path's response."""
    hot, stack = (c.post(path, content=body, headers={**RID, **(headers or {})}) for c in both)
    assert hot.status_code == stack.status_code, (hot.text, stack.text)
    assert sorted(hot.headers.multi_items()) == sorted(stack.headers.multi_items())
    assert hot.content == stack.content
    return hot


@pytest.mark.parametrize(("body", "status"), [c[1:3] for c in V1_CASES], ids=[c[0] for c in V1_CASES])
def test_the_hot_path_refuses_each_bad_v1_body_exactly_as_the_stack(
    both: tuple[TestClient, TestClient], body: bytes, status: int
) -> None:
    assert _same(both, "/v1/activations", body).status_code == status


@pytest.mark.parametrize(
    ("path", "body", "headers", "status"), [c[1:5] for c in V2_CASES], ids=[c[0] for c in V2_CASES]
)
def test_the_hot_path_refuses_each_bad_oip_request_exactly_as_the_stack(
    both: tuple[TestClient, TestClient], path: str, body: bytes, headers: dict[str, str], status: int
) -> None:
    assert _same(both, path, body, headers).status_code == status


def _valid_requests() -> list[tuple[str, str, bytes, dict[str, str]]]:
    x = raw_inputs(74, 3, seed=4)
    bin_body, bin_headers = binary(x)
    batch = {"gaze_error_deg": [[1.0, 2.0], [-3.0, 4.0]], "activations": [[0.2] * 72, [0.05] * 72]}
    return [
        ("v1-one-state", "/v1/activations", orjson.dumps(GOOD_V1), {}),
        ("v1-batch", "/v1/activations", orjson.dumps(batch), {}),
        ("v1-muscles", "/v1/activations?muscles=true", orjson.dumps(GOOD_V1), {}),
        ("v1-muscles-last-value-wins", "/v1/activations?muscles=true&muscles=0", orjson.dumps(GOOD_V1), {}),
        ("v1-bad-flag", "/v1/activations?muscles=maybe", orjson.dumps(GOOD_V1), {}),
        ("v1-shallow", "/v1/activations", orjson.dumps({"model": SHALLOW, "target_forward": [0, 0, 1]}), {}),
        ("v1-pinned-version", "/v1/activations", orjson.dumps({**GOOD_V1, "version": 2}), {}),
        ("v1-version-not-loaded", "/v1/activations", orjson.dumps({**GOOD_V1, "version": 1}), {}),
        ("oip-json", INFER, oip(tensor([3, 74], x.ravel().tolist()), id="r-7"), {}),
        ("oip-binary", INFER, bin_body, bin_headers),
        ("oip-version-route", f"/v2/models/{DEEP}/versions/2/infer", oip(tensor([3, 74], x.tolist())), {}),
        ("oip-unknown-version-route", f"/v2/models/{DEEP}/versions/9/infer", oip(tensor([3, 74], x.tolist())), {}),
        ("oip-unknown-model", "/v2/models/nope/infer", oip(tensor([3, 74], x.tolist())), {}),
    ]


@pytest.mark.parametrize(
    ("path", "body", "headers"), [c[1:] for c in _valid_requests()], ids=[c[0] for c in _valid_requests()]
)
def test_the_hot_path_answers_each_request_exactly_as_the_stack(
    both: tuple[TestClient, TestClient], path: str, body: bytes, headers: dict[str, str]
) -> None:
    _same(both, path, body, headers)


def _asgi(app: Any, path: str, messages: list[dict[str, Any]]) -> tuple[int, bytes]:
    """Drive an app with these receive messages (then a disconnect): (status, body)."""
    pending = list(messages)

    async def receive() -> dict[str, Any]:
        return pending.pop(0) if pending else {"type": "http.disconnect"}

    return asgi_post(app, path, [(b"transfer-encoding", b"chunked"), (b"x-request-id", b"chunks")], receive)


def test_a_body_in_chunks_is_answered_as_the_whole_body_is(loaded_app: InferenceApp, stack_app: FastAPI) -> None:
    body = orjson.dumps(GOOD_V1)
    chunks = [body[:7], b"", body[7:100], body[100:]]
    messages = [{"type": "http.request", "body": c, "more_body": k < len(chunks) - 1} for k, c in enumerate(chunks)]
    hot, stack = _asgi(loaded_app, "/v1/activations", messages), _asgi(stack_app, "/v1/activations", messages)
    assert hot == stack and hot[0] == 200
    assert len(orjson.loads(hot[1])["activations"]) == 72


def test_a_client_gone_before_its_body_is_read_is_logged_and_counted_as_499(
    loaded_app: InferenceApp, stack_app: FastAPI, caplog: pytest.LogCaptureFixture
) -> None:
    half = [{"type": "http.request", "body": b'{"gaze', "more_body": True}]
    with caplog.at_level(logging.INFO, "neckhead.inference.errors"):
        assert _asgi(loaded_app, INFER, half)[0] == _asgi(stack_app, INFER, half)[0] == 499
    gone = [r for r in caplog.records if "client disconnected" in r.getMessage()]
    assert len(gone) == 2
    text = loaded_app.state.metrics.render().decode()
    assert 'neckhead_http_requests_total{method="POST",route="/v2/models/{name}/infer",status="499"}' in text


def test_the_hot_path_counts_and_logs_each_request_by_its_route_template(
    models: ModelSet, caplog: pytest.LogCaptureFixture
) -> None:
    settings = make_settings(models.registry, models=[DEEP], access_log=True)
    app = create_app(settings, _manager(settings))
    assert app.hot_path is not None
    x = raw_inputs(74, 1).tolist()
    with TestClient(app) as c, caplog.at_level(logging.INFO, "neckhead.inference.access"):
        assert c.post(f"/v2/models/{DEEP}/versions/2/infer", content=oip(tensor([1, 74], x))).status_code == 200
        assert c.post("/v1/activations", content=b"{", headers={"X-Request-ID": "trace-9"}).status_code == 400
        text = c.get("/metrics").text
    route = "/v2/models/{name}/versions/{version}/infer"
    assert f'neckhead_http_requests_total{{method="POST",route="{route}",status="200"}} 1.0' in text
    assert 'neckhead_http_requests_total{method="POST",route="/v1/activations",status="400"} 1.0' in text
    assert f'neckhead_http_request_duration_seconds_count{{route="{route}"}} 1.0' in text
    assert "neckhead_http_requests_in_flight 1.0" in text  # the scrape itself only
    lines = [r.__dict__ for r in caplog.records if r.name == "neckhead.inference.access"]
    assert [(line["route"], line["status"]) for line in lines[:2]] == [(route, 200), ("/v1/activations", 400)]
    assert lines[1]["request_id"] == "trace-9" and lines[1]["path"] == "/v1/activations"


def _manager(settings: Any) -> Any:
    from neckhead.inference.app import build_manager

    manager = build_manager(settings)
    manager.load_all(settings.models)
    return manager


def test_an_unexpected_error_on_the_hot_path_is_a_500_naming_the_request_then_raised(models: ModelSet) -> None:
    settings = make_settings(models.registry, models=[DEEP])
    app = create_app(settings, _manager(settings))

    async def broken(model: Any, x: np.ndarray) -> np.ndarray:
        raise RuntimeError("planted bug")

    app.state.service.run = broken
    body = orjson.dumps(GOOD_V1)
    with TestClient(app, raise_server_exceptions=False) as c:
        r = c.post("/v1/activations", content=body, headers={"X-Request-ID": "bug-1"})
        text = c.get("/metrics").text
    assert r.status_code == 500 and r.json()["request_id"] == "bug-1"
    assert "internal error (RuntimeError); see the server log for request bug-1" in r.json()["detail"]
    assert 'route="/v1/activations",status="500"' in text
    with TestClient(app) as c, pytest.raises(RuntimeError, match="planted bug"):
        c.post("/v1/activations", content=body)


def test_what_the_hot_path_leaves_to_the_stack(models: ModelSet, loaded_app: InferenceApp) -> None:
    post = {"type": "http", "method": "POST", "path": "/v1/activations", "root_path": ""}
    assert HotPath.match(post) is not None
    assert HotPath.match({**post, "method": "GET"}) is None
    assert HotPath.match({**post, "root_path": "/api"}) is None
    assert HotPath.match({**post, "path": "/v1/activations/"}) is None
    assert HotPath.match({**post, "path": "/v2/models/a/b/infer"}) is None
    matched = HotPath.match({**post, "path": f"/v2/models/{DEEP}/versions/2/infer"})
    assert matched is not None and matched[1] == {"name": DEEP, "version": "2"}
    settings = make_settings(models.registry, models=[DEEP], otel=True)
    assert create_app(settings, loaded_app.state.service.manager).hot_path is None  # OTel spans live in the stack
    with TestClient(loaded_app, root_path="/api") as c:  # and the stack still answers the hot routes under a root path
        r = c.post("/api/v1/activations", content=orjson.dumps(GOOD_V1))
    assert r.status_code == 200 and len(r.json()["activations"]) == 72
