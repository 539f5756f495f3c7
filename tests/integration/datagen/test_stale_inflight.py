"""A Redis restart mid-shard leaves an in-flight record behind; the coordinator must not wait it out.

When Redis goes away while a shard computes, the worker commits the shard (storage does not need Redis) but
cannot end its attempt: `end_attempt` fails, Celery's retry cannot publish either and rejects the task
(`Reject(requeue=False)`), and the shard's in-flight record stays in Redis (AOF on, as in production) until its
TTL, task_time_limit_s + 10 s. The coordinator's stall watch used to re-enqueue lost shards only when the farm's
in-flight count was zero, so one lost message waited out that TTL (about two minutes in `bench stack`).
"""

from __future__ import annotations

import base64
import json
import threading
import time
from pathlib import Path

from farm_helpers import RedisServer, farm_settings, job_spec

from neckhead.biomech.model import NeckModel
from neckhead.data import manifest as mf
from neckhead.data.storage import Storage
from neckhead.datagen.coordinator import JobReport, LocalWorkers, run_job
from neckhead.datagen.progress import RedisProgress
from neckhead.ports import free_port

GRID = "head=-50:50:5,shoulders=-25:25:5,shard=61"
"""53,361 poses in 8 shards of about a second each: long enough to restart Redis while one computes."""


def _shard_of(message: str) -> int:
    """The shard id of a queued Celery task message (kombu's JSON envelope, protocol 2 body: [args, kwargs, ...])."""
    body = json.loads(base64.b64decode(json.loads(message)["body"]))
    return int(body[0][2])


def _committed(out: Path) -> int:
    return len(_committed_ids(out))


def _committed_ids(out: Path) -> set[int]:
    shards = out / "shards"
    if not shards.is_dir():
        return set()
    return {int(p.stem.removeprefix("shard-")) for p in shards.glob("shard-*.json")}


def test_a_record_left_by_a_redis_restart_does_not_hold_back_a_lost_shard(tmp_path: Path, model: NeckModel) -> None:
    server = RedisServer(free_port(), tmp_path / "redis", aof=True)
    server.start()
    # A record's TTL is task_time_limit_s + 10 s = 310 s: far beyond what this test waits. Redis stays down while
    # the shard in flight finishes plus 1 s (2-3 s on a slow day): the coordinator must ride that out (it gives up
    # after twice the connect timeout; the helpers' 1 s made its 2 s grace shorter than the outage on a loaded
    # machine, and the job failed on "lost the broker" instead of testing the stale record).
    settings = farm_settings(
        tmp_path,
        server.url,
        task_soft_time_limit_s=240.0,
        task_time_limit_s=300.0,
        visibility_timeout_s=600.0,
        broker_connect_timeout_s=10.0,
    )
    spec = job_spec(model, GRID)
    out = tmp_path / "ds"
    store = RedisProgress(server.url)
    lost_shards: list[int] = []
    stale: dict[int, float] = {}
    """A record left behind: shard -> when it expires (the worker is still alive, the shard committed)."""
    workers: list[LocalWorkers] = []

    def chaos() -> None:
        # Stop Redis just after a shard *starts*, so it has a whole shard's time left to compute. A shard commits
        # its file before it ends its attempt, so "running" also lists, for a moment, a shard that has committed;
        # stopping then lets its end_attempt through (or loses the race) and leaves no record behind.
        seen: set[int] = set()
        while True:
            running = set(store.running(spec.job_id))
            fresh = running - seen - _committed_ids(out)
            seen |= running
            if fresh and _committed(out) >= 1:
                break
            time.sleep(0.005)
        computing = fresh
        before = _committed(out)
        server.stop(graceful=True)  # SIGTERM: Redis writes its AOF, so the in-flight record survives
        while _committed(out) == before:  # the shard finishes and commits while Redis is away
            time.sleep(0.01)
        time.sleep(1.0)  # its end_attempt and Celery's retry fail: the task is rejected
        server.start()
        # One queued message lost with the restart (as a worker killed mid-shard loses its unacked one).
        lost = store.r.lpop(settings.queue)
        assert isinstance(lost, str), "nothing was queued to lose"
        lost_shards.append(_shard_of(lost))
        for shard in set(store.running(spec.job_id)) & computing:
            stale[shard] = float(store.r.zscore(store._k(spec.job_id, "inflight"), str(shard)) or 0.0)

    reports: list[JobReport] = []

    def started(local: LocalWorkers | None) -> None:
        assert local is not None
        workers.append(local)
        threading.Thread(target=chaos, daemon=True).start()

    def job() -> None:
        reports.append(run_job(spec, model, str(out), settings, workers=1, show_progress=False, on_started=started))

    runner = threading.Thread(target=job, daemon=True)
    try:
        runner.start()
        runner.join(150)
        assert not runner.is_alive(), f"the job waited on the stale in-flight record: {stale}, lost {lost_shards}"
    finally:
        for local in workers:
            local.stop()
        server.stop()
    finished = time.time()
    (report,) = reports
    assert stale, "the restart left no in-flight record behind (the test did not set the scene)"
    committed = mf.committed_shards(Storage(str(out)), spec.job_id)
    assert set(stale) <= set(committed)  # the record outlived an attempt that committed its shard
    assert report.status == "complete" and len(committed) == 8
    assert lost_shards[0] in committed and report.reenqueued >= 1
    # ... and the lost shard came back while the stale record still claimed its shard was running.
    assert all(finished < expires for expires in stale.values())
