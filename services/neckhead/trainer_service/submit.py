"""Send a run to the `neckhead.train` queue and follow its events: `neckhead train --submit`, the console."""

from __future__ import annotations

import json
import time
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import redis

from neckhead.errors import NeckheadError
from neckhead.trainer_service.app import create_app
from neckhead.trainer_service.runs import FINAL, Runs, runs_store
from neckhead.trainer_service.settings import RUN_TASK, TrainServiceSettings
from neckhead.trainer_service.spec import RunRequest

EVENTS_CHANNEL = "neckhead:train:events"
"""trainer/events.py's channel (the console and `--submit` listen; the trainer publishes)."""


class SubmitError(NeckheadError):
    """The broker is unreachable, or the run is already queued or running."""


class RunConflictError(SubmitError):
    """A run with this id is queued or running."""


def check_broker(settings: TrainServiceSettings) -> Runs:
    store = runs_store(settings)
    try:
        store.ping()
    except (redis.RedisError, OSError) as exc:
        raise SubmitError(f"cannot reach the broker at {store.describe()}: {exc}") from exc
    return store


def submit_run(settings: TrainServiceSettings, request: RunRequest, store: Runs | None = None) -> dict[str, Any]:
    """Record the run as queued and send it; returns its record. Refuses a run that is queued or running."""
    store = store or check_broker(settings)
    run_id = request.run_id
    existing = store.get(run_id)
    if existing is not None and existing.get("status") not in FINAL:
        if existing.get("run_dir") not in (None, request.run_dir):
            raise RunConflictError(
                f"run id {run_id!r} is taken by {existing.get('run_dir')} "
                f"({existing.get('status')}); choose another run directory name"
            )
        raise RunConflictError(
            f"run {run_id} is already {existing.get('status')}; follow it with `neckhead train "
            f"follow {run_id}` or cancel it with `neckhead train cancel {run_id}`"
        )
    task_id = f"{run_id}-{uuid.uuid4().hex[:8]}"
    fields = {
        "run_dir": request.run_dir,
        "data": request.data,
        "status": "queued",
        "config": request.config,
        "submitted_at": time.time(),
        "attempts": 0,
        "task_id": task_id,
        "error": None,
        "register": f"{request.register_dir}:{request.register_name}" if request.register_dir else None,
        "aggregate": request.aggregate,
    }
    store.create(run_id, fields)
    app = create_app(settings)
    try:
        app.send_task(RUN_TASK, kwargs={"request": request.to_dict()}, queue=settings.train_queue, task_id=task_id)
    except Exception as exc:
        store.update(run_id, status="failed", error=f"could not be sent: {exc}")
        raise SubmitError(f"could not send run {run_id} to {settings.describe_broker()}: {exc}") from exc
    record = store.get(run_id)
    assert record is not None
    return record


def cancel_run(settings: TrainServiceSettings, run_id: str, store: Runs | None = None) -> dict[str, Any]:
    """Ask a queued or running run to stop at its next checkpoint; returns its record."""
    store = store or check_broker(settings)
    record = store.get(run_id)
    if record is None:
        raise SubmitError(f"no run {run_id!r} is known to the broker at {store.describe()}")
    if record.get("status") in FINAL:
        raise SubmitError(f"run {run_id} is already {record['status']}: nothing to cancel")
    store.request_cancel(run_id)
    if record.get("status") == "running":
        store.update(run_id, status="cancelling")
    out = store.get(run_id)
    assert out is not None
    return out


def follow_events(run_dir: Path, poll_s: float = 0.2) -> Iterator[dict[str, Any]]:
    """The run's progress events, from its progress.jsonl in shared storage (every event, in order, whatever the
    broker does), until the caller stops iterating. Yields {} every `poll_s` when nothing is new (a tick)."""
    path = run_dir / "progress.jsonl"
    offset = 0
    pending = b""
    while True:
        try:
            size = path.stat().st_size
        except FileNotFoundError:
            size = 0
        if size < offset:  # the file was replaced (a redelivered run that had not reached a checkpoint)
            offset, pending = 0, b""
        if size > offset:
            with open(path, "rb") as fh:
                fh.seek(offset)
                chunk = fh.read(size - offset)
            offset += len(chunk)
            pending += chunk
            *lines, pending = pending.split(b"\n")
            for line in lines:
                if line.strip():
                    try:
                        yield json.loads(line)
                    except ValueError:
                        continue
            continue
        yield {}
        time.sleep(poll_s)
