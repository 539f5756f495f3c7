"""Job progress and attempt counters shared by workers and the coordinator.

Redis on a farm (the broker's server; keys under `neckhead:datagen:<job>:`), SQLite in the embedded farm's
directory otherwise. Both keep: attempts per shard, shards done / dead, poses done, shards in flight (with an
expiry, so a killed worker's shard stops counting, and the worker process that runs it), worker heartbeats, last
error per shard.
Storage stays the source of truth for what is committed; this is bookkeeping that may be lost (a Redis
restart) without losing data: `resume` rebuilds it from storage.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from neckhead.datagen.settings import DatagenSettings
from neckhead.queue_common import redact, redis_client, sqlite_db


@dataclass
class Snapshot:
    done: int = 0
    dead: int = 0
    inflight: int = 0
    poses_done: int = 0
    workers: list[str] = field(default_factory=list)
    errors: dict[int, str] = field(default_factory=dict)
    meta: dict[str, str] = field(default_factory=dict)
    """What the coordinator last published: poses_per_s, eta_s, shards, poses, run_id, updated_at..."""


class RedisProgress:
    def __init__(self, url: str, connect_timeout_s: float = 3.0) -> None:
        self.url = url
        self.r = redis_client(url, connect_timeout_s)

    def _k(self, job_id: str, name: str) -> str:
        return f"neckhead:datagen:{job_id}:{name}"

    def ping(self) -> None:
        self.r.ping()

    # workers
    def begin_attempt(self, job_id: str, shard_id: int, worker: str, ttl_s: float) -> int:
        pipe = self.r.pipeline()
        pipe.hincrby(self._k(job_id, "attempts"), str(shard_id), 1)
        pipe.zadd(self._k(job_id, "inflight"), {str(shard_id): time.time() + ttl_s})
        pipe.hset(self._k(job_id, "inflight_by"), str(shard_id), worker)
        attempts, _, _ = pipe.execute()
        return int(attempts)

    def end_attempt(self, job_id: str, shard_id: int) -> None:
        pipe = self.r.pipeline()
        pipe.zrem(self._k(job_id, "inflight"), str(shard_id))
        pipe.hdel(self._k(job_id, "inflight_by"), str(shard_id))
        pipe.execute()

    def running(self, job_id: str) -> dict[int, str]:
        """Shard -> the worker process ("host:pid") of each unexpired in-flight record ("" when unknown)."""
        shards = [str(s) for s in self.r.zrangebyscore(self._k(job_id, "inflight"), time.time(), "+inf")]
        if not shards:
            return {}
        workers = self.r.hmget(self._k(job_id, "inflight_by"), shards)
        return {int(s): str(w or "") for s, w in zip(shards, workers, strict=True)}

    def mark_done(self, job_id: str, shard_id: int, poses: int) -> None:
        if self.r.sadd(self._k(job_id, "done"), str(shard_id)):
            self.r.incrby(self._k(job_id, "poses"), poses)

    def mark_dead(self, job_id: str, shard_id: int, reason: str) -> None:
        self.r.sadd(self._k(job_id, "dead"), str(shard_id))

    def note_error(self, job_id: str, shard_id: int, error: str) -> None:
        self.r.hset(self._k(job_id, "errors"), str(shard_id), error[:2000])

    def last_error(self, job_id: str, shard_id: int) -> str | None:
        value = self.r.hget(self._k(job_id, "errors"), str(shard_id))
        return str(value) if value is not None else None

    def heartbeat(self, worker: str, ttl_s: float) -> None:
        self.r.zadd("neckhead:workers", {worker: time.time() + ttl_s})

    # coordinator
    def start_job(self, job_id: str, committed: dict[int, int], retry: list[int], meta: dict[str, Any]) -> None:
        """Rebuild the bookkeeping from storage: `committed` shard -> poses; `retry` get fresh attempts."""
        pipe = self.r.pipeline()
        for name in ("done", "poses", "dead", "inflight", "inflight_by"):
            pipe.delete(self._k(job_id, name))
        if committed:
            pipe.sadd(self._k(job_id, "done"), *[str(s) for s in committed])
        pipe.set(self._k(job_id, "poses"), sum(committed.values()))
        if retry:
            pipe.hdel(self._k(job_id, "attempts"), *[str(s) for s in retry])
            pipe.hdel(self._k(job_id, "errors"), *[str(s) for s in retry])
        pipe.hset(self._k(job_id, "meta"), mapping={k: str(v) for k, v in meta.items()})
        pipe.execute()

    def publish(self, job_id: str, fields: dict[str, Any]) -> None:
        """The coordinator's live figures (poses/s, ETA, ...), for `datagen status` and dashboards."""
        values = {**fields, "updated_at": time.time()}
        self.r.hset(self._k(job_id, "meta"), mapping={k: str(v) for k, v in values.items()})

    def snapshot(self, job_id: str) -> Snapshot:
        now = time.time()
        pipe = self.r.pipeline()
        pipe.scard(self._k(job_id, "done"))
        pipe.scard(self._k(job_id, "dead"))
        pipe.zcount(self._k(job_id, "inflight"), now, "+inf")
        pipe.get(self._k(job_id, "poses"))
        pipe.zrangebyscore("neckhead:workers", now, "+inf")
        pipe.hgetall(self._k(job_id, "errors"))
        pipe.hgetall(self._k(job_id, "meta"))
        done, dead, inflight, poses, workers, errors, meta = pipe.execute()
        return Snapshot(
            int(done),
            int(dead),
            int(inflight),
            int(poses or 0),
            sorted(workers),
            {int(k): v for k, v in errors.items()},
            dict(meta),
        )

    def describe(self) -> str:
        return redact(self.url)


class SqliteProgress:
    """The embedded farm's bookkeeping: one SQLite file, safe across the local worker processes."""

    _SCHEMA = """
    CREATE TABLE IF NOT EXISTS attempts (job TEXT, shard INTEGER, n INTEGER, PRIMARY KEY (job, shard));
    CREATE TABLE IF NOT EXISTS done (job TEXT, shard INTEGER, poses INTEGER, PRIMARY KEY (job, shard));
    CREATE TABLE IF NOT EXISTS dead (job TEXT, shard INTEGER, reason TEXT, PRIMARY KEY (job, shard));
    CREATE TABLE IF NOT EXISTS inflight (job TEXT, shard INTEGER, expires REAL, PRIMARY KEY (job, shard));
    CREATE TABLE IF NOT EXISTS inflight_by (job TEXT, shard INTEGER, worker TEXT, PRIMARY KEY (job, shard));
    CREATE TABLE IF NOT EXISTS errors (job TEXT, shard INTEGER, error TEXT, PRIMARY KEY (job, shard));
    CREATE TABLE IF NOT EXISTS workers (name TEXT PRIMARY KEY, expires REAL);
    CREATE TABLE IF NOT EXISTS meta (job TEXT, key TEXT, value TEXT, PRIMARY KEY (job, key));
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self.db = sqlite_db(path, self._SCHEMA)

    def ping(self) -> None:
        self.db.execute("SELECT 1")

    def begin_attempt(self, job_id: str, shard_id: int, worker: str, ttl_s: float) -> int:
        with self.db:
            self.db.execute(
                "INSERT INTO attempts VALUES (?, ?, 1) ON CONFLICT (job, shard) DO UPDATE SET n = n + 1",
                (job_id, shard_id),
            )
            self.db.execute("INSERT OR REPLACE INTO inflight VALUES (?, ?, ?)", (job_id, shard_id, time.time() + ttl_s))
            self.db.execute("INSERT OR REPLACE INTO inflight_by VALUES (?, ?, ?)", (job_id, shard_id, worker))
            row = self.db.execute("SELECT n FROM attempts WHERE job = ? AND shard = ?", (job_id, shard_id)).fetchone()
        return int(row[0])

    def end_attempt(self, job_id: str, shard_id: int) -> None:
        with self.db:
            for table in ("inflight", "inflight_by"):
                self.db.execute(f"DELETE FROM {table} WHERE job = ? AND shard = ?", (job_id, shard_id))

    def running(self, job_id: str) -> dict[int, str]:
        """Shard -> the worker process ("host:pid") of each unexpired in-flight record ("" when unknown)."""
        rows = self.db.execute(
            "SELECT i.shard, COALESCE(b.worker, '') FROM inflight i LEFT JOIN inflight_by b "
            "ON b.job = i.job AND b.shard = i.shard WHERE i.job = ? AND i.expires > ?",
            (job_id, time.time()),
        )
        return {int(s): str(w) for s, w in rows}

    def mark_done(self, job_id: str, shard_id: int, poses: int) -> None:
        self.db.execute("INSERT OR IGNORE INTO done VALUES (?, ?, ?)", (job_id, shard_id, poses))

    def mark_dead(self, job_id: str, shard_id: int, reason: str) -> None:
        self.db.execute("INSERT OR REPLACE INTO dead VALUES (?, ?, ?)", (job_id, shard_id, reason))

    def note_error(self, job_id: str, shard_id: int, error: str) -> None:
        self.db.execute("INSERT OR REPLACE INTO errors VALUES (?, ?, ?)", (job_id, shard_id, error[:2000]))

    def last_error(self, job_id: str, shard_id: int) -> str | None:
        row = self.db.execute("SELECT error FROM errors WHERE job = ? AND shard = ?", (job_id, shard_id)).fetchone()
        return str(row[0]) if row else None

    def heartbeat(self, worker: str, ttl_s: float) -> None:
        self.db.execute("INSERT OR REPLACE INTO workers VALUES (?, ?)", (worker, time.time() + ttl_s))

    def start_job(self, job_id: str, committed: dict[int, int], retry: list[int], meta: dict[str, Any]) -> None:
        with self.db:
            for table in ("done", "dead", "inflight", "inflight_by"):
                self.db.execute(f"DELETE FROM {table} WHERE job = ?", (job_id,))
            self.db.executemany("INSERT INTO done VALUES (?, ?, ?)", [(job_id, s, p) for s, p in committed.items()])
            for table in ("attempts", "errors"):
                self.db.executemany(f"DELETE FROM {table} WHERE job = ? AND shard = ?", [(job_id, s) for s in retry])
        self.publish(job_id, meta)

    def publish(self, job_id: str, fields: dict[str, Any]) -> None:
        rows = [(job_id, k, str(v)) for k, v in {**fields, "updated_at": time.time()}.items()]
        self.db.executemany("INSERT OR REPLACE INTO meta VALUES (?, ?, ?)", rows)

    def snapshot(self, job_id: str) -> Snapshot:
        now = time.time()
        q = self.db.execute
        done, poses = q("SELECT COUNT(*), COALESCE(SUM(poses), 0) FROM done WHERE job = ?", (job_id,)).fetchone()
        dead = q("SELECT COUNT(*) FROM dead WHERE job = ?", (job_id,)).fetchone()[0]
        inflight = q("SELECT COUNT(*) FROM inflight WHERE job = ? AND expires > ?", (job_id, now)).fetchone()[0]
        workers = [r[0] for r in q("SELECT name FROM workers WHERE expires > ? ORDER BY name", (now,))]
        errors = {int(s): e for s, e in q("SELECT shard, error FROM errors WHERE job = ?", (job_id,))}
        meta = {str(k): str(v) for k, v in q("SELECT key, value FROM meta WHERE job = ?", (job_id,))}
        return Snapshot(int(done), int(dead), int(inflight), int(poses), workers, errors, meta)

    def describe(self) -> str:
        return f"sqlite:{self.path}"


Progress = RedisProgress | SqliteProgress


def progress_store(settings: DatagenSettings) -> Progress:
    if settings.broker_url is None:
        return SqliteProgress(settings.embedded_dir / "progress.sqlite")
    return RedisProgress(settings.broker_url, settings.broker_connect_timeout_s)
