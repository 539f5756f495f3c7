"""The requests the load generator sends, serialized once: /v1 JSON, OIP JSON and OIP binary tensors."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import orjson


def raw_inputs(columns: Sequence[str], rows: int, rng: np.random.Generator) -> np.ndarray:
    """Plausible network inputs: angles within ±0.35 rad, activations 0..0.3, unit vectors."""
    x = np.empty((rows, len(columns)), dtype=np.float32)
    for j, name in enumerate(columns):
        x[:, j] = rng.uniform(0.0, 0.3, rows) if name.startswith("act_i:") else rng.uniform(-0.35, 0.35, rows)
    for prefix in ("gravity_base_", "target_forward_"):
        idx = [j for j, c in enumerate(columns) if c.startswith(prefix)]
        if len(idx) == 3:
            v = rng.normal(size=(rows, 3))
            if prefix == "gravity_base_":
                v[:, 2] -= 4.0
            else:
                v[:, 0] += 4.0
            x[:, idx] = (v / np.linalg.norm(v, axis=1, keepdims=True)).astype(np.float32)
    return x


def v1_body(fields: list[dict[str, Any]], rows: int, rng: np.random.Generator, batched: bool) -> dict[str, Any]:
    body: dict[str, Any] = {}
    for f in fields:
        width, name = int(f["width"]), f["name"]
        if name == "activations":
            v = rng.uniform(0.0, 0.3, (rows, width))
        elif name.endswith("_deg"):
            v = rng.uniform(-20.0, 20.0, (rows, width))
        else:
            v = rng.normal(size=(rows, width))
            v[:, 0] += 4.0
            v /= np.linalg.norm(v, axis=1, keepdims=True)
        body[name] = v.round(6).tolist() if batched else v[0].round(6).tolist()
    return body


def _http(path: str, body: bytes, port: int, extra: str = "", content_type: str = "application/json") -> bytes:
    head = (
        f"POST {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nContent-Type: {content_type}\r\n"
        f"Content-Length: {len(body)}\r\n{extra}\r\n"
    )
    return head.encode() + body


def _oip_json(input_name: str, x: np.ndarray) -> bytes:
    return orjson.dumps(
        {"inputs": [{"name": input_name, "shape": list(x.shape), "datatype": "FP32", "data": x.ravel()}]},
        option=orjson.OPT_SERIALIZE_NUMPY,
    )


def _oip_binary(input_name: str, output_name: str, x: np.ndarray) -> tuple[bytes, int]:
    raw = x.astype("<f4").tobytes()
    header = orjson.dumps(
        {
            "inputs": [
                {
                    "name": input_name,
                    "shape": list(x.shape),
                    "datatype": "FP32",
                    "parameters": {"binary_data_size": len(raw)},
                }
            ],
            "outputs": [{"name": output_name, "parameters": {"binary_data": True}}],
        }
    )
    return header + raw, len(header)


@dataclass
class Requests:
    v1_b1: list[bytes]
    oip_bin_b1: list[bytes]
    v1_big: list[bytes]
    oip_json_big: list[bytes]
    oip_bin_big: list[bytes]


def build_requests(info: dict[str, Any], port: int, big: int, rng: np.random.Generator, variants: int = 32) -> Requests:
    name, cols = info["name"], info["input_columns"]
    infer = f"/v2/models/{name}/infer"
    fields = info["v1_fields"]
    v1_b1 = [_http("/v1/activations", orjson.dumps(v1_body(fields, 1, rng, False)), port) for _ in range(variants)]
    oip_bin_b1 = []
    for _ in range(variants):
        body, n = _oip_binary(info["input_name"], info["output_name"], raw_inputs(cols, 1, rng))
        oip_bin_b1.append(
            _http(infer, body, port, f"Inference-Header-Content-Length: {n}\r\n", "application/octet-stream")
        )
    v1_big = [_http("/v1/activations", orjson.dumps(v1_body(fields, big, rng, True)), port) for _ in range(4)]
    oip_json_big = [_http(infer, _oip_json(info["input_name"], raw_inputs(cols, big, rng)), port) for _ in range(4)]
    oip_bin_big = []
    for _ in range(4):
        body, n = _oip_binary(info["input_name"], info["output_name"], raw_inputs(cols, big, rng))
        oip_bin_big.append(
            _http(infer, body, port, f"Inference-Header-Content-Length: {n}\r\n", "application/octet-stream")
        )
    return Requests(v1_b1, oip_bin_b1, v1_big, oip_json_big, oip_bin_big)
