"""The server's life: fail fast on bad settings, live before ready, and a SIGTERM that drains in-flight requests."""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import httpx
import numpy as np
import orjson
import pytest
from inference_fixtures import (
    ModelSet,
    Server,
    free_port,
    make_slow_model,
    ort_run,
    raw_inputs,
    start_server,
    stop_server,
    wait_ready,
)


def _serve(args: list[str], env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    full = {k: v for k, v in os.environ.items() if not k.startswith("NECKHEAD_")}
    full.update(env)
    return subprocess.run(
        [sys.executable, "-m", "neckhead.cli", "serve", *args], capture_output=True, text=True, env=full, timeout=60
    )


def _listening(port: int) -> bool:
    with socket.socket() as s:
        s.settimeout(0.5)
        return s.connect_ex(("127.0.0.1", port)) == 0


def test_prod_without_an_api_key_refuses_to_start(models: ModelSet) -> None:
    port = free_port()
    t0 = time.monotonic()
    proc = _serve(
        ["--model", "sda-tiny", "--registry", str(models.registry), "--port", str(port)], {"NECKHEAD_ENV": "prod"}
    )
    assert proc.returncode == 2
    assert "NECKHEAD_API_KEY must be set when NECKHEAD_ENV=prod" in proc.stderr
    assert time.monotonic() - t0 < 30 and not _listening(port)


def test_an_unknown_model_or_a_tampered_file_refuses_to_start(models: ModelSet, tmp_path: Path) -> None:
    port = free_port()
    proc = _serve(["--model", "nope", "--registry", str(models.registry), "--port", str(port)], {})
    assert proc.returncode == 2 and "no model named 'nope'" in proc.stderr and not _listening(port)
    run = tmp_path / "run"
    run.mkdir()
    for name in ("model.onnx", "model.json"):
        (run / name).write_bytes((models.runs["shallow-v1"] / name).read_bytes())
    with (run / "model.onnx").open("ab") as fh:
        fh.write(b"\0")
    proc = _serve(["--model", str(run), "--port", str(port)], {})
    assert proc.returncode == 2 and "sha256" in proc.stderr and not _listening(port)


@pytest.fixture
def slow_model(models: ModelSet, tmp_path: Path) -> Path:
    return make_slow_model(tmp_path / "slow", models.runs["sda-v1"])


def test_live_answers_before_ready_and_ready_follows_the_warm_up(
    slow_model: Path, models: ModelSet, tmp_path: Path
) -> None:
    server = start_server(
        [str(slow_model)], models.registry, tmp_path / "server.log", {"NECKHEAD_WARMUP_ITERATIONS": "40"}
    )
    try:
        seen_live_not_ready = False
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            assert server.proc.poll() is None, server.log_text()
            try:
                live = httpx.get(f"{server.url}/v2/health/live", timeout=1).status_code
                ready = httpx.get(f"{server.url}/v2/health/ready", timeout=1).status_code
            except httpx.HTTPError:
                time.sleep(0.02)
                continue
            if live == 200 and ready == 503:
                seen_live_not_ready = True
            if ready == 200:
                break
            time.sleep(0.02)
        assert seen_live_not_ready, "never saw live-but-not-ready: warm-up too fast to observe?"
        assert httpx.get(f"{server.url}/v2/health/ready", timeout=1).status_code == 200
    finally:
        stop_server(server)


def _in_flight(server: Server) -> float:
    text = httpx.get(f"{server.url}/metrics", timeout=5).text
    match = re.search(r"^neckhead_http_requests_in_flight (\S+)$", text, re.M)
    return float(match.group(1)) if match else 0.0


def test_sigterm_drains_in_flight_requests_then_exits_cleanly(
    slow_model: Path, models: ModelSet, tmp_path: Path
) -> None:
    server = start_server(
        [str(slow_model)],
        models.registry,
        tmp_path / "server.log",
        {"NECKHEAD_DRAIN_TIMEOUT_S": "60", "NECKHEAD_WARMUP_ITERATIONS": "1"},
    )
    wait_ready(server)
    rows, n = 2048, 4
    xs = [raw_inputs(74, rows, seed=k) for k in range(n)]
    expected = [ort_run(slow_model / "model.onnx", x) for x in xs]
    results: list[tuple[int, int, bool] | str] = [""] * n
    finished: list[float] = []

    def send(k: int) -> None:
        raw = xs[k].tobytes()
        header = orjson.dumps(
            {
                "inputs": [
                    {
                        "name": "input",
                        "shape": [rows, 74],
                        "datatype": "FP32",
                        "parameters": {"binary_data_size": len(raw)},
                    }
                ],
                "parameters": {"binary_data_output": True},
            }
        )
        try:
            r = httpx.post(
                f"{server.url}/v2/models/slow/infer",
                content=header + raw,
                timeout=120,
                headers={"Inference-Header-Content-Length": str(len(header))},
            )
        except httpx.HTTPError as exc:
            results[k] = f"{type(exc).__name__}: {exc}"
            return
        finished.append(time.monotonic())
        h = int(r.headers.get("inference-header-content-length", 0))
        y = np.frombuffer(r.content[h:], dtype="<f4").reshape(rows, 72) if r.status_code == 200 else None
        results[k] = (r.status_code, k, y is not None and bool(np.array_equal(y, expected[k])))

    threads = [threading.Thread(target=send, args=(k,)) for k in range(n)]
    for t in threads:
        t.start()
    deadline = time.monotonic() + 30
    while _in_flight(server) < n + 1 and time.monotonic() < deadline:  # + the metrics request itself
        time.sleep(0.01)
    assert _in_flight(server) >= n + 1, "the requests never were in flight together"
    sigterm = time.monotonic()
    server.proc.send_signal(signal.SIGTERM)
    time.sleep(0.1)
    refused = not _listening(server.port)  # no new connections while draining
    for t in threads:
        t.join(120)
    code = server.proc.wait(60)
    assert results == [(200, k, True) for k in range(n)], results
    assert sum(t > sigterm for t in finished) >= 2, "the requests had finished before the SIGTERM"
    assert refused, "the server still accepted connections after SIGTERM"
    assert code == 0, server.log_text()
    log = server.log_text()
    assert "stop signal: draining in-flight requests" in log and '"level":"ERROR"' not in log
