"""Celery tasks of the `neckhead.train` queue: thin wrappers over `trainer_service.core`. Arguments are JSON."""

from __future__ import annotations

import contextlib
import os
import socket
import threading
from typing import Any

import redis
from celery import Task
from celery.exceptions import SoftTimeLimitExceeded
from celery.signals import worker_process_init
from celery.utils.log import get_task_logger

from neckhead.trainer_service.app import create_app
from neckhead.trainer_service.core import execute_run
from neckhead.trainer_service.runs import Runs, runs_store
from neckhead.trainer_service.settings import RUN_TASK, TrainServiceSettings
from neckhead.trainer_service.spec import RunRequest

app = create_app()
logger = get_task_logger(__name__)
_state: dict[str, Any] = {}


def _settings() -> TrainServiceSettings:
    settings: TrainServiceSettings = app.conf.neckhead_settings
    return settings


def _worker_name() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def _store() -> Runs:
    if _state.get("pid") != os.getpid():
        _state["store"] = runs_store(_settings())
        _state["pid"] = os.getpid()
    store: Runs = _state["store"]
    return store


@worker_process_init.connect
def _start_heartbeat(**_: Any) -> None:
    """Say this pool process is alive (the console's workers view; `neckhead worker --queue train --check`)."""
    s = _settings()

    def beat() -> None:
        while True:
            with contextlib.suppress(Exception):  # a missed heartbeat must never kill the worker
                _store().heartbeat(_worker_name(), 3 * s.heartbeat_s)
            threading.Event().wait(s.heartbeat_s)

    threading.Thread(target=beat, name="neckhead-train-heartbeat", daemon=True).start()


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
        return execute_run(spec, _store(), _worker_name(), _settings().train_max_attempts)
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
