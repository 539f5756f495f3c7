"""The console's registry setting: a directory, or an object-store URL kept whole (s3://bucket/models)."""

from __future__ import annotations

from pathlib import Path

import pytest

from neckhead.console.settings import ConsoleSettings


def test_an_s3_registry_url_is_kept_as_text(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("NECKHEAD_REGISTRY_DIR", "s3://bucket/models")
    s = ConsoleSettings()
    assert s.registry_dir == "s3://bucket/models" and s.registry_location == "s3://bucket/models"


def test_a_registry_directory_is_a_path_made_absolute_for_the_trainer(tmp_path: Path) -> None:
    s = ConsoleSettings(registry_dir=str(tmp_path / "reg"))
    assert s.registry_dir == tmp_path / "reg" and s.registry_location == str((tmp_path / "reg").resolve())
