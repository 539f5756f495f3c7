"""Real servers (`neckhead serve` subprocesses on free loopback ports) over real trained models."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "unit" / "inference"))  # the shared model fixtures

from inference_fixtures import DEEP, SHALLOW, ModelSet, Server, build_models, running_server


@pytest.fixture(scope="session")
def models(tmp_path_factory: pytest.TempPathFactory) -> ModelSet:
    return build_models(tmp_path_factory.getbasetemp() / "inference-models")


@pytest.fixture(scope="module")
def server(models: ModelSet, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Server]:
    """One server for a module: the deep and the shallow model side by side (read-only use)."""
    log = tmp_path_factory.mktemp("server") / "server.log"
    with running_server([DEEP, SHALLOW], models.registry, log) as s:
        yield s
