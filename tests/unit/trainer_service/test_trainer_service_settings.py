"""TrainServiceSettings: the broker check and the environment round trip for local train workers."""

from __future__ import annotations

import os

import pytest
from pydantic import ValidationError

from neckhead.trainer_service.settings import TrainServiceSettings


def test_non_redis_broker_is_refused_without_leaking_the_password() -> None:
    with pytest.raises(ValidationError, match="unset it for the embedded broker") as info:
        TrainServiceSettings(broker_url="amqp://guest:secret@localhost:5672//")
    assert "secret" not in str(info.value)


def test_env_round_trips_through_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    original = TrainServiceSettings(broker_url="redis://127.0.0.1:6379/2", train_max_attempts=7, heartbeat_s=0.5)
    for name in list(os.environ):
        if name.startswith("NECKHEAD_"):
            monkeypatch.delenv(name)
    for key, value in original.env().items():
        monkeypatch.setenv(key, value)
    assert TrainServiceSettings() == original
