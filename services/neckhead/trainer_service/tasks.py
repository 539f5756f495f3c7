"""Celery tasks of the `neckhead.train` queue: thin wrappers over `trainer_service.core`. Arguments are JSON."""

from __future__ import annotations

import contextlib
from typing import Any

import redis
from celery import Task
from celery.exceptions import SoftTimeLimitExceeded
from celery.signals import worker_process_init
from celery.utils.log import get_task_logger

from neckhead.queue_common import PerProcess, start_heartbeat, worker_name
from neckhead.trainer_service.app import create_app
from neckhead.trainer_service.core import execute_run
from neckhead.trainer_service.runs import Runs, runs_store
from neckhead.trainer_service.settings import RUN_TASK, TrainServiceSettings
from neckhead.trainer_service.spec import RunRequest

app = create_app()
logger = get_task_logger(__name__)


def _settings() -> TrainServiceSettings:
    settings: TrainServiceSettings = app.conf.neckhead_settings
    return settings


_store: PerProcess[Runs] = PerProcess(lambda: runs_store(_settings()))


@worker_process_init.connect
def _start_heartbeat(**_: Any) -> None:
    """Say this pool process is alive (the console's workers view; `neckhead worker --queue train --check`)."""
    start_heartbeat(_store, _settings().heartbeat_s, "neckhead-train-heartbeat")


@app.task(
    bind=True,
    name=RUN_TASK,
    acks_late=True,
    reject_on_worker_lost=True,
    autoretry_for=(redis.ConnectionError,),
    retry_backoff=2,
    retry_backoff_max=60,
    retry_jitter=True,
    max_retries=10,
)
def run_training(self: Task, request: dict[str, Any]) -> dict[str, Any]:
    spec = RunRequest.from_dict(request)
    try:
        return execute_run(spec, _store(), worker_name(), _settings().train_max_attempts)
    except SoftTimeLimitExceeded as exc:
        # The attempt's time is up: its checkpoint is on disk; run again (a fresh attempt resumes from it).
        logger.warning("run %s: soft time limit; requeued to resume from its checkpoint", spec.run_id)
        raise self.retry(countdown=1, exc=exc) from exc
    except redis.ConnectionError:
        raise  # retried (autoretry_for)
    except Exception as exc:
        # Anything else ends the task (acknowledged, not redelivered): the record must not say "running" forever.
        with contextlib.suppress(Exception):
            _store().update(spec.run_id, status="failed", error=f"{type(exc).__name__}: {exc}")
        raise
