"""Real trained models in a registry, and the app over them (in process), for the inference unit tests."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient
from inference_fixtures import ModelSet, build_models, make_settings

from neckhead.inference.app import build_manager, create_app
from neckhead.inference.settings import InferenceSettings


@pytest.fixture(scope="session")
def models(tmp_path_factory: pytest.TempPathFactory, tiny_data: Path) -> ModelSet:
    return build_models(tmp_path_factory.getbasetemp() / "inference-models", tiny_data)


@pytest.fixture(scope="session")
def settings(models: ModelSet) -> InferenceSettings:
    return make_settings(models.registry)


@pytest.fixture(scope="session")
def loaded_app(settings: InferenceSettings) -> FastAPI:
    """The app with every model loaded and warm before it starts (no lifespan needed)."""
    manager = build_manager(settings)
    manager.load_all(settings.models)
    return create_app(settings, manager)


@pytest.fixture
def client(loaded_app: FastAPI) -> Iterator[TestClient]:
    with TestClient(loaded_app, raise_server_exceptions=False) as c:
        yield c
