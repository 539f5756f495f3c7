"""The typed model card (ModelCard and its parts) mirrors MODEL_CARD_SCHEMA key for key, nested objects included."""

from __future__ import annotations

import types
import typing
from pathlib import Path
from typing import Any, get_args, get_origin, get_type_hints, is_typeddict

import pytest

from neckhead.modelcard import card as card_module
from neckhead.modelcard.card import (
    MODEL_CARD_SCHEMA,
    AggregationRound,
    ModelCard,
    ModelCardError,
    build_card,
    card_from_json,
    card_to_json,
    dumps,
    read_card,
    write_card,
)


def _resolve(node: dict[str, Any]) -> dict[str, Any]:
    ref = node.get("$ref")
    if ref is None:
        return node
    assert ref.startswith("#/$defs/")
    resolved: dict[str, Any] = MODEL_CARD_SCHEMA["$defs"][ref.removeprefix("#/$defs/")]
    return resolved


def _typeddict_in(hint: Any) -> tuple[type | None, bool]:
    """(the TypedDict inside `hint`, whether it is the item type of a list)."""
    if is_typeddict(hint):
        return hint, False
    if get_origin(hint) is list and get_args(hint) and is_typeddict(get_args(hint)[0]):
        return get_args(hint)[0], True
    return None, False


def _compare(td: Any, node: dict[str, Any], where: str, seen: list[str]) -> None:
    node = _resolve(node)
    seen.append(where)
    assert set(td.__required_keys__) == set(node.get("required", [])), f"{where}: required keys differ"
    assert set(get_type_hints(td)) == set(node.get("properties", {})), f"{where}: keys differ from the properties"
    hints = get_type_hints(td)
    for key, hint in hints.items():
        prop = _resolve(node["properties"][key])
        inner, is_list = _typeddict_in(hint)
        if inner is None:
            assert prop.get("type") != "object" or "properties" not in prop, (
                f"{where}.{key}: the schema describes an object the type leaves untyped"
            )
            continue
        _compare(inner, prop["items"] if is_list else prop, f"{where}.{key}{'[]' if is_list else ''}", seen)


def test_typed_card_keys_equal_the_schema_recursively() -> None:
    seen: list[str] = []
    _compare(ModelCard, MODEL_CARD_SCHEMA, "$", seen)
    assert {"$", "$.dataset", "$.inputs[]", "$.outputs[]", "$.training", "$.training.aggregation[]", "$.onnx"} <= set(
        seen
    )


def test_every_schema_object_with_properties_has_a_typed_dict() -> None:
    """No nested object of the schema is left to a plain dict (the walk above would not see it)."""
    typed = {name for name, obj in vars(card_module).items() if is_typeddict(obj)}
    assert {"ModelCard", "TensorSpec", "DatasetRef", "TrainingInfo", "OnnxInfo", "AggregationRound"} <= typed


def test_optional_keys_are_not_required() -> None:
    assert "heldout_states_mse" in AggregationRound.__optional_keys__
    assert "aggregation" in get_type_hints(ModelCard)["training"].__optional_keys__
    assert not ModelCard.__optional_keys__


def _card() -> ModelCard:
    n_in, n_out = 3, 2
    return build_card(
        name="tiny",
        arch="shallow",
        preset="fast",
        anatomy_hash="a" * 64,
        dataset={"id": "0123456789abcdef", "url": "file:///data/tiny", "grid": "tiny", "n_samples": 10},
        inputs=[
            {
                "name": "input",
                "shape": [None, n_in],
                "dtype": "float32",
                "units": "unit vector",
                "columns": ["x", "y", "z"],
            }
        ],
        outputs=[
            {
                "name": "activations",
                "shape": [None, n_out],
                "dtype": "float32",
                "units": "activation (0..1)",
                "columns": ["m0", "m1"],
            }
        ],
        metrics={"test_rmse": 0.1, "head_error_deg": {"rms": 0.8}},
        training={
            "config": {"lr": 1e-3},
            "wall_s": 1.5,
            "device": "cpu",
            "epochs": 3,
            "torch": "2.x",
            "epochs_by_phase": {"finetune": 3},
            "time_capped": False,
            "history": [{"phase": "finetune"}],
        },
        onnx={
            "sha256": "b" * 64,
            "bytes": 100,
            "opset": 20,
            "input_name": "input",
            "output_name": "activations",
            "n_inputs": n_in,
            "n_outputs": n_out,
            "max_abs_diff": 1e-7,
            "checked_rows": 12,
        },
        created_utc="2026-01-02T03:04:05Z",
    )


def test_card_json_round_trip_keeps_the_bytes(tmp_path: Path) -> None:
    """ModelCard -> bytes -> ModelCard -> bytes is the identity, and write_card writes exactly those bytes."""
    card = _card()
    raw = card_to_json(card)
    assert card_from_json(raw) == card
    assert card_to_json(card_from_json(raw)) == raw == dumps(card)
    write_card(card, tmp_path / "model.json")
    assert (tmp_path / "model.json").read_bytes() == raw
    assert read_card(tmp_path / "model.json") == card


def test_card_from_json_refuses_what_is_not_a_card() -> None:
    with pytest.raises(ModelCardError, match="not valid JSON"):
        card_from_json(b"{broken")
    with pytest.raises(ModelCardError, match="required"):
        card_from_json(b"{}")


def test_a_card_from_before_held_out_states_still_loads() -> None:
    card = _card()
    old_round = {
        "round": 1,
        "parent": "/runs/r",
        "new_states": 10,
        "total_states": 10,
        "rollouts": [],
        "rollout_head_error_rms_deg_mean": None,
        "rollouts_collapsed": 0,
        "states_mse": 1e-3,
        "test_rmse": 0.01,
        "rollout_s": 1.0,
        "finetune_s": 2.0,
    }
    card["training"]["aggregation"] = [typing.cast(AggregationRound, old_round)]
    card["training"]["aggregation_settings"] = {"rounds": 1}
    assert card_from_json(card_to_json(card))["training"]["aggregation"][0]["states_mse"] == 1e-3
    card["training"]["aggregation"][0]["heldout_states_mse"] = -1.0
    with pytest.raises(ModelCardError, match="heldout_states_mse"):
        card_to_json(card)


def test_unions_are_not_mistaken_for_typed_dicts() -> None:
    # a guard for _typeddict_in: X | None hints are plain values, never nested objects
    assert _typeddict_in(int | None) == (None, False)
    assert isinstance(int | None, types.UnionType)
