"""Aggregation rollouts with pushes on the skull and held, balanced tones (issue 16 §2)."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest

from neckhead.biomech.model import NeckModel
from neckhead.control.aggregate import (
    PUSH_FIRST_S,
    PUSH_FORWARD_SPREAD_DEG,
    PUSH_S,
    PUSH_TRANSIENT_S,
    AggregateSettings,
    _PushHook,
    collect,
    random_pushes,
    rollout_scenario,
    state_weights,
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


def test_forward_pushes_keep_the_onsets_and_impulses_and_point_along_plus_x() -> None:
    uniform = random_pushes(11, 12.0, 5, (1.0, 3.0))
    forward = random_pushes(11, 12.0, 5, (1.0, 3.0), forward_share=1.0)
    assert [t for t, _ in forward] == [t for t, _ in uniform]
    assert np.allclose([np.linalg.norm(f) for _, f in forward], [np.linalg.norm(f) for _, f in uniform])
    for _, force in forward:
        angle_deg = np.degrees(np.arctan2(force[1], force[0]))
        assert force[2] == 0.0 and abs(angle_deg) <= PUSH_FORWARD_SPREAD_DEG + 1e-9


def test_a_forward_share_makes_about_that_share_of_pushes_forward() -> None:
    def forward_fraction(share: float) -> float:
        pushes = [f for seed in range(60) for _, f in random_pushes(seed, 6.0, 4, (1.0, 3.0), forward_share=share)]
        within = [abs(np.degrees(np.arctan2(f[1], f[0]))) <= PUSH_FORWARD_SPREAD_DEG for f in pushes]
        return float(np.mean(within))

    uniform_within = 2 * PUSH_FORWARD_SPREAD_DEG / 360.0  # a uniform direction lands within the spread this often
    assert abs(forward_fraction(0.0) - uniform_within) < 0.06
    assert abs(forward_fraction(0.5) - (0.5 + 0.5 * uniform_within)) < 0.08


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
        ({"push_forward_share": 1.5}, "push_forward_share must be in \\[0, 1\\]"),
        ({"push_forward_share": float("nan")}, "push_forward_share"),
        ({"push_state_weight": 0.5}, "push_state_weight must be in \\[1, 100\\]"),
        ({"push_state_weight": float("inf")}, "push_state_weight"),
    ],
)
def test_bad_push_and_tone_settings_are_refused(changes: dict[str, object], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        AggregateSettings(**{"scenario_duration_s": 12.0, **changes})  # type: ignore[arg-type]


def test_state_weights_mark_each_push_transient_of_a_pushed_rollout_only() -> None:
    settings = AggregateSettings(scenario_duration_s=6.0, pushes_per_scenario=3, push_state_weight=5.0)
    runs = [{"seed": 7, "states": 600, "pushes": 3}, {"seed": 8, "states": 600}]  # the second rollout unpushed
    w = state_weights(runs, settings)
    ticks = round(PUSH_TRANSIENT_S * settings.loop.control_hz)
    assert w.shape == (1200,) and set(np.unique(w)) == {1.0, 5.0}
    heavy = np.flatnonzero(w == 5.0)
    onsets = [round(t * settings.loop.control_hz) for t, _ in random_pushes(7, 6.0, 3, settings.push_impulse_ns)]
    # a tick k is observed at k / control_hz: the first `ticks` ticks from each onset's tick on (rounded up)
    assert len(heavy) == 3 * ticks and heavy.max() < 600
    assert all(any(o <= k < o + ticks + 1 for o in onsets) for k in heavy)


def test_state_weights_at_one_leave_every_state_alike() -> None:
    settings = AggregateSettings(scenario_duration_s=6.0, pushes_per_scenario=3)
    assert np.array_equal(state_weights([{"seed": 7, "states": 600, "pushes": 3}], settings), np.ones(600))


def test_the_rounds_fine_tune_draws_the_push_transients_by_their_weight(
    model72: NeckModel, tiny_runs: dict[str, Path], tiny_data: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import shutil

    from neckhead.control.aggregate import aggregate
    from neckhead.trainer import finetune

    seen: list[tuple[int, np.ndarray | None]] = []
    real = finetune.fine_tune_on_states

    def spy(parent: Path, data_url: str, inputs: np.ndarray, targets: np.ndarray, out_dir: Path, **kw: Any) -> Any:
        seen.append((len(inputs), kw.get("weights")))
        return real(parent, data_url, inputs, targets, out_dir, **kw)

    monkeypatch.setattr(finetune, "fine_tune_on_states", spy)
    run = tmp_path / "run"
    shutil.copytree(tiny_runs["sda"], run)
    settings = replace(QUICK, pushes_per_scenario=1, push_state_weight=5.0, heldout_scenarios=0)
    aggregate(run, str(tiny_data), model72, settings, log=lambda _: None)
    ((n, weights),) = seen
    assert weights is not None and weights.shape == (n,)
    assert int((weights == 5.0).sum()) == round(PUSH_TRANSIENT_S * settings.loop.control_hz)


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
