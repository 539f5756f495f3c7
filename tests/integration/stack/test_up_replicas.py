"""`neckhead up`'s inference replicas: SIGKILL one while a client streams `/v1/activations` through the one origin;
nginx retries what the dead replica could not answer on the other (passive health, `proxy_next_upstream`), so no
request fails, and the supervisor restarts the killed replica, which serves again."""

from __future__ import annotations

import json
import os
import signal
import threading
import time
from pathlib import Path

import httpx
import numpy as np
import pytest
from stack_helpers import ROOT, Up, clean_env, up_args

from neckhead.stack.supervisor import free_port

pytestmark = pytest.mark.slow


class _Stream:
    """A steady client: one keep-alive connection, a POST every 10 ms, every answer's status (or error) counted."""

    def __init__(self, base: str, body: bytes) -> None:
        self.base, self.body = base, body
        self.ok = 0
        self.failures: list[str] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        with httpx.Client(base_url=self.base, timeout=10.0) as http:
            while not self._stop.is_set():
                try:
                    r = http.post(
                        "/api/inference/v1/activations", content=self.body, headers={"content-type": "application/json"}
                    )
                    if r.status_code == 200:
                        self.ok += 1
                    else:
                        self.failures.append(f"{r.status_code} {r.text[:200]}")
                except httpx.HTTPError as exc:
                    self.failures.append(repr(exc))
                time.sleep(0.01)

    def __enter__(self) -> _Stream:
        self._thread.start()
        return self

    def __exit__(self, *_: object) -> None:
        self._stop.set()
        self._thread.join(15)


def _state(tmp_path: Path) -> dict:
    return json.loads((tmp_path / "state" / "state.json").read_text())


def test_a_killed_inference_replica_loses_no_request_and_is_restarted(tmp_path: Path, registry: Path) -> None:
    from neckhead.bench.api.payloads import v1_body

    port = free_port()
    args = up_args(tmp_path, registry, port, "--broker", "embedded")
    up = Up(args, clean_env(NECKHEAD_UP_INFERENCE_REPLICAS="2"), ROOT)
    base = f"http://127.0.0.1:{port}"
    try:
        up.wait_for("(Ctrl-C stops)", 150.0)
        info = httpx.get(f"{base}/api/inference/v1/models", timeout=10).json()["models"][0]
        body = json.dumps(v1_body(info["v1_fields"], 1, np.random.default_rng(0), False)).encode()
        victim = _state(tmp_path)["services"]["inference-1"]
        with _Stream(base, body) as stream:
            time.sleep(2.0)
            assert stream.ok > 0, stream.failures[:5]
            os.kill(int(victim["pid"]), signal.SIGKILL)
            up.wait_for("inference-1 ready again after restart 1", 90.0)
            time.sleep(2.0 * 5)  # past nginx's fail_timeout (5 s): the restarted replica is back in the upstream
        assert stream.failures == [], f"{len(stream.failures)} failed of {stream.ok + len(stream.failures)}"
        assert stream.ok > 100
        after = _state(tmp_path)["services"]["inference-1"]
        assert after["restarts"] == 1 and after["pid"] != victim["pid"]
        direct = httpx.post(
            f"{victim['url']}/v1/activations", content=body, headers={"content-type": "application/json"}, timeout=10
        )
        assert direct.status_code == 200, direct.text  # the restarted replica serves on its own port again
        assert _state(tmp_path)["services"]["inference-2"]["restarts"] == 0
        code = up.stop()
    finally:
        if up.proc.poll() is None:
            up.proc.kill()
    assert code == 0, up.log()
    assert "nothing left running" in up.lines[-1]
