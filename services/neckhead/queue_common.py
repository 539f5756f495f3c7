"""What both queues' services (the data farm, the trainer service) share beyond Celery's config, in one place.

Services never import each other (docs/architecture.md), so the pieces both wrote alike live here: URL redaction
and the Redis-only broker check of their settings, settings as worker environment variables, the bookkeeping
connections (Redis on a farm, one SQLite file beside the embedded broker), a pool process's name, per-process state
that a fork must not share, and the heartbeat thread. The standard library and redis only: no neckhead layer, no
Celery (`neckhead.celery_reliability` holds the Celery rules).
"""

from __future__ import annotations

import contextlib
import os
import socket
import sqlite3
import threading
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, Generic, Protocol, TypeVar
from urllib.parse import urlsplit, urlunsplit

import redis

T = TypeVar("T")


def redact(url: str) -> str:
    """The URL without its password, for messages and logs."""
    parts = urlsplit(url)
    if parts.password is None:
        return url
    host = parts.hostname or ""
    netloc = f"{parts.username or ''}:***@{host}" + (f":{parts.port}" if parts.port else "")
    return urlunsplit(parts._replace(netloc=netloc))


def check_redis_broker(broker_url: str | None, embedded: str) -> None:
    """Both queues run on Redis or on the embedded broker (`embedded` names it in the message): ValueError else."""
    if broker_url is not None and urlsplit(broker_url).scheme not in ("redis", "rediss"):
        raise ValueError(
            f"broker_url must be redis:// or rediss:// (got {redact(broker_url)}); unset it for {embedded}"
        )


def settings_env(values: Mapping[str, Any], names: Mapping[str, str] | None = None) -> dict[str, str]:
    """Settings (a `model_dump()`) as NECKHEAD_* variables for worker processes started locally; `names` gives a
    field another variable (deployment_env -> NECKHEAD_ENV). None is left out, a bool is lower case."""
    out: dict[str, str] = {}
    for name, value in values.items():
        if value is None:
            continue
        key = (names or {}).get(name, f"NECKHEAD_{name.upper()}")
        out[key] = str(value).lower() if isinstance(value, bool) else str(value)
    return out


def redis_client(url: str, connect_timeout_s: float) -> redis.Redis:
    """The bookkeeping's Redis connection (strings in and out): fails in `connect_timeout_s` when Redis is down."""
    return redis.Redis.from_url(
        url, socket_connect_timeout=connect_timeout_s, socket_timeout=10.0, decode_responses=True
    )


def sqlite_db(path: Path, schema: str) -> sqlite3.Connection:
    """The embedded bookkeeping's SQLite file (made with `schema`), in WAL mode: safe across local worker processes."""
    path.parent.mkdir(parents=True, exist_ok=True)
    db = sqlite3.connect(path, timeout=30.0, isolation_level=None, check_same_thread=False)
    db.execute("PRAGMA journal_mode=WAL")
    db.executescript(schema)
    return db


def worker_name() -> str:
    """This pool process as its records and heartbeats name it: "host:pid"."""
    return f"{socket.gethostname()}:{os.getpid()}"


class PerProcess(Generic[T]):
    """A value built on first use in each process: a forked pool process builds its own (connections, models)
    instead of sharing its parent's."""

    def __init__(self, build: Callable[[], T]) -> None:
        self._build = build
        self._pid: int | None = None
        self._value: T | None = None

    def __call__(self) -> T:
        if self._value is None or self._pid != os.getpid():
            self._value = self._build()
            self._pid = os.getpid()
        return self._value


class Heartbeats(Protocol):
    def heartbeat(self, worker: str, ttl_s: float) -> None: ...


def start_heartbeat(
    store: Callable[[], Heartbeats], interval_s: float, thread_name: str, stop: threading.Event | None = None
) -> threading.Thread:
    """Say every `interval_s` that this pool process is alive (for 3 intervals), on a daemon thread, until `stop` is
    set (a worker never sets it): a missed heartbeat (Redis down a moment) must never kill the worker."""
    stopped = stop or threading.Event()

    def beat() -> None:
        while not stopped.is_set():
            with contextlib.suppress(Exception):
                store().heartbeat(worker_name(), 3 * interval_s)
            stopped.wait(interval_s)

    thread = threading.Thread(target=beat, name=thread_name, daemon=True)
    thread.start()
    return thread
