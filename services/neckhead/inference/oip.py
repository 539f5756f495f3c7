"""Open Inference Protocol v2 (KServe v2 / Triton HTTP) inference requests and responses, framework-free.

JSON tensors (`"data"`, flat or nested row-major) and the binary tensor data extension, exactly as
`tritonclient.http` speaks it:

* request: the JSON header first, then each binary input's raw little-endian bytes in input order; the header's
  length is the HTTP header `Inference-Header-Content-Length`, each binary input carries
  `"parameters": {"binary_data_size": N}` and no `"data"`;
* outputs are binary when the requested output says `"parameters": {"binary_data": true}`, or, with no `outputs`
  list, when the request's `"parameters": {"binary_data_output": true}`; a binary output carries
  `"parameters": {"binary_data_size": N}` and its bytes follow the JSON header in the response body, whose length
  is again in `Inference-Header-Content-Length`.

Everything malformed is an `OipError` with a precise message (the route maps it to `{"error": ...}` and a 4xx).
"""

from __future__ import annotations

import math
import sys
import zlib
from dataclasses import dataclass
from typing import Any

import numpy as np
import orjson

from neckhead.inference.models import LoadedModel

HEADER_LENGTH = "inference-header-content-length"
FP32 = "FP32"
_ENCODE_OPTS = orjson.OPT_SERIALIZE_NUMPY
_NUMBER_TYPES = frozenset({int, float})
_LITTLE = sys.byteorder == "little"


class OipError(ValueError):
    """A malformed or unsatisfiable inference request; `status` is the HTTP status to answer with."""

    def __init__(self, message: str, status: int = 400) -> None:
        super().__init__(message)
        self.status = status


@dataclass(frozen=True)
class InferRequest:
    x: np.ndarray
    request_id: str | None
    binary_output: bool


def decode_body(body: bytes, content_encoding: str | None, max_bytes: int) -> bytes:
    """The request body, decompressed (gzip/deflate, as tritonclient can send it) within `max_bytes`."""
    if not content_encoding or content_encoding == "identity":
        return body
    encoding = content_encoding.strip().lower()
    if encoding not in ("gzip", "deflate"):
        raise OipError(f"unsupported Content-Encoding {content_encoding!r}: use gzip, deflate or none", 415)
    decoder = zlib.decompressobj(wbits=31 if encoding == "gzip" else 15)
    try:
        out = decoder.decompress(body, max_bytes + 1)
    except zlib.error as exc:
        raise OipError(f"the body is not valid {encoding} data: {exc}") from exc
    if len(out) > max_bytes or decoder.unconsumed_tail:
        raise OipError(f"the decompressed body exceeds the limit of {max_bytes} bytes", 413)
    if not decoder.eof:
        raise OipError(f"the {encoding} body is truncated")
    return out


def _header_length(value: str | None, body_len: int) -> int:
    if value is None:
        return body_len
    text = value.strip()
    if not text.isdigit() or not text.isascii():
        raise OipError(f"Inference-Header-Content-Length must be a non-negative integer, not {value!r}")
    length = int(text)
    if length > body_len:
        raise OipError(f"Inference-Header-Content-Length is {length} but the body has only {body_len} bytes")
    return length


def _expect(obj: Any, key: str, kind: type | tuple[type, ...], where: str, required: bool = True) -> Any:
    value = obj.get(key)
    if value is None:
        if required:
            raise OipError(f"{where} needs {key!r}")
        return None
    if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
        names = kind.__name__ if isinstance(kind, type) else " or ".join(k.__name__ for k in kind)
        raise OipError(f"{where}.{key} must be {_TYPE_NAMES.get(names, names)}, not {_json_type(value)}")
    return value


_TYPE_NAMES = {"str": "a string", "list": "an array", "dict": "an object", "int": "an integer", "bool": "a boolean"}


def _json_type(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, int | float):
        return "a number"
    names: dict[type, str] = {str: "a string", list: "an array", dict: "an object"}
    return names.get(type(value), type(value).__name__)


def _flatten(data: list[Any], where: str) -> list[Any]:
    """Flat data, or rows of numbers (row-major nesting of a 2-D tensor) -> one flat list (numbers are checked by
    the caller)."""
    if not data or not isinstance(data[0], list):
        return data
    flat: list[Any] = []
    for item in data:
        if not isinstance(item, list):
            raise OipError(f"{where}.data mixes arrays and scalars")
        flat.extend(item)
    return flat


def parse_infer(body: bytes, header_length: str | None, model: LoadedModel, max_batch: int) -> InferRequest:
    """An OIP v2 inference request for `model` -> its (B, n_in) float32 input and how to answer."""
    json_len = _header_length(header_length, len(body))
    try:
        request = orjson.loads(body[:json_len])
    except orjson.JSONDecodeError as exc:
        raise OipError(
            f"the request is not valid JSON: {exc}"
            + (
                " (binary tensor data needs the Inference-Header-Content-Length header)"
                if header_length is None and json_len and b"binary_data_size" in body
                else ""
            )
        ) from exc
    if not isinstance(request, dict):
        raise OipError(f"the request must be a JSON object, not {_json_type(request)}")
    request_id = _expect(request, "id", str, "request", required=False)
    params = _expect(request, "parameters", dict, "request", required=False) or {}
    binary_default = params.get("binary_data_output", False)
    if not isinstance(binary_default, bool):
        raise OipError("request.parameters.binary_data_output must be a boolean")
    inputs = _expect(request, "inputs", list, "request")
    expected = model.oip_inputs[0]
    names = [i.get("name") if isinstance(i, dict) else None for i in inputs]
    unknown = [n for n in names if n != model.input_name]
    if unknown or len(inputs) != 1:
        takes = f"{expected['name']!r} ({expected['datatype']}, shape {expected['shape']})"
        if unknown:
            raise OipError(f"unexpected input {unknown[0]!r}: model {model.label} takes one input, {takes}")
        raise OipError(f"model {model.label} takes exactly one input, {takes}; the request has {len(inputs)}")
    x, binary_used = _parse_input(inputs[0], body, json_len, model, max_batch)
    if json_len + binary_used != len(body):
        raise OipError(
            f"the body has {len(body) - json_len} bytes after the JSON header but the inputs' "
            f"binary_data_size add up to {binary_used}"
        )
    binary_output = _parse_outputs(request, model, binary_default)
    return InferRequest(x, request_id, binary_output)


def _parse_input(
    tensor: dict[str, Any], body: bytes, offset: int, model: LoadedModel, max_batch: int
) -> tuple[np.ndarray, int]:
    """The one input tensor -> its (rows, n_in) float32 array and how many binary bytes after the header it took."""
    where = f"input {model.input_name!r}"
    shape = _input_shape(tensor, where, model, max_batch)
    params = _expect(tensor, "parameters", dict, where, required=False) or {}
    size = params.get("binary_data_size")
    if size is not None:
        x, used = _binary_input(tensor, size, shape, body, offset, where), size
    else:
        x, used = _json_input(tensor, shape, where), 0
    _check_finite(x, where, model)
    return x, used


def _input_shape(tensor: dict[str, Any], where: str, model: LoadedModel, max_batch: int) -> list[int]:
    """The input's datatype (FP32) and shape ([rows, n_in], 1 <= rows <= max_batch) checked; the shape."""
    datatype = _expect(tensor, "datatype", str, where)
    if datatype != FP32:
        raise OipError(f"{where} has datatype {datatype!r}; model {model.label} takes {FP32}")
    shape: list[int] = _expect(tensor, "shape", list, where)
    if len(shape) != 2 or not all(isinstance(d, int) and not isinstance(d, bool) for d in shape):
        raise OipError(f"{where}.shape must be [batch, {model.n_in}] (two integers), not {shape}")
    rows, cols = shape
    if cols != model.n_in:
        raise OipError(f"{where}.shape is {shape}; model {model.label} takes [batch, {model.n_in}]")
    if rows < 1:
        raise OipError(f"{where}.shape {shape} is an empty batch: send at least one row")
    if rows > max_batch:
        raise OipError(f"{where}: a batch of {rows} exceeds the limit of {max_batch} rows per request", 413)
    return shape


def _binary_input(
    tensor: dict[str, Any], size: Any, shape: list[int], body: bytes, offset: int, where: str
) -> np.ndarray:
    """A binary input: `size` little-endian FP32 bytes of `body` from `offset` (aligned, native)."""
    rows, cols = shape
    count = rows * cols
    if not isinstance(size, int) or isinstance(size, bool) or size < 0:
        raise OipError(f"{where}.parameters.binary_data_size must be a non-negative integer, not {size!r}")
    if "data" in tensor:
        raise OipError(f"{where} has both binary_data_size and data: send one")
    if size != 4 * count:
        raise OipError(f"{where}: binary_data_size is {size} bytes but shape {shape} of {FP32} needs {4 * count}")
    if offset + size > len(body):
        raise OipError(
            f"{where}: binary_data_size is {size} bytes but only {len(body) - offset} follow the JSON header"
        )
    x = np.frombuffer(body, dtype="<f4", count=count, offset=offset).reshape(rows, cols)
    if not (_LITTLE and x.flags.aligned):
        x = x.astype(np.float32)  # an aligned, native copy
    return x


def _json_input(tensor: dict[str, Any], shape: list[int], where: str) -> np.ndarray:
    """A JSON input: `data`, flat or rows, of exactly rows * cols numbers."""
    rows, cols = shape
    count = rows * cols
    data = _expect(tensor, "data", list, where)
    flat = _flatten(data, where)
    if len(flat) != count:
        raise OipError(f"{where}: shape {shape} needs {count} values, data has {len(flat)}")
    if not set(map(type, flat)) <= _NUMBER_TYPES:
        bad = next(v for v in flat if type(v) not in _NUMBER_TYPES)
        raise OipError(f"{where}.data must hold numbers for {FP32}, found {_json_type(bad)}")
    try:
        return np.asarray(flat, dtype=np.float32).reshape(rows, cols)
    except (OverflowError, ValueError) as exc:
        raise OipError(f"{where}.data: {exc}") from exc


def _check_finite(x: np.ndarray, where: str, model: LoadedModel) -> None:
    if not np.isfinite(x).all():
        r, c = (int(k) for k in np.argwhere(~np.isfinite(x))[0])
        column = model.input_columns[c] if c < len(model.input_columns) else str(c)
        value = float(x[r, c])
        kind = "NaN" if math.isnan(value) else "infinite (or beyond float32)"
        raise OipError(f"{where} holds a non-finite value: row {r}, column {c} ({column}) is {kind}")


def _parse_outputs(request: dict[str, Any], model: LoadedModel, binary_default: bool) -> bool:
    outputs = _expect(request, "outputs", list, "request", required=False)
    if not outputs:
        return binary_default
    binary = binary_default
    seen: set[str] = set()
    for i, out in enumerate(outputs):
        where = f"request.outputs[{i}]"
        if not isinstance(out, dict):
            raise OipError(f"{where} must be an object, not {_json_type(out)}")
        name = _expect(out, "name", str, where)
        if name != model.output_name:
            raise OipError(
                f"{where}: unknown output {name!r}; model {model.label} has one output, {model.output_name!r}"
            )
        if name in seen:
            raise OipError(f"{where}: output {name!r} requested twice")
        seen.add(name)
        params = _expect(out, "parameters", dict, where, required=False) or {}
        if params.get("classification"):
            raise OipError(f"{where}: the classification extension is not supported (the outputs are activations)")
        flag = params.get("binary_data", binary_default)
        if not isinstance(flag, bool):
            raise OipError(f"{where}.parameters.binary_data must be a boolean")
        binary = flag
    return binary


def encode_infer(model: LoadedModel, request: InferRequest, y: np.ndarray) -> tuple[bytes, dict[str, str]]:
    """The OIP response body and its extra headers (Inference-Header-Content-Length when binary)."""
    output: dict[str, Any] = {"name": model.output_name, "datatype": FP32, "shape": list(y.shape)}
    response: dict[str, Any] = {"model_name": model.name, "model_version": model.oip_version}
    if request.request_id is not None:
        response["id"] = request.request_id
    response["outputs"] = [output]
    if not request.binary_output:
        output["data"] = y.ravel()
        return orjson.dumps(response, option=_ENCODE_OPTS), {"content-type": "application/json"}
    raw = y.tobytes() if _LITTLE else y.astype("<f4").tobytes()
    output["parameters"] = {"binary_data_size": len(raw)}
    header = orjson.dumps(response)
    return header + raw, {"content-type": "application/octet-stream", HEADER_LENGTH: str(len(header))}


def model_metadata(models: list[LoadedModel], model: LoadedModel) -> dict[str, Any]:
    """OIP model metadata, built from the ONNX Runtime session's inputs and outputs."""
    return {
        "name": model.name,
        "versions": [m.oip_version for m in models],
        "platform": "onnx_onnxv1",
        "inputs": model.oip_inputs,
        "outputs": model.oip_outputs,
    }
