"""The API's shapes for OpenAPI (/docs, /openapi.json). The hot routes parse their bodies by hand (see service.py);
these declare what they accept and return, precisely enough for Schemathesis to check the server against them."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from neckhead.inference.fields import KNOWN_FIELDS, TONE


def _field_schema(name: str) -> dict[str, Any]:
    spec = next(s for s in KNOWN_FIELDS if s.name == name)
    if spec.columns:
        width = len(spec.columns)
        items: dict[str, Any] = {
            "type": "array",
            "minItems": width,
            "maxItems": width,
            "prefixItems": [
                {"type": "number", "minimum": lo, "maximum": hi} for lo, hi in zip(spec.lo, spec.hi, strict=True)
            ],
            "items": False,
        }
    else:
        items = {
            "type": "array",
            "minItems": 1,
            "items": {"type": "number", "minimum": spec.lo[0], "maximum": spec.hi[0]},
        }
    one_number = [{"type": "number", "minimum": spec.lo[0], "maximum": spec.hi[0]}] if name == TONE else []
    norm = f", {spec.norm_text}" if spec.norm_text else ""
    return {
        "description": f"{spec.description} ({spec.units}{norm}); one state, or a batch of them",
        "anyOf": [*one_number, items, {"type": "array", "minItems": 1, "items": items}],
    }


ACTIVATIONS_REQUEST: dict[str, Any] = {
    "title": "ActivationsRequest",
    "description": "One state or a batch. The fields a model takes follow from its input columns (GET /v1/models: "
    "v1_fields): the SdA and mlp take gaze_error_deg + activations (72, in output muscle order), "
    "state takes gaze_error_deg + head_direction_deg + gravity_base, shallow takes target_forward; a model trained "
    "on a tone axis also takes an optional tone (0 relaxed .. 1 tense; 0 when left out).",
    "type": "object",
    "properties": {
        "model": {"type": "string", "description": "a served model name (default: the first one)"},
        "version": {"type": "integer", "minimum": 1, "description": "a loaded version (default: the one served)"},
        **{spec.name: _field_schema(spec.name) for spec in KNOWN_FIELDS},
    },
    "additionalProperties": False,
    "example": {"gaze_error_deg": [10.0, -5.0], "activations": [0.05] * 72},
}

_TENSOR_PARAMETERS: dict[str, Any] = {
    "type": "object",
    "properties": {
        "binary_data_size": {
            "type": "integer",
            "minimum": 0,
            "description": "binary extension: this input's bytes follow the JSON header",
        }
    },
}

INFER_REQUEST: dict[str, Any] = {
    "title": "InferRequest",
    "description": "Open Inference Protocol v2 inference request. With the binary tensor data extension the body is "
    "this JSON header (its length in the Inference-Header-Content-Length header) followed by each "
    "binary input's little-endian bytes.",
    "type": "object",
    "required": ["inputs"],
    "properties": {
        "id": {"type": "string", "description": "echoed in the response"},
        "parameters": {"type": "object", "properties": {"binary_data_output": {"type": "boolean"}}},
        "inputs": {
            "type": "array",
            "minItems": 1,
            "items": {
                "type": "object",
                "required": ["name", "shape", "datatype"],
                "properties": {
                    "name": {"type": "string", "description": "the model's input name (GET /v2/models/{name})"},
                    "shape": {
                        "type": "array",
                        "minItems": 2,
                        "maxItems": 2,
                        "description": "[batch, n_in]",
                        "items": {"type": "integer", "minimum": 1},
                    },
                    "datatype": {"type": "string", "enum": ["FP32"], "description": "every model here takes FP32"},
                    "parameters": _TENSOR_PARAMETERS,
                    "data": {"type": "array", "description": "row-major values, flat or nested by row"},
                },
            },
        },
        "outputs": {
            "type": "array",
            "items": {
                "type": "object",
                "required": ["name"],
                "properties": {
                    "name": {"type": "string"},
                    "parameters": {"type": "object", "properties": {"binary_data": {"type": "boolean"}}},
                },
            },
        },
    },
    "example": {
        "id": "42",
        "inputs": [{"name": "input", "datatype": "FP32", "shape": [1, 74], "data": [0.1, -0.05] + [0.05] * 72}],
    },
}

BINARY_BODY: dict[str, Any] = {
    "type": "string",
    "format": "binary",
    "description": "JSON header + raw tensor bytes (binary tensor data extension)",
}


class Problem(BaseModel):
    """RFC 9457 problem details (every /v1 error)."""

    model_config = ConfigDict(extra="allow")
    type: str = "about:blank"
    title: str
    status: int
    detail: str
    instance: str
    request_id: str | None = None


class OipErrorBody(BaseModel):
    """Every /v2 error: the Open Inference Protocol's error object."""

    error: str


class ActivationsResponse(BaseModel):
    model: str
    version: int | None = Field(description="registry version; null for a model loaded from a path")
    activations: list[float] | list[list[float]] = Field(description="72 per state, in output muscle order")
    muscles: list[str] | None = Field(None, description="the muscle of each activation (with ?muscles=true)")


class V1Field(BaseModel):
    name: str
    width: int
    units: str
    columns: list[int]
    description: str


class ModelInfo(BaseModel):
    model_config = ConfigDict(extra="allow")
    name: str
    version: int | None
    arch: str
    anatomy_hash: str
    platform: str
    sha256: str
    input_columns: list[str]
    output_columns: list[str]
    v1_fields: list[V1Field] | None
    loaded_versions: list[int | None]
    registry_versions: list[int]


class ModelsResponse(BaseModel):
    default: str | None
    ready: bool
    models: list[ModelInfo]


class PromoteRequest(BaseModel):
    model_config = ConfigDict(extra="forbid")
    version: int | None = Field(None, ge=1, description="the registry version to serve (default: the newest)")


class PromoteResponse(BaseModel):
    model: str
    version: int
    previous_version: int | None
    sha256: str
    loaded_utc: str


class ServerMetadata(BaseModel):
    name: str
    version: str
    extensions: list[str]


class Live(BaseModel):
    live: bool


class Ready(BaseModel):
    ready: bool


class ModelReady(BaseModel):
    name: str
    version: str
    ready: bool


class TensorMetadata(BaseModel):
    name: str
    datatype: str
    shape: list[int]


class ModelMetadata(BaseModel):
    name: str
    versions: list[str]
    platform: str
    inputs: list[TensorMetadata]
    outputs: list[TensorMetadata]


class OutputParameters(BaseModel):
    binary_data_size: int


class InferOutput(BaseModel):
    name: str
    datatype: str
    shape: list[int]
    data: list[float] | None = None
    parameters: OutputParameters | None = None


class InferResponse(BaseModel):
    model_name: str
    model_version: str
    id: str | None = None
    outputs: list[InferOutput]


DOC_MODELS: tuple[type[BaseModel], ...] = (
    Problem,
    OipErrorBody,
    ActivationsResponse,
    ModelsResponse,
    ModelInfo,
    PromoteRequest,
    PromoteResponse,
    ServerMetadata,
    Live,
    Ready,
    ModelReady,
    ModelMetadata,
    InferResponse,
)
