"""A private `redis-server` on a loopback port, which the benches and the tests start, restart and stop
themselves (never the machine's shared Redis on 6379)."""

from __future__ import annotations

import shutil
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

from neckhead.processes import spawn


class RedisServerMissingError(RuntimeError):
    """Debian's redis-server is not installed."""


@dataclass
class RedisServer:
    """`redis-server` on `port` with its files in `workdir`; `aof` keeps an append-only file (a restart keeps the
    queues, as a production Redis would), else nothing is persisted."""

    port: int
    workdir: Path
    aof: bool = False
    proc: subprocess.Popen[bytes] | None = None

    @property
    def url(self) -> str:
        return f"redis://127.0.0.1:{self.port}/0"

    def start(self, timeout_s: float = 20.0) -> None:
        import redis

        exe = shutil.which("redis-server")
        if exe is None:
            raise RedisServerMissingError(
                "redis-server not found: install Debian's redis-server (apt-get install -y redis-server)"
            )
        self.workdir.mkdir(parents=True, exist_ok=True)
        persistence = ["--appendonly", "yes", "--appendfsync", "everysec"] if self.aof else ["--appendonly", "no"]
        self.proc = spawn(
            [
                exe,
                "--port",
                str(self.port),
                "--bind",
                "127.0.0.1",
                "--save",
                "",
                *persistence,
                "--dir",
                str(self.workdir),
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,
        )
        client = redis.Redis(port=self.port, socket_connect_timeout=0.2)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                client.ping()
                return
            except redis.RedisError:
                time.sleep(0.05)
        raise RuntimeError(f"private redis-server on port {self.port} did not start")

    def stop(self, *, graceful: bool = False) -> None:
        """SIGKILL by default (a crash); `graceful`: SIGTERM, so Redis flushes its append-only file first."""
        if self.proc is None:
            return
        if self.proc.poll() is None:
            if graceful:
                self.proc.terminate()
                try:
                    self.proc.wait(20)
                except subprocess.TimeoutExpired:
                    self.proc.kill()
            else:
                self.proc.kill()
        self.proc.wait(20)
        self.proc = None
