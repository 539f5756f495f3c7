"""DAgger for a network with a tone input: its randomized scenarios carry a tone path; everyone else's are unchanged."""

from __future__ import annotations

import numpy as np
import pytest

from neckhead.control.training_scenarios import random_scenario


@pytest.mark.parametrize("seed", [0, 7, 123])
def test_a_toned_training_scenario_keeps_the_paths_and_adds_a_valid_tone_path(seed: int) -> None:
    plain = random_scenario(seed, 12.0)
    toned = random_scenario(seed, 12.0, tone=True)
    assert plain.tone_keys is None
    assert np.array_equal(plain.target_keys, toned.target_keys)
    assert np.array_equal(plain.shoulder_keys, toned.shoulder_keys)
    assert toned.tone_keys is not None and len(toned.tone_keys) >= 3
    tones = toned.tone_path(np.linspace(0.0, 12.0, 1201))
    assert tones.min() >= 0.0 and tones.max() <= 1.0 and np.ptp(tones) > 0.1  # the tone really varies


def test_toned_training_scenarios_are_deterministic_per_seed() -> None:
    a, b = random_scenario(5, 10.0, tone=True), random_scenario(5, 10.0, tone=True)
    assert a == b and a != random_scenario(6, 10.0, tone=True)
