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


@pytest.mark.parametrize("spec", ["http://10.0.0.9:8000/sda-fast", "http://127.0.0.1:9000/sda-fast",
                                  "https://127.0.0.1:8000/sda-fast", "http://127.0.0.1:8000/", "http://127.0.0.1:8000",
                                  "http://127.0.0.1:8000/a/b", "file:///etc/passwd", "/some/model/dir", "nope"])
def test_anything_else_is_refused(spec: str) -> None:
    assert same_api_controller(spec, NAMED) is None


def test_without_an_api_controller_nothing_is_accepted() -> None:
    assert same_api_controller("http://127.0.0.1:8000/sda-fast", {"oracle": "oracle"}) is None
