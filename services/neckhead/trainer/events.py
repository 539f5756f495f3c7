"""Training progress: a JSONL file in the run directory and, when a Redis is configured, a pub/sub channel.

The Redis comes from the caller, else from `TrainerSettings.from_env()` (NECKHEAD_BROKER_URL, the data farm's
broker): a frozen dataclass, since the trainer's extra carries no pydantic-settings.
"""

from __future__ import annotations

import json
import os
import time
import uuid
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

CHANNEL = "neckhead:train:events"
RECONNECT_MIN_S = 2.0
RECONNECT_MAX_S = 30.0


@dataclass(frozen=True)
class TrainerSettings:
    """The trainer's settings from `NECKHEAD_*` environment variables.

    broker_url: NECKHEAD_BROKER_URL, the Redis that progress events are also published to (unset or empty: none).
    """

    broker_url: str | None = None

    @classmethod
    def from_env(cls, environ: Mapping[str, str] | None = None) -> TrainerSettings:
        env = os.environ if environ is None else environ
        return cls(broker_url=env.get("NECKHEAD_BROKER_URL") or None)


class ProgressLog:
    """One writer's events. Each record carries `session` (this writer, a fresh id per process that opens the run)
    and `seq` (0, 1, ... within the session), so a reader that gets the same event from the file and the channel
    (or sees a run resumed by another process) keeps each event once."""

    def __init__(
        self, run_dir: Path, run_id: str, redis_url: str | None = None, settings: TrainerSettings | None = None
    ) -> None:
        self.path = run_dir / "progress.jsonl"
        self.run_id = run_id
        self.session = uuid.uuid4().hex[:12]
        self.seq = 0
        self._redis: Any = None
        url = redis_url if redis_url is not None else (settings or TrainerSettings.from_env()).broker_url
        self._url = url or None
        self._retry_at = 0.0
        self._backoff_s = RECONNECT_MIN_S
        if self._url:
            self._connect()

    def _connect(self) -> None:
        """(Re)connect to the channel's Redis; on failure, try again after a growing pause (never blocks training
        for more than a connect timeout per attempt)."""
        try:
            import redis

            client = redis.Redis.from_url(self._url or "", socket_connect_timeout=1.0, socket_timeout=1.0)
            client.ping()
            self._redis = client
            self._backoff_s = RECONNECT_MIN_S
        except Exception:
            self._redis = None
            self._retry_at = time.monotonic() + self._backoff_s
            self._backoff_s = min(RECONNECT_MAX_S, 2 * self._backoff_s)

    def emit(self, event: str, **fields: Any) -> dict[str, Any]:
        record = {
            "time": round(time.time(), 3),
            "run": self.run_id,
            "event": event,
            "session": self.session,
            "seq": self.seq,
            **fields,
        }
        self.seq += 1
        line = json.dumps(record)
        with open(self.path, "a") as fh:
            fh.write(line + "\n")
        if self._redis is None and self._url and time.monotonic() >= self._retry_at:
            self._connect()  # the broker came back (a restart): publish again; readers catch up from the file
        if self._redis is not None:
            try:
                self._redis.publish(CHANNEL, line)
            except Exception:
                self._redis = None
                self._retry_at = time.monotonic() + self._backoff_s
        return record
