"""Training progress: a JSONL file in the run directory and, when a Redis is configured, a pub/sub channel."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any

CHANNEL = "neckhead:train:events"


class ProgressLog:
    def __init__(self, run_dir: Path, run_id: str, redis_url: str | None = None) -> None:
        self.path = run_dir / "progress.jsonl"
        self.run_id = run_id
        self._redis: Any = None
        url = redis_url if redis_url is not None else os.environ.get("NECKHEAD_BROKER_URL")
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
