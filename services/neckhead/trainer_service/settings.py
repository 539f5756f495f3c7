"""Typed, validated settings of the trainer service (the `neckhead.train` queue), from `NECKHEAD_*` variables."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Self

from pydantic import Field, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

from neckhead.celery_reliability import embedded_transport, redis_transport
from neckhead.queue_common import check_redis_broker, redact, settings_env

TRAIN_QUEUE = "neckhead.train"
RUN_TASK = "neckhead.train.run"


class TrainServiceSettings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="NECKHEAD_", extra="ignore", frozen=True)

    broker_url: str | None = None
    """redis://host:port/db (the data farm's broker); unset = the embedded broker (kombu's filesystem transport +
    SQLite bookkeeping in `embedded_dir`, shared with the data farm's queue)."""
    embedded_dir: Path = Field(default_factory=lambda: Path.home() / ".cache" / "neckhead" / "embedded")
    embedded_polling_interval_s: float = Field(0.1, gt=0, le=1.0)
    train_queue: str = Field(TRAIN_QUEUE, min_length=1)
    train_soft_time_limit_s: float = Field(25 * 60.0, gt=0)
    """A run (the fast preset caps its training phases at 17 min; load, evaluate and export come on top) gets this
    long per attempt; then it stops at once and is requeued, resuming from its last checkpoint."""
    train_time_limit_s: float = Field(30 * 60.0, gt=0)
    """The pool process is killed after this long (the soft limit did not stop it); the run is redelivered."""
    train_visibility_timeout_s: float = Field(2 * 3600.0, gt=0)
    """Redis redelivers a run unacknowledged this long (its worker vanished); must exceed the hard time limit, or a
    run still training would be delivered twice."""
    unacked_restore_interval_s: float = Field(10.0, gt=0)
    train_max_attempts: int = Field(5, ge=1)
    """A run whose worker dies this many times (killed, out of memory) is marked failed instead of retried."""
    broker_connect_timeout_s: float = Field(3.0, gt=0)
    heartbeat_s: float = Field(2.0, gt=0)
    train_soft_shutdown_timeout_s: float = Field(5.0, ge=0)
    """On SIGTERM a train worker waits this long (not a whole run): the run is requeued and resumes elsewhere."""

    @model_validator(mode="after")
    def _consistent_limits(self) -> Self:
        if self.train_soft_time_limit_s >= self.train_time_limit_s:
            raise ValueError("train_soft_time_limit_s must be below train_time_limit_s")
        if self.train_visibility_timeout_s <= self.train_time_limit_s:
            raise ValueError(
                "train_visibility_timeout_s must exceed train_time_limit_s, or Redis would redeliver "
                "runs that are still training"
            )
        check_redis_broker(self.broker_url, "the embedded broker")
        return self

    @property
    def embedded(self) -> bool:
        return self.broker_url is None

    def describe_broker(self) -> str:
        return "embedded" if self.broker_url is None else redact(self.broker_url)

    def env(self) -> dict[str, str]:
        """These settings as environment variables, for worker processes started locally."""
        return settings_env(self.model_dump())

    def broker_options(self) -> tuple[str, str, dict[str, Any]]:
        """(broker URL, result backend URL, transport options)."""
        if self.broker_url is None:
            root = self.embedded_dir
            return (
                "filesystem://",
                f"file://{root / 'results'}",
                embedded_transport(root, self.embedded_polling_interval_s),
            )
        # Its own unacked bookkeeping: the data farm's workers restore their unacked shards after their (shorter)
        # visibility timeout, and must never redeliver a run still training here (kombu shares these keys).
        options = redis_transport(
            self.train_visibility_timeout_s,
            self.unacked_restore_interval_s,
            self.broker_connect_timeout_s,
            unacked_key="neckhead:train:unacked",
            unacked_index_key="neckhead:train:unacked_index",
            unacked_mutex_key="neckhead:train:unacked_mutex",
        )
        return self.broker_url, self.broker_url, options
