"""Chaos: kill a worker mid-job, restart Redis mid-job, a shard that crashes its worker every time.

Each test checks the promise of docs/architecture.md §6: at-least-once delivery with exactly-once effects, so the
dataset is
byte-identical to a serial run, or the manifest says exactly which shards were given up.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from farm_helpers import CHAOS_GRID, RedisServer, dataset_files, farm_settings, job_spec

from neckhead.biomech.model import NeckModel
from neckhead.data import manifest as mf
from neckhead.data.storage import Storage
from neckhead.datagen.app import create_app
from neckhead.datagen.coordinator import LocalWorkers, resume_job, run_job
from neckhead.datagen.core import DatagenError, prepare_output, read_commit
from neckhead.datagen.progress import RedisProgress, progress_store


def _committed(out: Path) -> int:
    shards = out / "shards"
    return len(list(shards.glob("shard-*.json"))) if shards.is_dir() else 0


def _when_committed(out: Path, n: int, action: Callable[[], object], timeout_s: float = 60) -> threading.Thread:
    def run() -> None:
        deadline = time.monotonic() + timeout_s
        while _committed(out) < n and time.monotonic() < deadline:
            time.sleep(0.01)
        action()

    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    return thread


def test_sigkill_of_a_pool_process_mid_job_still_gives_the_serial_bytes(
    tmp_path: Path, private_redis: RedisServer, model: NeckModel, serial_chaos: dict[str, bytes]
) -> None:
    out = tmp_path / "ds"
    killed: list[int] = []

    def kill_one(local: LocalWorkers | None) -> None:
        assert local is not None

        def act() -> None:
            pids = local.pool_pids()
            os.kill(pids[0], signal.SIGKILL)
            killed.append(pids[0])

        _when_committed(out, 5, act)

    settings = farm_settings(tmp_path, private_redis.url)
    report = run_job(
        job_spec(model, CHAOS_GRID), model, str(out), settings, workers=2, show_progress=False, on_started=kill_one
    )
    assert killed, "the chaos action never ran"
    assert report.status == "complete"
    assert dataset_files(out) == serial_chaos


def test_sigkill_of_the_whole_worker_mid_job_still_completes(
    tmp_path: Path, private_redis: RedisServer, model: NeckModel, serial_chaos: dict[str, bytes]
) -> None:
    """The worker's main process dies too: Redis redelivers its unacked shards after the visibility timeout,
    or the coordinator re-enqueues them when nothing is queued or running; the supervisor restarts the worker."""
    out = tmp_path / "ds"
    killed: list[int] = []

    def kill_all(local: LocalWorkers | None) -> None:
        assert local is not None

        def act() -> None:
            assert local.proc is not None
            os.killpg(local.proc.pid, signal.SIGKILL)
            killed.append(local.proc.pid)

        _when_committed(out, 5, act)

    settings = farm_settings(tmp_path, private_redis.url, visibility_timeout_s=60.0, stall_timeout_s=3.0)
    report = run_job(
        job_spec(model, CHAOS_GRID), model, str(out), settings, workers=2, show_progress=False, on_started=kill_all
    )
    assert killed
    assert report.status == "complete"
    assert dataset_files(out) == serial_chaos


def test_redis_restart_mid_job_then_resume_completes(
    tmp_path: Path, private_redis: RedisServer, model: NeckModel, serial_chaos: dict[str, bytes]
) -> None:
    out = tmp_path / "ds"
    settings = farm_settings(tmp_path, private_redis.url)
    stopped = threading.Event()

    def stop_redis(_: LocalWorkers | None) -> None:
        def act() -> None:
            private_redis.stop()
            stopped.set()

        _when_committed(out, 5, act)

    with pytest.raises(DatagenError, match="resume"):
        run_job(
            job_spec(model, CHAOS_GRID),
            model,
            str(out),
            settings,
            workers=2,
            show_progress=False,
            on_started=stop_redis,
        )
    assert stopped.is_set()
    partial = _committed(out)
    assert 5 <= partial < 49
    private_redis.start()  # a fresh, empty Redis: every queued task and counter is gone
    report = resume_job(str(out), settings, workers=2, show_progress=False)
    assert report.status == "complete"
    assert report.poses_computed <= (49 - 5) * 9 * 121
    assert dataset_files(out) == serial_chaos


def test_poison_shard_is_dead_lettered_and_every_other_shard_commits(
    tmp_path: Path, private_redis: RedisServer, model: NeckModel, serial_tiny: dict[str, bytes]
) -> None:
    out = tmp_path / "ds"
    settings = farm_settings(tmp_path, private_redis.url, chaos_crash_shards="3", max_attempts=2)
    report = run_job(job_spec(model, "tiny"), model, str(out), settings, workers=2, show_progress=False)
    assert report.status == "incomplete"
    manifest = mf.read_manifest(Storage(str(out)))
    assert [d["shard_id"] for d in manifest["dead_letters"]] == [3]
    assert manifest["dead_letters"][0]["attempts"] == 2
    assert manifest["totals"]["shards_committed"] == 10
    committed = {name for name in dataset_files(out) if name.startswith("shards/")}
    assert committed == {name for name in serial_tiny if name.startswith("shards/")} - {
        "shards/shard-000003.npy",
        "shards/shard-000003.json",
    }
    for name in committed:
        assert dataset_files(out)[name] == serial_tiny[name]


def test_sigterm_lets_the_running_shard_finish_before_the_worker_exits(
    tmp_path: Path, private_redis: RedisServer, model: NeckModel
) -> None:
    grid = "head=-50:50:5,shoulders=-25:25:5,shard=121"  # one shard of 14,641 poses: about a second of work
    spec = job_spec(model, grid)
    out = tmp_path / "ds"
    manifest, _ = prepare_output(Storage(str(out)), spec, model)
    settings = farm_settings(tmp_path, private_redis.url)
    store = progress_store(settings)
    local = LocalWorkers(settings, 1, tmp_path / "worker.log").start()
    try:
        local.wait_ready(store)
        plan = spec.grid.shard(0)
        create_app(settings).signature(
            "neckhead.datagen.shard", args=(str(out), spec.job_id, 0, plan.head_start, plan.head_stop)
        ).apply_async()
        deadline = time.monotonic() + 30
        while store.snapshot(spec.job_id).inflight == 0 and time.monotonic() < deadline:
            time.sleep(0.01)
        # The test means something only if the signal lands while the shard runs: in flight, not yet committed.
        assert store.snapshot(spec.job_id).inflight == 1, "the shard was never seen in flight"
        assert read_commit(Storage(str(out)), str(manifest["job_id"]), plan) is None, (
            "the shard was committed before SIGTERM was sent"
        )
        assert local.proc is not None
        signalled_at = time.time()
        os.kill(local.proc.pid, signal.SIGTERM)
        local.proc.wait(30)
    finally:
        local.stop()
    assert read_commit(Storage(str(out)), str(manifest["job_id"]), plan) is not None
    record = out / "shards" / f"{plan.name}.json"
    assert record.stat().st_mtime >= signalled_at, "the shard was committed before SIGTERM was sent"
    # ... and completed exactly once: one attempt, done once, nothing left in flight.
    assert isinstance(store, RedisProgress)
    assert store.r.hget(store._k(spec.job_id, "attempts"), "0") == "1"
    snapshot = store.snapshot(spec.job_id)
    assert (snapshot.done, snapshot.inflight, snapshot.dead) == (1, 0, 0)
