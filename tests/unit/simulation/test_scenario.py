"""Scenarios: the strict file format, interpolation, gaze-step detection, the library."""

from __future__ import annotations

import copy
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from neckhead.biomech.frames import base_rotation, directions
from neckhead.biomech.model import NeckModel
from neckhead.simulation.scenario import (
    EYE_MIDPOINT_NEUTRAL_M,
    LIBRARY_RANGE_DEG,
    TAGS,
    Scenario,
    ScenarioError,
    dumps_scenario,
    library_scenarios,
    load_scenario,
    loads_scenario,
    parse_scenario,
    scale_scenario,
    scenario_names,
)

EXPECTED_TAGS = {
    "level_doll_orbit": ("level",),
    "tilt_forward_25": ("fixed_tilt",),
    "tilt_back_25": ("fixed_tilt",),
    "tilt_left_25": ("fixed_tilt",),
    "tilt_right_25": ("fixed_tilt",),
    "varying_shoulders": ("varying_shoulders",),
    "tilt_forward_35": ("fixed_tilt",),
    "tilt_back_35": ("fixed_tilt",),
    "tilt_left_35": ("fixed_tilt",),
    "tilt_right_35": ("fixed_tilt",),
    "varying_shoulders_35": ("varying_shoulders",),
    "gaze_steps_40": ("gaze_steps",),
    "gaze_steps_40_tilted": ("gaze_steps",),
    "pursuit_10": ("pursuit",),
    "pursuit_20": ("pursuit",),
    "pursuit_40": ("pursuit",),
    "doll_face": ("face",),
}
FIXED_TILTS_DEG = {
    "tilt_forward_25": (25.0, 0.0),
    "tilt_back_25": (-25.0, 0.0),
    "tilt_left_25": (0.0, 25.0),
    "tilt_right_25": (0.0, -25.0),
    "tilt_forward_35": (35.0, 0.0),
    "tilt_back_35": (-35.0, 0.0),
    "tilt_left_35": (0.0, 35.0),
    "tilt_right_35": (0.0, -35.0),
}
LIBRARY_DIR = Path(__file__).parents[3] / "services" / "neckhead" / "simulation" / "scenarios"


def _ahead(yaw_deg: float, pitch_deg: float, distance_m: float = 1.0) -> list[float]:
    """A point seen from the neutral eye midpoint at (yaw, pitch), world frame."""
    p = EYE_MIDPOINT_NEUTRAL_M + distance_m * directions(np.radians([yaw_deg]), np.radians([pitch_deg]))[0]
    return [float(v) for v in p]


def _base() -> dict[str, Any]:
    """A small valid scenario: the doll moves from 10° right to 10° left in 2 s, level shoulders."""
    return {
        "name": "tiny",
        "duration_s": 4.0,
        "target": {"keys": [[0.0, *_ahead(-10.0, 0.0)], [2.0, *_ahead(10.0, 0.0)], [4.0, *_ahead(10.0, 5.0)]]},
        "shoulders": {"keys": [[0.0, 0.0, 0.0], [4.0, 10.0, -5.0]]},
    }


def _full_relative_angles(s: Scenario) -> np.ndarray:
    t = s.sample_times_s()
    return np.vstack([s.relative_angles_deg(t, "neutral"), s.relative_angles_deg(t, "carried")])


# --- the library ----------------------------------------------------------------------------------------------


def test_library_holds_at_least_the_listed_scenarios() -> None:
    assert set(EXPECTED_TAGS) <= set(scenario_names())
    assert list(scenario_names()) == sorted(scenario_names())
    assert [s.name for s in library_scenarios()] == list(scenario_names())


@pytest.mark.parametrize("name", scenario_names())
def test_library_scenario_file_parses_and_round_trips(name: str) -> None:
    path = LIBRARY_DIR / f"{name}.json"
    # a wagon's base path needs a key every 10 ms (a linear path accelerates only at its keys)
    assert path.stat().st_size < (300_000 if "wagon" in load_scenario(name).tags else 100_000)
    from_file = loads_scenario(path.read_text(), path.name)
    assert from_file == load_scenario(name) == load_scenario(path)
    assert from_file.name == name
    assert parse_scenario(from_file.to_dict()) == from_file
    assert loads_scenario(json.dumps(from_file.to_dict())) == from_file
    assert loads_scenario(dumps_scenario(from_file)) == from_file


@pytest.mark.parametrize("name", scenario_names())
def test_library_scenario_keeps_the_target_within_the_library_range_of_the_tilted_base(name: str) -> None:
    angles = _full_relative_angles(load_scenario(name))
    assert np.max(np.abs(angles)) <= LIBRARY_RANGE_DEG


@pytest.mark.parametrize("name", scenario_names())
def test_library_scenario_tags_describe_its_shoulders_and_events(name: str) -> None:
    s = load_scenario(name)
    assert s.tags and set(s.tags) <= set(TAGS)
    angles = s.shoulder_keys[:, 1:]
    if "level" in s.tags:
        assert not np.any(angles)
    if "fixed_tilt" in s.tags:
        assert np.all(angles == angles[0]) and np.any(angles[0])
    if "varying_shoulders" in s.tags:
        assert np.ptp(angles[:, 0]) > 10.0 and np.ptp(angles[:, 1]) > 10.0
    assert bool(s.gaze_steps_s()) == ("gaze_steps" in s.tags)
    assert bool(s.expect_expressions) == ("face" in s.tags)


@pytest.mark.parametrize("name", sorted(EXPECTED_TAGS))
def test_listed_library_scenario_has_its_tags(name: str) -> None:
    assert load_scenario(name).tags == EXPECTED_TAGS[name]


@pytest.mark.parametrize("name", scenario_names())
def test_library_scenario_smooth_paths_have_dense_keys(name: str) -> None:
    s = load_scenario(name)
    assert 10.0 <= s.duration_s <= 30.0
    assert s.target_keys[-1, 0] == pytest.approx(s.duration_s)
    if "gaze_steps" not in s.tags:
        assert np.max(np.diff(s.target_keys[:, 0])) <= 0.1 + 1e-9
    if len(s.shoulder_keys) > 1:
        assert np.max(np.diff(s.shoulder_keys[:, 0])) <= 0.1 + 1e-9


@pytest.mark.parametrize(("name", "tilt_deg"), sorted(FIXED_TILTS_DEG.items()))
def test_fixed_tilt_scenarios_hold_their_tilt(name: str, tilt_deg: tuple[float, float]) -> None:
    s = load_scenario(name)
    for t in (0.0, 7.3, s.duration_s):
        assert np.degrees(s.shoulders_rad(t)) == pytest.approx(tilt_deg)


def test_varying_shoulders_sweeps_both_axes_within_25_deg() -> None:
    angles = load_scenario("varying_shoulders").shoulder_keys[:, 1:]
    assert np.max(np.abs(angles)) <= 25.0
    assert np.min(np.max(np.abs(angles), axis=0)) >= 24.0


def test_varying_shoulders_35_sweeps_both_axes_to_35_deg() -> None:
    angles = load_scenario("varying_shoulders_35").shoulder_keys[:, 1:]
    assert np.max(np.abs(angles)) <= 35.0
    assert np.min(np.max(np.abs(angles), axis=0)) >= 34.0


@pytest.mark.parametrize("name", scenario_names())
def test_scaled_library_scenario_shrinks_directions_and_tilts_about_the_models_eyes(name: str) -> None:
    s = load_scenario(name)
    eye = np.array([-0.03, 0.0, 0.48])  # a head far from neck72's, as neck6d's is
    scaled = scale_scenario(s, 0.55, eye)
    t = s.sample_times_s()
    rel, rel_scaled = s.relative_angles_deg(t), scaled.relative_angles_deg(t, eye_m=eye)
    assert np.max(np.abs(rel_scaled)) <= 0.55 * np.max(np.abs(rel)) + 3.0
    assert np.max(np.abs(rel_scaled)) <= 0.55 * LIBRARY_RANGE_DEG + 3.0
    assert np.array_equal(scaled.shoulder_keys[:, 1:], 0.55 * s.shoulder_keys[:, 1:])
    wagon = s.base_path_m(s.target_keys[:, 0])  # a doll carried on the wagon: distances from the carried eyes
    far = np.linalg.norm(s.target_keys[:, 1:] - wagon - EYE_MIDPOINT_NEUTRAL_M, axis=1)
    assert np.allclose(np.linalg.norm(scaled.target_keys[:, 1:] - wagon - eye, axis=1), far)
    assert (scaled.name, scaled.tags, len(scaled.gaze_steps_s(eye))) == (s.name, s.tags, len(s.gaze_steps_s()))


def test_scale_scenario_by_one_about_the_neutral_eyes_is_the_same_scenario() -> None:
    s = load_scenario("varying_shoulders")
    assert scale_scenario(s, 1.0) is s


@pytest.mark.parametrize("factor", [0.0, -0.5, 1.5, math.nan])
def test_scale_scenario_refuses_a_factor_outside_0_1(factor: float) -> None:
    with pytest.raises(ValueError, match="range factor"):
        scale_scenario(load_scenario("level_doll_orbit"), factor)


def test_level_doll_orbit_circles_in_front_of_the_head() -> None:
    s = load_scenario("level_doll_orbit")
    angles = s.relative_angles_deg(s.sample_times_s())
    assert np.max(angles[:, 0]) >= 34.0 and np.min(angles[:, 0]) <= -34.0
    assert np.max(angles[:, 1]) >= 19.0 and np.min(angles[:, 1]) <= -19.0
    distance = np.linalg.norm(s.target_keys[:, 1:] - EYE_MIDPOINT_NEUTRAL_M, axis=1)
    assert distance.min() >= 0.79 and distance.max() <= 1.01


def test_tilt_forward_target_straight_ahead_is_up_relative_to_the_base() -> None:
    s = Scenario(
        name="ahead",
        duration_s=1.0,
        target_keys=np.array([[0.0, *_ahead(0.0, 0.0)]]),
        shoulder_keys=np.array([[0.0, 25.0, 0.0]]),
    )
    assert s.relative_angles_deg(np.array([0.5]))[0] == pytest.approx([0.0, 25.0])


def test_doll_face_raises_the_doll_at_least_30_deg_above_the_eye_line() -> None:
    s = load_scenario("doll_face")
    ((awe_t0, awe_t1),) = [(a, b) for a, b, e in s.expect_expressions if e == "awe"]
    t = np.arange(awe_t0, awe_t1, 0.01)
    d = s.target_path_m(t) - EYE_MIDPOINT_NEUTRAL_M
    elevation = np.degrees(np.arctan2(d[:, 2], np.hypot(d[:, 0], d[:, 1])))
    assert elevation.min() >= 30.0


def test_doll_face_expects_pleasure_anger_awe_pleasure_in_order() -> None:
    windows = load_scenario("doll_face").expect_expressions
    assert [e for _, _, e in sorted(windows)] == ["pleasure", "anger", "awe", "pleasure"]


# --- interpolation and gaze steps ---------------------------------------------------------------------------------


def _two_key_scenario(**overrides: Any) -> Scenario:
    fields: dict[str, Any] = {
        "name": "interp",
        "duration_s": 5.0,
        "target_keys": np.array([[1.0, 1.0, 0.0, 0.2], [3.0, 1.0, 0.4, 0.6]]),
        "shoulder_keys": np.array([[1.0, 0.0, 10.0], [2.0, 20.0, -10.0]]),
    }
    fields.update(overrides)
    return Scenario(**fields)


def test_target_is_interpolated_linearly_between_keys() -> None:
    assert _two_key_scenario().target_m(1.5) == pytest.approx([1.0, 0.1, 0.3])


def test_target_is_held_before_the_first_and_after_the_last_key() -> None:
    s = _two_key_scenario()
    assert s.target_m(0.0) == pytest.approx([1.0, 0.0, 0.2])
    assert s.target_m(4.9) == pytest.approx([1.0, 0.4, 0.6])


def test_shoulders_come_in_radians_interpolated_and_held() -> None:
    s = _two_key_scenario()
    assert s.shoulders_rad(1.5) == pytest.approx((math.radians(10.0), 0.0))
    assert s.shoulders_rad(0.0) == pytest.approx((0.0, math.radians(10.0)))
    assert s.shoulders_rad(5.0) == pytest.approx((math.radians(20.0), math.radians(-10.0)))


def test_base_rotation_pitch_tips_the_top_forward_and_roll_raises_the_left_shoulder() -> None:
    up = base_rotation(math.radians(25.0), 0.0) @ np.array([0.0, 0.0, 1.0])
    left = base_rotation(0.0, math.radians(25.0)) @ np.array([0.0, 1.0, 0.0])
    assert up[0] > 0.4 and left[2] > 0.4


def test_gaze_steps_40_has_its_six_steps_of_40_deg() -> None:
    s = load_scenario("gaze_steps_40")
    steps = s.gaze_steps_s()
    assert steps == (1.5, 3.0, 5.5, 7.0, 9.0, 10.5)
    for t in steps:
        before, after = s.target_m(t) - EYE_MIDPOINT_NEUTRAL_M, s.target_m(t + 0.001) - EYE_MIDPOINT_NEUTRAL_M
        cos = float(np.dot(before, after) / np.linalg.norm(before) / np.linalg.norm(after))
        assert math.degrees(math.acos(cos)) == pytest.approx(40.0, abs=0.05)


def test_tilted_gaze_steps_have_the_same_steps() -> None:
    assert load_scenario("gaze_steps_40_tilted").gaze_steps_s() == load_scenario("gaze_steps_40").gaze_steps_s()


def test_smooth_orbit_has_no_gaze_steps() -> None:
    assert load_scenario("level_doll_orbit").gaze_steps_s() == ()


def test_a_step_spread_over_several_close_keys_counts_once_at_its_start() -> None:
    keys = [
        [0.0, *_ahead(-20.0, 0.0)],
        [1.0, *_ahead(-20.0, 0.0)],
        [1.01, *_ahead(-10.0, 0.0)],
        [1.02, *_ahead(0.0, 0.0)],
        [1.03, *_ahead(10.0, 0.0)],
        [1.04, *_ahead(20.0, 0.0)],
        [3.0, *_ahead(20.0, 0.0)],
    ]
    s = Scenario(name="ramp", duration_s=3.0, target_keys=np.array(keys), shoulder_keys=np.zeros((1, 3)))
    assert s.gaze_steps_s() == (1.0,)
    assert s.gaze_steps_s(threshold_deg=45.0) == ()


def test_a_slow_glide_is_not_a_gaze_step() -> None:
    keys = [[0.0, *_ahead(-20.0, 0.0)], [1.0, *_ahead(-20.0, 0.0)], [1.5, *_ahead(20.0, 0.0)]]
    s = Scenario(name="glide", duration_s=3.0, target_keys=np.array(keys), shoulder_keys=np.zeros((1, 3)))
    assert s.gaze_steps_s() == ()


# --- strict parsing: every bad input names its field ----------------------------------------------------------


def _set(path: tuple[Any, ...], value: Any) -> Callable[[dict[str, Any]], Any]:
    def edit(d: dict[str, Any]) -> None:
        node: Any = d
        for key in path[:-1]:
            node = node[key]
        node[path[-1]] = value

    return edit


def _delete(path: tuple[Any, ...]) -> Callable[[dict[str, Any]], Any]:
    def edit(d: dict[str, Any]) -> None:
        node: Any = d
        for key in path[:-1]:
            node = node[key]
        del node[path[-1]]

    return edit


BAD_INPUTS: list[tuple[str, Callable[[dict[str, Any]], Any], str, str]] = [
    # (case id, edit, field path in the message, words in the message)
    ("missing name", _delete(("name",)), "name", "missing"),
    ("missing duration", _delete(("duration_s",)), "duration_s", "missing"),
    ("missing target", _delete(("target",)), "target", "missing"),
    ("missing shoulders", _delete(("shoulders",)), "shoulders", "missing"),
    ("missing target keys", _set(("target",), {}), "target.keys", "missing"),
    ("unknown top key", _set(("durationn_s",), 3.0), "durationn_s", "unknown key"),
    ("unknown target key", _set(("target", "kyes"), []), "target.kyes", "unknown key"),
    ("unknown shoulders key", _set(("shoulders", "interp"), "linear"), "shoulders.interp", "unknown key"),
    ("unknown expect key", _set(("expect",), {"expressions": [], "face": 1}), "expect.face", "unknown key"),
    ("name not a string", _set(("name",), 5), "name", "must be a string"),
    ("name upper case", _set(("name",), "Tiny"), "name", "must match"),
    ("name empty", _set(("name",), ""), "name", "must match"),
    ("name too long", _set(("name",), "a" * 65), "name", "must match"),
    ("duration a string", _set(("duration_s",), "4"), "duration_s", "must be a number"),
    ("duration a bool", _set(("duration_s",), True), "duration_s", "must be a number, got true"),
    ("duration zero", _set(("duration_s",), 0), "duration_s", "must be in (0, 3600]"),
    ("duration too long", _set(("duration_s",), 3601.0), "duration_s", "must be in (0, 3600]"),
    ("duration nan", _set(("duration_s",), float("nan")), "duration_s", "finite"),
    ("dt too small", _set(("dt_s",), 0.0001), "dt_s", "must be in [0.0002, 0.005]"),
    ("dt too large", _set(("dt_s",), 0.006), "dt_s", "must be in [0.0002, 0.005]"),
    ("dt a bool", _set(("dt_s",), False), "dt_s", "must be a number"),
    ("description not a string", _set(("description",), ["x"]), "description", "must be a string"),
    ("keys not an array", _set(("target", "keys"), {"0": [1, 2, 3]}), "target.keys", "must be an array"),
    ("keys empty", _set(("target", "keys"), []), "target.keys", "at least one key"),
    ("row not an array", _set(("target", "keys", 1), 2.0), "target.keys[1]", "must be [t_s, x_m, y_m, z_m]"),
    ("target row too short", _set(("target", "keys", 1), [2.0, 1.0, 0.0]), "target.keys[1]", "got 3 values"),
    (
        "shoulder row too long",
        _set(("shoulders", "keys", 0), [0.0, 1.0, 2.0, 3.0]),
        "shoulders.keys[0]",
        "got 4 values",
    ),
    ("coordinate a bool", _set(("target", "keys", 1, 2), True), "target.keys[1][2]", "must be a number"),
    ("coordinate null", _set(("target", "keys", 1, 3), None), "target.keys[1][3]", "got null"),
    ("coordinate nan", _set(("target", "keys", 2, 1), float("nan")), "target.keys[2][1]", "finite"),
    ("coordinate infinite", _set(("shoulders", "keys", 1, 2), float("-inf")), "shoulders.keys[1][2]", "finite"),
    ("times decrease", _set(("target", "keys", 1, 0), 5.0), "target.keys[2][0]", "times must increase (4 after 5)"),
    ("times repeat", _set(("target", "keys", 1, 0), 0.0), "target.keys[1][0]", "times must increase (0 after 0)"),
    ("first time negative", _set(("shoulders", "keys", 0, 0), -0.5), "shoulders.keys[0][0]", ">= 0"),
    ("key beyond duration", _set(("duration_s",), 3.0), "target.keys[2][0]", "beyond duration_s 3"),
    ("key inside the head", _set(("target", "keys", 1), [2.0, 0.2, 0.05, 0.2]), "target.keys[1]", "inside the head"),
    (
        "segment through the head",
        _set(("target", "keys"), [[0.0, *_ahead(0.0, 0.0)], [2.0, -1.0, 0.0, 0.17]]),
        "target.keys[0..1]",
        "passes",
    ),
    ("shoulder pitch too large", _set(("shoulders", "keys", 1, 1), 36.0), "shoulders.keys[1][1]", "beyond ±35°"),
    ("shoulder roll too large", _set(("shoulders", "keys", 0, 2), -35.5), "shoulders.keys[0][2]", "beyond ±35°"),
    (
        "target too far left",
        _set(("target", "keys", 1), [2.0, *_ahead(60.0, 0.0)]),
        "target.keys[0..1]",
        "(worst: yaw 60.0° at t=2.00 s)",
    ),
    (
        "target too high for the tilted base",
        _set(("target", "keys", 2), [4.0, *_ahead(10.0, 45.0)]),
        "target.keys[1..2]",
        "beyond the neck's ±50°",
    ),
    ("tags not an array", _set(("tags",), "level"), "tags", "must be an array"),
    ("unknown tag", _set(("tags",), ["level", "wobbly"]), "tags[1]", "unknown tag 'wobbly'"),
    ("duplicate tag", _set(("tags",), ["level", "level"]), "tags[1]", "duplicate tag"),
    (
        "expect window reversed",
        _set(("expect",), {"expressions": [[2.0, 1.0, "awe"]]}),
        "expect.expressions[0]",
        "t0 < t1",
    ),
    (
        "expect window empty",
        _set(("expect",), {"expressions": [[2.0, 2.0, "awe"]]}),
        "expect.expressions[0]",
        "t0 < t1",
    ),
    (
        "expect window past the end",
        _set(("expect",), {"expressions": [[1.0, 5.0, "awe"]]}),
        "expect.expressions[0][1]",
        "beyond duration_s",
    ),
    (
        "expect window before the start",
        _set(("expect",), {"expressions": [[-1.0, 1.0, "awe"]]}),
        "expect.expressions[0][0]",
        "before the start",
    ),
    (
        "expect unknown expression",
        _set(("expect",), {"expressions": [[1.0, 2.0, "joy"]]}),
        "expect.expressions[0][2]",
        "unknown expression 'joy'",
    ),
    (
        "expect row too short",
        _set(("expect",), {"expressions": [[1.0, 2.0]]}),
        "expect.expressions[0]",
        "[t0_s, t1_s, expression]",
    ),
    (
        "expect windows overlap",
        _set(("expect",), {"expressions": [[0.0, 2.0, "awe"], [1.5, 3.0, "anger"]]}),
        "expect.expressions[1]",
        "overlaps expect.expressions[0]",
    ),
    ("base row of 3", _set(("base",), {"keys": [[0.0, 0.0, 0.0]]}), "base.keys[0]", "t_s, x_m, y_m, z_m"),
    (
        "base times back",
        _set(("base",), {"keys": [[0.0, 0, 0, 0], [0.2, 0, 0, 0.01], [0.1, 0, 0, 0]]}),
        "base.keys[2][0]",
        "times must increase (0.1 after 0.2)",
    ),
    ("base NaN", _set(("base",), {"keys": [[0.0, 0, 0, math.nan]]}), "base.keys[0][3]", "finite"),
    ("base too far", _set(("base",), {"keys": [[0.0, 0, 0, 0], [1.0, 60.0, 0, 0]]}), "base.keys[1][1]", "±50 m"),
    ("base unknown key", _set(("base",), {"keys": [[0.0, 0, 0, 0]], "rate": 1}), "base.rate", "unknown key"),
    (
        "doll inside the carried head",
        _set(("base",), {"keys": [[0.0, 0, 0, 0], [4.0, 0.9, 0.0, 0.0]]}),
        "base.keys",
        "inside the head",
    ),
]


@pytest.mark.parametrize(("edit", "path", "words"), [c[1:] for c in BAD_INPUTS], ids=[c[0] for c in BAD_INPUTS])
def test_bad_scenario_is_refused_naming_the_field(edit: Callable[[dict[str, Any]], Any], path: str, words: str) -> None:
    d = _base()
    edit(d)
    with pytest.raises(ScenarioError) as info:
        parse_scenario(d, "bad.json")
    message = str(info.value)
    assert message.startswith(f"bad.json: {path}: "), message
    assert words in message, message
    assert info.value.path == path


def test_base_scenario_of_the_bad_input_cases_is_valid() -> None:
    s = parse_scenario(_base(), "ok.json")
    assert s.name == "tiny" and s.target_keys.shape == (3, 4)


def test_scenario_that_is_not_an_object_is_refused() -> None:
    with pytest.raises(ScenarioError, match=r"^x\.json: the scenario must be a JSON object, got an array$"):
        parse_scenario([_base()], "x.json")


def test_relative_range_error_says_when_and_by_how_much() -> None:
    d = _base()
    d["target"]["keys"] = [[0.0, *_ahead(55.0, 0.0)]]
    with pytest.raises(ScenarioError) as info:
        parse_scenario(d, "far.json")
    assert str(info.value).startswith(
        "far.json: target.keys[0]: at t=0.00 s the target is at yaw 55.0° relative to "
        "the shoulder base (pitch 0.0°, roll 0.0°)"
    )
    assert "5.0° beyond the neck's ±50°" in str(info.value)


@pytest.mark.parametrize("literal", ["NaN", "Infinity", "-Infinity"])
def test_non_finite_literal_in_the_file_text_is_refused_naming_the_field(literal: str) -> None:
    text = json.dumps(_base()).replace('"duration_s": 4.0', f'"duration_s": {literal}')
    with pytest.raises(ScenarioError, match=rf"^nan\.json: duration_s: must be a number, got {literal}$"):
        loads_scenario(text, "nan.json")


def test_nan_inside_a_key_row_of_the_file_text_names_the_row() -> None:
    d = _base()
    d["target"]["keys"][1][2] = "@"
    text = json.dumps(d).replace('"@"', "NaN")
    with pytest.raises(ScenarioError, match=r"^nan\.json: target\.keys\[1\]\[2\]: must be a number, got NaN$"):
        loads_scenario(text, "nan.json")


def test_overflowing_number_in_the_file_text_is_refused() -> None:
    text = json.dumps(_base()).replace('"duration_s": 4.0', '"duration_s": 1e999')
    with pytest.raises(ScenarioError, match=r"^big\.json: duration_s: must be a finite number"):
        loads_scenario(text, "big.json")


def test_duplicate_key_in_the_file_text_is_refused() -> None:
    text = json.dumps(_base()).replace('"name": "tiny"', '"name": "tiny", "name": "other"')
    with pytest.raises(ScenarioError, match=r"^dup\.json: name: duplicate key$"):
        loads_scenario(text, "dup.json")


def test_invalid_json_text_is_refused_with_its_position() -> None:
    with pytest.raises(ScenarioError, match=r"^broken\.json: not valid JSON: .* line 1 column"):
        loads_scenario('{"name": ', "broken.json")


def test_load_scenario_reads_a_file_by_path(tmp_path: Path) -> None:
    path = tmp_path / "mine.json"
    path.write_text(json.dumps(_base()))
    assert load_scenario(path) == load_scenario(str(path)) == parse_scenario(_base())


def test_load_scenario_names_a_missing_file(tmp_path: Path) -> None:
    missing = tmp_path / "nothere.json"
    with pytest.raises(ScenarioError, match=r"nothere\.json: no such file$"):
        load_scenario(missing)


def test_load_scenario_lists_the_library_for_an_unknown_name() -> None:
    with pytest.raises(ScenarioError, match=r"unknown scenario 'no_such_scenario'.*level_doll_orbit"):
        load_scenario("no_such_scenario")


def test_constructing_an_invalid_scenario_directly_is_refused() -> None:
    with pytest.raises(ScenarioError, match=r"^scenario 'inside': target\.keys\[0\]: .*inside the head"):
        Scenario(
            name="inside", duration_s=1.0, target_keys=np.array([[0.0, 0.1, 0.0, 0.17]]), shoulder_keys=np.zeros((1, 3))
        )


def test_scenario_keys_are_read_only() -> None:
    s = load_scenario("level_doll_orbit")
    with pytest.raises(ValueError, match="read-only"):
        s.target_keys[0, 1] = 0.0


def test_to_dict_omits_defaults_and_keeps_optional_fields() -> None:
    d = _base()
    d.update(dt_s=0.002, description="d", tags=["level"], expect={"expressions": [[0.5, 1.0, "neutral"]]})
    s = parse_scenario(copy.deepcopy(d))
    assert s.to_dict() == parse_scenario(s.to_dict()).to_dict()
    assert s.to_dict()["dt_s"] == 0.002 and s.expect_expressions == ((0.5, 1.0, "neutral"),)
    assert set(parse_scenario(_base()).to_dict()) == {"name", "duration_s", "target", "shoulders"}


def test_the_neutral_eye_midpoint_constant_is_neck72s_own_within_0_2_mm(neck72: NeckModel) -> None:
    np.testing.assert_allclose(neck72.eye_midpoint_neutral_m, EYE_MIDPOINT_NEUTRAL_M, rtol=0.0, atol=2e-4)


def test_relative_angles_can_be_seen_from_a_models_own_eye_midpoint(neck72: NeckModel) -> None:
    s = load_scenario("tilt_forward_25")
    t = s.sample_times_s()
    own = s.relative_angles_deg(t, "carried", eye_m=neck72.eye_midpoint_neutral_m)
    assert np.array_equal(
        s.relative_angles_deg(t, "carried", eye_m=EYE_MIDPOINT_NEUTRAL_M), s.relative_angles_deg(t, "carried")
    )
    np.testing.assert_allclose(own, s.relative_angles_deg(t, "carried"), atol=0.05)
    assert not np.array_equal(own, s.relative_angles_deg(t, "carried"))


def test_a_base_path_translates_the_base_and_round_trips() -> None:
    d = {**_base(), "base": {"keys": [[0.0, 0.0, 0.0, 0.0], [2.0, 0.0, 0.0, 0.02], [4.0, 0.1, 0.0, 0.0]]}}
    s = parse_scenario(d, "wagon.json")
    assert s.base_keys is not None and np.allclose(
        s.base_path_m(np.array([1.0, 3.0, 9.0])), [[0, 0, 0.01], [0.05, 0, 0.01], [0.1, 0, 0]]
    )
    assert loads_scenario(dumps_scenario(s)) == s and parse_scenario(s.to_dict()) == s
    assert s != parse_scenario(_base()) and np.array_equal(
        parse_scenario(_base()).base_path_m(np.zeros(2)), np.zeros((2, 3))
    )


def test_the_range_rule_follows_the_doll_relative_to_the_moving_base() -> None:
    """A doll carried 1 m ahead of a wagon that travels 5 m stays in range; left behind, it is refused."""
    wagon = [[0.0, 0.0, 0.0, 0.0], [4.0, 5.0, 0.0, 0.0]]
    carried = {**_base(), "shoulders": {"keys": [[0.0, 0.0, 0.0]]}, "base": {"keys": wagon}}
    ahead = np.array(_ahead(0.0, 0.0))
    carried["target"] = {"keys": [[0.0, *ahead], [4.0, *(ahead + np.array([5.0, 0.0, 0.0]))]]}
    assert parse_scenario(carried).base_keys is not None
    behind = {**carried, "target": {"keys": [[0.0, *_ahead(0.0, 0.0)], [4.0, *_ahead(0.0, 0.0)]]}}
    with pytest.raises(ScenarioError, match=r"inside the head|beyond the neck"):
        parse_scenario(behind)
