"""Server push: one hub per console process fans events out to every SSE client.

Sources:
- trainer events (`trainer/events.py`): the Redis channel `neckhead:train:events` (low latency) and every run's
  progress.jsonl in shared storage (complete: what the channel missed while the broker was away). Each event
  carries (run, session, seq); the hub keeps each one once, whichever source brings it first.
- run status changes (queued, running, cancelled, done, failed) from the trainer service's bookkeeping;
- datagen jobs' live figures (shards done / dead / running / queued, poses/s, ETA, workers alive);
- the broker's health: `broker: up | down | embedded`; a lost Redis is retried with backoff, and on its return the
  hub resubscribes and catches up from storage.

SSE frames: `id: BOOT.N`, `event: train | run | job | health | reset`, `data: JSON`. A client that falls
`sse_queue` events behind is disconnected (its browser reconnects). The hub keeps its last `sse_replay` frames: a
browser reconnecting with `Last-Event-ID: BOOT.N` first gets every frame after N it missed, in order, then the live
ones. When it cannot be told what it missed (N is older than the buffer, or BOOT names another console process,
e.g. before a restart) it gets one `reset` frame instead ({reason: gap | restarted, ...}): reload the snapshots
(GET /v1/jobs, /v1/runs, ...), which the dashboard does.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import time
import uuid
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import anyio
import redis
import redis.asyncio as aioredis

from neckhead.console.settings import ConsoleSettings

CHANNEL = "neckhead:train:events"
log = logging.getLogger("neckhead.console.hub")


@dataclass
class SeqSet:
    """The seqs of one writer session seen so far: everything up to `low`, and the ones above it."""

    low: int | None = None
    above: set[int] = field(default_factory=set)

    def add(self, seq: int) -> bool:
        """True when `seq` is new."""
        if self.low is None:
            self.low = seq - 1
        if seq <= self.low or seq in self.above:
            return False
        self.above.add(seq)
        while self.low + 1 in self.above:
            self.above.remove(self.low + 1)
            self.low += 1
        return True


class Subscriber:
    def __init__(self, maxsize: int, backlog: list[str] | None = None) -> None:
        self.queue: asyncio.Queue[str | None] = asyncio.Queue(maxsize)
        self.overflowed = False
        self.backlog = backlog or []
        """Frames it missed (Last-Event-ID replay) or one reset frame: sent before anything from the queue."""


class Hub:
    def __init__(
        self,
        settings: ConsoleSettings,
        run_dirs: Callable[[], list[Path]],
        run_records: Callable[[], list[dict[str, Any]]],
        job_figures: Callable[[], dict[str, Any]],
    ) -> None:
        self.settings = settings
        self.run_dirs, self.run_records, self.job_figures = run_dirs, run_records, job_figures
        self.subscribers: set[Subscriber] = set()
        self.broker = "embedded" if settings.embedded else "connecting"
        self.broker_error: str | None = None
        self.broker_since = time.time()
        self.seen: dict[tuple[str, str], SeqSet] = {}
        self.offsets: dict[Path, int] = {}
        self.pending: dict[Path, bytes] = {}
        self.next_id = 0
        self.boot = uuid.uuid4().hex[:8]
        """This process's prefix of the event ids: a Last-Event-ID from another (an earlier console) is told apart."""
        self.replay: deque[tuple[int, str]] = deque(maxlen=settings.sse_replay)
        self.stats = {
            "from_channel": 0,
            "from_files": 0,
            "duplicates": 0,
            "sent": 0,
            "reconnects": 0,
            "overflowed_clients": 0,
            "replayed": 0,
            "resets": 0,
        }
        self.last_train: dict[str, dict[str, Any]] = {}
        self._statuses: dict[str, Any] = {}
        self._jobs: dict[str, Any] = {}
        self._tasks: list[asyncio.Task[None]] = []
        self._catch_up = asyncio.Event()

    # --- lifecycle ---
    async def start(self) -> None:
        loops = [self._tail_loop(), self._status_loop()]
        if not self.settings.embedded:
            loops.append(self._redis_loop())
        self._tasks = [asyncio.create_task(c) for c in loops]

    async def stop(self) -> None:
        for task in self._tasks:
            task.cancel()
        for task in self._tasks:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await task
        for sub in list(self.subscribers):
            with contextlib.suppress(asyncio.QueueFull):
                sub.queue.put_nowait(None)

    # --- clients ---
    def subscribe(self, last_event_id: str | None = None) -> Subscriber:
        """A new client; with the id of the last frame it got (a reconnect), what it missed comes first."""
        sub = Subscriber(self.settings.sse_queue, self.missed(last_event_id) if last_event_id else None)
        self.subscribers.add(sub)
        return sub

    def missed(self, last_event_id: str) -> list[str]:
        """The frames after `last_event_id`, or one reset frame when they are not all in the buffer."""
        boot, _, number = last_event_id.strip().partition(".")
        oldest = self.replay[0][0] if self.replay else self.next_id + 1
        reset: dict[str, Any] | None = None
        if boot != self.boot or not number.isdigit() or int(number) > self.next_id:
            reset = {"reason": "restarted", "last_event_id": last_event_id[:64], "boot": self.boot}
        elif int(number) < oldest - 1:
            reset = {
                "reason": "gap",
                "last_event_id": last_event_id[:64],
                "missed": oldest - 1 - int(number),
                "buffer": self.settings.sse_replay,
            }
        if reset is not None:
            self.stats["resets"] += 1
            return [self.frame("reset", reset, self.next_id)]  # its id places the client at now
        frames = [text for n, text in self.replay if n > int(number)]
        self.stats["replayed"] += len(frames)
        return frames

    def unsubscribe(self, sub: Subscriber) -> None:
        self.subscribers.discard(sub)

    def health(self) -> dict[str, Any]:
        return {
            "broker": self.broker,
            "since": round(self.broker_since, 3),
            "error": self.broker_error,
            "last_event_id": f"{self.boot}.{self.next_id}",
        }

    def frame(self, kind: str, data: dict[str, Any], event_id: int | None = None) -> str:
        head = f"id: {self.boot}.{event_id}\n" if event_id is not None else ""
        return f"{head}event: {kind}\ndata: {json.dumps(data, separators=(',', ':'))}\n\n"

    def broadcast(self, kind: str, data: dict[str, Any]) -> None:
        self.next_id += 1
        text = self.frame(kind, data, self.next_id)
        self.replay.append((self.next_id, text))
        for sub in list(self.subscribers):
            try:
                sub.queue.put_nowait(text)
                self.stats["sent"] += 1
            except asyncio.QueueFull:
                sub.overflowed = True
                self.stats["overflowed_clients"] += 1
                self.subscribers.discard(sub)

    # --- trainer events ---
    def deliver(self, event: dict[str, Any], source: str) -> bool:
        run, session, seq = event.get("run"), event.get("session"), event.get("seq")
        if (
            isinstance(run, str)
            and isinstance(session, str)
            and isinstance(seq, int)
            and not self.seen.setdefault((run, session), SeqSet()).add(seq)
        ):
            self.stats["duplicates"] += 1
            return False
        self.stats["from_channel" if source == "channel" else "from_files"] += 1
        if isinstance(run, str):
            self.last_train[run] = event
        self.broadcast("train", event)
        return True

    def deliver_line(self, line: bytes | str, source: str) -> None:
        try:
            event = json.loads(line)
        except ValueError:
            return
        if isinstance(event, dict):
            self.deliver(event, source)

    def _set_broker(self, state: str, error: str | None = None) -> None:
        if state != self.broker:
            self.broker, self.broker_error, self.broker_since = state, error, time.time()
            log.warning("broker %s%s", state, f": {error}" if error else "")
            self.broadcast("health", self.health())

    async def _redis_loop(self) -> None:
        url = self.settings.broker_url or ""
        backoff = 0.2
        while True:
            client = aioredis.Redis.from_url(url, socket_connect_timeout=1.0, socket_timeout=5.0)
            pubsub = client.pubsub()
            try:
                await client.ping()
                await pubsub.subscribe(CHANNEL)
                if self.broker == "down":
                    self.stats["reconnects"] += 1
                self._set_broker("up")
                backoff = 0.2
                self._catch_up.set()  # what the channel missed meanwhile is in the runs' files
                last_ping = time.monotonic()
                while True:
                    message = await pubsub.get_message(ignore_subscribe_messages=True, timeout=1.0)
                    if message is not None and message.get("type") == "message":
                        self.deliver_line(message["data"], "channel")
                    if time.monotonic() - last_ping > 1.0:
                        await client.ping()
                        last_ping = time.monotonic()
            except asyncio.CancelledError:
                raise
            except (redis.RedisError, OSError) as exc:
                self._set_broker("down", f"{type(exc).__name__}: {exc}")
            finally:
                with contextlib.suppress(Exception):
                    await pubsub.aclose()  # type: ignore[no-untyped-call]
                with contextlib.suppress(Exception):
                    await client.aclose()
            await asyncio.sleep(backoff)
            backoff = min(self.settings.broker_backoff_max_s, backoff * 2)

    def _tail_once(self, dirs: list[Path]) -> list[bytes]:
        """New complete lines of every run's progress.jsonl (blocking file reads; run in a thread)."""
        lines: list[bytes] = []
        for run_dir in dirs:
            path = run_dir / "progress.jsonl"
            try:
                size = path.stat().st_size
            except OSError:
                continue
            if path not in self.offsets:
                self.offsets[path] = size  # history is served by GET /v1/runs/{id}; push only what is new
                continue
            offset = self.offsets[path]
            if size < offset:  # replaced (a run restarted before its first checkpoint)
                offset, self.pending[path] = 0, b""
            if size == offset:
                continue
            try:
                with open(path, "rb") as fh:
                    fh.seek(offset)
                    chunk = fh.read(size - offset)
            except OSError:
                continue
            self.offsets[path] = offset + len(chunk)
            *complete, rest = (self.pending.get(path, b"") + chunk).split(b"\n")
            self.pending[path] = rest
            lines.extend(line for line in complete if line.strip())
        return lines

    async def _tail_loop(self) -> None:
        dirs: list[Path] = []
        last_dirs = 0.0
        while True:
            try:
                if time.monotonic() - last_dirs > 2.0:
                    dirs = await anyio.to_thread.run_sync(self.run_dirs)
                    last_dirs = time.monotonic()
                for line in await anyio.to_thread.run_sync(self._tail_once, dirs):
                    self.deliver_line(line, "file")
            except asyncio.CancelledError:
                raise
            except Exception:
                log.exception("tailing the runs' progress files")
            self._catch_up.clear()
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._catch_up.wait(), self.settings.poll_s)

    async def _status_loop(self) -> None:
        while True:
            try:
                if self.broker != "down":
                    records = await anyio.to_thread.run_sync(self.run_records)
                    for record in records:
                        key = record.get("id")
                        state = (record.get("status"), record.get("attempts"), record.get("cancel_requested"))
                        if isinstance(key, str) and self._statuses.get(key) != state:
                            self._statuses[key] = state
                            self.broadcast(
                                "run",
                                {
                                    k: record.get(k)
                                    for k in (
                                        "id",
                                        "status",
                                        "attempts",
                                        "error",
                                        "registered",
                                        "cancel_requested",
                                        "worker",
                                        "updated_at",
                                    )
                                },
                            )
                    jobs = await anyio.to_thread.run_sync(self.job_figures)
                    for job_id, figures in jobs.items():
                        if self._jobs.get(job_id) != figures:
                            self._jobs[job_id] = figures
                            self.broadcast("job", {"id": job_id, **figures})
            except asyncio.CancelledError:
                raise
            except (redis.RedisError, OSError) as exc:
                if not self.settings.embedded:
                    self._set_broker("down", f"{type(exc).__name__}: {exc}")
            except Exception:
                log.exception("reading run and job status")
            await asyncio.sleep(max(self.settings.poll_s, 0.5))
