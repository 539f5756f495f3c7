"""A session may name another model of an inference API the service already uses (the dashboard's "open in
viewer"), never an arbitrary URL."""

from __future__ import annotations

import pytest

from neckhead.simulation.service.server import same_api_controller

NAMED = {"oracle": "oracle", "reflex": "reflex", "sda": "http://127.0.0.1:8000/sda-fast"}


def test_another_model_on_a_configured_inference_api_gets_its_model_name() -> None:
    assert same_api_controller("http://127.0.0.1:8000/shallow-fast", NAMED) == "shallow-fast"
    assert same_api_controller("http://127.0.0.1:8000/sda-fast@v2", NAMED) == "sda-fast@v2"


def test_a_model_name_that_is_already_a_controller_name_keeps_the_whole_url() -> None:
    assert same_api_controller("http://127.0.0.1:8000/sda", NAMED) == "http://127.0.0.1:8000/sda"


@pytest.mark.parametrize(
    "spec",
    [
        "http://10.0.0.9:8000/sda-fast",
        "http://127.0.0.1:9000/sda-fast",
        "https://127.0.0.1:8000/sda-fast",
        "http://127.0.0.1:8000/",
        "http://127.0.0.1:8000",
        "http://127.0.0.1:8000/a/b",
        "file:///etc/passwd",
        "/some/model/dir",
        "nope",
    ],
)
def test_anything_else_is_refused(spec: str) -> None:
    assert same_api_controller(spec, NAMED) is None


def test_without_an_api_controller_nothing_is_accepted() -> None:
    assert same_api_controller("http://127.0.0.1:8000/sda-fast", {"oracle": "oracle"}) is None


def test_session_creation_is_rate_limited_per_address_with_retry_after() -> None:
    from fastapi.testclient import TestClient

    from neckhead.simulation.service.server import create_app
    from neckhead.simulation.service.settings import SimSettings

    app = create_app(SimSettings(session_rate_per_s=0.01, session_burst=2, max_sessions=1))
    with TestClient(app) as client:
        # refused for another reason (an unknown scenario) still spends a token: the limit is on attempts
        answers = [client.post("/v1/sessions", json={"scenario": "no-such-scenario"}) for _ in range(3)]
        assert [a.status_code for a in answers] == [404, 404, 429]
        limited = answers[-1]
        assert limited.headers["content-type"].startswith("application/problem+json")
        assert int(limited.headers["Retry-After"]) >= 1
        assert client.get("/v1/sessions").status_code == 200  # reads are not limited
