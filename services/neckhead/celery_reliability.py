"""The Celery reliability rules both queues follow (the data farm's and the trainer service's), in one place.

At-least-once delivery with an exactly-once effect (docs/architecture.md §6): a task is acknowledged only after it
ran (acks_late), a worker that dies mid-task gets it redelivered (reject_on_worker_lost; on Redis, after the
visibility timeout), each pool process holds one task at a time (prefetch 1), JSON only, and SIGTERM is a soft
shutdown (REMAP_SIGTERM). The apps add their own queue, limits and timeouts. Celery and the standard library only:
no neckhead layer, so both services may import it.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

WORKER_ENV = {"REMAP_SIGTERM": "SIGQUIT"}
"""Environment every worker process gets: SIGTERM -> Celery's soft shutdown."""


def embedded_transport(root: Path, polling_interval_s: float) -> dict[str, Any]:
    """kombu's filesystem transport in `root` (queue/, control/, results/ are made): the embedded broker."""
    for sub in ("queue", "control", "results"):
        (root / sub).mkdir(parents=True, exist_ok=True)
    return {
        "data_folder_in": str(root / "queue"),
        "data_folder_out": str(root / "queue"),
        "control_folder": str(root / "control"),
        "polling_interval": polling_interval_s,
    }


def redis_transport(
    visibility_timeout_s: float, unacked_restore_interval_s: float, connect_timeout_s: float, **extra: Any
) -> dict[str, Any]:
    """Redis transport options: redelivery of what a vanished worker held after `visibility_timeout_s`."""
    return {
        **extra,
        "visibility_timeout": visibility_timeout_s,
        "unacked_restore_interval": unacked_restore_interval_s,
        "unacked_restore_throttle": 1,
        "socket_connect_timeout": connect_timeout_s,
        "socket_timeout": 30.0,
        "health_check_interval": 10,
    }


def reliable_conf(
    *,
    queue: str,
    transport_options: dict[str, Any],
    embedded: bool,
    soft_time_limit_s: float,
    time_limit_s: float,
    soft_shutdown_timeout_s: float,
    connect_timeout_s: float,
    result_expires_s: float,
) -> dict[str, Any]:
    """The `app.conf` of a reliable queue."""
    return {
        "task_serializer": "json",
        "result_serializer": "json",
        "accept_content": ["json"],
        "result_accept_content": ["json"],
        "task_acks_late": True,
        "task_reject_on_worker_lost": True,
        "worker_prefetch_multiplier": 1,
        "task_soft_time_limit": soft_time_limit_s,
        "task_time_limit": time_limit_s,
        "task_default_queue": queue,
        "broker_transport_options": transport_options,
        "result_backend_transport_options": {} if embedded else transport_options,
        "result_expires": result_expires_s,
        "broker_connection_retry_on_startup": True,
        "broker_connection_timeout": connect_timeout_s,
        # With WORKER_ENV, SIGTERM is a soft shutdown: running tasks get this long, then what is left is requeued;
        # an idle worker exits at once.
        "worker_soft_shutdown_timeout": soft_shutdown_timeout_s,
        "worker_enable_soft_shutdown_on_idle": False,
        "worker_hijack_root_logger": False,
        "worker_send_task_events": False,
        "worker_enable_remote_control": not embedded,
        "task_store_errors_even_if_ignored": True,
    }
