"""Closed-loop aggregation (DAgger): rounds roll out, label, fine-tune, and are recorded in the model card."""

from __future__ import annotations

from pathlib import Path
from typing import Any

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


def test_aggregation_rounds_are_recorded_in_the_final_model_card(
    model72: NeckModel, tiny_runs: dict[str, Path], tiny_data: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import shutil

    from neckhead.trainer import finetune

    calls: list[dict[str, Any]] = []
    real = finetune.fine_tune_on_states

    def spy(parent: Path, data_url: str, inputs: np.ndarray, targets: np.ndarray, out_dir: Path, **kw: Any) -> Any:
        calls.append({"inputs": inputs.copy(), "heldout": kw.get("heldout")})
        return real(parent, data_url, inputs, targets, out_dir, **kw)

    monkeypatch.setattr(finetune, "fine_tune_on_states", spy)
    run = tmp_path / "run"
    shutil.copytree(tiny_runs["sda"], run)
    lines: list[str] = []
    result = aggregate(run, str(tiny_data), model72, QUICK, log=lines.append)
    assert result.final_dir == run / "aggregated"
    card = read_card(run / "aggregated" / "model.json")
    verify_onnx(card, run / "aggregated" / "model.onnx")
    rounds = card["training"]["aggregation"]
    assert [r["round"] for r in rounds] == [1, 2]
    assert rounds[1]["total_states"] == rounds[0]["new_states"] + rounds[1]["new_states"]
    assert card["metrics"]["aggregation_rounds"] == 2
    # held out: rolled out and labelled, never trained on (in its round or a later one), and reported beside train
    for r in rounds:
        assert r["heldout_states"] > 0 and r["heldout_states_mse"] is not None and r["heldout_states_mse"] >= 0
        assert r["states_mse"] >= 0
        assert {h["seed"] for h in r["heldout_rollouts"]}.isdisjoint(s["seed"] for q in rounds for s in q["rollouts"])
    assert card["metrics"]["aggregation_heldout_states_mse"] == rounds[-1]["heldout_states_mse"]
    assert len(calls) == 2
    trained = np.concatenate([c["inputs"] for c in calls])
    for c in calls:
        hx, _ = c["heldout"]
        assert len(hx) > 0
        assert not (hx[:, None, :] == trained[None, :, :]).all(axis=2).any()  # no held-out row was trained on
    progress = [line for line in lines if line.startswith("aggregate round")]
    assert len(progress) == 2 and all("train" in line and "held-out" in line for line in progress)
    assert onnx_controller(run / "aggregated", model72).describe()["aggregation_rounds"] == 2


def test_aggregate_settings_are_validated() -> None:
    with pytest.raises(ValueError, match="rounds"):
        AggregateSettings(rounds=0)
    with pytest.raises(ValueError, match="heldout_scenarios"):
        AggregateSettings(heldout_scenarios=-1)
    with pytest.raises(ValueError, match="heldout_scenarios"):
        AggregateSettings(scenarios_per_round=999, heldout_scenarios=2)
