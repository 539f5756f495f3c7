"""A real `neckhead serve` (uvicorn, one worker) in a subprocess on a free loopback port: the one way the API bench
and the tests start a server (and the one `free_port`).

Imports nothing beyond the standard library at module level (httpx when waiting), so the inference-only tests and
the bench can both use it.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from neckhead.ports import free_port
from neckhead.processes import die_with_parent

__all__ = ["ServerProcess", "ServerStartError", "free_port"]


class ServerStartError(RuntimeError):
    """The server exited before it was ready, or was not ready in time (the message quotes its log's tail)."""


class ServerProcess:
    """`python -m neckhead.cli serve --model ... --host 127.0.0.1 --port PORT` with a clean NECKHEAD_* environment
    (`NECKHEAD_ENV=dev` plus `env`), optionally pinned to one CPU; output goes to `log_path`.

    `wait_ready()` polls `/v2/health/ready`; `stop()` sends SIGTERM (the server drains in-flight requests), waits,
    kills after `timeout_s`, and returns the exit code.
    """

    def __init__(
        self,
        models: str | Sequence[str],
        registry: Path | None = None,
        env: dict[str, str] | None = None,
        cpu: int | None = None,
        log_path: Path | None = None,
    ) -> None:
        self.port = free_port()
        refs = [models] if isinstance(models, str) else list(models)
        cmd = [sys.executable, "-m", "neckhead.cli", "serve", "--host", "127.0.0.1", "--port", str(self.port)]
        for ref in refs:
            cmd += ["--model", ref]
        if registry is not None:
            cmd += ["--registry", str(registry)]
        full_env = {k: v for k, v in os.environ.items() if not k.startswith("NECKHEAD_")}
        full_env.update({"NECKHEAD_ENV": "dev", **(env or {})})
        self.log_path = log_path

        def pre_exec() -> None:
            die_with_parent()
            if cpu is not None:
                os.sched_setaffinity(0, {cpu})

        if log_path is None:
            self.proc = subprocess.Popen(
                cmd, env=full_env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, preexec_fn=pre_exec
            )
        else:
            with log_path.open("ab") as log:  # the child keeps its own descriptor
                self.proc = subprocess.Popen(cmd, env=full_env, stdout=log, stderr=log, preexec_fn=pre_exec)

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def log_text(self) -> str:
        return self.log_path.read_text(errors="replace") if self.log_path and self.log_path.is_file() else ""

    def wait_ready(self, timeout_s: float = 120.0, poll_s: float = 0.05) -> None:
        import httpx

        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise ServerStartError(
                    f"the server exited with code {self.proc.returncode} before it was ready "
                    f"(log: {self.log_path}):\n{self.log_text()[-4000:]}"
                )
            try:
                if httpx.get(f"{self.url}/v2/health/ready", timeout=1.0).status_code == 200:
                    return
            except httpx.HTTPError:
                pass
            time.sleep(poll_s)
        raise ServerStartError(
            f"the server was not ready within {timeout_s:.0f} s (log: {self.log_path}):\n{self.log_text()[-4000:]}"
        )

    def stop(self, timeout_s: float = 30.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        return int(self.proc.returncode)
