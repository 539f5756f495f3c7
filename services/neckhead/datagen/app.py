"""The Celery app of the data farm, configured from `DatagenSettings` (see docs/architecture.md §6 for the reliability
rules).

Workers: `celery -A neckhead.datagen.app worker` (or `neckhead worker`). With `NECKHEAD_BROKER_URL` unset the app
uses the embedded farm: kombu's filesystem transport in `NECKHEAD_EMBEDDED_DIR`, polled every 20 ms. The reliability
rules (acks_late, prefetch 1, ...) are `neckhead.celery_reliability`'s, shared with the train queue.
"""

from __future__ import annotations

from typing import Any

from celery import Celery

from neckhead.celery_reliability import WORKER_ENV, embedded_transport, redis_transport, reliable_conf
from neckhead.datagen.settings import DatagenSettings

__all__ = ["WORKER_ENV", "broker_options", "create_app"]


def broker_options(settings: DatagenSettings) -> tuple[str, str, dict[str, Any]]:
    """(broker URL, result backend URL, transport options)."""
    if settings.embedded:
        root = settings.embedded_dir
        options = embedded_transport(root, settings.embedded_polling_interval_s)
        return "filesystem://", settings.result_backend_url or f"file://{root / 'results'}", options
    assert settings.broker_url is not None
    options = redis_transport(
        settings.visibility_timeout_s, settings.unacked_restore_interval_s, settings.broker_connect_timeout_s
    )
    return settings.broker_url, settings.result_backend_url or settings.broker_url, options


def create_app(settings: DatagenSettings | None = None) -> Celery:
    settings = settings or DatagenSettings()
    broker, backend, options = broker_options(settings)
    app = Celery("neckhead.datagen", broker=broker, backend=backend, include=["neckhead.datagen.tasks"])
    app.conf.update(
        reliable_conf(
            queue=settings.queue,
            transport_options=options,
            embedded=settings.embedded,
            soft_time_limit_s=settings.task_soft_time_limit_s,
            time_limit_s=settings.task_time_limit_s,
            soft_shutdown_timeout_s=settings.soft_shutdown_timeout_s,
            connect_timeout_s=settings.broker_connect_timeout_s,
            result_expires_s=24 * 3600,
        )
    )
    app.conf.neckhead_settings = settings
    return app


app = create_app()
