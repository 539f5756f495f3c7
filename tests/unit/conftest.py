"""Shared fixtures: the registered models (built once per session) and a real tiny dataset (1,089 poses)."""

from __future__ import annotations

from pathlib import Path

import pytest

from neckhead.bench.tiny_model import tiny_dataset
from neckhead.biomech.anatomy import Anatomy, load_anatomy
from neckhead.biomech.model import NeckModel, builtin_model
from neckhead.biomech.registry import REGISTRY, load_registered, neck6d_path


@pytest.fixture(scope="session")
def tiny_data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tiny_dataset(tmp_path_factory.mktemp("trainer-tiny"))


def _require_neck6d() -> None:
    if not neck6d_path().is_file():
        pytest.fail(
            f"third-party reference model missing: {neck6d_path()} (the project's ../shared, or set "
            "NECKHEAD_NECK6D_MJCF)",
            pytrace=False,
        )


@pytest.fixture(scope="session")
def anatomy() -> Anatomy:
    return load_anatomy()


@pytest.fixture(scope="session")
def neck72(anatomy: Anatomy) -> NeckModel:
    return builtin_model(anatomy)


@pytest.fixture(scope="session")
def neck6d() -> NeckModel:
    _require_neck6d()
    return load_registered("neck6d")


@pytest.fixture(scope="session", params=sorted(REGISTRY))
def registered_model(request: pytest.FixtureRequest) -> NeckModel:
    """Every registered model, loaded once per session (parameterized smoke tests)."""
    if request.param == "neck6d":
        _require_neck6d()
    return load_registered(request.param)
