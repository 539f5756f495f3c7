"""Fixtures for the data-farm integration tests (helpers live in farm_helpers.py)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
from farm_helpers import CHAOS_GRID, RedisServer, serial_dataset

from neckhead.bench.server_process import free_port
from neckhead.biomech.model import NeckModel, builtin_model


@pytest.fixture
def private_redis(tmp_path: Path) -> Iterator[RedisServer]:
    server = RedisServer(free_port(), tmp_path)
    server.start()
    yield server
    server.stop()


@pytest.fixture(scope="session")
def session_redis(tmp_path_factory: pytest.TempPathFactory) -> Iterator[RedisServer]:
    server = RedisServer(free_port(), tmp_path_factory.mktemp("redis"))
    server.start()
    yield server
    server.stop()


@pytest.fixture(scope="session")
def model() -> NeckModel:
    return builtin_model()


@pytest.fixture(scope="session")
def serial_tiny(tmp_path_factory: pytest.TempPathFactory, model: NeckModel) -> dict[str, bytes]:
    return serial_dataset(tmp_path_factory.mktemp("serial-tiny"), model, "tiny")


@pytest.fixture(scope="session")
def serial_chaos(tmp_path_factory: pytest.TempPathFactory, model: NeckModel) -> dict[str, bytes]:
    return serial_dataset(tmp_path_factory.mktemp("serial-chaos"), model, CHAOS_GRID)
