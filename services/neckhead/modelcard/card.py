"""The model card: `model.json` beside `model.onnx`, the contract between the trainer and whoever serves the model.

A card says what the network is (arch, preset), what it was trained on (anatomy hash, dataset), how to feed it and
read it (input/output names, shapes, dtypes, units and one name per column), how good it is (metrics), how it was
made (training) and which ONNX file it belongs to (sha256, size, opset). `MODEL_CARD_SCHEMA` (JSON Schema, draft
2020-12) fixes the structure; `validate_card` adds the checks a schema cannot express (one column name per feature,
names that agree with the ONNX export) and insists on strict JSON (no NaN, no numpy scalars).

Torch-free and MuJoCo-free: the inference service imports this module.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping, Sequence
from datetime import UTC, datetime
from pathlib import Path, PurePath
from typing import Any, Literal, TypedDict, cast

import numpy as np
from jsonschema import Draft202012Validator
from jsonschema.exceptions import best_match

from neckhead import __version__
from neckhead.atomic import write_bytes_atomic
from neckhead.errors import NeckheadError

FORMAT = "neckhead.model/1"
CARD_FILE = "model.json"
ONNX_FILE = "model.onnx"
ARCHS = ("sda", "shallow", "mlp", "state")

_HEX64: dict[str, Any] = {"type": "string", "pattern": "^[0-9a-f]{64}$"}
_TEXT: dict[str, Any] = {"type": "string", "minLength": 1}

MODEL_CARD_SCHEMA: dict[str, Any] = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "$id": "https://neckhead.invalid/schemas/model-card-1.json",
    "title": "neckhead model card (model.json)",
    "type": "object",
    "required": [
        "format",
        "neckhead_version",
        "name",
        "arch",
        "preset",
        "anatomy_hash",
        "dataset",
        "inputs",
        "outputs",
        "metrics",
        "training",
        "onnx",
        "created_utc",
    ],
    "properties": {
        "format": {"const": FORMAT},
        "neckhead_version": _TEXT,
        "name": {"type": "string", "minLength": 1, "maxLength": 128},
        "arch": {"enum": list(ARCHS)},
        "preset": _TEXT,
        "anatomy_hash": _HEX64,
        "dataset": {
            "type": "object",
            "required": ["id", "url", "grid", "n_samples"],
            "properties": {
                "id": _TEXT,
                "url": _TEXT,
                "grid": _TEXT,
                "n_samples": {"type": "integer", "minimum": 1},
            },
        },
        "inputs": {"type": "array", "minItems": 1, "items": {"$ref": "#/$defs/tensor"}},
        "outputs": {"type": "array", "minItems": 1, "items": {"$ref": "#/$defs/tensor"}},
        "metrics": {
            "type": "object",
            "additionalProperties": {"anyOf": [{"type": "number"}, {"type": "object"}]},
        },
        "training": {
            "type": "object",
            "required": ["config", "wall_s", "device", "epochs"],
            "properties": {
                "config": {"type": "object"},
                "wall_s": {"type": "number", "minimum": 0},
                "device": _TEXT,
                "epochs": {"type": "integer", "minimum": 0},
                "torch": _TEXT,
                "epochs_by_phase": {"type": "object", "additionalProperties": {"type": "integer", "minimum": 0}},
                "time_capped": {"type": "boolean"},
                "history": {"type": "array", "items": {"type": "object"}},
                # Closed-loop aggregation (neckhead.control.aggregate): one record per round, and its settings.
                "aggregation": {"type": "array", "items": {"$ref": "#/$defs/aggregation_round"}},
                "aggregation_settings": {"type": "object"},
            },
        },
        "onnx": {
            "type": "object",
            "required": ["sha256", "bytes", "opset"],
            "properties": {
                "sha256": _HEX64,
                "bytes": {"type": "integer", "minimum": 1},
                "opset": {"type": "integer", "minimum": 1},
                "input_name": _TEXT,
                "output_name": _TEXT,
                "n_inputs": {"type": "integer", "minimum": 1},
                "n_outputs": {"type": "integer", "minimum": 1},
                "max_abs_diff": {"type": "number", "minimum": 0},
                "checked_rows": {"type": "integer", "minimum": 1},
            },
        },
        "created_utc": {"type": "string", "pattern": r"^\d{4}-\d{2}-\d{2}T\d{2}:\d{2}:\d{2}(\.\d+)?Z$"},
    },
    "$defs": {
        "tensor": {
            "type": "object",
            "required": ["name", "shape", "dtype", "units", "columns"],
            "properties": {
                "name": _TEXT,
                # (batch, features...): the batch dimension is dynamic (null), the others fixed.
                "shape": {
                    "type": "array",
                    "minItems": 2,
                    "prefixItems": [{"type": "null"}],
                    "items": {"type": "integer", "minimum": 1},
                },
                "dtype": {"enum": ["float32"]},
                "units": _TEXT,
                # One name per entry of the last axis (feature names; muscle names for activations).
                "columns": {"type": "array", "items": _TEXT, "uniqueItems": True},
            },
        },
        "aggregation_round": {
            "type": "object",
            "required": [
                "round",
                "parent",
                "new_states",
                "total_states",
                "rollouts",
                "rollout_head_error_rms_deg_mean",
                "rollouts_collapsed",
                "states_mse",
                "test_rmse",
                "rollout_s",
                "finetune_s",
            ],
            "properties": {
                "round": {"type": "integer", "minimum": 1},
                "parent": _TEXT,
                "new_states": {"type": "integer", "minimum": 0},
                "total_states": {"type": "integer", "minimum": 0},
                "rollouts": {"type": "array", "items": {"type": "object"}},
                "rollout_head_error_rms_deg_mean": {"type": ["number", "null"]},
                "rollouts_collapsed": {"type": "integer", "minimum": 0},
                # MSE on the states the round fine-tuned on (all rounds' training states so far).
                "states_mse": {"type": "number", "minimum": 0},
                "test_rmse": {"type": "number", "minimum": 0},
                "rollout_s": {"type": "number", "minimum": 0},
                "finetune_s": {"type": "number", "minimum": 0},
                # Held out (cards from before held-out states lack these): the states of this round's held-out
                # rollouts, never trained on, and the fine-tuned model's MSE on them (null when none were held out).
                "heldout_states": {"type": "integer", "minimum": 0},
                "heldout_states_mse": {"type": ["number", "null"], "minimum": 0},
                "heldout_rollouts": {"type": "array", "items": {"type": "object"}},
            },
        },
    },
}


# The card as Python types, mirroring MODEL_CARD_SCHEMA key for key (tests/unit/modelcard/test_modelcard_types.py
# checks that they agree, nested objects included). A required key of the schema is a key of the TypedDict's
# required base; an optional one is declared in its `total=False` subclass (the NotRequired of PEP 655, spelled
# this way because Python 3.11's TypedDict cannot see NotRequired[...] under `from __future__ import annotations`).
# The schema does not forbid extra keys, and a card keeps what it was built with: these types are for reading and
# building, the bytes on disk are `dumps` of the same dict.


class TensorSpec(TypedDict):
    """One input or output tensor: `shape` is (None, features...), one column name per feature."""

    name: str
    shape: list[int | None]
    dtype: Literal["float32"]
    units: str
    columns: list[str]


class DatasetRef(TypedDict):
    id: str
    url: str
    grid: str
    n_samples: int


class _AggregationRoundRequired(TypedDict):
    round: int
    parent: str
    new_states: int
    total_states: int
    rollouts: list[dict[str, Any]]
    rollout_head_error_rms_deg_mean: float | None
    rollouts_collapsed: int
    states_mse: float
    test_rmse: float
    rollout_s: float
    finetune_s: float


class AggregationRound(_AggregationRoundRequired, total=False):
    """One closed-loop aggregation round (`training.aggregation[i]`); held-out figures since held-out states."""

    heldout_states: int
    heldout_states_mse: float | None
    heldout_rollouts: list[dict[str, Any]]


class _TrainingRequired(TypedDict):
    config: dict[str, Any]
    wall_s: float
    device: str
    epochs: int


class TrainingInfo(_TrainingRequired, total=False):
    torch: str
    epochs_by_phase: dict[str, int]
    time_capped: bool
    history: list[dict[str, Any]]
    aggregation: list[AggregationRound]
    aggregation_settings: dict[str, Any]


class _OnnxRequired(TypedDict):
    sha256: str
    bytes: int
    opset: int


class OnnxInfo(_OnnxRequired, total=False):
    """What `neckhead.trainer.export.export_onnx` returns."""

    input_name: str
    output_name: str
    n_inputs: int
    n_outputs: int
    max_abs_diff: float
    checked_rows: int


class ModelCard(TypedDict):
    """A model card (model.json), every key required."""

    format: str
    neckhead_version: str
    name: str
    arch: str
    preset: str
    anatomy_hash: str
    dataset: DatasetRef
    inputs: list[TensorSpec]
    outputs: list[TensorSpec]
    metrics: dict[str, Any]
    training: TrainingInfo
    onnx: OnnxInfo
    created_utc: str


_VALIDATOR = Draft202012Validator(MODEL_CARD_SCHEMA)


class ModelCardError(NeckheadError, ValueError):
    """A model card that is missing, malformed, invalid, or does not belong to the ONNX file beside it."""


def _path_str(path: Sequence[str | int]) -> str:
    out = "$"
    for part in path:
        out += f"[{part}]" if isinstance(part, int) else f".{part}"
    return out


def _plain(obj: Any, path: tuple[str | int, ...] = ()) -> Any:
    """`obj` as plain JSON values: numpy scalars/arrays, tuples and paths converted; anything else refused."""
    if obj is None or isinstance(obj, bool | int | str):
        return obj
    if isinstance(obj, float):
        return obj
    if isinstance(obj, np.generic):
        return _plain(obj.item(), path)
    if isinstance(obj, np.ndarray):
        return _plain(obj.tolist(), path)
    if isinstance(obj, PurePath):
        return str(obj)
    if isinstance(obj, Mapping):
        out: dict[str, Any] = {}
        for key, value in obj.items():
            if not isinstance(key, str):
                raise ModelCardError(f"model card invalid at {_path_str(path)}: key {key!r} is not a string")
            out[key] = _plain(value, (*path, key))
        return out
    if isinstance(obj, list | tuple):
        return [_plain(value, (*path, i)) for i, value in enumerate(obj)]
    raise ModelCardError(f"model card invalid at {_path_str(path)}: {type(obj).__name__} is not a JSON value")


def _check_strict_json(obj: Any, path: tuple[str | int, ...] = ()) -> None:
    """Only dict/list/str/int/float/bool/None, string keys, finite numbers: what every JSON reader accepts."""
    if obj is None or isinstance(obj, bool | int | str):
        return
    if isinstance(obj, float):
        if not math.isfinite(obj):
            raise ModelCardError(f"model card invalid at {_path_str(path)}: {obj} is not a finite number")
        return
    if isinstance(obj, dict):
        for key, value in obj.items():
            if not isinstance(key, str):
                raise ModelCardError(f"model card invalid at {_path_str(path)}: key {key!r} is not a string")
            _check_strict_json(value, (*path, key))
        return
    if isinstance(obj, list):
        for i, value in enumerate(obj):
            _check_strict_json(value, (*path, i))
        return
    raise ModelCardError(
        f"model card invalid at {_path_str(path)}: {type(obj).__name__} is not a JSON value "
        "(build the card with build_card, which converts numpy values)"
    )


def _check_tensors(card: dict[str, Any]) -> None:
    seen: set[str] = set()
    for side in ("inputs", "outputs"):
        for i, tensor in enumerate(card[side]):
            where = _path_str((side, i))
            if tensor["name"] in seen:
                raise ModelCardError(f"model card invalid at {where}.name: {tensor['name']!r} is used twice")
            seen.add(tensor["name"])
            if len(tensor["columns"]) != tensor["shape"][-1]:
                raise ModelCardError(
                    f"model card invalid at {where}.columns: {len(tensor['columns'])} names for "
                    f"a last dimension of {tensor['shape'][-1]}"
                )
    onnx = card["onnx"]
    for side, name_key, n_key in (("inputs", "input_name", "n_inputs"), ("outputs", "output_name", "n_outputs")):
        if name_key not in onnx:
            continue
        match = [t for t in card[side] if t["name"] == onnx[name_key]]
        if not match:
            names = [t["name"] for t in card[side]]
            raise ModelCardError(
                f"model card invalid at $.onnx.{name_key}: the ONNX graph's {onnx[name_key]!r} "
                f"is not among the card's {side} {names}"
            )
        if n_key in onnx and match[0]["shape"][-1] != onnx[n_key]:
            raise ModelCardError(
                f"model card invalid at $.onnx.{n_key}: the ONNX graph has {onnx[n_key]} features, "
                f"the card's {side} {onnx[name_key]!r} has shape {match[0]['shape']}"
            )


def validate_card(card: Any) -> None:
    """Raise ModelCardError (with the JSON path and the reason) unless `card` is a valid, strict-JSON model card."""
    if not isinstance(card, dict):
        raise ModelCardError(f"model card invalid at $: a JSON object is needed, not {type(card).__name__}")
    error = best_match(_VALIDATOR.iter_errors(card))
    if error is not None:
        raise ModelCardError(f"model card invalid at {error.json_path}: {error.message}")
    _check_strict_json(card)
    _check_tensors(card)


def utc_now() -> str:
    return datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%SZ")


def build_card(
    *,
    name: str,
    arch: str,
    preset: str,
    anatomy_hash: str,
    dataset: Mapping[str, Any],
    inputs: Sequence[Mapping[str, Any]],
    outputs: Sequence[Mapping[str, Any]],
    metrics: Mapping[str, Any],
    training: Mapping[str, Any],
    onnx: Mapping[str, Any],
    created_utc: str | None = None,
) -> ModelCard:
    """A validated model card. numpy scalars/arrays, tuples and paths are converted to plain JSON values.

    `onnx` is what `neckhead.trainer.export.export_onnx` returned (sha256, bytes, opset, names, sizes, ...): all of
    it is kept, and its input/output names and sizes must agree with `inputs`/`outputs`.
    """
    card: dict[str, Any] = _plain(
        {
            "format": FORMAT,
            "neckhead_version": __version__,
            "name": name,
            "arch": arch,
            "preset": preset,
            "anatomy_hash": anatomy_hash,
            "dataset": dict(dataset),
            "inputs": [dict(t) for t in inputs],
            "outputs": [dict(t) for t in outputs],
            "metrics": dict(metrics),
            "training": dict(training),
            "onnx": dict(onnx),
            "created_utc": created_utc if created_utc is not None else utc_now(),
        }
    )
    return as_card(card)


def as_card(obj: Any) -> ModelCard:
    """`obj` as a ModelCard once `validate_card` accepts it (ModelCardError otherwise); the same object."""
    validate_card(obj)
    return cast(ModelCard, obj)


def dumps(card: ModelCard | Mapping[str, Any]) -> bytes:
    """The card's canonical bytes: sorted keys, indent 2, strict JSON, a final newline."""
    return (json.dumps(card, indent=2, sort_keys=True, allow_nan=False, ensure_ascii=False) + "\n").encode()


def card_to_json(card: ModelCard) -> bytes:
    """The validated card as its canonical bytes (what model.json holds; see `dumps`)."""
    validate_card(card)
    return dumps(card)


def card_from_json(data: bytes | str) -> ModelCard:
    """The validated card in `data` (model.json's bytes); ModelCardError if it is not JSON or not a valid card."""
    try:
        obj = json.loads(data)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ModelCardError(f"not valid JSON: {exc}") from exc
    return as_card(obj)


def write_card(card: ModelCard, path: Path) -> None:
    """Validate `card` and write it to `path` atomically (see `dumps` for the layout)."""
    write_bytes_atomic(Path(path), card_to_json(card), make_parents=True)


def read_card(path: Path) -> ModelCard:
    """The validated card at `path`; ModelCardError if it is missing, not JSON, or invalid."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError as exc:
        raise ModelCardError(f"no model card at {path}") from exc
    try:
        card = json.loads(raw)
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ModelCardError(f"{path} is not valid JSON: {exc}") from exc
    try:
        return as_card(card)
    except ModelCardError as exc:
        raise ModelCardError(f"{path}: {exc}") from exc


def sha256_file(path: Path, chunk: int = 1 << 20) -> str:
    digest = hashlib.sha256()
    with Path(path).open("rb") as fh:
        while block := fh.read(chunk):
            digest.update(block)
    return digest.hexdigest()


def verify_onnx(card: Mapping[str, Any], onnx_path: Path) -> None:
    """Raise ModelCardError unless the file at `onnx_path` is the one the card describes (its sha256)."""
    onnx_path = Path(onnx_path)
    try:
        expected = card["onnx"]["sha256"]
    except (KeyError, TypeError) as exc:
        raise ModelCardError("model card invalid at $.onnx.sha256: missing") from exc
    try:
        actual = sha256_file(onnx_path)
    except FileNotFoundError as exc:
        raise ModelCardError(f"no ONNX file at {onnx_path}") from exc
    if actual != expected:
        raise ModelCardError(
            f"{onnx_path}: sha256 {actual} does not match the model card's {expected} "
            "(the file was modified, or the card belongs to another export)"
        )
