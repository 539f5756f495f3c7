"""Helpers of the trainer-service and console integration tests: a private redis-server (restartable), real
worker / console / inference processes with clean NECKHEAD_* environments, a tiny dataset, an SSE reader."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx
import pytest

from neckhead.bench.redis_server import RedisServer as _RedisServer
from neckhead.bench.redis_server import RedisServerMissingError
from neckhead.bench.server_process import free_port
from neckhead.bench.tiny_model import tiny_dataset
from neckhead.processes import die_with_parent

TINY_TRAIN = {
    "hidden": (32, 32),
    "pairs_per_epoch": 16384,
    "batch_size": 256,
    "pretrain_epochs_per_layer": 1,
    "finetune_max_epochs": 12,
    "early_stop_patience": 50,
    "finetune_lr": 1e-2,
    "val_pairs": 2000,
    "test_pairs": 2000,
    "threads": 1,
    "time_cap_s": 0.0,
    "device": "cpu",
}
"""14 epochs of ~0.3 s: long enough to interrupt after a checkpoint, short enough for a test."""


@dataclass
class RedisServer(_RedisServer):
    """The benches' private redis-server; a missing binary fails the test with how to install it."""

    def start(self, timeout_s: float = 20.0) -> None:
        try:
            super().start(timeout_s)
        except RedisServerMissingError as exc:
            pytest.fail(f"{exc} (the tests start a private one)", pytrace=False)


def clean_env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("NECKHEAD_")}
    env.update({"NECKHEAD_ENV": "dev", **extra})
    return env


class Proc:
    """A `python -m neckhead.cli ...` process in its own session (killpg reaches its pool processes)."""

    def __init__(self, args: list[str], env: dict[str, str], log: Path) -> None:
        self.args, self.log = args, log
        with open(log, "ab") as fh:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "neckhead.cli", *args],
                env=env,
                stdout=fh,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                start_new_session=True,
                preexec_fn=die_with_parent,
            )

    def kill(self) -> None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.proc.pid, signal.SIGKILL)
        self.proc.wait(10)

    def stop(self, timeout_s: float = 15.0) -> None:
        if self.proc.poll() is not None:
            return
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.proc.pid, signal.SIGTERM)
        try:
            self.proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.kill()

    def text(self) -> str:
        return self.log.read_text(errors="replace") if self.log.is_file() else ""


def wait_for(predicate: Callable[[], Any], timeout_s: float, what: str, poll_s: float = 0.1) -> Any:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        with contextlib.suppress(Exception):
            value = predicate()
            if value:
                return value
        time.sleep(poll_s)
    raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}")


def epochs_logged(run_dir: Path) -> int:
    log = run_dir / "progress.jsonl"
    return log.read_text().count('"event": "epoch"') if log.is_file() else 0


@dataclass
class SseReader:
    """Reads `GET /v1/events` in a thread; keeps every (event, data) it gets."""

    url: str
    events: list[tuple[str, dict[str, Any]]] = field(default_factory=list)
    errors: list[str] = field(default_factory=list)
    _stop: threading.Event = field(default_factory=threading.Event)

    def start(self) -> SseReader:
        threading.Thread(target=self._run, daemon=True).start()
        return self

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                with httpx.stream("GET", self.url, timeout=httpx.Timeout(5.0, read=30.0)) as response:
                    kind, data = "message", ""
                    for line in response.iter_lines():
                        if self._stop.is_set():
                            return
                        if line.startswith("event: "):
                            kind = line[7:]
                        elif line.startswith("data: "):
                            data = line[6:]
                        elif line == "" and data:
                            self.events.append((kind, json.loads(data)))
                            kind, data = "message", ""
            except Exception as exc:
                self.errors.append(repr(exc))
                time.sleep(0.2)

    def stop(self) -> None:
        self._stop.set()

    def of(self, kind: str, **match: Any) -> list[dict[str, Any]]:
        return [d for k, d in list(self.events) if k == kind and all(d.get(a) == b for a, b in match.items())]


__all__ = [
    "TINY_TRAIN",
    "Proc",
    "RedisServer",
    "SseReader",
    "clean_env",
    "epochs_logged",
    "free_port",
    "tiny_dataset",
    "wait_for",
]
