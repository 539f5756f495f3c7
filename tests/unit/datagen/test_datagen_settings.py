"""DatagenSettings: validated limits, broker URLs, environment round trip."""

from __future__ import annotations

import pytest
from pydantic import ValidationError

from neckhead.datagen.settings import DatagenSettings


def test_defaults_are_the_embedded_farm_with_consistent_limits() -> None:
    s = DatagenSettings(broker_url=None)
    assert s.embedded
    assert s.task_soft_time_limit_s < s.task_time_limit_s <= s.visibility_timeout_s / 2


def test_soft_limit_must_be_below_the_hard_limit() -> None:
    with pytest.raises(ValidationError, match="soft_time_limit"):
        DatagenSettings(task_soft_time_limit_s=300.0, task_time_limit_s=300.0)


def test_visibility_timeout_must_cover_twice_the_time_limit() -> None:
    with pytest.raises(ValidationError, match="visibility_timeout_s"):
        DatagenSettings(task_time_limit_s=300.0, task_soft_time_limit_s=200.0, visibility_timeout_s=500.0)


def test_non_redis_broker_is_refused_without_leaking_the_password() -> None:
    with pytest.raises(ValidationError) as info:
        DatagenSettings(broker_url="amqp://guest:secret@localhost:5672//")
    assert "secret" not in str(info.value)
    assert "redis://" in str(info.value)


def test_settings_come_from_neckhead_environment_variables(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("NECKHEAD_BROKER_URL", "redis://127.0.0.1:6379/3")
    monkeypatch.setenv("NECKHEAD_MAX_ATTEMPTS", "7")
    s = DatagenSettings()
    assert s.broker_url == "redis://127.0.0.1:6379/3"
    assert s.max_attempts == 7


def test_env_round_trips_through_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    original = DatagenSettings(
        broker_url="redis://127.0.0.1:6379/2", max_attempts=5, storage_fsync=False, chaos_crash_shards="1,4"
    )
    for key, value in original.env().items():
        monkeypatch.setenv(key, value)
    assert DatagenSettings() == original


def test_crash_shards_parse_and_reject_garbage() -> None:
    assert DatagenSettings(chaos_crash_shards="3, 5").crash_shards() == {3, 5}
    with pytest.raises(ValueError, match="comma-separated integers"):
        DatagenSettings(chaos_crash_shards="three").crash_shards()
