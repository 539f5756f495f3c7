"""The Celery app of the trainer service's queue, `neckhead.train` (docs/architecture.md §6 for the rules).

Workers: `neckhead worker --queue train` (one pool process: torch uses every core), or
`celery -A neckhead.trainer_service.tasks worker -Q neckhead.train`. A client that only sends runs (`neckhead train
--submit`, the console) creates an app here too: it never imports the tasks, so never torch. No app is built at
import (the tasks module builds the worker's).
"""

from __future__ import annotations

from celery import Celery

from neckhead.trainer_service.settings import TrainServiceSettings

WORKER_ENV = {"REMAP_SIGTERM": "SIGQUIT"}
"""Environment every worker process gets: SIGTERM -> Celery's soft shutdown."""


def create_app(settings: TrainServiceSettings | None = None) -> Celery:
    settings = settings or TrainServiceSettings()
    broker, backend, options = settings.broker_options()
    app = Celery("neckhead.train", broker=broker, backend=backend, include=["neckhead.trainer_service.tasks"])
    app.conf.update(
        task_serializer="json",
        result_serializer="json",
        accept_content=["json"],
        result_accept_content=["json"],
        task_acks_late=True,
        task_reject_on_worker_lost=True,
        worker_prefetch_multiplier=1,
        task_soft_time_limit=settings.train_soft_time_limit_s,
        task_time_limit=settings.train_time_limit_s,
        task_default_queue=settings.train_queue,
        broker_transport_options=options,
        result_backend_transport_options=options if not settings.embedded else {},
        result_expires=7 * 24 * 3600,
        broker_connection_retry_on_startup=True,
        broker_connection_timeout=settings.broker_connect_timeout_s,
        worker_soft_shutdown_timeout=settings.train_soft_shutdown_timeout_s,
        worker_enable_soft_shutdown_on_idle=False,
        worker_hijack_root_logger=False,
        worker_send_task_events=False,
        worker_enable_remote_control=not settings.embedded,
        worker_max_tasks_per_child=1,
        task_store_errors_even_if_ignored=True,
    )
    app.conf.neckhead_settings = settings
    return app
