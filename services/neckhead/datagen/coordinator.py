"""Run a data-generation job: check everything, fan the missing shards out, follow progress, assemble the manifest.

`neckhead datagen` and `neckhead datagen resume` call `run_job` / `resume_job`. With `workers > 0` the coordinator
also starts and supervises one local Celery worker with that many pool processes; remote workers join by pointing
`neckhead worker` at the same broker and storage.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import redis
from celery import group
from kombu.exceptions import OperationalError as KombuOperationalError
from tqdm import tqdm

from neckhead.biomech.model import NeckModel
from neckhead.data import manifest as mf
from neckhead.data.grid import GridSpec, ShardPlan
from neckhead.data.storage import Storage, StorageError
from neckhead.datagen import core
from neckhead.datagen.app import WORKER_ENV, create_app
from neckhead.datagen.progress import Progress, Snapshot, progress_store
from neckhead.datagen.settings import DatagenSettings
from neckhead.queue_common import redact

FREE_SPACE_MARGIN = 1.05
SHARD_TASK = "neckhead.datagen.shard"


@dataclass
class JobReport:
    job_id: str
    out: str
    status: str
    wall_s: float
    poses: int
    poses_computed: int
    shards_total: int
    shards_committed: int
    dead_letters: list[dict[str, Any]]
    workers: int
    broker: str
    run_id: str
    reenqueued: int = 0
    startup_s: float = 0.0
    """Local workers' start until every pool process heartbeats (not in wall_s)."""
    end_to_end_s: float = 0.0
    """Worker start to manifest written, shutdown included."""
    timeline: list[tuple[float, int]] = field(default_factory=list)
    """(seconds since the first task was sent, poses committed) samples, for plots."""

    @property
    def poses_per_s(self) -> float:
        return self.poses_computed / self.wall_s if self.wall_s > 0 else 0.0

    def to_dict(self) -> dict[str, Any]:
        out = dict(self.__dict__)
        out["poses_per_s"] = self.poses_per_s
        return out


class LocalWorkers:
    """One Celery worker process with `concurrency` pool processes, restarted if it dies."""

    def __init__(self, settings: DatagenSettings, concurrency: int, log_path: Path) -> None:
        self.settings = settings
        self.concurrency = concurrency
        self.log_path = log_path
        self.proc: subprocess.Popen[bytes] | None = None
        self.restarts = 0

    def start(self) -> LocalWorkers:
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        cmd = [
            sys.executable,
            "-m",
            "celery",
            "-A",
            "neckhead.datagen.app",
            "worker",
            "--pool",
            "prefork",
            "--concurrency",
            str(self.concurrency),
            "--queues",
            self.settings.queue,
            "--hostname",
            f"neckhead-local-{uuid.uuid4().hex[:8]}@%h",
            "--without-mingle",
            "--without-gossip",
            "--loglevel",
            "WARNING",
        ]
        env = {**os.environ, **self.settings.env(), **WORKER_ENV}
        with open(self.log_path, "ab") as log:
            self.proc = subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
        return self

    @property
    def pid(self) -> int | None:
        return self.proc.pid if self.proc is not None else None

    def pool_pids(self) -> list[int]:
        """The pool processes (children of the worker), from /proc."""
        if self.proc is None:
            return []
        return children_of(self.proc.pid)

    def wait_ready(self, store: Progress, timeout_s: float = 60.0) -> float:
        """Block until every pool process heartbeats; returns the seconds waited."""
        t0 = time.perf_counter()
        host = socket.gethostname()
        while time.perf_counter() - t0 < timeout_s:
            if self.proc is not None and self.proc.poll() is not None:
                raise core.DatagenError(
                    f"the local worker exited with code {self.proc.returncode} while starting; see {self.log_path}"
                )
            pids = self.pool_pids()
            alive = set(store.snapshot("-").workers)
            if len(pids) >= self.concurrency and all(f"{host}:{pid}" in alive for pid in pids):
                return time.perf_counter() - t0
            time.sleep(0.1)
        raise core.DatagenError(f"the local worker did not become ready in {timeout_s:g} s; see {self.log_path}")

    def supervise(self) -> bool:
        """Restart the worker if it exited; True when it did."""
        if self.proc is not None and self.proc.poll() is not None:
            self.restarts += 1
            self.start()
            return True
        return False

    def stop(self, timeout_s: float = 30.0) -> None:
        """SIGTERM (Celery's warm shutdown: running tasks finish), then SIGKILL the group after the timeout."""
        if self.proc is None or self.proc.poll() is not None:
            return
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.proc.pid, signal.SIGTERM)
        try:
            self.proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait(5.0)


def children_of(pid: int) -> list[int]:
    out = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        fields = stat.rsplit(")", 1)[-1].split()
        if len(fields) > 1 and int(fields[1]) == pid:
            out.append(int(entry.name))
    return sorted(out)


def _queue_length(conn: Any, queue: str) -> int:
    """Messages waiting in the queue (all priorities), for kombu's Redis and filesystem transports."""
    size: int = conn.default_channel._size(queue)  # public queue_declare(passive) 404s before a worker declares it
    return size


def check_broker(settings: DatagenSettings) -> Progress:
    """Fail fast, with the URL, when the broker cannot be reached."""
    store = progress_store(settings)
    try:
        store.ping()
    except (redis.RedisError, OSError) as exc:
        raise core.DatagenError(f"cannot reach the broker at {store.describe()}: {exc}") from exc
    return store


def _check_storage(storage: Storage, manifest: dict[str, Any], missing: list[ShardPlan]) -> None:
    try:
        storage.check_writable()
    except StorageError as exc:
        raise core.DatagenError(f"storage {storage.url} is not writable: {exc}") from exc
    need = int(sum(p.poses for p in missing) * core.record_bytes(manifest) * FREE_SPACE_MARGIN)
    free = storage.free_bytes()
    if free is not None and free < need:
        raise core.DatagenError(
            f"storage {storage.url} has {free / 1e9:.2f} GB free, the missing shards need "
            f"{need / 1e9:.2f} GB; free space or choose another --out"
        )


def run_job(
    spec: core.JobSpec,
    model: NeckModel,
    out: str,
    settings: DatagenSettings,
    workers: int,
    show_progress: bool = True,
    on_started: Callable[[LocalWorkers | None], None] | None = None,
) -> JobReport:
    store = check_broker(settings)
    storage = Storage(out, fsync=settings.storage_fsync)
    manifest, _new = core.prepare_output(storage, spec, model)
    return _drive(storage, manifest, settings, store, workers, show_progress, on_started)


def resume_job(
    out: str,
    settings: DatagenSettings,
    workers: int,
    show_progress: bool = True,
    on_started: Callable[[LocalWorkers | None], None] | None = None,
) -> JobReport:
    store = check_broker(settings)
    storage = Storage(out, fsync=settings.storage_fsync)
    try:
        manifest = mf.read_manifest(storage)
    except mf.ManifestError as exc:
        raise core.DatagenError(str(exc)) from exc
    core.JobSpec.from_manifest(manifest).model.load()  # the job's model must still be loadable here
    return _drive(storage, manifest, settings, store, workers, show_progress, on_started)


def _drive(
    storage: Storage,
    manifest: dict[str, Any],
    settings: DatagenSettings,
    store: Progress,
    workers: int,
    show_progress: bool,
    on_started: Callable[[LocalWorkers | None], None] | None,
) -> JobReport:
    """Start the run (record it, fan out what is missing), follow it to the end, finalize and record the report."""
    job_id = manifest["job_id"]
    grid = GridSpec.from_dict(manifest["grid"])
    plans = {p.shard_id: p for p in grid.shards()}
    missing = core.missing_shards(storage, manifest)
    _check_storage(storage, manifest, missing)
    run_id = datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ") + "-" + uuid.uuid4().hex[:6]
    committed = mf.committed_shards(storage, job_id)
    core.clear_dead_letters(storage, missing)
    store.start_job(
        job_id,
        {s: r["poses"] for s, r in committed.items()},
        [p.shard_id for p in missing],
        {"out": storage.url, "run_id": run_id, "shards": len(plans), "poses": grid.n_poses},
    )
    broker = "embedded" if settings.embedded else redact(settings.broker_url or "")
    report = JobReport(
        job_id, storage.url, "complete", 0.0, grid.n_poses, 0, len(plans), len(committed), [], workers, broker, run_id
    )
    if not missing:
        final = core.finalize(storage, manifest)
        report.status = final["status"]
        return report
    app = create_app(settings)
    t_start = time.perf_counter()
    local = _start_local_workers(settings, workers, run_id, store, report)
    if on_started is not None:
        on_started(local)
    poses_before = sum(r["poses"] for r in committed.values())
    bar = tqdm(
        total=grid.n_poses,
        initial=poses_before,
        unit="pose",
        unit_scale=True,
        desc=f"datagen {grid.name}",
        disable=not show_progress,
        mininterval=0.5,
        smoothing=0.1,
    )
    farm = _Follow(storage, job_id, grid.n_poses, plans, committed, settings, store, app, local, report, bar)
    try:
        farm.send(missing)
        farm.follow()
    finally:
        bar.close()
        report.wall_s = time.perf_counter() - farm.t0
        if local is not None:
            # Our shards are all settled here, so a short grace is enough: a task of another job still running on
            # this worker is redelivered (acks_late) if the grace runs out.
            local.stop(timeout_s=3.0)
    _finish_run(storage, manifest, store, report, poses_before, t_start)
    return report


def _start_local_workers(
    settings: DatagenSettings, workers: int, run_id: str, store: Progress, report: JobReport
) -> LocalWorkers | None:
    """The supervised local worker when `workers > 0`, once every pool process heartbeats (its startup_s)."""
    if workers <= 0:
        return None
    local = LocalWorkers(settings, workers, settings.embedded_dir / "logs" / f"worker-{run_id}.log").start()
    report.startup_s = local.wait_ready(store)
    return local


def _finish_run(
    storage: Storage, manifest: dict[str, Any], store: Progress, report: JobReport, poses_before: int, t_start: float
) -> None:
    """Finalize the manifest, publish the final state, fill the report in and write it under runs/."""
    job_id, run_id = report.job_id, report.run_id
    final = core.finalize(storage, manifest)
    with contextlib.suppress(redis.RedisError, OSError):
        store.publish(job_id, {"state": final["status"], "eta_s": 0})
    report.end_to_end_s = time.perf_counter() - t_start
    report.status = final["status"]
    report.shards_committed = final["totals"]["shards_committed"]
    report.dead_letters = final["dead_letters"]
    report.poses_computed = final["totals"]["poses_committed"] - poses_before
    with contextlib.suppress(StorageError):
        storage.write_atomic(f"{mf.RUNS}/{run_id}.json", (json.dumps(report.to_dict(), indent=2) + "\n").encode())


class _Follow:
    """The farm's main loop for one run: poll the broker, supervise, count what storage holds, re-enqueue lost shards.

    Storage is the truth (committed shards and dead letters); the broker's counters only pace the loop and feed
    the live progress. The clock `t0` starts when the shards are first sent.
    """

    def __init__(
        self,
        storage: Storage,
        job_id: str,
        n_poses: int,
        plans: dict[int, ShardPlan],
        committed: dict[int, dict[str, Any]],
        settings: DatagenSettings,
        store: Progress,
        app: Any,
        local: LocalWorkers | None,
        report: JobReport,
        bar: Any,
    ) -> None:
        self.storage, self.job_id, self.n_poses, self.plans = storage, job_id, n_poses, plans
        self.settings, self.store, self.app = settings, store, app
        self.local, self.report, self.bar = local, report, bar
        self.poses_before = sum(r["poses"] for r in committed.values())
        self.done_map = dict(committed)
        self.dead_ids: set[int] = set()
        self.running: list[int] = []
        """The shards really running now (see `_live`), from the last poll."""
        self.snap_left = len(plans)
        self.idle_since: float | None = None
        self.broker_lost_since: float | None = None
        self.last_storage_check = 0.0
        self.warned_no_workers = False
        self.t0 = time.perf_counter()

    def send(self, batch: list[ShardPlan]) -> None:
        group(
            self.app.signature(
                SHARD_TASK, args=(self.storage.url, self.job_id, p.shard_id, p.head_start, p.head_stop), immutable=True
            )
            for p in batch
        ).apply_async(queue=self.settings.queue)

    def follow(self) -> None:
        """Until every shard is committed or dead in storage."""
        with self.app.connection_for_read() as conn:
            while True:
                time.sleep(0.1 if self.snap_left <= 2 else 0.5)
                now = time.perf_counter()
                polled = self._poll(conn, now)
                if polled is None:
                    continue
                snap, queued = polled
                self._watch_workers(snap, now)
                if (
                    now - self.last_storage_check > 1.0 or snap.done + snap.dead >= len(self.plans)
                ) and self._count_storage(snap, queued, now):
                    return
                self._watch_stall(snap, queued, now)

    def _poll(self, conn: Any, now: float) -> tuple[Snapshot, int] | None:
        """The broker's snapshot and queue length (and the shards really running); None while the broker is briefly
        lost (DatagenError after twice its connect timeout)."""
        try:
            snap = self.store.snapshot(self.job_id)
            self.snap_left = len(self.plans) - snap.done - snap.dead
            queued = _queue_length(conn, self.settings.queue)
            self.running = self._live(self.store.running(self.job_id), snap.workers)
            self.broker_lost_since = None
        except (redis.RedisError, OSError, KombuOperationalError) as exc:  # kombu wraps the queue length's errors
            self.broker_lost_since = self.broker_lost_since or now
            if now - self.broker_lost_since > 2 * self.settings.broker_connect_timeout_s:
                raise core.DatagenError(
                    f"lost the broker at {self.report.broker} ({exc}); every committed shard is "
                    f"kept: run `neckhead datagen resume {self.storage.url}`"
                ) from exc
            return None
        return snap, queued

    def _note(self, text: str) -> None:
        """A notice (a re-enqueue, a restart) on stderr above the bar: stdout carries only `--json`'s report, which
        tqdm.write's default (stdout) broke in `bench stack`."""
        self.bar.write(text, file=sys.stderr)

    def _live(self, records: dict[int, str], workers: list[str]) -> list[int]:
        """The in-flight records that are a shard really running: one storage has not settled (neither committed nor
        dead-lettered), on a worker process that still heartbeats ("" = a worker that did not say: trusted).

        A record outlives its attempt whenever the worker cannot remove it: Redis away when the attempt ends (the
        shard is committed, `end_attempt` fails, Celery's retry cannot publish and rejects the task with
        requeue=False) or the worker killed mid-shard. Counted as running, such a record held the stall watch below
        for its whole TTL (task_time_limit_s + 10 s) while a lost shard waited: about two minutes in
        `bench stack` (docs/stack.md)."""
        alive = set(workers)
        return sorted(
            s
            for s, worker in records.items()
            if s not in self.done_map and s not in self.dead_ids and (not worker or worker in alive)
        )

    def _watch_workers(self, snap: Snapshot, now: float) -> None:
        """Warn once when no worker is alive after 10 s; restart the local worker if it exited."""
        if not snap.workers and not self.warned_no_workers and now - self.t0 > 10.0:
            self.warned_no_workers = True
            self._note(
                f"no worker process is alive: start one with `neckhead worker --broker "
                f"{self.report.broker}` (same storage path), or rerun with --workers N"
            )
        if self.local is not None and self.local.supervise():
            self._note(f"local worker exited; restarted it ({self.local.restarts} restart(s))")

    def _count_storage(self, snap: Snapshot, queued: int, now: float) -> bool:
        """Count committed shards and dead letters in storage, show and publish progress; True when all settled."""
        self.last_storage_check = now
        plans, job_id = self.plans, self.job_id
        self.done_map = mf.committed_shards(self.storage, job_id, known=self.done_map)
        dead_map = {s: d for s, d in mf.dead_letters(self.storage, job_id).items() if s not in self.done_map}
        self.dead_ids = set(dead_map)
        done_storage, dead_storage = len(self.done_map), len(dead_map)
        poses_now = sum(r["poses"] for r in self.done_map.values())
        self.bar.update(poses_now - self.bar.n)
        self.report.timeline.append((round(now - self.t0, 3), poses_now))
        self.bar.set_postfix_str(
            f"shards {done_storage}/{len(plans)}, dead {dead_storage}, "
            f"running {len(self.running)}, queued {queued}, workers {len(snap.workers)}"
        )
        elapsed = now - self.t0
        rate = (poses_now - self.poses_before) / elapsed if elapsed > 0 else 0.0
        with contextlib.suppress(redis.RedisError, OSError):
            self.store.publish(
                job_id,
                {
                    "state": "running",
                    "shards_done": done_storage,
                    "shards_dead": dead_storage,
                    "poses_done": poses_now,
                    "poses_per_s": round(rate, 1),
                    "eta_s": round((self.n_poses - poses_now) / rate, 1) if rate > 0 else "",
                    "workers_alive": len(snap.workers),
                    "queued": queued,
                    "running": len(self.running),
                },
            )
        return done_storage + dead_storage >= len(plans)

    def _watch_stall(self, snap: Snapshot, queued: int, now: float) -> None:
        """Nothing queued or really running for stall_timeout_s: re-enqueue the shards neither committed nor dead."""
        if self.running or queued != 0:
            self.idle_since = None
            return
        self.idle_since = self.idle_since or now
        if now - self.idle_since <= self.settings.stall_timeout_s:
            return
        self.done_map = mf.committed_shards(self.storage, self.job_id, known=self.done_map)
        dead_ids = set(mf.dead_letters(self.storage, self.job_id))
        lost = [p for s, p in self.plans.items() if s not in self.done_map and s not in dead_ids]
        if lost:
            self._note(
                f"{len(lost)} shard(s) neither queued, running nor committed for "
                f"{self.settings.stall_timeout_s:g} s: re-enqueued"
            )
            self.report.reenqueued += len(lost)
            self.send(lost)
        self.idle_since = None


def job_status(out: str, settings: DatagenSettings, verify: bool = False) -> dict[str, Any]:
    """What storage holds (and, when the broker answers, what the farm is doing)."""
    storage = Storage(out)
    try:
        manifest = mf.read_manifest(storage)
    except mf.ManifestError as exc:
        raise core.DatagenError(str(exc)) from exc
    job_id = manifest["job_id"]
    grid = GridSpec.from_dict(manifest["grid"])
    done = mf.committed_shards(storage, job_id)
    dead = {s: d for s, d in mf.dead_letters(storage, job_id).items() if s not in done}
    out_status: dict[str, Any] = {
        "out": storage.url,
        "job_id": job_id,
        "manifest_status": manifest.get("status"),
        "grid": grid.name,
        "shards": len(grid.shards()),
        "shards_committed": len(done),
        "dead_letters": list(dead.values()),
        "poses": grid.n_poses,
        "poses_committed": sum(r["poses"] for r in done.values()),
        "missing_shards": [p.shard_id for p in core.missing_shards(storage, manifest)][:50],
        "runs": storage.list(mf.RUNS),
    }
    try:
        snap = progress_store(settings).snapshot(job_id)
        out_status["farm"] = {
            "broker": "embedded" if settings.embedded else redact(settings.broker_url or ""),
            "running": snap.inflight,
            "workers_alive": snap.workers,
            "errors": {str(k): v for k, v in snap.errors.items()},
            "live": snap.meta,
        }
    except (redis.RedisError, OSError) as exc:
        out_status["farm"] = {"error": f"broker unreachable: {exc}"}
    if verify:
        from neckhead.data.reader import Dataset

        out_status["verify_problems"] = Dataset(out, allow_incomplete=True).verify()
    return out_status
