"""neckhead.queue_common: what both queue services share (redaction, broker check, worker env, bookkeeping stores,
per-process state, heartbeats)."""

from __future__ import annotations

import os
import threading
from pathlib import Path

import pytest

from neckhead.queue_common import (
    PerProcess,
    check_redis_broker,
    redact,
    settings_env,
    sqlite_db,
    start_heartbeat,
    worker_name,
)


def test_redact_hides_only_the_password() -> None:
    assert redact("redis://user:pw@host:6380/1") == "redis://user:***@host:6380/1"
    assert redact("redis://host:6379/0") == "redis://host:6379/0"


def test_broker_check_accepts_redis_and_the_embedded_broker() -> None:
    for url in (None, "redis://h:6379/0", "rediss://h:6380/1"):
        check_redis_broker(url, "the embedded farm")


def test_broker_check_names_the_embedded_broker_and_hides_the_password() -> None:
    with pytest.raises(ValueError, match="unset it for the embedded broker") as info:
        check_redis_broker("amqp://guest:secret@h:5672//", "the embedded broker")
    assert "secret" not in str(info.value)


def test_settings_env_drops_none_lowers_bools_and_renames_on_request() -> None:
    values = {"broker_url": None, "storage_fsync": False, "max_attempts": 3, "deployment_env": "test"}
    assert settings_env(values, {"deployment_env": "NECKHEAD_ENV"}) == {
        "NECKHEAD_STORAGE_FSYNC": "false",
        "NECKHEAD_MAX_ATTEMPTS": "3",
        "NECKHEAD_ENV": "test",
    }


def test_sqlite_db_makes_its_directory_and_schema_in_wal_mode(tmp_path: Path) -> None:
    db = sqlite_db(tmp_path / "a" / "b.sqlite", "CREATE TABLE IF NOT EXISTS t (x INTEGER);")
    db.execute("INSERT INTO t VALUES (1)")
    assert db.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    again = sqlite_db(tmp_path / "a" / "b.sqlite", "CREATE TABLE IF NOT EXISTS t (x INTEGER);")
    assert again.execute("SELECT x FROM t").fetchall() == [(1,)]


def test_worker_name_is_host_and_pid() -> None:
    assert worker_name().endswith(f":{os.getpid()}")


def test_per_process_builds_once_per_process() -> None:
    builds: list[int] = []

    def build() -> int:
        builds.append(os.getpid())
        return len(builds)

    value = PerProcess(build)
    assert value() == value() == 1
    read_end, write_end = os.pipe()
    child = os.fork()
    if child == 0:  # a forked pool process: builds its own value (the parent's list has one entry: 1 + 1)
        os.write(write_end, str(value()).encode())
        os._exit(0)
    os.close(write_end)
    os.waitpid(child, 0)
    assert os.read(read_end, 16) == b"2"
    assert value() == 1 and builds == [os.getpid()]


class _Store:
    def __init__(self, fail_first: int) -> None:
        self.fail_first = fail_first
        self.beats: list[tuple[str, float]] = []
        self.seen = threading.Event()

    def heartbeat(self, worker: str, ttl_s: float) -> None:
        if self.fail_first > 0:
            self.fail_first -= 1
            raise ConnectionError("Redis is restarting")
        self.beats.append((worker, ttl_s))
        self.seen.set()


def test_heartbeat_keeps_beating_through_a_failing_store() -> None:
    store, stop = _Store(fail_first=2), threading.Event()
    thread = start_heartbeat(lambda: store, 0.01, "test-heartbeat", stop)
    try:
        assert store.seen.wait(5.0), "no heartbeat after the store recovered"
        assert thread.is_alive() and thread.daemon
    finally:
        stop.set()
        thread.join(5.0)
    worker, ttl_s = store.beats[0]
    assert worker == worker_name() and ttl_s == pytest.approx(0.03)
