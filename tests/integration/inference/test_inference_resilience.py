"""Bad input against a real server while other clients keep being served: every bad request gets a 4xx (or, for
broken HTTP, a closed connection), never a 5xx or a crash, and the good clients see no failure."""

from __future__ import annotations

import socket
import threading
import time

import httpx
import numpy as np
import orjson
from inference_fixtures import DEEP, ModelSet, Server, ort_run, raw_inputs
from test_inference_bad_input import V1_CASES, V2_CASES

from neckhead.modelcard.registry import Registry


def _raw(port: int, payload: bytes, read: bool = True) -> bytes:
    with socket.create_connection(("127.0.0.1", port), timeout=5) as s:
        s.sendall(payload)
        if not read:
            return b""
        chunks = []
        try:
            while chunk := s.recv(65536):
                chunks.append(chunk)
        except (TimeoutError, ConnectionResetError):
            pass
        return b"".join(chunks)


def test_bad_input_never_disturbs_the_other_clients(server: Server, models: ModelSet) -> None:
    x = raw_inputs(74, 4, seed=2)
    expected = ort_run(Registry(models.registry).version(DEEP, 2).onnx_path, x)
    good: list[bool] = []
    stop = threading.Event()

    def good_client() -> None:
        body = orjson.dumps(
            {"inputs": [{"name": "input", "shape": [4, 74], "datatype": "FP32", "data": x.ravel().tolist()}]}
        )
        with httpx.Client(base_url=server.url, timeout=10) as http:
            while not stop.is_set():
                try:
                    r = http.post(f"/v2/models/{DEEP}/infer", content=body)
                    y = np.asarray(r.json()["outputs"][0]["data"], dtype=np.float32).reshape(4, 72)
                    good.append(r.status_code == 200 and bool(np.array_equal(y, expected)))
                except Exception:  # any failure of a good request is a test failure
                    good.append(False)

    threads = [threading.Thread(target=good_client) for _ in range(2)]
    for t in threads:
        t.start()
    statuses: list[int] = []
    try:
        with httpx.Client(base_url=server.url, timeout=30) as http:
            for _ in range(2):
                for _, body, *_ in V1_CASES:
                    statuses.append(http.post("/v1/activations", content=body).status_code)
                for _, path, body, headers, *_ in V2_CASES:
                    statuses.append(http.post(path, content=body, headers=headers).status_code)
        # broken HTTP: garbage, a lying Content-Length, a client that hangs up mid-body, a half-sent request line
        assert b"400" in _raw(server.port, b"NOT HTTP AT ALL\r\n\r\n").split(b"\r\n")[0]
        _raw(
            server.port, b'POST /v1/activations HTTP/1.1\r\nHost: x\r\nContent-Length: 100000\r\n\r\n{"gaze', read=False
        )
        _raw(server.port, b"POST /v2/models/sda-tiny/infer HTTP/1.1\r\nHost: x\r\nContent-Le", read=False)
        huge = _raw(server.port, b"POST /v1/activations HTTP/1.1\r\nHost: x\r\nContent-Length: 999999999\r\n\r\n")
        assert huge.startswith(b"HTTP/1.1 413")
        time.sleep(0.5)
    finally:
        stop.set()
        for t in threads:
            t.join(30)
    assert statuses and all(400 <= s < 500 for s in statuses), sorted(set(statuses))
    assert len(good) > 20 and all(good), f"{good.count(False)} of {len(good)} good requests failed"
    assert server.proc.poll() is None
    assert httpx.get(f"{server.url}/v2/health/ready", timeout=5).status_code == 200
    assert 'status="500"' not in httpx.get(f"{server.url}/metrics", timeout=5).text
