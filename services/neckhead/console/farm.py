"""The data farm as the console sees it, read-only: datasets in storage, and the farm's live figures.

Storage is the truth (manifest, committed shards, dead letters). The live figures are the bookkeeping the farm's
workers and coordinator keep (`neckhead.datagen.progress`): Redis keys `neckhead:datagen:<job>:*` and the
heartbeats `neckhead:workers`, or the embedded farm's progress.sqlite. The console may not import the farm (its own
layer), so the few reads are here; tests/integration/console runs them against real workers.
"""

from __future__ import annotations

import sqlite3
import time
from pathlib import Path
from typing import Any

import redis

from neckhead.data import manifest as mf
from neckhead.data.storage import Storage

DATAGEN_WORKERS_KEY = "neckhead:workers"


def _k(job_id: str, name: str) -> str:
    return f"neckhead:datagen:{job_id}:{name}"


class FarmReader:
    """Live figures of datagen jobs, from Redis or the embedded SQLite file."""

    def __init__(self, broker_url: str | None, embedded_dir: Path) -> None:
        self.broker_url = broker_url
        self.sqlite_path = embedded_dir / "progress.sqlite"
        self.r = (
            redis.Redis.from_url(broker_url, socket_connect_timeout=1.0, socket_timeout=2.0, decode_responses=True)
            if broker_url
            else None
        )

    def _db(self) -> sqlite3.Connection | None:
        if not self.sqlite_path.is_file():
            return None
        return sqlite3.connect(f"file:{self.sqlite_path}?mode=ro", uri=True, timeout=5.0)

    def live(self, job_id: str) -> dict[str, Any]:
        """{shards_done, shards_dead, running, poses_done, errors, meta, ids: {done, dead, running}} as the farm's
        bookkeeping holds them (the ids are a few hundred small ints for the paper grid: one pipeline)."""
        now = time.time()
        if self.r is not None:
            pipe = self.r.pipeline()
            pipe.smembers(_k(job_id, "done"))
            pipe.smembers(_k(job_id, "dead"))
            pipe.zrangebyscore(_k(job_id, "inflight"), now, "+inf")
            pipe.get(_k(job_id, "poses"))
            pipe.hgetall(_k(job_id, "errors"))
            pipe.hgetall(_k(job_id, "meta"))
            done, dead, running, poses, errors, meta = pipe.execute()
            return _live(_ids(done), _ids(dead), _ids(running), int(poses or 0), dict(errors), dict(meta))
        db = self._db()
        if db is None:
            return _live([], [], [], 0, {}, {})
        with db:
            q = db.execute
            done = [r[0] for r in q("SELECT shard FROM done WHERE job = ?", (job_id,))]
            poses = q("SELECT COALESCE(SUM(poses), 0) FROM done WHERE job = ?", (job_id,)).fetchone()[0]
            dead = [r[0] for r in q("SELECT shard FROM dead WHERE job = ?", (job_id,))]
            running = [r[0] for r in q("SELECT shard FROM inflight WHERE job = ? AND expires > ?", (job_id, now))]
            errors = {str(s): e for s, e in q("SELECT shard, error FROM errors WHERE job = ?", (job_id,))}
            meta = {str(k): str(v) for k, v in q("SELECT key, value FROM meta WHERE job = ?", (job_id,))}
        db.close()
        return _live(_ids(done), _ids(dead), _ids(running), int(poses), errors, meta)

    def workers(self) -> list[str]:
        """The data farm's pool processes that heartbeat (host:pid)."""
        now = time.time()
        if self.r is not None:
            return sorted(str(w) for w in self.r.zrangebyscore(DATAGEN_WORKERS_KEY, now, "+inf"))
        db = self._db()
        if db is None:
            return []
        with db:
            names = [r[0] for r in db.execute("SELECT name FROM workers WHERE expires > ? ORDER BY name", (now,))]
        db.close()
        return names


def _ids(values: Any) -> list[int]:
    out: set[int] = set()
    for v in values:
        try:
            out.add(int(v))
        except (TypeError, ValueError):
            continue
    return sorted(out)


def _live(
    done: list[int], dead: list[int], running: list[int], poses: int, errors: dict[str, Any], meta: dict[str, Any]
) -> dict[str, Any]:
    return {
        "shards_done": len(done),
        "shards_dead": len(dead),
        "running": len(running),
        "poses_done": poses,
        "errors": errors,
        "meta": meta,
        "ids": {"done": done, "dead": dead, "running": running},
    }


def _name_ids(names: list[str]) -> set[int]:
    """Shard ids from record file names (shard-00042.json), without reading them."""
    out: set[int] = set()
    for name in names:
        if name.startswith("shard-") and name.endswith(".json"):
            try:
                out.add(int(name[6:-5]))
            except ValueError:
                continue
    return out


def _shard_poses(grid: dict[str, Any], ids: set[int]) -> int | None:
    """Poses in these shards, from the manifest's grid (head poses per shard x load conditions), or None."""
    try:
        k, n_head = int(grid["shard_head_poses"]), int(grid["n_head_poses"])
        conditions = int(grid["n_poses"]) // n_head
        return sum(max(0, min((i + 1) * k, n_head) - i * k) * conditions for i in ids)
    except (KeyError, TypeError, ValueError, ZeroDivisionError):
        return None


def dataset_listing(path: Path) -> dict[str, Any] | None:
    """What storage holds for the dataset in `path`, cheaply (the job list): the manifest and two directory
    listings, no shard record read. Committed and dead shards are known by their record names; poses committed come
    from the grid's shard sizes. `dataset_summary` reads the records (the job detail)."""
    storage = Storage(str(path))
    try:
        manifest = mf.read_manifest(storage)
    except Exception:
        return None
    grid = manifest.get("grid", {})
    done = _name_ids(storage.list(mf.SHARDS))
    dead = _name_ids(storage.list(mf.DEAD_LETTERS)) - done
    return {
        "id": path.name,
        "job_id": str(manifest["job_id"]),
        "out": str(path),
        "grid": grid.get("name"),
        "manifest_status": manifest.get("status"),
        "shards": grid.get("n_shards"),
        "shards_committed": len(done),
        "poses": grid.get("n_poses"),
        "poses_committed": grid.get("n_poses") if manifest.get("status") == "complete" else _shard_poses(grid, done),
        "dead_letters": [{"shard_id": s} for s in sorted(dead)],
        "detail": False,
        "shard_ids": {"done": sorted(done), "dead": sorted(dead), "running": []},
    }


def _number(value: Any) -> float | None:
    try:
        return float(value)
    except (TypeError, ValueError):
        return None


def dataset_summary(path: Path) -> dict[str, Any] | None:
    """What storage holds for the dataset in `path` (None: not a dataset)."""
    storage = Storage(str(path))
    try:
        manifest = mf.read_manifest(storage)
    except Exception:
        return None
    job_id = str(manifest["job_id"])
    grid = manifest.get("grid", {})
    committed = mf.committed_shards(storage, job_id)
    dead = {s: d for s, d in mf.dead_letters(storage, job_id).items() if s not in committed}
    return {
        "id": path.name,
        "job_id": job_id,
        "out": str(path),
        "grid": grid.get("name"),
        "manifest_status": manifest.get("status"),
        "shards": grid.get("n_shards"),
        "shards_committed": len(committed),
        "poses": grid.get("n_poses"),
        "poses_committed": sum(int(r.get("poses", 0)) for r in committed.values()),
        "dead_letters": [
            {"shard_id": s, "reason": d.get("reason"), "error": d.get("error"), "attempts": d.get("attempts")}
            for s, d in sorted(dead.items())
        ],
        "detail": True,
        "shard_ids": {"done": sorted(committed), "dead": sorted(dead), "running": []},
    }


def job_view(summary: dict[str, Any], live: dict[str, Any] | None, workers_alive: int | None) -> dict[str, Any]:
    """A dataset's summary with the farm's figures: done / dead / running / queued, poses/s, ETA, workers."""
    out = dict(summary)
    if live is None:
        out["farm"] = None
        return out
    meta = live.get("meta", {})
    ids = live.get("ids") or {}
    stored = summary.get("shard_ids") or {}
    done = set(stored.get("done", [])) | set(ids.get("done", []))
    out["shard_ids"] = {
        "done": sorted(done),
        "dead": sorted((set(stored.get("dead", [])) | set(ids.get("dead", []))) - done),
        "running": sorted(set(ids.get("running", [])) - done),
    }
    out["farm"] = {
        "state": meta.get("state") or ("complete" if summary.get("manifest_status") == "complete" else "idle"),
        "shards_done": live["shards_done"],
        "shards_dead": live["shards_dead"],
        "running": live["running"],
        "queued": int(_number(meta.get("queued")) or 0),
        "poses_done": live["poses_done"],
        "poses_per_s": _number(meta.get("poses_per_s")),
        "eta_s": _number(meta.get("eta_s")),
        "workers_alive": workers_alive,
        "updated_at": _number(meta.get("updated_at")),
        "errors": live.get("errors", {}),
    }
    return out
