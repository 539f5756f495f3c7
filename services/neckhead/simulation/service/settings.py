"""The simulation service's settings: `NECKHEAD_SIM_*` environment variables (flags override), plus NECKHEAD_ENV.

Validated when built, so a bad value stops `neckhead sim` before it listens: in prod an access token is required
(REST: `Authorization: Bearer TOKEN`; the WebSocket: `?token=TOKEN` or the same header).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any, Literal, Self

from pydantic import AliasChoices, Field, SecretStr, field_validator, model_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict

from neckhead.simulation.service.session import BUILTIN_CONTROLLERS

MIN_TOKEN_CHARS = 16
_REPO_ROOT = Path(__file__).resolve().parents[4]
DEFAULT_WEB_DIR = _REPO_ROOT / "web" / "dist"
"""The browser viewer's build (`npm run build` in web/), served at / when present."""
DEFAULT_CONTROLLER_NAME = "default"


class SimSettings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="NECKHEAD_SIM_", extra="ignore", frozen=True, populate_by_name=True)

    env: Literal["dev", "test", "prod"] = Field("dev", validation_alias=AliasChoices("NECKHEAD_ENV", "env"))
    token: SecretStr | None = None
    """Access token; required when NECKHEAD_ENV=prod (at least 16 characters)."""
    host: str = "127.0.0.1"
    port: int = Field(8100, ge=1, le=65535)
    controller: str = "reflex"
    """The default controller of a new session: "oracle", "reflex", a name of `controllers`, or a spec (an
    inference API URL http://HOST:PORT/MODEL[@vN], a model directory), then listed as "default"."""
    controllers: Annotated[dict[str, str], NoDecode] = Field(default_factory=dict)
    """Named controller specs, JSON: {"sda": "http://127.0.0.1:8000/sda-fast"}. oracle and reflex are always there."""
    model: str = "neck72"
    """The default model (a registered name: neck72, neck6d)."""
    max_sessions: int = Field(4, ge=1, le=64)
    idle_timeout_s: float = Field(120.0, gt=0)
    """A session with no client connected for this long is closed."""
    max_message_bytes: int = Field(256 * 1024, ge=1024)
    """Largest WebSocket message accepted (close 1009 beyond); a scenario JSON must fit."""
    allowed_origins: Annotated[list[str], NoDecode] = Field(default_factory=list)
    """WebSocket Origin values accepted (comma-separated or JSON); empty: any origin (and clients without one)."""
    stream_hz: float = Field(60.0, ge=10.0, le=120.0)
    web_dir: Path = DEFAULT_WEB_DIR
    runner: Literal["process", "thread"] = "process"
    """Sessions in worker processes (default; parallel on the cores) or in threads of the server."""
    paced: bool = True
    """False: sessions run as fast as they can (the benchmark's headroom measurement)."""
    api_timeout_s: float = Field(0.2, gt=0, le=5.0)
    """Per-request timeout of an inference-API controller: past it the session falls back to the reflex."""
    retry_s: float = Field(0.5, gt=0, le=30.0)
    recording_s: float = Field(600.0, gt=0, le=3600.0)
    start_timeout_s: float = Field(60.0, gt=0)
    log_level: Literal["debug", "info", "warning", "error"] = "info"
    session_rate_per_s: float = Field(2.0, ge=0)
    """New sessions a second one client address may create on average (0: no limit); 429 with Retry-After beyond."""
    session_burst: int = Field(20, ge=1)

    @field_validator("controllers", mode="before")
    @classmethod
    def _parse_controllers(cls, value: Any) -> Any:
        if isinstance(value, str):
            value = json.loads(value) if value.strip() else {}
        if not isinstance(value, dict) or not all(isinstance(k, str) and isinstance(v, str) for k, v in value.items()):
            raise ValueError('controllers must be a JSON object of names to specs, e.g. {"sda": "http://h:8000/sda"}')
        return value

    @field_validator("allowed_origins", mode="before")
    @classmethod
    def _split_origins(cls, value: Any) -> Any:
        if isinstance(value, str):
            text = value.strip()
            return json.loads(text) if text.startswith("[") else [p.strip() for p in text.split(",") if p.strip()]
        return value

    @model_validator(mode="after")
    def _check(self) -> Self:
        bad = [n for n in self.controllers if n in BUILTIN_CONTROLLERS or not n.strip()]
        if bad:
            raise ValueError(f"controller names {bad} are reserved or empty")
        if self.env == "prod":
            token = self.token.get_secret_value() if self.token is not None else ""
            if len(token.strip()) < MIN_TOKEN_CHARS:
                raise ValueError(
                    f"NECKHEAD_SIM_TOKEN must be set (at least {MIN_TOKEN_CHARS} characters) when NECKHEAD_ENV=prod"
                )
        return self

    def named_controllers(self) -> dict[str, str]:
        """Every controller name a session may use, with its spec (the default controller's spec included)."""
        out = {n: n for n in BUILTIN_CONTROLLERS}
        out.update(self.controllers)
        if self.controller not in out:
            out[DEFAULT_CONTROLLER_NAME] = self.controller
        return out

    def default_controller_name(self) -> str:
        return self.controller if self.controller in self.named_controllers() else DEFAULT_CONTROLLER_NAME

    @property
    def token_value(self) -> str | None:
        value = self.token.get_secret_value() if self.token is not None else ""
        return value or None
