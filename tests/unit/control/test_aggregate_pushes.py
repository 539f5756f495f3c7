"""Aggregation rollouts with pushes on the skull and held, balanced tones (issue 16 §2)."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import mujoco
import numpy as np
import pytest

from neckhead.biomech.model import NeckModel
from neckhead.control.aggregate import (
    PUSH_FIRST_S,
    PUSH_S,
    AggregateSettings,
    _PushHook,
    collect,
    random_pushes,
    rollout_scenario,
)
from neckhead.control.controllers import ControllerError

QUICK = AggregateSettings(rounds=1, scenarios_per_round=1, scenario_duration_s=2.5, epochs=1)


def test_random_pushes_are_deterministic_per_seed() -> None:
    a, b = random_pushes(4, 12.0, 5, (1.0, 3.0)), random_pushes(4, 12.0, 5, (1.0, 3.0))
    assert [t for t, _ in a] == [t for t, _ in b]
    assert all(np.array_equal(fa, fb) for (_, fa), (_, fb) in zip(a, b, strict=True))
    assert [t for t, _ in a] != [t for t, _ in random_pushes(5, 12.0, 5, (1.0, 3.0))]


def test_random_pushes_are_spaced_horizontal_and_within_the_impulse_range() -> None:
    pushes = random_pushes(11, 12.0, 5, (1.5, 2.5))
    onsets = [t for t, _ in pushes]
    assert len(pushes) == 5 and onsets == sorted(onsets)
    assert onsets[0] >= PUSH_FIRST_S and onsets[-1] + PUSH_S <= 12.0 - 1.0
    assert min(np.diff(onsets)) >= 0.5 * (12.0 - 1.0 - PUSH_FIRST_S) / 5
    for _, force in pushes:
        assert force[2] == 0.0
        assert 1.5 - 1e-9 <= np.linalg.norm(force) * PUSH_S <= 2.5 + 1e-9


def test_no_pushes_asked_gives_none() -> None:
    assert random_pushes(3, 12.0, 0, (1.0, 3.0)) == []


def test_push_hook_applies_the_force_for_one_push_duration_only(model72: NeckModel) -> None:
    d = mujoco.MjData(model72.mj)
    force = np.array([100.0, 0.0, 0.0])
    hook = _PushHook(model72.head_body_id, [(0.5, force)], 0.001)
    pushed = []
    for k in range(400, 600):
        hook(d, k * 0.001)  # after the step ending at t: the force of the next step
        pushed.append(bool(np.any(d.xfrc_applied[model72.head_body_id, :3] != 0.0)))
    assert sum(pushed) == round(PUSH_S / 0.001)
    assert pushed.index(True) == 100  # set after the step ending at 0.5 s: the steps from 0.5 s on are pushed


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"pushes_per_scenario": -1}, "pushes_per_scenario"),
        ({"pushes_per_scenario": 11}, "pushes_per_scenario must be an integer in \\[0, 10\\]"),
        ({"scenario_duration_s": 2.0, "pushes_per_scenario": 1}, "pushes_per_scenario"),
        ({"push_impulse_ns": (0.0, 2.0)}, "push_impulse_ns"),
        ({"push_impulse_ns": (3.0, 2.0)}, "push_impulse_ns"),
        ({"push_impulse_ns": (1.0, 11.0)}, "push_impulse_ns"),
        ({"push_impulse_ns": (1.0, float("nan"))}, "push_impulse_ns"),
        ({"tones": (0.0, 1.5)}, "each of tones must be in \\[0, 1\\]"),
        ({"tones": (float("nan"),)}, "each of tones"),
    ],
)
def test_bad_push_and_tone_settings_are_refused(changes: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        AggregateSettings(**{"scenario_duration_s": 12.0, **changes})  # type: ignore[arg-type]


def test_held_tones_cycle_over_the_rounds_scenarios(model72: NeckModel) -> None:
    settings = AggregateSettings(scenario_duration_s=6.0, tones=(0.0, 0.5, 1.0))
    held = [rollout_scenario(model72, 100 + j, j, settings, tone_input=True) for j in range(4)]
    tones = [float(s.tone_path(np.array([3.0]))[0]) for s in held]
    assert tones == [0.0, 0.5, 1.0, 0.0]
    assert all(s.tone_keys is not None and len(s.tone_keys) == 1 for s in held)
    # the doll and shoulder paths are the random scenario's own
    plain = rollout_scenario(model72, 101, 1, replace(settings, tones=()), tone_input=False)
    assert np.array_equal(held[1].target_keys, plain.target_keys) and plain.tone_keys is None


def test_a_tone_network_without_held_tones_gets_the_random_tone_path(model72: NeckModel) -> None:
    scenario = rollout_scenario(model72, 7, 0, AggregateSettings(scenario_duration_s=12.0), tone_input=True)
    assert scenario.tone_keys is not None and len(scenario.tone_keys) > 1


def test_held_tones_for_a_network_without_a_tone_input_are_refused(
    model72: NeckModel, tiny_runs: dict[str, Path]
) -> None:
    with pytest.raises(ControllerError, match="need a network with a tone input"):
        collect(model72, tiny_runs["sda"], [7], replace(QUICK, tones=(1.0,)))


def test_pushed_rollouts_visit_other_states_deterministically(model72: NeckModel, tiny_runs: dict[str, Path]) -> None:
    pushed = replace(QUICK, pushes_per_scenario=1, push_impulse_ns=(2.0, 2.0))
    x1, y1, runs = collect(model72, tiny_runs["sda"], [7], pushed)
    x2, y2, _ = collect(model72, tiny_runs["sda"], [7], pushed)
    x0, _, plain_runs = collect(model72, tiny_runs["sda"], [7], QUICK)
    assert np.array_equal(x1, x2) and np.array_equal(y1, y2)
    assert runs[0]["pushes"] == 1 and "pushes" not in plain_runs[0]
    onset = random_pushes(7, 2.5, 1, (2.0, 2.0))[0][0]
    before = round(onset * 100)  # 100 Hz ticks: identical up to the push, then the head is knocked off
    assert np.array_equal(x1[:before], x0[:before])
    assert not np.allclose(x1[before + 2 :], x0[before + 2 :])


def test_settings_record_as_json_values_for_the_model_card() -> None:
    recorded = AggregateSettings(scenario_duration_s=12.0, tones=(0.0, 1.0), pushes_per_scenario=2).to_dict()
    assert recorded["tones"] == [0.0, 1.0] and recorded["push_impulse_ns"] == [1.0, 3.0]
    assert json.loads(json.dumps(recorded)) == recorded
