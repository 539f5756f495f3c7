"""Randomized training scenarios (aggregation rollouts): deterministic, always valid, covering every mode."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from neckhead.control.training_scenarios import random_scenario
from neckhead.simulation.scenario import EYE_MIDPOINT_NEUTRAL_M, LIBRARY_RANGE_DEG, Scenario, parse_scenario


def _full_relative_angles(s: Scenario) -> np.ndarray:
    t = s.sample_times_s()
    return np.vstack([s.relative_angles_deg(t, "neutral"), s.relative_angles_deg(t, "carried")])


def test_random_scenario_is_deterministic_for_a_seed() -> None:
    assert random_scenario(7) == random_scenario(7)


def test_random_scenarios_differ_across_seeds() -> None:
    a, b = random_scenario(1), random_scenario(2)
    assert a != b
    assert not np.array_equal(a.target_path_m(np.arange(0, 10, 0.1)), b.target_path_m(np.arange(0, 10, 0.1)))


@pytest.mark.parametrize("seed", range(50))
def test_random_scenario_is_always_valid(seed: int) -> None:
    s = random_scenario(seed, 12.0, max_tilt_deg=25.0)
    assert parse_scenario(s.to_dict()) == s
    assert np.max(np.abs(_full_relative_angles(s))) <= LIBRARY_RANGE_DEG
    assert np.max(np.abs(s.shoulder_keys[:, 1:])) <= 25.0
    assert s.duration_s == 12.0 and s.target_keys[-1, 0] == pytest.approx(12.0)
    distance = np.linalg.norm(s.target_keys[:, 1:] - EYE_MIDPOINT_NEUTRAL_M, axis=1)
    assert distance.min() >= 0.6 and distance.max() <= 1.35
    assert bool(s.gaze_steps_s()) <= ("gaze_steps" in s.tags)


def test_random_scenarios_cover_every_shoulder_mode_and_gaze_steps() -> None:
    scenarios = [random_scenario(seed) for seed in range(30)]
    tags = {t for s in scenarios for t in s.tags}
    assert {"level", "fixed_tilt", "varying_shoulders", "gaze_steps"} <= tags
    assert sum(bool(s.gaze_steps_s()) for s in scenarios) >= 5


def test_random_scenario_respects_max_tilt() -> None:
    for seed in range(10):
        assert np.max(np.abs(random_scenario(seed, max_tilt_deg=5.0).shoulder_keys[:, 1:])) <= 5.0


@pytest.mark.parametrize(
    ("args", "kwargs"), [((-1,), {}), ((1, 0.0), {}), ((1,), {"max_tilt_deg": 36.0}), ((1, float("nan")), {})]
)
def test_random_scenario_refuses_bad_arguments(args: tuple[Any, ...], kwargs: dict[str, Any]) -> None:
    with pytest.raises(ValueError):
        random_scenario(*args, **kwargs)
