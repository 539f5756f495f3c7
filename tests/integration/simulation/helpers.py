"""For the simulation service tests: the servers as subprocesses (`python -m neckhead.simulation.service`, `neckhead
serve`; conftest.py puts the inference tests' model fixtures on sys.path) and a small WebSocket client of the stream
(websockets' sync client + the generated code)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx
from inference_fixtures import API_KEY, DEEP, free_port
from websockets.sync.client import ClientConnection, connect

from neckhead.processes import die_with_parent
from neckhead.simulation.wire import sim_pb2 as pb


def create(base: str, **body: Any) -> dict[str, Any]:
    r = httpx.post(f"{base}/v1/sessions", json=body, timeout=60.0)
    assert r.status_code == 201, r.text
    out: dict[str, Any] = r.json()
    return out


def open_stream(ws_base: str, session: dict[str, Any], **kw: Any) -> ClientConnection:
    return connect(ws_base + session["stream"], max_size=None, open_timeout=10, **kw)


def recv(ws: ClientConnection, timeout: float = 5.0) -> pb.ServerMessage:
    data = ws.recv(timeout=timeout)
    assert isinstance(data, bytes), "the server sends binary messages only"
    return pb.ServerMessage.FromString(data)


def next_of(ws: ClientConnection, kind: str, timeout: float = 5.0) -> Any:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        msg = recv(ws, max(0.01, deadline - time.monotonic()))
        if msg.WhichOneof("kind") == kind:
            return getattr(msg, kind)
    raise AssertionError(f"no {kind} within {timeout} s")


def send(ws: ClientConnection, seq: int, **command: Any) -> None:
    ws.send(pb.ClientMessage(seq=seq, **command).SerializeToString())


@dataclass
class Proc:
    proc: subprocess.Popen[bytes]
    port: int
    log: Path

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    @property
    def ws(self) -> str:
        return f"ws://127.0.0.1:{self.port}"

    def text(self) -> str:
        return self.log.read_text(errors="replace") if self.log.is_file() else ""

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()


def _env(extra: dict[str, str] | None) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("NECKHEAD_")}
    env.update({"NECKHEAD_ENV": "dev", **(extra or {})})
    return env


def wait_http(p: Proc, path: str, timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if p.proc.poll() is not None:
            raise AssertionError(f"server exited with {p.proc.returncode}:\n{p.text()}")
        try:
            if httpx.get(p.url + path, timeout=1.0).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.05)
    raise AssertionError(f"server not ready within {timeout_s} s:\n{p.text()}")


def start_sim(log: Path, *args: str, env: dict[str, str] | None = None) -> Proc:
    port = free_port()
    cmd = [sys.executable, "-m", "neckhead.simulation.service", "--host", "127.0.0.1", "--port", str(port), *args]
    with log.open("ab") as fh:
        proc = subprocess.Popen(cmd, env=_env(env), stdout=fh, stderr=fh, preexec_fn=die_with_parent)
    p = Proc(proc, port, log)
    wait_http(p, "/v1/health/live")
    return p


def start_inference(registry: Path, log: Path, port: int | None = None) -> Proc:
    port = port or free_port()
    cmd = [
        sys.executable,
        "-m",
        "neckhead.cli",
        "serve",
        "--registry",
        str(registry),
        "--port",
        str(port),
        "--host",
        "127.0.0.1",
        "--model",
        DEEP,
    ]
    with log.open("ab") as fh:
        proc = subprocess.Popen(
            cmd, env=_env({"NECKHEAD_API_KEY": API_KEY}), stdout=fh, stderr=fh, preexec_fn=die_with_parent
        )
    p = Proc(proc, port, log)
    wait_http(p, "/v2/health/ready")
    return p
