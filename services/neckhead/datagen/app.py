"""The Celery app of the data farm, configured from `DatagenSettings` (see docs/architecture.md §6 for the reliability
rules).

Workers: `celery -A neckhead.datagen.app worker` (or `neckhead worker`). With `NECKHEAD_BROKER_URL` unset the app
uses the embedded farm: kombu's filesystem transport in `NECKHEAD_EMBEDDED_DIR`, polled every 20 ms.
"""

from __future__ import annotations

from typing import Any

from celery import Celery

from neckhead.datagen.settings import DatagenSettings

WORKER_ENV = {"REMAP_SIGTERM": "SIGQUIT"}
"""Environment every worker process gets: SIGTERM -> Celery's soft shutdown."""


def broker_options(settings: DatagenSettings) -> tuple[str, str, dict[str, Any]]:
    """(broker URL, result backend URL, transport options)."""
    if settings.embedded:
        root = settings.embedded_dir
        for sub in ("queue", "control", "results"):
            (root / sub).mkdir(parents=True, exist_ok=True)
        options: dict[str, Any] = {
            "data_folder_in": str(root / "queue"),
            "data_folder_out": str(root / "queue"),
            "control_folder": str(root / "control"),
            "polling_interval": settings.embedded_polling_interval_s,
        }
        return "filesystem://", settings.result_backend_url or f"file://{root / 'results'}", options
    assert settings.broker_url is not None
    options = {
        "visibility_timeout": settings.visibility_timeout_s,
        "unacked_restore_interval": settings.unacked_restore_interval_s,
        "unacked_restore_throttle": 1,
        "socket_connect_timeout": settings.broker_connect_timeout_s,
        "socket_timeout": 30.0,
        "health_check_interval": 10,
    }
    return settings.broker_url, settings.result_backend_url or settings.broker_url, options


def create_app(settings: DatagenSettings | None = None) -> Celery:
    settings = settings or DatagenSettings()
    broker, backend, options = broker_options(settings)
    app = Celery("neckhead.datagen", broker=broker, backend=backend, include=["neckhead.datagen.tasks"])
    app.conf.update(
        task_serializer="json",
        result_serializer="json",
        accept_content=["json"],
        result_accept_content=["json"],
        task_acks_late=True,
        task_reject_on_worker_lost=True,
        worker_prefetch_multiplier=1,
        task_soft_time_limit=settings.task_soft_time_limit_s,
        task_time_limit=settings.task_time_limit_s,
        task_default_queue=settings.queue,
        broker_transport_options=options,
        result_backend_transport_options=options if not settings.embedded else {},
        result_expires=24 * 3600,
        broker_connection_retry_on_startup=True,
        broker_connection_timeout=settings.broker_connect_timeout_s,
        # SIGTERM is remapped to SIGQUIT in our workers (REMAP_SIGTERM, see WORKER_ENV): a soft shutdown that lets
        # running shards finish for this long, then requeues what is left; an idle worker exits at once.
        worker_soft_shutdown_timeout=settings.soft_shutdown_timeout_s,
        worker_enable_soft_shutdown_on_idle=False,
        worker_hijack_root_logger=False,
        worker_send_task_events=False,
        worker_enable_remote_control=not settings.embedded,
        task_store_errors_even_if_ignored=True,
    )
    app.conf.neckhead_settings = settings
    return app


app = create_app()
