"""Training progress events: the JSONL file, and where the Redis to publish to comes from (typed settings)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from neckhead.trainer.events import ProgressLog, TrainerSettings


def test_trainer_settings_read_the_broker_url_from_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    assert TrainerSettings.from_env({"NECKHEAD_BROKER_URL": "redis://h:1/0"}).broker_url == "redis://h:1/0"
    assert TrainerSettings.from_env({}).broker_url is None
    assert TrainerSettings.from_env({"NECKHEAD_BROKER_URL": ""}).broker_url is None
    monkeypatch.setenv("NECKHEAD_BROKER_URL", "redis://env:2/0")
    assert TrainerSettings.from_env().broker_url == "redis://env:2/0"


def test_progress_log_without_a_broker_writes_jsonl_only(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("NECKHEAD_BROKER_URL", raising=False)
    log = ProgressLog(tmp_path, "run1", settings=TrainerSettings(broker_url=None))
    log.emit("start", epochs=3)
    (line,) = (tmp_path / "progress.jsonl").read_text().splitlines()
    assert json.loads(line)["event"] == "start" and log._redis is None


def test_an_unreachable_broker_is_ignored(tmp_path: Path) -> None:
    log = ProgressLog(tmp_path, "run1", settings=TrainerSettings(broker_url="redis://127.0.0.1:1/0"))
    assert log._redis is None
    log.emit("epoch")
    assert (tmp_path / "progress.jsonl").is_file()
