"""The trainer service's bookkeeping: run records, cancel flags, attempt counters, train-worker heartbeats.

Redis on a farm (the broker's server; keys under `neckhead:train:`), SQLite beside the embedded broker otherwise.
A run record is a flat map: id, run_dir, data, status, config, submitted_at, updated_at, attempts, worker, error,
metrics, model, registered. The run directory in shared storage stays the source of truth for what was trained
(checkpoint, progress.jsonl, model.json); this is what the queue knows about it, and may be lost (a Redis restart)
without losing a run: resubmitting it with resume continues from its checkpoint.

Torch-free and Celery-free: the console reads and writes it too.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

from neckhead.queue_common import redact, redis_client, sqlite_db
from neckhead.trainer_service.settings import TrainServiceSettings

STATUSES = ("queued", "running", "cancelling", "cancelled", "done", "failed")
FINAL = ("cancelled", "done", "failed")
_PREFIX = "neckhead:train:"
WORKERS_KEY = _PREFIX + "workers"
"""Train workers' heartbeats (a sorted set: name -> expiry). The data farm's are `neckhead:workers`."""


def _encode(fields: dict[str, Any]) -> dict[Any, Any]:
    return {k: json.dumps(v) for k, v in fields.items()}


def _decode(raw: dict[Any, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in raw.items():
        try:
            out[k] = json.loads(v)
        except ValueError:
            out[k] = v
    return out


class RedisRuns:
    def __init__(self, url: str, connect_timeout_s: float = 3.0) -> None:
        self.url = url
        self.r = redis_client(url, connect_timeout_s)

    def _k(self, run_id: str) -> str:
        return f"{_PREFIX}run:{run_id}"

    def ping(self) -> None:
        self.r.ping()

    def describe(self) -> str:
        return redact(self.url)

    def create(self, run_id: str, fields: dict[str, Any]) -> None:
        """A new submission of `run_id` (a resubmission replaces the record, keeping nothing but the id)."""
        pipe = self.r.pipeline()
        pipe.delete(self._k(run_id))
        pipe.hset(self._k(run_id), mapping=_encode({**fields, "id": run_id, "updated_at": time.time()}))
        pipe.sadd(_PREFIX + "runs", run_id)
        pipe.srem(_PREFIX + "cancel", run_id)
        pipe.execute()

    def update(self, run_id: str, **fields: Any) -> None:
        self.r.hset(self._k(run_id), mapping=_encode({**fields, "updated_at": time.time()}))

    def get(self, run_id: str) -> dict[str, Any] | None:
        raw = self.r.hgetall(self._k(run_id))
        if not raw:
            return None
        record = _decode(raw)
        record["cancel_requested"] = bool(self.r.sismember(_PREFIX + "cancel", run_id))
        return record

    def records(self) -> list[dict[str, Any]]:
        ids = sorted(str(i) for i in self.r.smembers(_PREFIX + "runs"))
        out = [self.get(i) for i in ids]
        return [r for r in out if r is not None]

    def request_cancel(self, run_id: str) -> None:
        self.r.sadd(_PREFIX + "cancel", run_id)

    def cancel_requested(self, run_id: str) -> bool:
        return bool(self.r.sismember(_PREFIX + "cancel", run_id))

    def begin_attempt(self, run_id: str) -> int:
        return int(self.r.hincrby(self._k(run_id), "attempts", 1))

    def heartbeat(self, worker: str, ttl_s: float) -> None:
        self.r.zadd(WORKERS_KEY, {worker: time.time() + ttl_s})

    def workers(self) -> list[str]:
        return sorted(str(w) for w in self.r.zrangebyscore(WORKERS_KEY, time.time(), "+inf"))


class SqliteRuns:
    """The embedded broker's bookkeeping: one SQLite file, safe across processes."""

    _SCHEMA = """
    CREATE TABLE IF NOT EXISTS runs (id TEXT PRIMARY KEY, record TEXT);
    CREATE TABLE IF NOT EXISTS cancel (id TEXT PRIMARY KEY);
    CREATE TABLE IF NOT EXISTS workers (name TEXT PRIMARY KEY, expires REAL);
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self.db = sqlite_db(path, self._SCHEMA)

    def ping(self) -> None:
        self.db.execute("SELECT 1")

    def describe(self) -> str:
        return f"sqlite:{self.path}"

    def create(self, run_id: str, fields: dict[str, Any]) -> None:
        record = json.dumps({**fields, "id": run_id, "updated_at": time.time()})
        with self.db:
            self.db.execute("INSERT OR REPLACE INTO runs VALUES (?, ?)", (run_id, record))
            self.db.execute("DELETE FROM cancel WHERE id = ?", (run_id,))

    def _modify(self, run_id: str, change: dict[str, Any], add: dict[str, int] | None = None) -> dict[str, Any]:
        self.db.execute("BEGIN IMMEDIATE")
        try:
            row = self.db.execute("SELECT record FROM runs WHERE id = ?", (run_id,)).fetchone()
            record: dict[str, Any] = json.loads(row[0]) if row else {"id": run_id}
            record.update(change)
            for key, n in (add or {}).items():
                record[key] = int(record.get(key, 0)) + n
            record["updated_at"] = time.time()
            self.db.execute("INSERT OR REPLACE INTO runs VALUES (?, ?)", (run_id, json.dumps(record)))
            self.db.execute("COMMIT")
        except BaseException:
            self.db.execute("ROLLBACK")
            raise
        return record

    def update(self, run_id: str, **fields: Any) -> None:
        self._modify(run_id, fields)

    def get(self, run_id: str) -> dict[str, Any] | None:
        row = self.db.execute("SELECT record FROM runs WHERE id = ?", (run_id,)).fetchone()
        if row is None:
            return None
        record: dict[str, Any] = json.loads(row[0])
        record["cancel_requested"] = self.cancel_requested(run_id)
        return record

    def records(self) -> list[dict[str, Any]]:
        ids = [r[0] for r in self.db.execute("SELECT id FROM runs ORDER BY id")]
        out = [self.get(i) for i in ids]
        return [r for r in out if r is not None]

    def request_cancel(self, run_id: str) -> None:
        self.db.execute("INSERT OR IGNORE INTO cancel VALUES (?)", (run_id,))

    def cancel_requested(self, run_id: str) -> bool:
        return self.db.execute("SELECT 1 FROM cancel WHERE id = ?", (run_id,)).fetchone() is not None

    def begin_attempt(self, run_id: str) -> int:
        return int(self._modify(run_id, {}, add={"attempts": 1})["attempts"])

    def heartbeat(self, worker: str, ttl_s: float) -> None:
        self.db.execute("INSERT OR REPLACE INTO workers VALUES (?, ?)", (worker, time.time() + ttl_s))

    def workers(self) -> list[str]:
        return [
            r[0] for r in self.db.execute("SELECT name FROM workers WHERE expires > ? ORDER BY name", (time.time(),))
        ]


Runs = RedisRuns | SqliteRuns


def runs_store(settings: TrainServiceSettings) -> Runs:
    if settings.broker_url is None:
        return SqliteRuns(settings.embedded_dir / "train.sqlite")
    return RedisRuns(settings.broker_url, settings.broker_connect_timeout_s)
