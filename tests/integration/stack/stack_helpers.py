"""Helpers of the stack tests: the process tree from /proc, `neckhead up` as a subprocess that is read line by line
(the tiny trained model comes from neckhead.bench.tiny_model, through conftest.py's `registry` fixture)."""

from __future__ import annotations

import os
import queue
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from neckhead.bench.stack import alive, descendants
from neckhead.processes import die_with_parent

__all__ = ["ROOT", "Up", "alive", "clean_env", "descendants", "up_args"]

ROOT = Path(__file__).resolve().parents[3]


def clean_env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("NECKHEAD_")}
    env.update({"NECKHEAD_ENV": "dev", "PYTHONUNBUFFERED": "1", "OMP_NUM_THREADS": "1", **extra})
    return env


def up_args(work: Path, registry: str | Path, port: int, *extra: str) -> list[str]:
    """`neckhead up` flags for a stack whose data, runs and state live under `work`."""
    return [
        "--port",
        str(port),
        "--registry",
        str(registry),
        "--data-root",
        str(work / "data"),
        "--runs-root",
        str(work / "runs"),
        "--state-dir",
        str(work / "state"),
        *extra,
    ]


class Up:
    """`neckhead up ...` in a subprocess; its output collected by a thread (and kept in `lines`)."""

    def __init__(self, args: list[str], env: dict[str, str], cwd: Path) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "neckhead.cli", "up", *args],
            env=env,
            cwd=cwd,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            bufsize=1,
            preexec_fn=die_with_parent,
        )
        self.lines: list[str] = []
        self._q: queue.Queue[str | None] = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))
            self._q.put(line)
        self._q.put(None)

    def wait_for(self, text: str, timeout_s: float) -> str:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            try:
                line = self._q.get(timeout=0.5)
            except queue.Empty:
                continue
            if line is None:
                raise AssertionError(f"neckhead up exited ({self.proc.wait()}) before {text!r}:\n" + self.log())
            if text in line:
                return line
        raise AssertionError(f"no {text!r} within {timeout_s} s:\n" + self.log())

    def log(self) -> str:
        return "\n".join(self.lines[-200:])

    def stop(self, timeout_s: float = 120.0) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        try:
            return self.proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            raise
