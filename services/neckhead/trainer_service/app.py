"""The Celery app of the trainer service's queue, `neckhead.train` (docs/architecture.md §6 for the rules; the shared
config is `neckhead.celery_reliability`'s).

Workers: `neckhead worker --queue train` (one pool process: torch uses every core), or
`celery -A neckhead.trainer_service.tasks worker -Q neckhead.train`. A client that only sends runs (`neckhead train
--submit`, the console) creates an app here too: it never imports the tasks, so never torch. No app is built at
import (the tasks module builds the worker's).
"""

from __future__ import annotations

from celery import Celery

from neckhead.celery_reliability import WORKER_ENV, reliable_conf
from neckhead.trainer_service.settings import TrainServiceSettings

__all__ = ["WORKER_ENV", "create_app"]


def create_app(settings: TrainServiceSettings | None = None) -> Celery:
    settings = settings or TrainServiceSettings()
    broker, backend, options = settings.broker_options()
    app = Celery("neckhead.train", broker=broker, backend=backend, include=["neckhead.trainer_service.tasks"])
    app.conf.update(
        reliable_conf(
            queue=settings.train_queue,
            transport_options=options,
            embedded=settings.embedded,
            soft_time_limit_s=settings.train_soft_time_limit_s,
            time_limit_s=settings.train_time_limit_s,
            soft_shutdown_timeout_s=settings.train_soft_shutdown_timeout_s,
            connect_timeout_s=settings.broker_connect_timeout_s,
            result_expires_s=7 * 24 * 3600,
        ),
        worker_max_tasks_per_child=1,
    )
    app.conf.neckhead_settings = settings
    return app
