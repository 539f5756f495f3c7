"""DAgger scenarios that move the wagon: a random base translation path, the doll carried; without it, unchanged."""

from __future__ import annotations

import hashlib
import json

import numpy as np
import pytest

from neckhead.control.training_scenarios import WAGON_DT_S, random_scenario, random_wagon_keys
from neckhead.simulation.scenario import LIBRARY_RANGE_DEG, MAX_BASE_TRAVEL_M, parse_scenario

PLAIN_FINGERPRINT = "0492fa7c355189fb049f4c2b67fc6bf75267276fd25aa0e48c35ea4d76c3b7f3"
"""sha256 of the JSON of random_scenario(seed, 10) for seeds 0-5, plain, at ±35° and with tone, taken at 13e3ebc,
before the wagon keyword existed: a scenario without the wagon must stay byte-identical."""


def _acceleration(keys: np.ndarray) -> np.ndarray:
    """(k - 2, 3) the mean acceleration of each 10 ms interval pair of a key path (the control tick's view)."""
    return np.diff(keys[:, 1:], 2, axis=0) / WAGON_DT_S**2


def test_scenarios_without_the_wagon_are_byte_identical_to_before() -> None:
    digest = hashlib.sha256()
    for seed in range(6):
        for kwargs in ({}, {"max_tilt_deg": 35.0}, {"tone": True}):
            scenario = random_scenario(seed, 10.0, wagon=False, **kwargs)
            digest.update(json.dumps(scenario.to_dict(), sort_keys=True).encode())
    assert digest.hexdigest() == PLAIN_FINGERPRINT


@pytest.mark.parametrize("seed", range(30))
def test_a_wagon_scenario_is_valid_and_keeps_the_plain_paths_relative_to_the_base(seed: int) -> None:
    plain = random_scenario(seed, 12.0, max_tilt_deg=35.0)
    moving = random_scenario(seed, 12.0, max_tilt_deg=35.0, wagon=True)
    assert moving.base_keys is not None and "wagon" in moving.tags
    assert parse_scenario(moving.to_dict()) == moving
    assert np.array_equal(plain.shoulder_keys, moving.shoulder_keys)
    t = moving.sample_times_s()
    for eyes in ("neutral", "carried"):
        relative = moving.relative_angles_deg(t, eyes)
        assert np.max(np.abs(relative)) <= LIBRARY_RANGE_DEG
        # the doll rides on the wagon: its directions from the base are the plain scenario's, to the wagon's
        # curvature between the doll's 50 ms keys (millimetres at a metre)
        assert np.max(np.abs(relative - plain.relative_angles_deg(t, eyes))) < 0.5
    assert np.max(np.abs(moving.base_keys[:, 1:])) < MAX_BASE_TRAVEL_M


def test_wagon_paths_are_deterministic_per_seed_and_differ_across_seeds() -> None:
    assert random_scenario(4, wagon=True) == random_scenario(4, wagon=True)
    assert not np.array_equal(random_wagon_keys(4, 10.0), random_wagon_keys(5, 10.0))


def test_wagon_paths_bump_brake_and_sway_at_the_library_wagons_accelerations() -> None:
    peaks = np.array([np.max(np.abs(_acceleration(random_wagon_keys(seed, 12.0))), axis=0) for seed in range(40)])
    for axis, (lo, hi) in enumerate([(2.5, 3.6), (1.5, 2.6), (2.0, 3.1)]):  # x: starts/braking, y: sway, z: bumps
        moved = peaks[peaks[:, axis] > 0.0, axis]
        assert len(moved) >= 10, f"axis {'xyz'[axis]} moved in only {len(moved)} of 40 paths"
        assert moved.min() >= lo and moved.max() <= hi


def test_wagon_paths_start_at_rest_on_a_10_ms_key_grid_to_the_scenario_end() -> None:
    keys = random_wagon_keys(3, 7.305)
    assert np.allclose(np.diff(keys[:-1, 0]), WAGON_DT_S)
    assert keys[0].tolist() == [0.0, 0.0, 0.0, 0.0] and keys[-1, 0] == pytest.approx(7.305)
    assert np.all(np.abs(keys[:20, 1:]) < 1e-9)  # nothing happens before the first event at 0.3 s or later


def test_a_long_wagon_ride_stays_within_the_base_travel_limit() -> None:
    keys = random_wagon_keys(11, 600.0)
    assert np.max(np.abs(keys[:, 1:])) < MAX_BASE_TRAVEL_M
    assert keys[:, 1].min() > -1.0  # the doll ahead of the wagon never comes back past the origin's eyes
