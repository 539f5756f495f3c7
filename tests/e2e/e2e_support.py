"""Helpers of the viewer's end-to-end tests (tests/e2e): the two services as subprocesses, the viewer tab.

The viewer end to end, in a real browser: two tiny real models (SdA and shallow) trained on the tiny dataset, a
real `neckhead serve` over them, a real simulation service (`python -m neckhead.simulation.service`) serving the
built viewer (web/dist), and Debian's chromium driven by Playwright (headless, software WebGL2 via SwiftShader).

Every test saves a screenshot to out/e2e/<test name>.png. Needs `npm run --prefix web build` first (`make setup`).
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx

from neckhead.ports import free_port  # noqa: F401  (re-exported to the e2e tests)
from neckhead.processes import die_with_parent

ROOT = Path(__file__).resolve().parents[2]
OUT = ROOT / "out" / "e2e"
WEB_DIST = ROOT / "web" / "dist"
DEEP, SHALLOW = "sda-tiny", "shallow-tiny"
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-background-networking",
    "--disable-gpu",
    "--enable-unsafe-swiftshader",
    "--use-angle=swiftshader",
    "--disable-background-timer-throttling",
    "--disable-renderer-backgrounding",
    "--disable-backgrounding-occluded-windows",
]
VIEWPORT = {"width": 1280, "height": 800}


def _env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("NECKHEAD_")}
    env.update({"NECKHEAD_ENV": "dev", "OMP_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1", **extra})
    return env


def _wait_http(url: str, proc: subprocess.Popen[bytes], log: Path, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise AssertionError(f"{proc.args!r} exited with {proc.returncode}:\n{log.read_text(errors='replace')}")
        with contextlib.suppress(httpx.HTTPError):
            if httpx.get(url, timeout=1.0).status_code == 200:
                return
        time.sleep(0.1)
    raise AssertionError(f"{url} not ready within {timeout_s} s:\n{log.read_text(errors='replace')}")


def _stop(proc: subprocess.Popen[bytes], timeout_s: float = 20.0) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


@dataclass
class Inference:
    """`neckhead serve` over the two models; `kill()` and `start()` again on the same port."""

    registry: Path
    port: int
    log: Path
    proc: subprocess.Popen[bytes] | None = None

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def start(self) -> None:
        exe = Path(sys.executable).with_name("neckhead")
        cmd = [
            str(exe),
            "serve",
            "--registry",
            str(self.registry),
            "--model",
            DEEP,
            "--model",
            SHALLOW,
            "--host",
            "127.0.0.1",
            "--port",
            str(self.port),
        ]
        with self.log.open("ab") as fh:
            self.proc = subprocess.Popen(
                cmd, env=_env(), stdout=fh, stderr=subprocess.STDOUT, preexec_fn=die_with_parent
            )
        _wait_http(f"{self.url}/v2/health/ready", self.proc, self.log, 90.0)

    def kill(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()

    def stop(self) -> None:
        if self.proc is not None:
            _stop(self.proc)


@dataclass
class Sim:
    port: int
    log: Path
    proc: subprocess.Popen[bytes]
    created: list[str] = field(default_factory=list)

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def sessions(self) -> list[dict[str, Any]]:
        r = httpx.get(f"{self.url}/v1/sessions", timeout=5.0)
        r.raise_for_status()
        out: list[dict[str, Any]] = r.json()
        return out

    def delete(self, sid: str) -> None:
        with contextlib.suppress(httpx.HTTPError):
            httpx.delete(f"{self.url}/v1/sessions/{sid}", timeout=10.0)


class Viewer:
    """One viewer tab on one session, with helpers over window.__neckhead."""

    def __init__(self, page: Any, sim: Sim) -> None:
        self.page = page
        self.sim = sim
        self.errors: list[str] = []
        page.on("pageerror", lambda e: self.errors.append(str(e)))

    def open(self, **params: str) -> Viewer:
        query = "&".join(f"{k}={v}" for k, v in params.items())
        self.page.goto(f"{self.sim.url}/{'?' + query if query else ''}")
        self.page.wait_for_function(
            "() => window.__neckhead && window.__neckhead.framesReceived > 5 && window.__neckhead.scene !== null",
            timeout=30_000,
        )
        sid = self.hook("sessionId")
        self.sim.created.append(sid)
        return self

    def hook(self, expr: str) -> Any:
        return self.page.evaluate(f"() => window.__neckhead.{expr}")

    @property
    def frame(self) -> dict[str, Any]:
        f: dict[str, Any] = self.hook("lastFrame")
        return f

    def wait_until(self, predicate: Callable[[], bool], timeout_s: float, what: str, poll_s: float = 0.05) -> float:
        """Seconds until `predicate()` held; fails after `timeout_s`."""
        t0 = time.monotonic()
        while True:
            if predicate():
                return time.monotonic() - t0
            if time.monotonic() - t0 > timeout_s:
                raise AssertionError(f"not within {timeout_s} s: {what} (last frame: {self.frame})")
            time.sleep(poll_s)

    def command_applied(self, since_seq: int) -> None:
        self.wait_until(lambda: self.frame["lastCommandSeq"] > since_seq, 5.0, "the command applied")

    def screenshot(self, name: str) -> Path:
        OUT.mkdir(parents=True, exist_ok=True)
        path = OUT / f"{name}.png"
        self.page.screenshot(path=str(path))
        return path
