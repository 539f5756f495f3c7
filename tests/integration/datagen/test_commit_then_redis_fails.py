"""A shard committed to storage whose Redis bookkeeping then fails is never dead-lettered.

`ShardRunner.run` commits the shard (storage needs no Redis), then `mark_done` tells Redis. When Redis goes away at
that moment (here: a real redis-server restarted exactly then, with its AOF, as in production) the shard's data is
safe; only the bookkeeping is missing. The error must go back to the queue (Celery retries a redis.ConnectionError)
so that the retry finds the commit and marks the shard done, not into the generic "this shard fails" path, which
wrote a dead letter beside the committed shard and added it to the farm's dead set.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import redis
from farm_helpers import RedisServer, job_spec

from neckhead.biomech.model import NeckModel
from neckhead.data import manifest as mf
from neckhead.data.storage import Storage
from neckhead.datagen.core import ShardRunner, prepare_output, read_commit
from neckhead.datagen.progress import RedisProgress
from neckhead.ports import free_port

GRID = "head=-50:50:25,shoulders=-25:25:25,shard=5"
"""25 poses in 5 shards: a shard is a fraction of a second."""


class RedisRestartsAtMarkDone(RedisProgress):
    """The real Redis store; the real server is restarted while `mark_done` talks to it (the hook only times it)."""

    def __init__(self, url: str, server: RedisServer) -> None:
        super().__init__(url)
        self.server = server

    def mark_done(self, job_id: str, shard_id: int, poses: int) -> None:
        self.server.stop(graceful=True)
        try:
            super().mark_done(job_id, shard_id, poses)
        finally:
            self.server.start()  # back before the runner's error handling talks to it again


def test_a_committed_shard_is_retried_not_dead_lettered_when_redis_fails_at_mark_done(
    tmp_path: Path, model: NeckModel
) -> None:
    server = RedisServer(free_port(), tmp_path / "redis", aof=True)
    server.start()
    try:
        spec = job_spec(model, GRID)
        storage = Storage(str(tmp_path / "ds"), fsync=False)
        manifest, _ = prepare_output(storage, spec, model)
        plan = spec.grid.shard(0)
        runner = ShardRunner(max_attempts=3, attempt_ttl_s=60.0, worker="test:1", fsync=False)
        job, heads = spec.job_id, (plan.head_start, plan.head_stop)

        with pytest.raises(redis.ConnectionError):  # to the queue, which retries it
            runner.run(RedisRestartsAtMarkDone(server.url, server), str(storage.url), job, 0, heads)

        assert read_commit(storage, job, plan) is not None  # the data was committed before Redis failed
        assert mf.dead_letters(storage, job) == {}  # and is not declared dead beside it
        store = RedisProgress(server.url)
        assert not store.r.sismember(store._k(job, "dead"), "0")
        # The queue's retry finds the commit and does the bookkeeping that failed.
        again = runner.run(store, str(storage.url), job, 0, heads)
        assert again["status"] == "already committed"
        assert store.r.sismember(store._k(job, "done"), "0")
        assert manifest["job_id"] == job
    finally:
        server.stop()
