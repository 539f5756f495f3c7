"""A Python client of the neckhead inference API (numpy + httpx only; no neckhead internals).

    from neckhead.clients.inference import InferenceClient

    with InferenceClient("http://127.0.0.1:8000", "sda") as client:
        client.ready()                                   # model loaded and warmed up?
        info = client.model_info()                       # arch, input/output columns (muscle order), version, ...
        y = client.infer(x)                              # raw network inputs (B, n_in) -> (B, 72), OIP v2 binary
        a = client.activations([10.0, -5.0], a_now)      # /v1/activations: gaze error in degrees + 72 activations

`infer` speaks the Open Inference Protocol v2 with the binary tensor data extension (`binary=False`: JSON
tensors); its result equals ONNX Runtime's own `session.run` on the same float32 input bit for bit. Every
error (a 4xx/5xx from the server, or no connection) raises `InferenceError` with the server's message.
"""

from __future__ import annotations

import json
from types import TracebackType
from typing import Any

import httpx
import numpy as np
from numpy.typing import ArrayLike

from neckhead.errors import NeckheadError

HEADER_LENGTH = "Inference-Header-Content-Length"


class InferenceError(NeckheadError, RuntimeError):
    """The server refused a request (status and its message), or could not be reached (status None)."""

    def __init__(self, message: str, status: int | None = None, url: str | None = None) -> None:
        super().__init__(message)
        self.status, self.url = status, url


class InferenceClient:
    def __init__(
        self, base_url: str, model: str, *, version: int | None = None, timeout_s: float = 5.0, binary: bool = True
    ) -> None:
        self.base_url = base_url.rstrip("/")
        self.model, self.version, self.binary = model, version, binary
        self._http = httpx.Client(
            base_url=self.base_url,
            timeout=timeout_s,
            limits=httpx.Limits(max_keepalive_connections=4, keepalive_expiry=4.0),
        )
        path = f"/v2/models/{model}" + (f"/versions/{version}" if version is not None else "")
        self._infer_path = f"{path}/infer"
        self._ready_path = f"{path}/ready"
        self._metadata_path = path
        self._info: dict[str, Any] | None = None
        self._io_names: tuple[str, str] | None = None

    # ---- plumbing ------------------------------------------------------------------------------------------
    def _request(self, method: str, path: str, **kwargs: Any) -> httpx.Response:
        url = f"{self.base_url}{path}"
        try:
            response = self._http.request(method, path, **kwargs)
        except httpx.HTTPError as exc:
            raise InferenceError(
                f"cannot reach the inference API at {url}: {type(exc).__name__}: {exc}", url=url
            ) from exc
        if response.status_code >= 400:
            raise InferenceError(
                f"{method} {url} -> {response.status_code}: {_server_message(response)}", response.status_code, url
            )
        return response

    def _names(self) -> tuple[str, str]:
        """The model's input and output tensor names, from its OIP metadata (fetched once)."""
        if self._io_names is None:
            meta = self._request("GET", self._metadata_path).json()
            self._io_names = (str(meta["inputs"][0]["name"]), str(meta["outputs"][0]["name"]))
        return self._io_names

    # ---- API -----------------------------------------------------------------------------------------------
    def ready(self) -> bool:
        """True when the server has this model (version) loaded and warmed up; False otherwise or unreachable."""
        try:
            return self._http.get(self._ready_path).status_code == 200
        except httpx.HTTPError:
            return False

    def model_info(self) -> dict[str, Any]:
        """This model's entry in GET /v1/models: name, version, arch, anatomy_hash, input_columns, output_columns
        (the muscle order of every result), v1_fields, sha256, ... (the served version, unless pinned)."""
        if self.version is not None and self._info is not None:
            return self._info
        listing = self._request("GET", "/v1/models").json()
        for entry in listing.get("models", []):
            if entry.get("name") == self.model:
                if self.version is not None and self.version not in entry.get("loaded_versions", []):
                    raise InferenceError(
                        f"model {self.model!r} has no loaded version {self.version} (loaded: "
                        f"{entry.get('loaded_versions')})",
                        404,
                        f"{self.base_url}/v1/models",
                    )
                info: dict[str, Any] = dict(entry)
                if self.version is not None:
                    info["version"] = self.version
                self._info = info
                return info
        served = ", ".join(str(m.get("name")) for m in listing.get("models", []))
        raise InferenceError(
            f"model {self.model!r} is not served at {self.base_url} (served: {served})",
            404,
            f"{self.base_url}/v1/models",
        )

    def infer(self, inputs: ArrayLike) -> np.ndarray:
        """Raw network inputs (B, n_in) or (n_in,) -> float32 outputs (B, 72) or (72,), via OIP v2 infer."""
        x = np.ascontiguousarray(np.asarray(inputs, dtype=np.float32))
        single = x.ndim == 1
        if single:
            x = x[None, :]
        if x.ndim != 2:
            raise ValueError(f"inputs must be (n_in,) or (batch, n_in), not shape {x.shape}")
        input_name, output_name = self._names()
        tensor: dict[str, Any] = {"name": input_name, "shape": list(x.shape), "datatype": "FP32"}
        request: dict[str, Any] = {"inputs": [tensor]}
        headers: dict[str, str] = {}
        if self.binary:
            raw = x.astype("<f4", copy=False).tobytes()
            tensor["parameters"] = {"binary_data_size": len(raw)}
            request["outputs"] = [{"name": output_name, "parameters": {"binary_data": True}}]
            header = json.dumps(request, separators=(",", ":")).encode()
            body = header + raw
            headers[HEADER_LENGTH] = str(len(header))
            headers["Content-Type"] = "application/octet-stream"
        else:
            tensor["data"] = x.ravel().tolist()
            body = json.dumps(request, separators=(",", ":")).encode()
            headers["Content-Type"] = "application/json"
        response = self._request("POST", self._infer_path, content=body, headers=headers)
        y = _decode_output(response)
        return y[0] if single else y

    def activations(self, gaze_error_deg: ArrayLike, activations: ArrayLike) -> np.ndarray:
        """72 activations (or (B, 72)) for the egocentric gaze error in degrees [2] (or [B, 2]) and the current
        activations [72] (or [B, 72]), via POST /v1/activations."""
        gaze = np.asarray(gaze_error_deg, dtype=np.float64)
        acts = np.asarray(activations, dtype=np.float64)
        body: dict[str, Any] = {"model": self.model, "gaze_error_deg": gaze.tolist(), "activations": acts.tolist()}
        if self.version is not None:
            body["version"] = self.version
        response = self._request(
            "POST", "/v1/activations", content=json.dumps(body).encode(), headers={"Content-Type": "application/json"}
        )
        return np.asarray(response.json()["activations"], dtype=np.float32)

    def close(self) -> None:
        self._http.close()

    def __enter__(self) -> InferenceClient:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


def _server_message(response: httpx.Response) -> str:
    try:
        body = response.json()
    except ValueError:
        return response.text[:500] or response.reason_phrase
    if isinstance(body, dict):
        return str(body.get("detail") or body.get("error") or body)
    return str(body)


def _decode_output(response: httpx.Response) -> np.ndarray:
    content = response.content
    length = response.headers.get(HEADER_LENGTH)
    header_len = int(length) if length is not None else len(content)
    try:
        result = json.loads(content[:header_len])
        (output,) = result["outputs"]
        shape = [int(d) for d in output["shape"]]
        size = output.get("parameters", {}).get("binary_data_size")
        if size is not None:
            raw = content[header_len : header_len + int(size)]
            y = np.frombuffer(raw, dtype="<f4").astype(np.float32).reshape(shape)
        else:
            y = np.asarray(output["data"], dtype=np.float32).reshape(shape)
    except (ValueError, KeyError, TypeError) as exc:
        raise InferenceError(
            f"unexpected inference response from {response.url}: {exc}", response.status_code, str(response.url)
        ) from exc
    return y
