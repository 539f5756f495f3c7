"""Celery tasks: thin wrappers over `datagen.core`. Arguments are ids and URLs, never data."""

from __future__ import annotations

import os
from typing import Any

import redis
from celery import Task
from celery.exceptions import SoftTimeLimitExceeded
from celery.signals import worker_process_init
from celery.utils.log import get_task_logger

from neckhead.data.storage import StorageError
from neckhead.datagen.app import app
from neckhead.datagen.core import ShardRunner
from neckhead.datagen.progress import Progress, progress_store
from neckhead.datagen.settings import DatagenSettings
from neckhead.queue_common import PerProcess, start_heartbeat, worker_name

logger = get_task_logger(__name__)


def _settings() -> DatagenSettings:
    settings: DatagenSettings = app.conf.neckhead_settings
    return settings


def _crash_if_poisoned(shard_id: int) -> None:
    """Testing only (NECKHEAD_CHAOS_CRASH_SHARDS): die like a segfault would, without cleanup."""
    if shard_id in _settings().crash_shards():
        os._exit(70)


def _new_runner() -> ShardRunner:
    s = _settings()
    return ShardRunner(
        max_attempts=s.max_attempts,
        attempt_ttl_s=s.task_time_limit_s + 10.0,
        worker=worker_name(),
        fsync=s.storage_fsync,
        before_compute=_crash_if_poisoned,
    )


_progress: PerProcess[Progress] = PerProcess(lambda: progress_store(_settings()))
_runner = PerProcess(_new_runner)


@worker_process_init.connect
def _start_heartbeat(**_: Any) -> None:
    """Build the model, then say this pool process is alive (heartbeats), so ready means warm."""
    try:
        _runner().warm_up()
    except Exception:
        logger.exception("could not build the built-in model at start")
    start_heartbeat(_progress, _settings().heartbeat_s, "neckhead-heartbeat")


@app.task(
    bind=True,
    name="neckhead.datagen.shard",
    acks_late=True,
    reject_on_worker_lost=True,
    autoretry_for=(StorageError, redis.ConnectionError),
    retry_backoff=2,
    retry_backoff_max=60,
    retry_jitter=True,
    max_retries=5,
)
def generate_shard(
    self: Task, storage_url: str, job_id: str, shard_id: int, head_start: int, head_stop: int
) -> dict[str, Any]:
    return _runner().run(
        _progress(), storage_url, job_id, shard_id, (head_start, head_stop), transient=(SoftTimeLimitExceeded,)
    )
