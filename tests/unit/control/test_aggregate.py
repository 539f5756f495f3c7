"""Closed-loop aggregation (DAgger): rounds roll out, label, fine-tune, and are recorded in the model card."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from neckhead.biomech.model import NeckModel
from neckhead.control.aggregate import AggregateSettings, aggregate, collect
from neckhead.control.controllers import onnx_controller
from neckhead.modelcard.card import read_card, verify_onnx

QUICK = AggregateSettings(rounds=2, scenarios_per_round=1, scenario_duration_s=1.5, epochs=1)


def test_rollout_states_are_labelled_by_the_static_optimum(model72: NeckModel, tiny_runs: dict[str, Path]) -> None:
    x, y, runs = collect(model72, tiny_runs["sda"], [7], QUICK)
    assert x.shape == (150, 74) and y.shape == (150, 72)
    assert runs[0]["states"] == 150
    assert np.all((y >= 0) & (y <= 1)) and np.all(np.isfinite(x))


def test_aggregation_rounds_are_recorded_in_the_final_model_card(model72: NeckModel, tiny_runs: dict[str, Path],
                                                                 tiny_data: Path, tmp_path: Path) -> None:
    import shutil

    run = tmp_path / "run"
    shutil.copytree(tiny_runs["sda"], run)
    result = aggregate(run, str(tiny_data), model72, QUICK, log=lambda _msg: None)
    assert result.final_dir == run / "aggregated"
    card = read_card(run / "aggregated" / "model.json")
    verify_onnx(card, run / "aggregated" / "model.onnx")
    rounds = card["training"]["aggregation"]
    assert [r["round"] for r in rounds] == [1, 2]
    assert rounds[1]["total_states"] == rounds[0]["new_states"] + rounds[1]["new_states"]
    assert card["metrics"]["aggregation_rounds"] == 2
    assert onnx_controller(run / "aggregated", model72).describe()["aggregation_rounds"] == 2


def test_aggregate_settings_are_validated() -> None:
    with pytest.raises(ValueError, match="rounds"):
        AggregateSettings(rounds=0)
