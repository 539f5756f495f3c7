"""Promoting a new version under load: no request fails, every answer is exactly its version's answer, and the
switch is atomic (per connection no v1 answer after a v2 one; every request sent after the promotion returned is
answered by v2)."""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import httpx
import numpy as np
import orjson
from inference_fixtures import API_KEY, DEEP, ModelSet, copy_registry, ort_run, raw_inputs, running_server

from neckhead.modelcard.registry import Registry


@dataclass
class Answer:
    worker: int
    sent: float
    done: float
    status: int
    version: int | None
    correct: bool


def test_promotion_under_load_drops_nothing_and_switches_atomically(models: ModelSet, tmp_path: Path) -> None:
    registry = copy_registry(models, tmp_path / "registry")
    reg = Registry(registry)
    xs = raw_inputs(74, 16, seed=21)
    expected = {v: ort_run(reg.version(DEEP, v).onnx_path, xs) for v in (1, 2)}
    assert not np.array_equal(expected[1], expected[2])
    gaze = np.degrees(xs[:, :2].astype(np.float64))
    v1_inputs = np.concatenate([gaze * (math.pi / 180.0), xs[:, 2:]], axis=1).astype(np.float32)
    expected_v1_route = {v: ort_run(reg.version(DEEP, v).onnx_path, v1_inputs) for v in (1, 2)}

    answers: list[Answer] = []
    errors: list[str] = []
    stop = threading.Event()
    lock = threading.Lock()

    def worker(k: int, url: str, route: str) -> None:
        with httpx.Client(base_url=url, timeout=10.0) as http:
            i = 0
            while not stop.is_set():
                j = i % len(xs)
                i += 1
                sent = time.monotonic()
                try:
                    if route == "oip":
                        raw = xs[j : j + 1].tobytes()
                        header = orjson.dumps(
                            {
                                "inputs": [
                                    {
                                        "name": "input",
                                        "shape": [1, 74],
                                        "datatype": "FP32",
                                        "parameters": {"binary_data_size": len(raw)},
                                    }
                                ],
                                "parameters": {"binary_data_output": True},
                            }
                        )
                        r = http.post(
                            f"/v2/models/{DEEP}/infer",
                            content=header + raw,
                            headers={"Inference-Header-Content-Length": str(len(header))},
                        )
                        n = int(r.headers.get("inference-header-content-length", 0))
                        version = int(orjson.loads(r.content[:n])["model_version"]) if r.status_code == 200 else None
                        y = np.frombuffer(r.content[n:], dtype="<f4") if r.status_code == 200 else None
                        table = expected
                    else:
                        r = http.post(
                            "/v1/activations",
                            content=orjson.dumps(
                                {
                                    "gaze_error_deg": gaze[j].tolist(),
                                    "activations": xs[j, 2:].astype(np.float64).tolist(),
                                }
                            ),
                        )
                        body = r.json()
                        version = body.get("version")
                        y = np.asarray(body["activations"], dtype=np.float32) if r.status_code == 200 else None
                        table = expected_v1_route
                except httpx.HTTPError as exc:
                    with lock:
                        errors.append(f"worker {k}: {type(exc).__name__}: {exc}")
                    continue
                done = time.monotonic()
                correct = y is not None and version in table and bool(np.array_equal(y, table[version][j]))
                with lock:
                    answers.append(Answer(k, sent, done, r.status_code, version, correct))

    with running_server([f"{DEEP}@v1"], registry, tmp_path / "server.log") as server:
        threads = [threading.Thread(target=worker, args=(k, server.url, "oip" if k < 2 else "v1")) for k in range(3)]
        for t in threads:
            t.start()
        time.sleep(1.0)
        promote_started = time.monotonic()
        r = httpx.post(
            f"{server.url}/v1/models/{DEEP}/promote",
            json={"version": 2},
            headers={"Authorization": f"Bearer {API_KEY}"},
            timeout=30,
        )
        promote_done = time.monotonic()
        time.sleep(1.0)
        stop.set()
        for t in threads:
            t.join(30)
    assert r.status_code == 200, r.text
    assert r.json()["version"] == 2 and r.json()["previous_version"] == 1
    assert not errors, errors[:5]
    assert len(answers) > 100
    assert all(a.status == 200 for a in answers), [a.status for a in answers if a.status != 200][:5]
    assert all(a.correct for a in answers), "an answer did not equal its version's ONNX Runtime output"
    versions = {a.version for a in answers}
    assert versions == {1, 2}
    for k in range(3):
        mine = sorted((a for a in answers if a.worker == k), key=lambda a: a.sent)
        first_v2 = next(i for i, a in enumerate(mine) if a.version == 2)
        assert all(a.version == 2 for a in mine[first_v2:]), f"worker {k} got a v1 answer after a v2 one"
    assert all(a.version == 1 for a in answers if a.done < promote_started)
    assert all(a.version == 2 for a in answers if a.sent > promote_done)
