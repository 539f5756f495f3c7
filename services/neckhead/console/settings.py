"""The console's settings: one typed class, from `NECKHEAD_*` environment variables (flags override)."""

from __future__ import annotations

from pathlib import Path
from typing import Literal, Self
from urllib.parse import urlsplit

from pydantic import Field, SecretStr, field_validator, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

MIN_API_KEY_CHARS = 16


class ConsoleSettings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="NECKHEAD_", extra="ignore", frozen=True)

    env: Literal["dev", "test", "prod"] = "dev"
    """Outside dev every action (POST) needs the admin key; dev leaves them open."""
    api_key: SecretStr | None = None
    """Admin key: `Authorization: Bearer KEY` or `X-API-Key: KEY`; forwarded to the inference API's promote."""
    data_root: Path = Path("out/data")
    """Datasets (one directory per datagen job; POST /v1/jobs creates them here)."""
    runs_root: Path = Path("out/runs")
    """Training run directories (POST /v1/runs creates them here; the run id is the directory's name)."""
    registry_dir: Path | str = Path("out/registry")
    """The model registry: a directory, or an fsspec URL such as s3://bucket/models (kept as text)."""
    broker_url: str | None = None
    """The farm's Redis (both queues); unset = the embedded broker in `embedded_dir`."""
    embedded_dir: Path = Field(default_factory=lambda: Path.home() / ".cache" / "neckhead" / "embedded")
    inference_url: str = "http://127.0.0.1:8000"
    """The inference API: which version it serves (GET /v1/models) and promote (POST /v1/models/{name}/promote)."""
    host: str = "127.0.0.1"
    console_port: int = Field(8090, ge=1, le=65535)
    web_dir: Path = Path("web/dist")
    """The built web app: `/console` serves it when it holds console.html or console/index.html."""
    state_dir: Path = Path("out/console")
    """The console's own files: logs of the datagen coordinators it started."""
    broker_backoff_max_s: float = Field(5.0, gt=0)
    """Reconnect attempts to a lost broker back off up to this long."""
    poll_s: float = Field(0.5, gt=0, le=10)
    """How often run files (progress.jsonl) and job figures are looked at for the event stream."""
    action_rate_per_s: float = Field(2.0, ge=0)
    """Actions (POST) a second one client address may take on average (0: no limit); 429 with Retry-After beyond."""
    action_burst: int = Field(20, ge=1)
    sse_queue: int = Field(10_000, ge=10)
    """Events buffered per SSE client; a client that falls further behind is disconnected (it reconnects)."""
    sse_replay: int = Field(2_000, ge=0)
    """The last events kept for a reconnecting browser (Last-Event-ID); one further behind gets a reset event."""

    @field_validator("registry_dir", mode="after")
    @classmethod
    def _registry_location(cls, value: Path | str) -> Path | str:
        """A URL stays text (a Path would fold s3://b/k into s3:/b/k), as the inference API's; else a directory."""
        from neckhead.modelcard.registry import is_url

        return value if isinstance(value, str) and is_url(value) else Path(value)

    @property
    def registry_location(self) -> str:
        """The registry as the trainer's --register takes it: the URL, or the directory made absolute."""
        if isinstance(self.registry_dir, str):
            return self.registry_dir
        return str(self.registry_dir.resolve())

    @model_validator(mode="after")
    def _check(self) -> Self:
        if self.env != "dev":
            key = self.api_key.get_secret_value() if self.api_key is not None else ""
            if not key.strip():
                raise ValueError(
                    f"NECKHEAD_API_KEY must be set when NECKHEAD_ENV={self.env} (the console's actions "
                    "need it); only NECKHEAD_ENV=dev may run without one"
                )
            if len(key) < MIN_API_KEY_CHARS:
                raise ValueError(
                    f"NECKHEAD_API_KEY is too weak for NECKHEAD_ENV={self.env}: use at least "
                    f"{MIN_API_KEY_CHARS} random characters"
                )
        if self.broker_url is not None and urlsplit(self.broker_url).scheme not in ("redis", "rediss"):
            raise ValueError("broker_url must be redis:// or rediss://; unset it for the embedded broker")
        if urlsplit(self.inference_url).scheme not in ("http", "https"):
            raise ValueError(f"inference_url must be http(s)://, got {self.inference_url!r}")
        return self

    @property
    def embedded(self) -> bool:
        return self.broker_url is None

    @property
    def admin_required(self) -> bool:
        return self.env != "dev"
