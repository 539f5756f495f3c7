"""`bench train` pieces on tiny data: Fig. 4 curves and the static accuracy of an exported model in the physics."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from neckhead.bench.tiny_model import SMOKE_TRAINING, tiny_dataset, train_tiny
from neckhead.bench.train import Fig4Config, StaticAccuracyConfig, fig4_curves, static_accuracy


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tiny_dataset(tmp_path_factory.mktemp("bench-train") / "data")


def test_fig4_gives_one_validation_curve_per_depth_and_pretraining(tiny: Path, tmp_path: Path) -> None:
    cfg = Fig4Config(depths=(1, 2), width=32, pairs_per_epoch=4096, finetune_epochs=2, batch_size=256)
    result = fig4_curves(str(tiny), cfg, tmp_path, log=lambda _: None)
    labels = [c["label"] for c in result["curves"]]
    assert len(labels) == 5 and labels[-1].startswith("shallow")
    assert {(c["depth"], c["pretrained"]) for c in result["curves"][:4]} == {
        (1, True),
        (1, False),
        (2, True),
        (2, False),
    }
    assert all(len(c["val_rmse_per_epoch"]) == 2 for c in result["curves"])


def test_static_accuracy_simulates_network_and_oracle_from_pose_i_to_j(tiny: Path, tmp_path: Path) -> None:
    train_tiny(tiny, tmp_path / "run", finetune_max_epochs=3, val_pairs=1000, test_pairs=1000, time_cap_s=0.0)
    out = static_accuracy(
        tmp_path / "run", str(tiny), StaticAccuracyConfig(pairs=6, duration_s=1.0), log=lambda _: None
    )
    assert out["pairs"] == 6
    assert math.isfinite(out["network"]["median_deg"])
    assert out["oracle"]["median_deg"] < 2.0  # the exact static optimum + reflex reaches the target pose
    assert out["start_error_deg"]["max_deg"] <= 40.0 + 1e-6


def test_static_accuracy_refuses_a_dataset_of_another_anatomy(tiny: Path, tmp_path: Path) -> None:
    import json
    import shutil

    train_tiny(
        tiny,
        tmp_path / "run",
        "mlp",
        recipe=SMOKE_TRAINING,
        hidden=(16,),
        pairs_per_epoch=2048,
        finetune_max_epochs=1,
        val_pairs=500,
        test_pairs=500,
    )
    other = tmp_path / "other"
    shutil.copytree(tiny, other)
    manifest = json.loads((other / "manifest.json").read_text())
    manifest["model"]["anatomy_hash"] = "f" * 64
    (other / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ValueError, match="anatomy hash mismatch"):
        static_accuracy(tmp_path / "run", str(other), StaticAccuracyConfig(pairs=2, duration_s=0.1))
