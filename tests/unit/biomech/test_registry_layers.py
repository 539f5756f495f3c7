"""Muscle layers from the registry: neck6d's entry names a layer for each of its muscles, checked on load."""

from __future__ import annotations

from pathlib import Path

import pytest

from neckhead.biomech import names
from neckhead.biomech.model import ModelError, NeckModel, load_mjcf
from neckhead.biomech.registry import (
    NECK6D_BASE_BODY,
    NECK6D_HEAD_BODY,
    NECK6D_LAYERS,
    REGISTRY,
    both_sides,
    check_layers,
    layer_counts,
    muscle_layers,
    neck6d_path,
)


def test_every_neck6d_muscle_in_the_shared_file_maps_to_exactly_one_layer(neck6d: NeckModel) -> None:
    layers = check_layers(neck6d, NECK6D_LAYERS)
    assert list(layers) == list(neck6d.muscle_names)
    assert set(layers.values()) == set(names.LAYERS)


def test_neck6d_layer_counts_are_its_anatomical_grouping(neck6d: NeckModel) -> None:
    assert layer_counts(neck6d) == {"superficial": 28, "intermediate": 30, "deep": 14}


def test_neck6d_layers_are_left_right_symmetric(neck6d: NeckModel) -> None:
    layers = check_layers(neck6d, NECK6D_LAYERS)
    for name, layer in layers.items():
        if name.endswith("_L"):
            assert layers[name.removesuffix("_L")] == layer


def test_anatomically_named_neck6d_muscles_sit_in_their_layer(neck6d: NeckModel) -> None:
    layers = check_layers(neck6d, NECK6D_LAYERS)
    assert layers["stern_mast"] == layers["trap_cl"] == "superficial"
    assert layers["semi_cap_sklc5"] == layers["scalenus_med"] == layers["splen_cerv_c3thx"] == "intermediate"
    assert layers["long_col_c1c5"] == layers["rectcap_post_min"] == "deep"


def test_builtin_model_layers_come_from_its_anatomy_table(neck72: NeckModel) -> None:
    assert layer_counts(neck72) == names.LAYER_COUNTS
    assert muscle_layers(neck72)["sternocleidomastoid_sternal_r"] == "superficial"


def test_unregistered_model_has_no_layers(tmp_path: Path, neck6d: NeckModel) -> None:
    copy = tmp_path / "mine.xml"  # the same file elsewhere: no entry's path, so no entry's layers
    copy.write_text(neck6d_path().read_text())
    (tmp_path / "Geometry").symlink_to(neck6d_path().parent / "Geometry")
    model = load_mjcf(copy, NECK6D_HEAD_BODY, NECK6D_BASE_BODY)
    assert muscle_layers(model) == {} and layer_counts(model) == {}


def test_a_muscle_in_no_layer_is_refused_naming_it(neck6d: NeckModel) -> None:
    short = {k: tuple(n for n in v if n != "Omo_hyoid_L") for k, v in NECK6D_LAYERS.items()}
    with pytest.raises(ModelError, match=r"muscles in no layer: \['Omo_hyoid_L'\]"):
        check_layers(neck6d, short)


def test_a_muscle_in_two_layers_is_refused_naming_both(neck6d: NeckModel) -> None:
    twice = {**NECK6D_LAYERS, "deep": (*NECK6D_LAYERS["deep"], "stern_mast")}
    with pytest.raises(ModelError, match=r"more than one layer: \['stern_mast \(superficial, deep\)'\]"):
        check_layers(neck6d, twice)


def test_a_layer_naming_a_muscle_the_model_lacks_is_refused(neck6d: NeckModel) -> None:
    typo = {**NECK6D_LAYERS, "deep": (*NECK6D_LAYERS["deep"], "longus_coli")}
    with pytest.raises(ModelError, match="does not have: \\['longus_coli'\\]"):
        check_layers(neck6d, typo)


def test_an_unknown_layer_name_is_refused(neck6d: NeckModel) -> None:
    with pytest.raises(ModelError, match="unknown muscle layers \\['middle'\\]"):
        check_layers(neck6d, {**NECK6D_LAYERS, "middle": ()})


def test_both_sides_gives_the_bare_then_the_left_name() -> None:
    assert both_sides("a", "b") == ("a", "a_L", "b", "b_L")


def test_registered_neck6d_entry_declares_layers_and_neck72_needs_none() -> None:
    assert REGISTRY["neck6d"].layers is NECK6D_LAYERS
    assert not REGISTRY["neck72"].layers
