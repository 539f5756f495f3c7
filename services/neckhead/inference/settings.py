"""The inference service's settings: one typed class, from `NECKHEAD_*` environment variables (flags override).

Validated when built, so a bad value stops `neckhead serve` before it listens: outside dev the admin API key must
be set (and not a placeholder), every limit must be positive, and at least one model must be named.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any, Literal, Self

from pydantic import Field, SecretStr, field_validator, model_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

from neckhead.modelcard.registry import is_url

MIN_API_KEY_CHARS = 16
"""Shorter keys are refused outside dev; that also refuses the usual placeholders ("changeme", "secret", ...)."""


class InferenceSettings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="NECKHEAD_", extra="ignore", frozen=True)

    env: Literal["dev", "prod"] = "dev"
    """`prod` insists on an API key for the admin routes; `dev` disables those routes while no key is set."""
    api_key: SecretStr | None = None
    """Admin key (promote): sent as `Authorization: Bearer KEY` or `X-API-Key: KEY`, compared in constant time."""
    registry_dir: Path | str = Path("out/registry")
    """The model registry in shared storage (`neckhead train --register DIR`): a directory, or an fsspec URL such
    as s3://bucket/models (credentials from the environment: AWS_ACCESS_KEY_ID, AWS_SECRET_ACCESS_KEY, ...;
    AWS_ENDPOINT_URL_S3 for an S3-compatible server)."""
    models: Annotated[list[str], NoDecode] = Field(default_factory=list)
    """Models to serve, side by side: registry names ("sda", served at its promoted version, else the newest),
    "name@v3", "name:latest" or paths to a model directory / model.onnx. Comma-separated or a JSON list."""
    host: str = "127.0.0.1"
    port: int = Field(8000, ge=1, le=65535)
    max_body_bytes: int = Field(8 << 20, ge=1024)
    """Requests with a larger body get 413 before the body is read."""
    max_batch: int = Field(4096, ge=1)
    """Rows per request; more get 413."""
    warmup_iterations: int = Field(10, ge=1)
    """Inference runs per model (batch 1 and a larger batch) before the model counts as ready."""
    ort_intra_op_threads: int = Field(1, ge=0)
    """ONNX Runtime threads per inference (0: one per core). 1 keeps batch-1 latency flat beside other work."""
    ort_inter_op_threads: int = Field(1, ge=0)
    ort_allow_spinning: bool = False
    """Let ONNX Runtime's worker threads busy-wait between runs (burns a core; only helps with spare cores)."""
    inline_max_batch: int = Field(64, ge=0)
    """Batches up to this size run on the event loop (no thread hop); larger ones in a worker thread, so the
    loop keeps answering small requests meanwhile."""
    large_batch_workers: int = Field(1, ge=1)
    """Worker threads running the large batches."""
    max_loaded_versions: int = Field(2, ge=1)
    """Versions kept loaded per model: the one served and, after a promotion, its predecessor (for clients that
    pinned it with /versions/{v})."""
    drain_timeout_s: float = Field(30.0, gt=0)
    """On SIGTERM, in-flight requests get this long to finish before they are cancelled."""
    keep_alive_s: float = Field(5.0, gt=0)
    rate_limit_per_s: float = Field(20_000.0, ge=0)
    """Requests a second per client address (a token bucket; 0 turns the limit off). Generous by default: one
    worker serves fewer than this to one client, so the benches never reach it; lower it per deployment."""
    rate_limit_burst: int = Field(20_000, ge=1)
    """Requests a client address may send at once before the rate applies."""
    proxy_headers: bool = False
    """Behind a reverse proxy: take the client address from X-Forwarded-For (from `forwarded_allow_ips` only)."""
    forwarded_allow_ips: str = "127.0.0.1"
    access_log: bool = True
    """One structured (JSON) log line per request, with its request id."""
    log_level: Literal["DEBUG", "INFO", "WARNING", "ERROR"] = "INFO"
    log_json: bool = True
    otel: bool = False
    """FastAPI's native OpenTelemetry (spans, metrics) for a configured OTel SDK; off, it costs nothing per request."""

    @field_validator("registry_dir", mode="after")
    @classmethod
    def _registry_location(cls, value: Path | str) -> Path | str:
        """A URL stays a string (a Path would fold its "//"); anything else is a local directory."""
        return value if isinstance(value, str) and is_url(value) else Path(value)

    @field_validator("models", mode="before")
    @classmethod
    def _split_models(cls, value: Any) -> Any:
        if isinstance(value, str):
            text = value.strip()
            if text.startswith("["):
                return json.loads(text)
            return [part.strip() for part in text.split(",") if part.strip()]
        return value

    @model_validator(mode="after")
    def _check(self) -> Self:
        if not self.models:
            raise ValueError("no model to serve: pass --model NAME_OR_PATH or set NECKHEAD_MODELS")
        if any(not ref.strip() for ref in self.models):
            raise ValueError("an empty model reference in models")
        if self.env != "dev":
            key = self.api_key.get_secret_value() if self.api_key is not None else ""
            if not key.strip():
                raise ValueError(
                    f"NECKHEAD_API_KEY must be set when NECKHEAD_ENV={self.env} (the admin routes need "
                    "it); only NECKHEAD_ENV=dev may run without one"
                )
            if len(key) < MIN_API_KEY_CHARS:
                raise ValueError(
                    f"NECKHEAD_API_KEY is too weak for NECKHEAD_ENV={self.env}: use at least "
                    f"{MIN_API_KEY_CHARS} random characters (e.g. `openssl rand -hex 24`)"
                )
        if self.inline_max_batch > self.max_batch:
            raise ValueError(f"inline_max_batch ({self.inline_max_batch}) cannot exceed max_batch ({self.max_batch})")
        return self

    @property
    def admin_enabled(self) -> bool:
        return self.api_key is not None and bool(self.api_key.get_secret_value().strip())
