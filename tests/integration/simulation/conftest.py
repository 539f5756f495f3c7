"""Real servers for the simulation service tests: `python -m neckhead.simulation.service` and `neckhead serve`
subprocesses on free loopback ports, over the tiny trained models of the inference tests."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import httpx
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "unit" / "inference"))  # the shared model fixtures

from inference_fixtures import API_KEY, DEEP, ModelSet, build_models, free_port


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
        proc = subprocess.Popen(cmd, env=_env(env), stdout=fh, stderr=fh)
    p = Proc(proc, port, log)
    wait_http(p, "/v1/health/live")
    return p


def start_inference(registry: Path, log: Path, port: int | None = None) -> Proc:
    port = port or free_port()
    cmd = [sys.executable, "-m", "neckhead.cli", "serve", "--registry", str(registry), "--port", str(port),
           "--host", "127.0.0.1", "--model", DEEP]
    with log.open("ab") as fh:
        proc = subprocess.Popen(cmd, env=_env({"NECKHEAD_API_KEY": API_KEY}), stdout=fh, stderr=fh)
    p = Proc(proc, port, log)
    wait_http(p, "/v2/health/ready")
    return p


@pytest.fixture(scope="session")
def models(tmp_path_factory: pytest.TempPathFactory) -> ModelSet:
    return build_models(tmp_path_factory.getbasetemp() / "inference-models")


@pytest.fixture(scope="module")
def inference(models: ModelSet, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Proc]:
    p = start_inference(models.registry, tmp_path_factory.mktemp("inference") / "serve.log")
    yield p
    p.stop()


@pytest.fixture(scope="module")
def sim(inference: Proc, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Proc]:
    controllers = f'{{"sda": "{inference.url}/{DEEP}"}}'
    p = start_sim(tmp_path_factory.mktemp("sim") / "sim.log", "--controllers", controllers, "--max-sessions", "3")
    yield p
    p.stop()
