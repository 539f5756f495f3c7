"""A real tiny dataset (1,089 poses through the data core), shared by the trainer, control and inference tests."""

from __future__ import annotations

from pathlib import Path

import pytest

from neckhead.biomech.model import builtin_model
from neckhead.biomech.statics import StaticsSettings
from neckhead.data.grid import GRIDS
from neckhead.data.storage import Storage
from neckhead.datagen.core import JobSpec, ModelRef, prepare_output, serial_run


@pytest.fixture(scope="session")
def tiny_data(tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("trainer-tiny")
    model = builtin_model()
    storage = Storage(str(root))
    manifest, _ = prepare_output(storage, JobSpec(GRIDS["tiny"], ModelRef.of(model, None, None, None),
                                                  StaticsSettings()), model)
    serial_run(storage, manifest, model)
    return root
