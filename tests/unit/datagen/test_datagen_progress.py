"""Both progress stores (Redis for a farm, SQLite for the embedded one) keep the same books."""

from __future__ import annotations

import time
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest
import redis

from neckhead.datagen.progress import Progress, RedisProgress, SqliteProgress

REDIS_URL = "redis://127.0.0.1:6379/0"


@pytest.fixture(params=["redis", "sqlite"])
def store(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[Progress]:
    if request.param == "sqlite":
        yield SqliteProgress(tmp_path / "progress.sqlite")
        return
    client = RedisProgress(REDIS_URL, connect_timeout_s=1.0)
    try:
        client.ping()
    except redis.ConnectionError:
        pytest.fail(f"the tests need the machine's Redis at {REDIS_URL}", pytrace=False)
    yield client


@pytest.fixture
def job() -> str:
    return f"test-{uuid.uuid4().hex}"


def test_each_attempt_increments_the_counter(store: Progress, job: str) -> None:
    assert [store.begin_attempt(job, 3, "w", 30.0) for _ in range(3)] == [1, 2, 3]
    assert store.begin_attempt(job, 4, "w", 30.0) == 1


def test_in_flight_shards_expire_when_their_worker_vanishes(store: Progress, job: str) -> None:
    store.begin_attempt(job, 1, "w", 30.0)
    store.begin_attempt(job, 2, "w", 0.05)
    time.sleep(0.1)
    assert store.snapshot(job).inflight == 1
    store.end_attempt(job, 1)
    assert store.snapshot(job).inflight == 0


def test_marking_a_shard_done_twice_counts_it_once(store: Progress, job: str) -> None:
    store.mark_done(job, 5, 100)
    store.mark_done(job, 5, 100)
    snap = store.snapshot(job)
    assert (snap.done, snap.poses_done) == (1, 100)


def test_start_job_rebuilds_counts_from_storage_and_resets_retried_attempts(store: Progress, job: str) -> None:
    store.begin_attempt(job, 7, "w", 30.0)
    store.note_error(job, 7, "boom")
    store.mark_dead(job, 7, "error")
    store.start_job(job, {0: 10, 1: 20}, retry=[7], meta={"shards": 8})
    snap = store.snapshot(job)
    assert (snap.done, snap.dead, snap.poses_done) == (2, 0, 30)
    assert store.last_error(job, 7) is None
    assert store.begin_attempt(job, 7, "w", 30.0) == 1


def test_heartbeats_list_live_workers_only(store: Progress, job: str) -> None:
    alive, gone = f"alive-{job}", f"gone-{job}"
    store.heartbeat(alive, 30.0)
    store.heartbeat(gone, 0.05)
    time.sleep(0.1)
    workers = store.snapshot(job).workers
    assert alive in workers and gone not in workers


def test_last_error_is_kept_per_shard(store: Progress, job: str) -> None:
    store.note_error(job, 2, "StorageError: disk full")
    assert store.last_error(job, 2) == "StorageError: disk full"
    assert store.last_error(job, 3) is None


def test_published_live_figures_show_in_the_snapshot(store: Progress, job: str) -> None:
    store.publish(job, {"poses_per_s": 123.5, "eta_s": 7})
    meta = store.snapshot(job).meta
    assert meta["poses_per_s"] == "123.5" and meta["eta_s"] == "7"
    assert float(meta["updated_at"]) > 0
