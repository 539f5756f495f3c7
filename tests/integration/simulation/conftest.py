"""Real servers for the simulation service tests: `python -m neckhead.simulation.service` and `neckhead serve`
subprocesses on free loopback ports, over the tiny trained models of the inference tests."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "unit" / "inference"))  # the shared model fixtures

from helpers import Proc, start_inference, start_sim
from inference_fixtures import DEEP, ModelSet, build_models


@pytest.fixture(scope="session")
def models(tmp_path_factory: pytest.TempPathFactory) -> ModelSet:
    return build_models(tmp_path_factory.getbasetemp() / "inference-models")


@pytest.fixture(scope="module")
def inference(models: ModelSet, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Proc]:
    p = start_inference(models.registry, tmp_path_factory.mktemp("inference") / "serve.log")
    yield p
    p.stop()


@pytest.fixture(scope="module")
def sim(inference: Proc, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Proc]:
    controllers = f'{{"sda": "{inference.url}/{DEEP}"}}'
    p = start_sim(tmp_path_factory.mktemp("sim") / "sim.log", "--controllers", controllers, "--max-sessions", "3")
    yield p
    p.stop()
