"""The anatomy table: loading, structure, mirroring, digest and validation errors."""

from __future__ import annotations

import dataclasses
import re
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from neckhead.biomech import names
from neckhead.biomech.anatomy import Anatomy, AnatomyError, Body, Eye, Joint, Muscle, load_anatomy, parse_anatomy

IK_FRACTION_ROUNDING = 8 * 0.0005
"""The published per-level fractions are rounded to 3 decimals: 8 levels can sum off 1 by at most this."""


def test_table_loads(anatomy: Anatomy) -> None:
    assert anatomy.name == names.MODEL_NAME
    assert len(anatomy.joints) == len(names.LEVELS)
    assert {j.name for j in anatomy.joints} == set(names.LEVELS)


def test_table_has_72_muscles(anatomy: Anatomy) -> None:
    assert len(anatomy.muscles) == 72


def test_layer_counts_are_12_12_48(anatomy: Anatomy) -> None:
    counts = Counter(m.layer for m in anatomy.muscles)
    assert counts == {"superficial": 12, "intermediate": 12, "deep": 48}


def test_muscle_order_equals_names_muscles(anatomy: Anatomy) -> None:
    assert tuple(m.name for m in anatomy.muscles) == names.MUSCLES


def test_left_twin_mirrors_right_muscle(anatomy: Anatomy) -> None:
    muscles = anatomy.muscles
    for right, left in zip(muscles[0::2], muscles[1::2], strict=True):
        assert right.name.endswith("_r") and left.name == right.name[:-2] + "_l"
        assert [p.body for p in left.path] == [p.body for p in right.path]
        assert [p.pos_m for p in left.path] == [(x, -y, z) for x, y, z in (p.pos_m for p in right.path)]
        assert (
            left.label,
            left.layer,
            left.max_force_n,
            left.optimal_fiber_length_m,
            left.tendon_slack_length_m,
            left.source,
            left.level,
        ) == (
            right.label,
            right.layer,
            right.max_force_n,
            right.optimal_fiber_length_m,
            right.tendon_slack_length_m,
            right.source,
            right.level,
        )


def test_right_muscles_lie_on_the_right_side(anatomy: Anatomy) -> None:
    for muscle in anatomy.muscles[0::2]:
        assert all(p.pos_m[1] <= 0.0 for p in muscle.path), muscle.name


def test_every_row_has_a_source(anatomy: Anatomy) -> None:
    rows: list[Body | Joint | Eye | Muscle] = [*anatomy.bodies, *anatomy.joints, *anatomy.eyes, *anatomy.muscles]
    empty = [row.name for row in rows if not row.source.strip()]
    assert empty == []


@pytest.mark.parametrize("axis", ["roll", "pitch", "yaw"])
def test_ik_fractions_sum_to_one_per_axis(anatomy: Anatomy, axis: str) -> None:
    total = sum(getattr(j.ik_fraction, axis) for j in anatomy.joints)
    assert total == pytest.approx(1.0, abs=IK_FRACTION_ROUNDING)


def test_digest_is_stable_across_loads(anatomy: Anatomy) -> None:
    assert load_anatomy().digest() == anatomy.digest()


def _replace_muscle_force(a: Anatomy) -> Anatomy:
    first = dataclasses.replace(a.muscles[0], max_force_n=a.muscles[0].max_force_n + 0.1)
    return dataclasses.replace(a, muscles=(first, *a.muscles[1:]))


def _replace_joint_stiffness(a: Anatomy) -> Anatomy:
    last = dataclasses.replace(a.joints[-1], stiffness_nm_per_rad=a.joints[-1].stiffness_nm_per_rad * 1.01)
    return dataclasses.replace(a, joints=(*a.joints[:-1], last))


def _replace_body_mass(a: Anatomy) -> Anatomy:
    skull = next(i for i, b in enumerate(a.bodies) if b.name == names.HEAD_BODY)
    bodies = list(a.bodies)
    bodies[skull] = dataclasses.replace(bodies[skull], mass_kg=bodies[skull].mass_kg + 1e-3)
    return dataclasses.replace(a, bodies=tuple(bodies))


def _replace_head_range(a: Anatomy) -> Anatomy:
    return dataclasses.replace(a, head_range=dataclasses.replace(a.head_range, yaw_deg=a.head_range.yaw_deg - 1))


def _replace_muscle_source(a: Anatomy) -> Anatomy:
    last = dataclasses.replace(a.muscles[-1], source=a.muscles[-1].source + ".")
    return dataclasses.replace(a, muscles=(*a.muscles[:-1], last))


@pytest.mark.parametrize(
    "change",
    [_replace_muscle_force, _replace_joint_stiffness, _replace_body_mass, _replace_head_range, _replace_muscle_source],
    ids=lambda f: f.__name__.removeprefix("_replace_"),
)
def test_digest_changes_when_a_value_changes(anatomy: Anatomy, change: Callable[[Anatomy], Anatomy]) -> None:
    assert change(anatomy).digest() != anatomy.digest()


def test_parse_of_unchanged_table_succeeds(raw_table: dict[str, Any], anatomy: Anatomy) -> None:
    assert parse_anatomy(raw_table).digest() == anatomy.digest()


def _drop_muscle_field(t: dict[str, Any]) -> None:
    del t["muscle"][0]["max_force_n"]


def _drop_body_field(t: dict[str, Any]) -> None:
    del t["body"][1]["mass_kg"]


def _bad_layer(t: dict[str, Any]) -> None:
    t["muscle"][0]["layer"] = "middle"


def _left_side_point(t: dict[str, Any]) -> None:
    t["muscle"][0]["origin_pos_m"][1] = 0.01


def _short_insertion_vector(t: dict[str, Any]) -> None:
    t["muscle"][0]["insertion_pos_m"] = [0.01, -0.02]


def _text_com_vector(t: dict[str, Any]) -> None:
    t["body"][1]["com_m"] = "0 0 0"


def _nan_coordinate(t: dict[str, Any]) -> None:
    t["muscle"][0]["origin_pos_m"][0] = float("nan")


def _text_stiffness(t: dict[str, Any]) -> None:
    t["joint"][0]["stiffness_nm_per_rad"] = "stiff"


def _text_ik_fraction(t: dict[str, Any]) -> None:
    t["joint"][0]["ik_fraction"]["yaw"] = "most"


def _zero_force(t: dict[str, Any]) -> None:
    t["muscle"][0]["max_force_n"] = 0.0


def _fractions_off(t: dict[str, Any]) -> None:
    t["joint"][0]["ik_fraction"]["yaw"] += 0.2


def _unknown_muscle_body(t: dict[str, Any]) -> None:
    t["muscle"][0]["origin_body"] = "c9"


def _swapped_muscle_rows(t: dict[str, Any]) -> None:
    t["muscle"][0], t["muscle"][1] = t["muscle"][1], t["muscle"][0]


@pytest.mark.parametrize(
    ("corrupt", "named"),
    [
        (_drop_muscle_field, "max_force_n"),
        (_drop_body_field, "mass_kg"),
        (_bad_layer, "layer"),
        (_left_side_point, "y > 0"),
        (_short_insertion_vector, "insertion"),
        (_text_com_vector, "com_m"),
        (_nan_coordinate, "origin"),
        (_text_stiffness, "stiffness_nm_per_rad"),
        (_text_ik_fraction, "ik_fraction"),
        (_zero_force, "max_force_n"),
        (_fractions_off, "ik_fraction.yaw"),
        (_unknown_muscle_body, "c9"),
        (_swapped_muscle_rows, "names.MUSCLES"),
    ],
    ids=lambda v: v.__name__.lstrip("_") if callable(v) else None,
)
def test_malformed_table_raises_anatomy_error_naming_the_field(
    raw_table: dict[str, Any], corrupt: Callable[[dict[str, Any]], None], named: str
) -> None:
    corrupt(raw_table)
    with pytest.raises(AnatomyError, match=re.escape(named)):
        parse_anatomy(raw_table)


def test_missing_table_file_raises_anatomy_error(tmp_path: Path) -> None:
    with pytest.raises(AnatomyError, match="not found"):
        load_anatomy(tmp_path / "absent.toml")


def test_invalid_toml_raises_anatomy_error(tmp_path: Path) -> None:
    table = tmp_path / "broken.toml"
    table.write_text("[meta\nname = 1\n")
    with pytest.raises(AnatomyError, match="not valid TOML"):
        load_anatomy(table)
