"""DAgger scenarios with edge tilts: half of the fixed tilts on the range's edge, the rest of the scenario unchanged."""

from __future__ import annotations

import numpy as np
import pytest

from neckhead.control.training_scenarios import random_scenario
from neckhead.simulation.scenario import LIBRARY_RANGE_DEG, parse_scenario


def _time_share_at(max_tilt_deg: float, edge_tilts: bool, pitch_at_least_deg: float) -> float:
    t = np.linspace(0.0, 10.0, 1001)
    shares = []
    for seed in range(200):
        s = random_scenario(seed, 10.0, max_tilt_deg=max_tilt_deg, edge_tilts=edge_tilts)
        shares.append(np.mean(np.degrees(s.shoulders_path_rad(t))[:, 0] >= pitch_at_least_deg))
    return float(np.mean(shares))


def test_edge_tilts_put_half_of_the_fixed_tilts_on_the_ranges_edge() -> None:
    fixed = [random_scenario(seed, max_tilt_deg=35.0, edge_tilts=True) for seed in range(200)]
    fixed = [s for s in fixed if "fixed_tilt" in s.tags]
    on_edge = [bool(np.isclose(np.max(np.abs(s.shoulder_keys[0, 1:])), 35.0)) for s in fixed]
    assert 0.35 <= np.mean(on_edge) <= 0.65
    assert np.max([np.max(np.abs(s.shoulder_keys[:, 1:])) for s in fixed]) <= 35.0


def test_edge_tilts_roughly_double_the_rollout_time_at_a_strong_forward_tilt() -> None:
    assert _time_share_at(35.0, True, 30.0) >= 1.5 * _time_share_at(35.0, False, 30.0)


@pytest.mark.parametrize("seed", range(20))
def test_an_edge_tilt_scenario_is_valid_and_keeps_the_plain_doll_path_and_mode(seed: int) -> None:
    plain = random_scenario(seed, 12.0, max_tilt_deg=35.0)
    edged = random_scenario(seed, 12.0, max_tilt_deg=35.0, edge_tilts=True)
    assert parse_scenario(edged.to_dict()) == edged
    assert plain.tags == edged.tags
    t = edged.sample_times_s()
    assert np.max(np.abs(edged.relative_angles_deg(t, "carried"))) <= LIBRARY_RANGE_DEG
    if "fixed_tilt" not in plain.tags:
        assert edged == plain  # only fixed tilts move to the edge
