"""The face: awe when the doll is raised, anger when it is shaken, pleasure when it is held calmly at eye level."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from neckhead.control.training_scenarios import random_scenario
from neckhead.simulation.face import EXPRESSIONS, FaceExpression, FaceSettings
from neckhead.simulation.scenario import EYE_MIDPOINT_NEUTRAL_M, Scenario, load_scenario, scenario_names

EYE = EYE_MIDPOINT_NEUTRAL_M
AHEAD = EYE + np.array([1.0, 0.0, 0.0])


def _run(path: Any, t: np.ndarray, face: FaceExpression | None = None) -> tuple[list[dict[str, float]], np.ndarray]:
    """Feed the doll positions path(t) (n, 3) tick by tick; the weights and the dominant expression per tick."""
    face = face or FaceExpression()
    weights, dominant = [], []
    for ti, p in zip(t, path(t), strict=True):
        weights.append(face.update(float(ti), p, EYE))
        dominant.append(face.dominant)
    return weights, np.array(dominant)


def _ticks(duration_s: float, rate_hz: float = 100.0) -> np.ndarray:
    return np.arange(round(duration_s * rate_hz) + 1) / rate_hz


def _scenario_run(s: Scenario, rate_hz: float = 100.0) -> tuple[np.ndarray, list[dict[str, float]], np.ndarray]:
    t = _ticks(s.duration_s, rate_hz)
    weights, dominant = _run(s.target_path_m, t)
    return t, weights, dominant


@pytest.mark.parametrize("rate_hz", [100.0, 50.0, 200.0])
def test_doll_face_shows_the_expected_expression_in_each_window(rate_hz: float) -> None:
    s = load_scenario("doll_face")
    t, _, dominant = _scenario_run(s, rate_hz)
    assert len(s.expect_expressions) == 4
    for t0, t1, expected in s.expect_expressions:
        window = (t >= t0) & (t <= t1)
        share = float(np.mean(dominant[window] == expected))
        assert share >= 0.8, f"{expected} in [{t0}, {t1}] s: {share:.0%} of the ticks at {rate_hz:g} Hz"


def test_weights_always_sum_to_one_and_stay_in_unit_range() -> None:
    for s in (load_scenario("doll_face"), load_scenario("gaze_steps_40"), random_scenario(4)):
        _, weights, _ = _scenario_run(s)
        w = np.array([[ws[e] for e in EXPRESSIONS] for ws in weights])
        assert np.allclose(w.sum(axis=1), 1.0, atol=1e-12)
        assert w.min() >= 0.0 and w.max() <= 1.0


@pytest.mark.parametrize(
    "name",
    [n for n in scenario_names() if "face" not in load_scenario(n).tags and "gaze_steps" not in load_scenario(n).tags],
)
def test_smoothly_moving_doll_keeps_the_face_neutral(name: str) -> None:
    _, _, dominant = _scenario_run(load_scenario(name))
    assert float(np.mean(dominant == "neutral")) >= 0.9


def test_level_doll_orbit_is_neutral_throughout() -> None:
    _, _, dominant = _scenario_run(load_scenario("level_doll_orbit"))
    assert set(dominant) == {"neutral"}


def test_shaking_makes_anger_dominate_within_half_a_second() -> None:
    start = 2.0

    def path(t: np.ndarray) -> np.ndarray:
        shake = np.where(t >= start, 0.04 * np.sin(2 * math.pi * 4.0 * (t - start)), 0.0)
        return AHEAD + np.column_stack([np.zeros_like(t), shake, np.zeros_like(t)])

    t = _ticks(4.0)
    _, dominant = _run(path, t)
    assert dominant[t < start][-1] == "pleasure"
    assert np.all(dominant[t >= start + 0.5] == "anger")


def test_a_gaze_step_jump_is_not_read_as_shaking() -> None:
    _, _, dominant = _scenario_run(load_scenario("gaze_steps_40"))
    assert "anger" not in set(dominant)


def test_one_jolt_of_a_smooth_start_is_not_read_as_shaking() -> None:
    def path(t: np.ndarray) -> np.ndarray:  # still, then off to the side at a steady 1 m/s
        y = np.where(t >= 1.0, 1.0 * (t - 1.0), 0.0)
        return AHEAD + np.column_stack([np.zeros_like(t), np.minimum(y, 0.5), np.zeros_like(t)])

    _, dominant = _run(path, _ticks(2.5))
    assert "anger" not in set(dominant)


@pytest.mark.parametrize(
    ("elevation_deg", "expected"),
    [(0.0, "pleasure"), (35.0, "awe"), (27.0, "awe"), (17.0, "neutral"), (-35.0, "neutral")],
)
def test_a_doll_held_still_shows_the_expression_of_its_elevation(elevation_deg: float, expected: str) -> None:
    e = math.radians(elevation_deg)
    point = EYE + 0.9 * np.array([math.cos(e), 0.0, math.sin(e)])
    _, dominant = _run(lambda t: np.broadcast_to(point, (len(t), 3)), _ticks(2.0))
    assert dominant[-1] == expected


def test_the_face_starts_neutral_and_eases_into_an_expression() -> None:
    face = FaceExpression()
    assert face.dominant == "neutral" and face.weights["neutral"] == 1.0
    first = face.update(0.0, AHEAD, EYE)
    assert first["neutral"] == 1.0
    second = face.update(0.01, AHEAD, EYE)
    assert 0.0 < second["pleasure"] < 0.1


def test_reset_returns_to_neutral_and_allows_time_to_start_over() -> None:
    face = FaceExpression()
    _run(lambda t: np.broadcast_to(AHEAD, (len(t), 3)), _ticks(2.0), face)
    assert face.dominant == "pleasure"
    face.reset()
    assert face.dominant == "neutral"
    face.update(0.0, AHEAD, EYE)


@pytest.mark.parametrize("t_next", [1.0, 0.5])
def test_time_that_does_not_increase_is_refused(t_next: float) -> None:
    face = FaceExpression()
    face.update(1.0, AHEAD, EYE)
    with pytest.raises(ValueError, match="must increase strictly"):
        face.update(t_next, AHEAD, EYE)


@pytest.mark.parametrize(
    ("t_s", "target", "eye"),
    [(float("nan"), AHEAD, EYE), (0.0, np.array([1.0, 0.0]), EYE), (0.0, AHEAD, np.array([np.inf, 0.0, 0.0]))],
)
def test_non_finite_or_misshapen_inputs_are_refused(t_s: float, target: np.ndarray, eye: np.ndarray) -> None:
    with pytest.raises(ValueError):
        FaceExpression().update(t_s, target, eye)


@pytest.mark.parametrize(
    "overrides",
    [
        {"shake_accel_m_per_s2": 0.0},
        {"calm_speed_m_per_s": -0.1},
        {"smoothing_s": float("nan")},
        {"smoothing_s": -1.0},
        {"awe_onset_deg": 30.0, "awe_elevation_deg": 30.0},
        {"resample_s": 0.3},
        {"shake_window_s": True},
    ],
)
def test_face_settings_refuse_nonsense(overrides: dict[str, Any]) -> None:
    with pytest.raises(ValueError):
        FaceSettings(**overrides)


def test_no_smoothing_follows_the_raw_scores_at_once() -> None:
    face = FaceExpression(FaceSettings(smoothing_s=0.0))
    face.update(0.0, AHEAD, EYE)
    assert face.dominant == "pleasure" and face.weights["pleasure"] == 1.0


def test_features_report_what_the_estimator_measured() -> None:
    face = FaceExpression()
    _run(lambda t: np.broadcast_to(EYE + np.array([0.8, 0.0, 0.8]), (len(t), 3)), _ticks(1.0), face)
    assert face.features["elevation_deg"] == pytest.approx(45.0)
    assert face.features["speed_rms_m_per_s"] == 0.0 and face.features["accel_rms_m_per_s2"] == 0.0


def test_a_teleported_doll_restarts_the_motion_history() -> None:
    def path(t: np.ndarray) -> np.ndarray:  # held still, then moved 10 cm sideways within one tick at 2 s
        return AHEAD + np.column_stack([np.zeros_like(t), np.where(t >= 2.0, 0.1, 0.0), np.zeros_like(t)])

    face = FaceExpression()
    t = _ticks(3.0)
    _, dominant = _run(path, t, face)
    assert set(dominant[t >= 1.0]) == {"pleasure"}
    assert face.features["speed_rms_m_per_s"] == 0.0


@pytest.mark.parametrize("rate_hz", [100.0, 200.0])
def test_the_history_arrays_compact_and_grow_without_changing_a_weight(rate_hz: float) -> None:
    """30 s of a shaken, jumping doll at 2 s of window: the arrays fill, compact and grow many times; a face whose
    arrays never have to (room for every row from the start) gives the same floats, tick for tick."""
    settings = FaceSettings(shake_window_s=2.0)
    t = _ticks(30.0, rate_hz)[1:]
    rng = np.random.default_rng(3)
    path = AHEAD + np.cumsum(rng.normal(0.0, 0.004, (len(t), 3)), axis=0)
    path += 0.04 * np.sin(2 * np.pi * 4.5 * t)[:, None] * (np.sin(2 * np.pi * t / 7.0) > 0)[:, None]
    path[rng.choice(len(t), 8, replace=False)] += 0.5  # teleports: the history restarts
    small, roomy = FaceExpression(settings, history_rows=4), FaceExpression(settings, history_rows=len(t) + 1)
    for ti, p in zip(t.tolist(), path, strict=True):
        assert small.update(ti, p, EYE) == roomy.update(ti, p, EYE)
        assert small.features == roomy.features
    assert len(small._times) < len(t)  # it did compact (not only grow to hold everything)


def test_doll_face_weights_match_the_pinned_run() -> None:
    """The weights and features of `doll_face` at 100 Hz every 50 ticks, recorded before the history moved from a
    deque to arrays (pinned/face_doll_face.json, commit in the file): the same floats (1e-12 for a libm ulp)."""
    import json
    from pathlib import Path

    pin = json.loads((Path(__file__).parent / "pinned" / "face_doll_face.json").read_text())
    s = load_scenario("doll_face")
    t = _ticks(s.duration_s)[1:]
    face = FaceExpression()
    got = []
    for k, (ti, p) in enumerate(zip(t.tolist(), s.target_path_m(t), strict=True)):
        w = face.update(ti, p, EYE)
        if k % 50 == 0:
            got.append([*w.values(), *face.features.values()])
    np.testing.assert_allclose(got, pin["rows"], rtol=0.0, atol=1e-12)
