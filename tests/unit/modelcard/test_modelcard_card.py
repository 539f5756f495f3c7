"""The model card (model.json): building, the schema's refusals, strict JSON, write/read round trip, verify_onnx."""

from __future__ import annotations

import copy
import hashlib
import json
import subprocess
import sys
from pathlib import Path
from typing import Any, cast

import numpy as np
import onnx
import pytest
from jsonschema import Draft202012Validator
from onnx import TensorProto, helper

from neckhead import __version__
from neckhead.modelcard import (
    FORMAT,
    MODEL_CARD_SCHEMA,
    ModelCard,
    ModelCardError,
    build_card,
    read_card,
    sha256_file,
    validate_card,
    verify_onnx,
    write_card,
)

N_IN, N_OUT = 74, 72
ANATOMY_HASH = hashlib.sha256(b"neckhead anatomy").hexdigest()


def write_onnx(path: Path, n_in: int = N_IN, n_out: int = N_OUT) -> bytes:
    """A real (tiny) ONNX network: sigmoid of a slice of the input; (None, n_in) -> (None, n_out)."""
    graph = helper.make_graph(
        [
            helper.make_node("Slice", ["input", "starts", "ends", "axes"], ["sliced"]),
            helper.make_node("Sigmoid", ["sliced"], ["activations"]),
        ],
        "tiny",
        [helper.make_tensor_value_info("input", TensorProto.FLOAT, ["batch", n_in])],
        [helper.make_tensor_value_info("activations", TensorProto.FLOAT, ["batch", n_out])],
        initializer=[
            helper.make_tensor("starts", TensorProto.INT64, [1], [0]),
            helper.make_tensor("ends", TensorProto.INT64, [1], [n_out]),
            helper.make_tensor("axes", TensorProto.INT64, [1], [1]),
        ],
    )
    data = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 20)], ir_version=10).SerializeToString()
    onnx.checker.check_model(onnx.load_model_from_string(data))
    path.write_bytes(data)
    return data


def onnx_summary(data: bytes) -> dict[str, Any]:
    return {
        "opset": 20,
        "bytes": len(data),
        "sha256": hashlib.sha256(data).hexdigest(),
        "max_abs_diff": 1.2e-7,
        "checked_rows": 23,
        "input_name": "input",
        "output_name": "activations",
        "n_inputs": N_IN,
        "n_outputs": N_OUT,
    }


def card_kwargs(data: bytes) -> dict[str, Any]:
    return {
        "name": "sda-paper",
        "arch": "sda",
        "preset": "paper",
        "anatomy_hash": ANATOMY_HASH,
        "dataset": {"id": "0123456789abcdef", "url": "file:///data/small", "grid": "small", "n_samples": 4096},
        "inputs": [
            {
                "name": "input",
                "shape": [None, N_IN],
                "dtype": "float32",
                "units": "mixed (see columns)",
                "columns": [f"feature_{i}" for i in range(N_IN)],
            }
        ],
        "outputs": [
            {
                "name": "activations",
                "shape": [None, N_OUT],
                "dtype": "float32",
                "units": "activation (0..1)",
                "columns": [f"muscle_{i}" for i in range(N_OUT)],
            }
        ],
        "metrics": {"val_mse": 1.5e-4, "head_error_deg": {"rms": 0.8, "p95": 1.9, "max": 3.2}},
        "training": {"config": {"lr": 1e-3, "layers": [400, 300]}, "wall_s": 12.5, "device": "cpu", "epochs": 30},
        "onnx": onnx_summary(data),
        "created_utc": "2026-01-02T03:04:05Z",
    }


@pytest.fixture
def onnx_file(tmp_path: Path) -> tuple[Path, bytes]:
    path = tmp_path / "model.onnx"
    return path, write_onnx(path)


@pytest.fixture
def card(onnx_file: tuple[Path, bytes]) -> dict[str, Any]:
    """A valid card as the plain dict it is in JSON, for a test to damage."""
    return dict(build_card(**card_kwargs(onnx_file[1])))


def as_card(data: dict[str, Any]) -> ModelCard:
    """The test's card as write_card's type: valid, or damaged on purpose (write_card validates it at run time)."""
    return cast(ModelCard, data)


def test_modelcard_imports_neither_torch_nor_mujoco_nor_onnxruntime() -> None:
    probe = (
        "import sys, neckhead.modelcard; "
        "print(sorted(m for m in ('torch', 'mujoco', 'onnxruntime', 'onnxscript') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", probe], check=True, capture_output=True, text=True).stdout
    assert out.strip() == "[]"


def test_schema_is_a_valid_draft_2020_12_schema() -> None:
    Draft202012Validator.check_schema(MODEL_CARD_SCHEMA)
    assert MODEL_CARD_SCHEMA["$schema"] == "https://json-schema.org/draft/2020-12/schema"


def test_build_card_stamps_format_and_package_version_and_keeps_the_export_summary(
    card: dict[str, Any], onnx_file: tuple[Path, bytes]
) -> None:
    assert card["format"] == FORMAT == "neckhead.model/1"
    assert card["neckhead_version"] == __version__
    assert card["onnx"] == onnx_summary(onnx_file[1])
    assert card["inputs"][0]["shape"] == [None, N_IN]


def test_build_card_defaults_created_utc_to_now_in_iso_utc(onnx_file: tuple[Path, bytes]) -> None:
    kwargs = card_kwargs(onnx_file[1])
    del kwargs["created_utc"]
    created = build_card(**kwargs)["created_utc"]
    assert len(created) == 20 and created.endswith("Z") and created[10] == "T"
    assert created[:2] == "20"


def test_build_card_converts_numpy_values_and_tuples_to_plain_json(onnx_file: tuple[Path, bytes]) -> None:
    kwargs = card_kwargs(onnx_file[1])
    kwargs["metrics"] = {"val_mse": np.float32(0.25), "per_layer": {"rms": np.array([0.5, 1.0])}}
    kwargs["inputs"][0]["shape"] = (None, np.int64(N_IN))
    kwargs["training"]["epochs"] = np.int32(7)
    kwargs["training"]["config"]["data"] = Path("/data/small")
    built = build_card(**kwargs)
    assert type(built["metrics"]["val_mse"]) is float and built["metrics"]["val_mse"] == 0.25
    assert built["metrics"]["per_layer"]["rms"] == [0.5, 1.0]
    assert built["inputs"][0]["shape"] == [None, N_IN] and type(built["inputs"][0]["shape"][1]) is int
    assert built["training"]["epochs"] == 7 and built["training"]["config"]["data"] == "/data/small"
    json.dumps(built, allow_nan=False)


def test_card_round_trips_through_write_and_read(card: dict[str, Any], tmp_path: Path) -> None:
    path = tmp_path / "run" / "model.json"
    write_card(as_card(card), path)
    assert read_card(path) == card


def test_written_card_is_sorted_indented_json_with_stable_bytes(card: dict[str, Any], tmp_path: Path) -> None:
    out = tmp_path / "cards"
    first, second = out / "a.json", out / "b.json"
    write_card(as_card(card), first)
    shuffled = dict(reversed(list(card.items())))
    write_card(as_card(shuffled), second)
    text = first.read_text()
    assert first.read_bytes() == second.read_bytes()
    assert text.endswith("}\n") and '\n  "anatomy_hash": ' in text
    keys = list(json.loads(text))
    assert keys == sorted(keys)
    assert sorted(p.name for p in out.iterdir()) == ["a.json", "b.json"]  # no temporary files left


@pytest.mark.parametrize("field", [r for r in MODEL_CARD_SCHEMA["required"]])
def test_schema_rejects_a_card_missing_a_required_field(card: dict[str, Any], field: str) -> None:
    del card[field]
    with pytest.raises(ModelCardError, match=f"'{field}' is a required property"):
        validate_card(card)


@pytest.mark.parametrize(
    ("section", "field"),
    [("dataset", "id"), ("dataset", "n_samples"), ("training", "wall_s"), ("onnx", "sha256"), ("onnx", "opset")],
)
def test_schema_rejects_a_card_missing_a_nested_field(card: dict[str, Any], section: str, field: str) -> None:
    del card[section][field]
    with pytest.raises(ModelCardError, match=rf"at \$\.{section}: '{field}' is a required property"):
        validate_card(card)


@pytest.mark.parametrize("bad", ["abc123", ANATOMY_HASH.upper(), ANATOMY_HASH[:-1] + "g", ANATOMY_HASH + "0", 42])
def test_schema_rejects_an_anatomy_hash_that_is_not_64_lowercase_hex(card: dict[str, Any], bad: Any) -> None:
    card["anatomy_hash"] = bad
    with pytest.raises(ModelCardError, match=r"at \$\.anatomy_hash"):
        validate_card(card)


def test_schema_rejects_a_bad_onnx_sha256(card: dict[str, Any]) -> None:
    card["onnx"]["sha256"] = "not-a-hash"
    with pytest.raises(ModelCardError, match=r"at \$\.onnx\.sha256"):
        validate_card(card)


@pytest.mark.parametrize("arch", ["transformer", "SDA", "", None])
def test_schema_rejects_an_unknown_arch(card: dict[str, Any], arch: Any) -> None:
    card["arch"] = arch
    with pytest.raises(ModelCardError, match=r"at \$\.arch: .* is not one of \['sda', 'shallow', 'mlp', 'state'\]"):
        validate_card(card)


@pytest.mark.parametrize("arch", ["sda", "shallow", "mlp", "state"])
def test_schema_accepts_every_documented_arch(card: dict[str, Any], arch: str) -> None:
    card["arch"] = arch
    validate_card(card)


@pytest.mark.parametrize("side", ["inputs", "outputs"])
def test_schema_rejects_a_fixed_batch_dimension(card: dict[str, Any], side: str) -> None:
    card[side][0]["shape"] = [1, card[side][0]["shape"][1]]
    with pytest.raises(ModelCardError, match=rf"at \$\.{side}\[0\]\.shape\[0\]: 1 is not of type 'null'"):
        validate_card(card)


def test_schema_rejects_a_shape_without_feature_dimension(card: dict[str, Any]) -> None:
    card["inputs"][0]["shape"] = [None]
    with pytest.raises(ModelCardError, match=r"at \$\.inputs\[0\]\.shape"):
        validate_card(card)


def test_schema_rejects_a_dtype_other_than_float32(card: dict[str, Any]) -> None:
    card["outputs"][0]["dtype"] = "float64"
    with pytest.raises(ModelCardError, match=r"at \$\.outputs\[0\]\.dtype"):
        validate_card(card)


def test_schema_rejects_a_metric_that_is_neither_number_nor_object(card: dict[str, Any]) -> None:
    card["metrics"]["val_mse"] = "low"
    with pytest.raises(ModelCardError, match=r"at \$\.metrics\.val_mse"):
        validate_card(card)


def test_schema_rejects_another_format(card: dict[str, Any]) -> None:
    card["format"] = "neckhead.model/2"
    with pytest.raises(ModelCardError, match=r"at \$\.format"):
        validate_card(card)


def test_validate_rejects_a_column_count_that_differs_from_the_last_dimension(card: dict[str, Any]) -> None:
    card["outputs"][0]["columns"] = card["outputs"][0]["columns"][:-1]
    with pytest.raises(ModelCardError, match=r"at \$\.outputs\[0\]\.columns: 71 names for a last dimension of 72"):
        validate_card(card)


def test_validate_rejects_duplicate_column_names(card: dict[str, Any]) -> None:
    card["outputs"][0]["columns"][1] = card["outputs"][0]["columns"][0]
    with pytest.raises(ModelCardError, match=r"at \$\.outputs\[0\]\.columns"):
        validate_card(card)


def test_validate_rejects_an_onnx_output_name_the_card_does_not_list(card: dict[str, Any]) -> None:
    card["onnx"]["output_name"] = "y"
    with pytest.raises(ModelCardError, match=r"at \$\.onnx\.output_name: .*'y'"):
        validate_card(card)


def test_validate_rejects_an_onnx_input_size_that_differs_from_the_card(card: dict[str, Any]) -> None:
    card["onnx"]["n_inputs"] = N_IN + 1
    with pytest.raises(ModelCardError, match=r"at \$\.onnx\.n_inputs"):
        validate_card(card)


@pytest.mark.parametrize("value", [float("nan"), float("inf")])
def test_validate_rejects_non_finite_numbers_which_strict_json_cannot_hold(card: dict[str, Any], value: float) -> None:
    card["metrics"]["head_error_deg"]["max"] = value
    with pytest.raises(ModelCardError, match=r"at \$\.metrics\.head_error_deg\.max: .* not a finite number"):
        validate_card(card)


def test_validate_rejects_numpy_scalars_left_in_a_card(card: dict[str, Any]) -> None:
    card["metrics"]["val_mse"] = np.float32(0.5)
    with pytest.raises(ModelCardError, match=r"at \$\.metrics\.val_mse: float32 is not a JSON value"):
        validate_card(card)


def test_write_card_refuses_an_invalid_card_and_writes_nothing(card: dict[str, Any], tmp_path: Path) -> None:
    card["arch"] = "transformer"
    out = tmp_path / "run"
    out.mkdir()
    with pytest.raises(ModelCardError):
        write_card(as_card(card), out / "model.json")
    assert list(out.iterdir()) == []


def test_read_card_rejects_a_file_that_is_not_json(tmp_path: Path) -> None:
    path = tmp_path / "model.json"
    path.write_text("{not json")
    with pytest.raises(ModelCardError, match="not valid JSON"):
        read_card(path)


def test_read_card_rejects_a_valid_json_file_that_is_not_a_valid_card(card: dict[str, Any], tmp_path: Path) -> None:
    broken = copy.deepcopy(card)
    broken["inputs"][0]["shape"][0] = 74
    path = tmp_path / "model.json"
    path.write_text(json.dumps(broken))
    with pytest.raises(ModelCardError, match=r"model\.json: model card invalid at \$\.inputs\[0\]\.shape\[0\]"):
        read_card(path)


def test_read_card_names_a_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ModelCardError, match="no model card at"):
        read_card(tmp_path / "model.json")


def test_verify_onnx_accepts_the_file_the_card_describes(card: dict[str, Any], onnx_file: tuple[Path, bytes]) -> None:
    verify_onnx(card, onnx_file[0])
    assert sha256_file(onnx_file[0]) == card["onnx"]["sha256"]


def test_verify_onnx_detects_a_modified_file(card: dict[str, Any], onnx_file: tuple[Path, bytes]) -> None:
    path, data = onnx_file
    tampered = bytearray(data)
    tampered[-1] ^= 0x01
    path.write_bytes(bytes(tampered))
    with pytest.raises(ModelCardError, match="does not match the model card's"):
        verify_onnx(card, path)


def test_verify_onnx_detects_another_valid_network(card: dict[str, Any], tmp_path: Path) -> None:
    other = tmp_path / "other.onnx"
    write_onnx(other, n_out=N_OUT - 1)
    with pytest.raises(ModelCardError, match="does not match"):
        verify_onnx(card, other)


def test_verify_onnx_names_a_missing_file(card: dict[str, Any], tmp_path: Path) -> None:
    with pytest.raises(ModelCardError, match="no ONNX file at"):
        verify_onnx(card, tmp_path / "absent.onnx")
