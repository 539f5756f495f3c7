"""Metrics of a run: settle times, statistics without NaN, face windows, the plot."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, get_args, get_origin, get_type_hints, is_typeddict

import numpy as np
import pytest

from neckhead.biomech.model import NeckModel
from neckhead.control.evaluate import EvalMetrics, evaluate, loop_settings_for, plot_rollout, settle_times
from neckhead.simulation.loop import LoopSettings, OracleController, ReflexOnlyController
from neckhead.simulation.scenario import load_scenario, parse_scenario


def test_settle_time_is_when_the_error_stays_below_the_bound() -> None:
    t = np.arange(0, 3, 0.01)
    err = np.where(t < 1.0, 1.0, np.where(t < 1.3, 30.0, 1.0))
    err[(t >= 2.0) & (t < 2.5)] = 20.0  # second step at 2.0, settles at 2.5
    settle = settle_times(t, err, (1.0, 2.0), 3.0)
    assert settle[0] == pytest.approx(0.3, abs=0.011)
    assert settle[1] == pytest.approx(0.5, abs=0.011)


def test_a_step_that_never_settles_has_no_settle_time() -> None:
    t = np.arange(0, 2, 0.01)
    assert settle_times(t, np.full(t.shape, 10.0), (1.0,), 2.0) == [None]


def test_metrics_follow_the_contract_and_are_strict_json(model72: NeckModel) -> None:
    scenario = load_scenario("gaze_steps_40")
    metrics, _ = evaluate(model72, OracleController(), scenario, LoopSettings())
    for key in ("head_error_deg", "gaze_error_deg"):
        assert set(metrics[key]) == {"rms", "p95", "max"}
    assert metrics["collapsed"] is False and metrics["realtime_factor"] > 0
    assert metrics["controller"]["name"] == "oracle"
    assert metrics["steps"]["count"] == len(scenario.gaze_steps_s())
    assert metrics["steps"]["all_settled"]
    json.dumps(metrics, allow_nan=False)


def _same_keys(value: Any, hint: Any, where: str) -> None:
    """`value` has exactly the keys of the TypedDict `hint` (recursively, lists of TypedDicts included)."""
    if is_typeddict(hint):
        assert set(value) == set(get_type_hints(hint)), f"{where}: {sorted(value)} vs {sorted(get_type_hints(hint))}"
        for key, sub in get_type_hints(hint).items():
            _same_keys(value[key], sub, f"{where}.{key}")
    elif get_origin(hint) is list and get_args(hint) and is_typeddict(get_args(hint)[0]):
        for i, item in enumerate(value):
            _same_keys(item, get_args(hint)[0], f"{where}[{i}]")


def test_the_metrics_file_has_exactly_the_keys_of_eval_metrics(model72: NeckModel) -> None:
    for name in ("gaze_steps_40", "doll_face"):  # the second one scores face windows
        metrics, _ = evaluate(model72, OracleController(), load_scenario(name), LoopSettings())
        _same_keys(metrics, EvalMetrics, name)
    assert EvalMetrics.__required_keys__ == frozenset(get_type_hints(EvalMetrics))


def test_a_collapsed_run_reports_its_time_and_keeps_metrics_finite(model72: NeckModel) -> None:
    scenario = parse_scenario(
        {
            "name": "fall",
            "duration_s": 8.0,
            "target": {"keys": [[0.0, 1.0, 0.0, 0.17]]},
            "shoulders": {"keys": [[0.0, 25.0, 0.0]]},
        }
    )
    # no velocity gain and a tiny length gain: the minimum-effort equilibrium is unstable and the head falls
    metrics, _ = evaluate(model72, ReflexOnlyController(model72.n_muscles), scenario, LoopSettings(kp=0.5, kd=0.0))
    assert metrics["collapsed"] is True
    assert 0 < metrics["collapse_time_s"] < 8.0 and metrics["collapse_reason"]
    text = json.dumps(metrics, allow_nan=False)
    assert "NaN" not in text


def test_face_windows_are_scored(model72: NeckModel) -> None:
    metrics, _ = evaluate(model72, OracleController(), load_scenario("doll_face"), LoopSettings())
    assert [w["expected"] for w in metrics["face"]] == [e for _, _, e in load_scenario("doll_face").expect_expressions]
    assert all(w["share"] >= 0.8 for w in metrics["face"]), metrics["face"]


def test_shallow_setpoint_default_is_level_and_can_be_overridden() -> None:
    class Shallow:
        preferred_setpoint = "level"

    scenario = load_scenario("tilt_left_25")
    assert loop_settings_for(Shallow(), LoopSettings(), scenario).setpoint == "level"  # type: ignore[arg-type]
    assert loop_settings_for(Shallow(), LoopSettings(), scenario, "sensed").setpoint == "sensed"  # type: ignore[arg-type]
    assert loop_settings_for(OracleController(), LoopSettings(), scenario).setpoint == "sensed"


def test_plot_is_written(model72: NeckModel, tmp_path: Path) -> None:
    scenario = load_scenario("level_doll_orbit")
    metrics, rollout = evaluate(
        model72, ReflexOnlyController(model72.n_muscles), scenario, LoopSettings(physics_dt_s=0.002)
    )
    plot_rollout(rollout, metrics, tmp_path / "run.png")
    assert (tmp_path / "run.png").stat().st_size > 10_000
    assert math.isfinite(metrics["head_error_deg"]["rms"])
