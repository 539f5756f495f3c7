"""Small real models (sda, state, shallow) trained on the tiny dataset, shared by the control tests."""

from __future__ import annotations

from pathlib import Path

import pytest

from neckhead.bench.tiny_model import TINY_TRAINING
from neckhead.biomech.model import NeckModel, builtin_model
from neckhead.trainer.config import preset_config
from neckhead.trainer.run import train_run


@pytest.fixture(scope="session")
def model72() -> NeckModel:
    return builtin_model()


@pytest.fixture(scope="session")
def tiny_runs(tiny_data: Path, tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("control-runs")
    runs = {}
    for arch in ("sda", "state", "shallow"):
        cfg = preset_config(arch, "fast", **TINY_TRAINING)
        runs[arch] = train_run(str(tiny_data), root / arch, cfg, progress=False, verify_data=False).run_dir
    return runs
