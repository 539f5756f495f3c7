"""Fine-tuning on extra states drawn by weight (the aggregation's push transients, issue 16 §2)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import onnxruntime as ort
import pytest

from neckhead.bench.tiny_model import TINY_TRAINING
from neckhead.trainer.config import preset_config
from neckhead.trainer.finetune import fine_tune_on_states
from neckhead.trainer.loop import TrainingError
from neckhead.trainer.run import train_run


@pytest.fixture(scope="module")
def parent(tiny_data: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    run = tmp_path_factory.mktemp("finetune-weights") / "parent"
    train_run(str(tiny_data), run, preset_config("sda", "fast", **TINY_TRAINING), progress=False, verify_data=False)
    return run


def _conflicting_states() -> tuple[np.ndarray, np.ndarray]:
    """The same 128 inputs twice, labelled 0.3 the first time and 0.7 the second."""
    rng = np.random.default_rng(5)
    x = rng.normal(0.0, 0.2, size=(128, 74)).astype(np.float32)
    x[:, 2:] = np.abs(x[:, 2:])
    y = np.concatenate([np.full((128, 72), 0.3), np.full((128, 72), 0.7)]).astype(np.float32)
    return np.concatenate([x, x]), y


def test_weighted_states_pull_the_fit_toward_the_heavier_label(parent: Path, tiny_data: Path, tmp_path: Path) -> None:
    x, y = _conflicting_states()
    weights = np.concatenate([np.full(128, 9.0), np.ones(128)])
    fine_tune_on_states(
        parent, str(tiny_data), x, y, tmp_path / "child", epochs=200, lr=3e-3, static_fraction=0.0, weights=weights
    )
    out = ort.InferenceSession(str(tmp_path / "child" / "model.onnx")).run(None, {"input": x[:128]})[0]
    # uniform draws would settle near 0.5, the two labels' mean; 9:1 toward 0.3 settles near 0.34
    assert float(np.mean(out)) < 0.4  # measured: 0.34 (uniform: 0.50)


@pytest.mark.parametrize(
    "weights",
    [np.ones(3), -np.ones(256), np.zeros(256), np.full(256, np.nan)],
    ids=["wrong-length", "negative", "all-zero", "nan"],
)
def test_bad_state_weights_are_refused(parent: Path, tiny_data: Path, tmp_path: Path, weights: np.ndarray) -> None:
    x, y = _conflicting_states()
    with pytest.raises(TrainingError, match="weights need 256 finite values"):
        fine_tune_on_states(parent, str(tiny_data), x, y, tmp_path / "child", epochs=1, weights=weights)
