"""What the HTTP figures are compared with: the answers of every route against in-process ONNX Runtime, and the raw
session call's own speed (same session options as the server)."""

from __future__ import annotations

import math
import os
import time
from typing import Any

import numpy as np
import orjson

from neckhead.bench.api.payloads import raw_inputs, v1_body
from neckhead.bench.server_process import ServerProcess
from neckhead.modelcard.registry import ModelVersion

V1_TOLERANCE = 1e-6
"""/v1 answers may differ from ONNX Runtime on the same float32 inputs by float32 rounding of the degree conversion
and the JSON round trip: at most this, absolute (activations are 0..1)."""


def v1_inputs(fields: list[dict[str, Any]], body: dict[str, Any], n_in: int) -> np.ndarray:
    """The network input rows a /v1 body stands for, computed here independently of the server: each field fills its
    columns, degrees become radians (float64, then float32, as the contract says)."""
    rows = len(next(iter(body[f["name"]] for f in fields)))
    x = np.empty((rows, n_in))
    for f in fields:
        start, stop = f["columns"]
        values = np.asarray(body[f["name"]], dtype=np.float64).reshape(rows, stop - start)
        x[:, start:stop] = values * (math.pi / 180.0) if f["name"].endswith("_deg") else values
    return x.astype(np.float32)


def verify(server: ServerProcess, mv: ModelVersion, info: dict[str, Any]) -> dict[str, Any]:
    """One answer per route against the raw ONNX Runtime output: bit for bit on /v2 (binary and JSON tensors);
    `/v1/activations` (the route behind the headline latency) within V1_TOLERANCE, one state and a batch."""
    import httpx
    import onnxruntime as ort

    from neckhead.clients.inference import InferenceClient
    from neckhead.inference.models import OrtOptions

    session = ort.InferenceSession(
        mv.onnx_path.read_bytes(), OrtOptions().session_options(), providers=["CPUExecutionProvider"]
    )
    rng = np.random.default_rng(7)
    x = raw_inputs(info["input_columns"], 5, rng)
    (expected,) = session.run([info["output_name"]], {info["input_name"]: x})
    out: dict[str, Any] = {}
    for binary in (True, False):
        with InferenceClient(server.url, info["name"], binary=binary) as client:
            got = client.infer(x)
        out["oip_binary_equal" if binary else "oip_json_equal"] = bool(np.array_equal(got, expected))
    fields = info.get("v1_fields")
    if fields:
        worst = 0.0
        ok = True
        for batched in (False, True):
            body = v1_body(fields, 5 if batched else 1, rng, batched=True)
            x1 = v1_inputs(fields, body, len(info["input_columns"]))
            (want,) = session.run([info["output_name"]], {info["input_name"]: x1})
            send = body if batched else {k: v[0] for k, v in body.items()}
            response = httpx.post(
                f"{server.url}/v1/activations",
                content=orjson.dumps({"model": info["name"], **send}),
                headers={"Content-Type": "application/json"},
                timeout=10.0,
            )
            if response.status_code != 200:
                ok = False
                continue
            got = np.asarray(response.json()["activations"], dtype=np.float32).reshape(want.shape)
            worst = max(worst, float(np.max(np.abs(got - want))))
        out["v1_json_close"] = ok and worst <= V1_TOLERANCE
        out["v1_json_max_abs_diff"] = worst if ok else None
    else:
        out["v1_json_close"] = None  # this model has no /v1 fields: not measured
    return out


def raw_ort(
    mv: ModelVersion, threads: int, spinning: bool, big: int, duration_s: float, cpu: int | None
) -> dict[str, Any]:
    """The in-process session call alone (same options as the server), batch 1 latency and batch `big` rate."""
    import onnxruntime as ort

    from neckhead.inference.models import OrtOptions

    before = os.sched_getaffinity(0)
    if cpu is not None:
        os.sched_setaffinity(0, {cpu})
    try:
        session = ort.InferenceSession(
            mv.onnx_path.read_bytes(),
            OrtOptions(threads, 1, spinning).session_options(),
            providers=["CPUExecutionProvider"],
        )
        (inp,), (out,) = session.get_inputs(), session.get_outputs()
        rng = np.random.default_rng(1)
        cols = mv.card["inputs"][0]["columns"]
        x1, xb = raw_inputs(cols, 1, rng), raw_inputs(cols, big, rng)
        run, outs = session.run, [out.name]
        for _ in range(200):
            run(outs, {inp.name: x1})
        lat: list[float] = []
        end = time.perf_counter() + duration_s
        while time.perf_counter() < end and len(lat) < 200_000:
            t = time.perf_counter()
            run(outs, {inp.name: x1})
            lat.append(time.perf_counter() - t)
        for _ in range(10):
            run(outs, {inp.name: xb})
        n, t0 = 0, time.perf_counter()
        end = t0 + duration_s
        while time.perf_counter() < end:
            run(outs, {inp.name: xb})
            n += 1
        wall = time.perf_counter() - t0
    finally:
        os.sched_setaffinity(0, before)
    lat_ms = np.asarray(lat) * 1e3
    return {
        "ort_threads": threads,
        "ort_allow_spinning": spinning,
        "batch1_calls": len(lat),
        "batch1_p50_ms": round(float(np.percentile(lat_ms, 50)), 4),
        "batch1_p99_ms": round(float(np.percentile(lat_ms, 99)), 4),
        "batch1_calls_per_s": round(len(lat) / float(np.sum(lat)), 1),
        f"batch{big}_calls": n,
        f"batch{big}_states_per_s": round(n * big / wall, 1),
    }
