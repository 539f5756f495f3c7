"""Training progress: a JSONL file in the run directory and, when a Redis is configured, a pub/sub channel.

The Redis comes from the caller, else from `TrainerSettings.from_env()` (NECKHEAD_BROKER_URL, the data farm's
broker): a frozen dataclass, since the trainer's extra carries no pydantic-settings.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

CHANNEL = "neckhead:train:events"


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
    def __init__(self, run_dir: Path, run_id: str, redis_url: str | None = None,
                 settings: TrainerSettings | None = None) -> None:
        self.path = run_dir / "progress.jsonl"
        self.run_id = run_id
        self._redis: Any = None
        url = redis_url if redis_url is not None else (settings or TrainerSettings.from_env()).broker_url
        if url:
            try:
                import redis

                client = redis.Redis.from_url(url, socket_connect_timeout=1.0, socket_timeout=1.0)
                client.ping()
                self._redis = client
            except Exception:
                self._redis = None

    def emit(self, event: str, **fields: Any) -> dict[str, Any]:
        record = {"time": round(time.time(), 3), "run": self.run_id, "event": event, **fields}
        line = json.dumps(record)
        with open(self.path, "a") as fh:
            fh.write(line + "\n")
        if self._redis is not None:
            try:
                self._redis.publish(CHANNEL, line)
            except Exception:
                self._redis = None
        return record
