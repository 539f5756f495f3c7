"""Fixtures of the stack tests (helpers in stack_helpers.py; the private redis-server of the farm tests)."""

from __future__ import annotations

import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "datagen"))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "storage"))  # moto_helpers

from farm_helpers import RedisServer

from neckhead.bench.tiny_model import tiny_registry
from neckhead.stack.supervisor import free_port


@pytest.fixture(scope="module")
def registry(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """sda-tiny, trained on the tiny grid and registered (the benches' helper)."""
    return Path(tiny_registry(tmp_path_factory.mktemp("stack-models")).registry)


@pytest.fixture
def private_redis(tmp_path: Path) -> Iterator[RedisServer]:
    server = RedisServer(free_port(), tmp_path)
    server.start()
    yield server
    server.stop()
