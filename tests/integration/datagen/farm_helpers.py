"""Helpers of the data-farm integration tests: a private redis-server, farm settings, a serial reference.

These tests run real Celery worker processes against a real Redis (a private server on a free port, so a test
may restart it) or the embedded farm, and compare what they write byte for byte with a serial run.
"""

from __future__ import annotations

import uuid
from dataclasses import dataclass
from pathlib import Path

import pytest

from neckhead.bench.redis_server import RedisServer as _RedisServer
from neckhead.bench.redis_server import RedisServerMissingError
from neckhead.biomech.model import NeckModel
from neckhead.biomech.statics import StaticsSettings
from neckhead.data.grid import GridSpec, parse_grid
from neckhead.data.storage import Storage
from neckhead.datagen.core import JobSpec, ModelRef, prepare_output, serial_run
from neckhead.datagen.settings import DatagenSettings

CHAOS_GRID = "head=-50:50:5,shoulders=-25:25:5,shard=9"
"""53,361 poses in 49 shards of ~0.1 s each: long enough to interrupt mid-job."""


@dataclass
class RedisServer(_RedisServer):
    """The benches' private redis-server; a missing binary fails the test with how to install it."""

    def start(self, timeout_s: float = 20.0) -> None:
        try:
            super().start(timeout_s)
        except RedisServerMissingError as exc:
            pytest.fail(f"{exc} (the tests start a private one)", pytrace=False)


def farm_settings(tmp_path: Path, broker_url: str | None, **overrides: object) -> DatagenSettings:
    """Short limits so failures show within seconds; a queue of its own per test."""
    values: dict[str, object] = {
        "broker_url": broker_url,
        "embedded_dir": tmp_path / "embedded",
        "queue": f"test-{uuid.uuid4().hex[:8]}",
        "task_soft_time_limit_s": 20.0,
        "task_time_limit_s": 25.0,
        "visibility_timeout_s": 60.0,
        "unacked_restore_interval_s": 1.0,
        "broker_connect_timeout_s": 1.0,
        "stall_timeout_s": 5.0,
        "soft_shutdown_timeout_s": 10.0,
        "heartbeat_s": 0.5,
    }
    values.update(overrides)
    return DatagenSettings(**values)  # type: ignore[arg-type]


def job_spec(model: NeckModel, grid: str | GridSpec) -> JobSpec:
    spec = parse_grid(grid) if isinstance(grid, str) else grid
    return JobSpec(spec, ModelRef.of(model, None, None, None), StaticsSettings())


def dataset_files(root: Path) -> dict[str, bytes]:
    """The dataset's bytes: manifest and shards (run logs excluded: they hold timings)."""
    files = {"manifest.json": (root / "manifest.json").read_bytes()}
    for path in sorted((root / "shards").iterdir()):
        files[f"shards/{path.name}"] = path.read_bytes()
    return files


def serial_dataset(root: Path, model: NeckModel, grid: str) -> dict[str, bytes]:
    storage = Storage(str(root))
    manifest, _ = prepare_output(storage, job_spec(model, grid), model)
    serial_run(storage, manifest, model)
    return dataset_files(root)
