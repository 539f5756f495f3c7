"""Typed, validated settings of the data farm, from `NECKHEAD_*` environment variables."""

from __future__ import annotations

from pathlib import Path
from typing import Self

from pydantic import AliasChoices, Field, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from neckhead.queue_common import check_redis_broker, settings_env

CHAOS_ENVS = frozenset({"dev", "test"})
"""The only NECKHEAD_ENV values under which the fault-injection knob (NECKHEAD_CHAOS_CRASH_SHARDS) is honoured."""


class DatagenSettings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="NECKHEAD_", extra="ignore", frozen=True)

    broker_url: str | None = None
    """redis://host:port/db; unset = the embedded farm (no server: kombu's filesystem transport + SQLite)."""
    result_backend_url: str | None = None
    """Defaults to the broker (Redis) or to files under `embedded_dir`."""
    embedded_dir: Path = Field(default_factory=lambda: Path.home() / ".cache" / "neckhead" / "embedded")
    embedded_polling_interval_s: float = Field(0.02, gt=0, le=1.0)
    """kombu's filesystem transport polls once a second by default: far too slow for sub-second shards."""
    queue: str = Field("neckhead.datagen", min_length=1)
    task_soft_time_limit_s: float = Field(240.0, gt=0)
    task_time_limit_s: float = Field(300.0, gt=0)
    visibility_timeout_s: float = Field(3600.0, gt=0)
    """Redis redelivers a task unacknowledged this long (its worker vanished); must exceed the time limits."""
    unacked_restore_interval_s: float = Field(10.0, gt=0)
    soft_shutdown_timeout_s: float = Field(60.0, ge=0)
    """On SIGTERM a worker lets running shards finish for this long, then requeues them."""
    max_attempts: int = Field(3, ge=1)
    broker_connect_timeout_s: float = Field(3.0, gt=0)
    stall_timeout_s: float = Field(20.0, gt=0)
    """The coordinator re-enqueues missing shards when nothing is queued or running for this long."""
    heartbeat_s: float = Field(2.0, gt=0)
    storage_fsync: bool = True
    chaos_crash_shards: str = ""
    """Testing only: comma-separated shard ids whose worker process dies (os._exit) on every attempt. Honoured only
    when NECKHEAD_ENV is dev or test: set in any other environment, the worker and the coordinator refuse to start."""
    deployment_env: str = Field("dev", min_length=1, validation_alias=AliasChoices("NECKHEAD_ENV", "deployment_env"))
    """NECKHEAD_ENV (dev, test, prod, ...), as every service reads it; unset means dev, as everywhere."""

    @model_validator(mode="after")
    def _consistent_limits(self) -> Self:
        if self.task_soft_time_limit_s >= self.task_time_limit_s:
            raise ValueError("task_soft_time_limit_s must be below task_time_limit_s")
        if self.visibility_timeout_s < 2 * self.task_time_limit_s:
            raise ValueError(
                "visibility_timeout_s must be at least twice task_time_limit_s, or Redis would "
                "redeliver tasks that are still running"
            )
        if self.chaos_crash_shards.strip() and self.deployment_env not in CHAOS_ENVS:
            raise ValueError(
                f"NECKHEAD_CHAOS_CRASH_SHARDS is a fault-injection knob, honoured only when "
                f"NECKHEAD_ENV is dev or test (got NECKHEAD_ENV={self.deployment_env}): unset it (it "
                "makes workers die on purpose)"
            )
        check_redis_broker(self.broker_url, "the embedded farm")
        return self

    @property
    def embedded(self) -> bool:
        return self.broker_url is None

    def crash_shards(self) -> frozenset[int]:
        if self.deployment_env not in CHAOS_ENVS:
            return frozenset()  # never honoured outside dev/test (the validator refuses to build such settings)
        try:
            return frozenset(int(s) for s in self.chaos_crash_shards.split(",") if s.strip())
        except ValueError as exc:
            raise ValueError(f"NECKHEAD_CHAOS_CRASH_SHARDS must be comma-separated integers: {exc}") from exc

    def env(self) -> dict[str, str]:
        """These settings as environment variables, for worker processes started locally."""
        return settings_env(self.model_dump(), {"deployment_env": "NECKHEAD_ENV"})
