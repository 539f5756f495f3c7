"""The Celery app carries docs/architecture.md §6's reliability settings, consistently derived from DatagenSettings."""

from __future__ import annotations

from pathlib import Path

from neckhead.datagen.app import WORKER_ENV, create_app
from neckhead.datagen.settings import DatagenSettings


def test_redis_app_has_at_least_once_settings_and_json_only() -> None:
    conf = create_app(DatagenSettings(broker_url="redis://127.0.0.1:6379/0")).conf
    assert conf.task_acks_late and conf.task_reject_on_worker_lost
    assert conf.worker_prefetch_multiplier == 1
    assert conf.task_serializer == conf.result_serializer == "json"
    assert list(conf.accept_content) == ["json"]
    assert conf.broker_url == "redis://127.0.0.1:6379/0"
    assert conf.result_backend == "redis://127.0.0.1:6379/0"


def test_time_limits_stay_well_under_the_visibility_timeout() -> None:
    settings = DatagenSettings(
        broker_url="redis://127.0.0.1:6379/0",
        task_time_limit_s=100.0,
        task_soft_time_limit_s=80.0,
        visibility_timeout_s=250.0,
    )
    conf = create_app(settings).conf
    visibility = conf.broker_transport_options["visibility_timeout"]
    assert visibility == conf.result_backend_transport_options["visibility_timeout"] == 250.0
    assert conf.task_soft_time_limit < conf.task_time_limit <= visibility / 2


def test_embedded_app_uses_the_filesystem_transport_with_fast_polling(tmp_path: Path) -> None:
    conf = create_app(DatagenSettings(broker_url=None, embedded_dir=tmp_path)).conf
    assert conf.broker_url == "filesystem://"
    options = conf.broker_transport_options
    assert options["polling_interval"] <= 0.05
    assert Path(options["data_folder_in"]).is_dir() and options["data_folder_in"] == options["data_folder_out"]
    assert conf.result_backend.startswith("file://")


def test_workers_turn_sigterm_into_a_soft_shutdown() -> None:
    conf = create_app(DatagenSettings(broker_url=None, soft_shutdown_timeout_s=45.0)).conf
    assert WORKER_ENV == {"REMAP_SIGTERM": "SIGQUIT"}
    assert conf.worker_soft_shutdown_timeout == 45.0
    assert not conf.worker_enable_soft_shutdown_on_idle
