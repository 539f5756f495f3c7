"""Datagen jobs started from the console: one `neckhead datagen` coordinator process per job (`--workers 0`: the
farm's workers compute the shards). The console itself loads no model; the coordinator (MuJoCo) runs beside it,
in its own session, so it outlives a console restart. Storage and the farm's bookkeeping say how a job goes."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from neckhead.console.settings import ConsoleSettings


@dataclass
class JobProcess:
    job: str
    action: str
    proc: subprocess.Popen[bytes]
    log_path: Path
    started_at: float

    def view(self) -> dict[str, Any]:
        code = self.proc.poll()
        return {
            "action": self.action,
            "pid": self.proc.pid,
            "state": "running" if code is None else "exited",
            "exit_code": code,
            "log": str(self.log_path),
            "started_at": round(self.started_at, 3),
        }


class JobLauncher:
    def __init__(self, settings: ConsoleSettings) -> None:
        self.settings = settings
        self.procs: dict[str, JobProcess] = {}

    def running(self, job: str) -> bool:
        p = self.procs.get(job)
        return p is not None and p.proc.poll() is None

    def _env(self) -> dict[str, str]:
        env = {k: v for k, v in os.environ.items() if k != "NECKHEAD_BROKER_URL"}
        if self.settings.broker_url:
            env["NECKHEAD_BROKER_URL"] = self.settings.broker_url
        env["NECKHEAD_EMBEDDED_DIR"] = str(self.settings.embedded_dir)
        return env

    def _start(self, job: str, action: str, argv: list[str]) -> JobProcess:
        logs = self.settings.state_dir / "jobs"
        logs.mkdir(parents=True, exist_ok=True)
        log_path = logs / f"{job}-{action}-{int(time.time())}.log"
        with open(log_path, "ab") as log:
            proc = subprocess.Popen(
                [sys.executable, "-m", "neckhead.cli", *argv],
                env=self._env(),
                stdout=log,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                start_new_session=True,
            )
        record = JobProcess(job, action, proc, log_path, time.time())
        self.procs[job] = record
        return record

    def start(self, job: str, out: Path, grid: str, model: dict[str, str] | None) -> JobProcess:
        argv = ["datagen", "--grid", grid, "--out", str(out), "--workers", "0", "--quiet", "--json"]
        if model:
            argv += ["--mjcf", model["mjcf"], "--head-body", model["head_body"], "--base-body", model["base_body"]]
        return self._start(job, "start", argv)

    def resume(self, job: str, out: Path) -> JobProcess:
        return self._start(job, "resume", ["datagen", "resume", str(out), "--workers", "0", "--quiet", "--json"])

    def view(self, job: str) -> dict[str, Any] | None:
        p = self.procs.get(job)
        return p.view() if p is not None else None

    def stop_all(self) -> None:
        """Nothing: the coordinators outlive the console on purpose (their jobs go on)."""
