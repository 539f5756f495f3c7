"""InferenceSettings: environment parsing, defaults, and the refusals that stop `neckhead serve` before it listens."""

from __future__ import annotations

from pathlib import Path

import pytest
from pydantic import ValidationError

from neckhead.inference.settings import InferenceSettings

STRONG = "a" * 10 + "0123456789abcdef"


@pytest.fixture(autouse=True)
def clean_env(monkeypatch: pytest.MonkeyPatch) -> None:
    import os

    for key in list(os.environ):
        if key.startswith("NECKHEAD_"):
            monkeypatch.delenv(key)


def test_settings_come_from_neckhead_environment_variables(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("NECKHEAD_MODELS", "sda, shallow@v2")
    monkeypatch.setenv("NECKHEAD_REGISTRY_DIR", "/models")
    monkeypatch.setenv("NECKHEAD_PORT", "9001")
    monkeypatch.setenv("NECKHEAD_MAX_BATCH", "128")
    monkeypatch.setenv("NECKHEAD_INLINE_MAX_BATCH", "16")
    monkeypatch.setenv("NECKHEAD_ACCESS_LOG", "false")
    s = InferenceSettings()
    assert s.models == ["sda", "shallow@v2"] and s.registry_dir == Path("/models") and s.port == 9001
    assert s.max_batch == 128 and s.inline_max_batch == 16 and s.access_log is False


def test_a_registry_url_stays_a_url(monkeypatch: pytest.MonkeyPatch) -> None:
    """A Path would fold s3://bucket/models into s3:/bucket/models."""
    monkeypatch.setenv("NECKHEAD_MODELS", "sda")
    monkeypatch.setenv("NECKHEAD_REGISTRY_DIR", "s3://bucket/models")
    assert InferenceSettings().registry_dir == "s3://bucket/models"
    assert InferenceSettings(registry_dir="out/registry").registry_dir == Path("out/registry")


def test_models_may_be_a_json_list(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("NECKHEAD_MODELS", '["./runs/a", "b:latest"]')
    assert InferenceSettings().models == ["./runs/a", "b:latest"]


def test_flags_override_the_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("NECKHEAD_MODELS", "sda")
    monkeypatch.setenv("NECKHEAD_PORT", "9001")
    assert InferenceSettings(models=["other"], port=8123).port == 8123


def test_no_model_is_refused() -> None:
    with pytest.raises(ValidationError, match="no model to serve"):
        InferenceSettings()


def test_dev_runs_without_an_api_key_with_the_admin_routes_off() -> None:
    s = InferenceSettings(models=["sda"])
    assert s.env == "dev" and s.api_key is None and s.admin_enabled is False


@pytest.mark.parametrize("key", [None, "", "   "])
def test_prod_without_an_api_key_fails_fast(key: str | None) -> None:
    with pytest.raises(ValidationError, match="NECKHEAD_API_KEY must be set when NECKHEAD_ENV=prod"):
        InferenceSettings(models=["sda"], env="prod", api_key=key)


@pytest.mark.parametrize("key", ["short", "changeme", "secret"])
def test_prod_refuses_a_weak_or_placeholder_api_key(key: str) -> None:
    with pytest.raises(ValidationError, match="too weak"):
        InferenceSettings(models=["sda"], env="prod", api_key=key)


def test_prod_with_a_strong_key_enables_the_admin_routes_and_hides_the_key() -> None:
    s = InferenceSettings(models=["sda"], env="prod", api_key=STRONG)
    assert s.admin_enabled and STRONG not in repr(s) and STRONG not in str(s.model_dump())


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("port", 0),
        ("port", 70000),
        ("max_batch", 0),
        ("max_body_bytes", 10),
        ("warmup_iterations", 0),
        ("drain_timeout_s", 0),
        ("ort_intra_op_threads", -1),
    ],
)
def test_out_of_range_limits_are_refused(field: str, value: int) -> None:
    with pytest.raises(ValidationError, match=field):
        InferenceSettings(models=["sda"], **{field: value})  # type: ignore[arg-type]


def test_inline_batch_above_the_batch_limit_is_refused() -> None:
    with pytest.raises(ValidationError, match="inline_max_batch"):
        InferenceSettings(models=["sda"], max_batch=8, inline_max_batch=16)


def test_unknown_env_is_refused() -> None:
    with pytest.raises(ValidationError, match="env"):
        InferenceSettings(models=["sda"], env="staging")
